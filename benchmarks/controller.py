"""Cost of one control step per robot vs the number of neighbours.

    python -m benchmarks.controller                  # this checkout
    python -m benchmarks.controller --against REV    # beside the controller of commit REV

Prints a table; numbers are medians over repeated runs on this machine (no assertions anywhere).
With `--against`, both versions are timed in turns in one process, so the ratio holds even
when the machine's speed drifts. Rows with "close" put one neighbour within the contact guard.
"""

from __future__ import annotations

import argparse
import importlib.util
import math
import subprocess
import sys
import tempfile
import time
from collections.abc import Callable
from pathlib import Path
from types import SimpleNamespace

import numpy as np

from swarm import behaviors as step_module
from swarm import control
from swarm.scenario.shapes import torus

ROOT = Path(__file__).resolve().parents[1]
NOW = SimpleNamespace(**{**vars(control), **vars(step_module)})  # the controller of this checkout


def neighbours_on_ring(
    m: int, radius: float, rng: np.random.Generator, b: SimpleNamespace = NOW, close: bool = False
) -> object:
    a = np.sort(rng.uniform(0.2, 2 * math.pi - 0.2, m))
    r = radius + rng.uniform(0.0, 1.5, m)
    rows = [
        (f"n{k}", r[k] * math.cos(a[k]), r[k] * math.sin(a[k]), int(b.Mode.SURROUND), 2)
        for k in range(m)
    ]
    if close and m:
        rows[0] = ("n0", radius + 0.3, 0.1, int(b.Mode.SURROUND), 2)  # 0.32 m from q
    return b.NeighbourStates.from_rows(rows)


def stepper(m: int, b: SimpleNamespace = NOW, close: bool = False) -> Callable[[], object]:
    """One `CagingController.step` with m neighbours on the torus's ring, in SURROUND."""
    params = b.ControllerParams(sensing_radius=10.0)  # every neighbour enters the sums
    t = torus()
    cage = b.Cage.for_object(t.d_min, t.d_max, 0.08, params, t.enclosing_radius)
    nb = neighbours_on_ring(m, cage.radius, np.random.default_rng(m), b, close)
    q = np.array([cage.radius, 0.0])
    ctrl = b.CagingController(params, b.ModeState(b.Mode.SURROUND))
    return lambda: ctrl.step(q, 1.5, np.zeros(2), cage, nb)


def time_steps(
    steps: list[Callable[[], object]], repeats: int = 7, inner: int = 400
) -> list[float]:
    """Median seconds per call of each, timed in turns."""
    samples: list[list[float]] = [[] for _ in steps]
    for _ in range(repeats):
        for step, acc in zip(steps, samples, strict=True):
            t0 = time.perf_counter()
            for _ in range(inner):
                step()
            acc.append((time.perf_counter() - t0) / inner)
    return [float(np.median(acc)) for acc in samples]


def time_step(m: int, repeats: int = 7, inner: int = 400) -> float:
    """Median seconds per `CagingController.step` with m neighbours."""
    return time_steps([stepper(m)], repeats, inner)[0]


def behaviors_at(rev: str) -> SimpleNamespace:
    """The controller as it was at commit `rev`, imported under other names. Three layouts have
    held it: swarm/behaviors.py alone; the package swarm/control/ (with `controller.py`); and
    swarm/control/ for the equations beside swarm/behaviors.py for the step."""

    def show(path: str) -> str | None:
        done = subprocess.run(
            ["git", "-C", str(ROOT), "show", f"{rev}:{path}"], capture_output=True, text=True
        )
        return done.stdout if done.returncode == 0 else None

    def rename(text: str) -> str:
        return text.replace("swarm.control", "then_swarm.control").replace(
            "swarm.behaviors", "then_swarm.behaviors"
        )

    tmp = Path(tempfile.mkdtemp())
    package = tmp / "then_swarm"
    package.mkdir()
    (package / "__init__.py").write_text("")
    single = show("swarm/behaviors.py")
    if single is not None:
        (package / "behaviors.py").write_text(rename(single))
    listing = subprocess.run(
        ["git", "-C", str(ROOT), "ls-tree", "--name-only", f"{rev}:swarm/control"],
        capture_output=True,
        text=True,
    ).stdout.split()
    if listing:
        (package / "control").mkdir()
        for name in listing:
            (package / "control" / name).write_text(rename(show(f"swarm/control/{name}") or ""))
    sys.path.insert(0, str(tmp))
    try:
        if not listing:
            return SimpleNamespace(**vars(importlib.import_module("then_swarm.behaviors")))
        control = importlib.import_module("then_swarm.control")
        names = dict(vars(control))
        step = "then_swarm.behaviors" if single is not None else "then_swarm.control.controller"
        names.update(vars(importlib.import_module(step)))
        return SimpleNamespace(**names)
    finally:
        sys.path.remove(str(tmp))


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--against", metavar="REV", help="also time the controller of this commit")
    args = parser.parse_args()
    cases = [(m, close) for m in (0, 5, 20, 50) for close in (False, True) if m or not close]
    if args.against:
        then = behaviors_at(args.against)
        print(f"| neighbours | {args.against} (µs) | now (µs) | now / then |")
        print("|---|---:|---:|---:|")
        for m, close in cases:
            old, new = time_steps([stepper(m, then, close), stepper(m, NOW, close)])
            label = f"{m}{', close' if close else ''}"
            print(f"| {label} | {old * 1e6:.1f} | {new * 1e6:.1f} | {new / old:.2f} |")
        return
    base = time_step(0)
    print("| neighbours | step (µs) | vs 0 neighbours |")
    print("|---:|---:|---:|")
    for m, close in cases:
        t = time_steps([stepper(m, close=close)])[0]
        label = f"{m}{', close' if close else ''}"
        print(f"| {label} | {t * 1e6:.1f} | {t / base:.2f}× |")


if __name__ == "__main__":
    main()
