"""The in-process runner's cost against team size, optionally beside an older commit's.

    python -m benchmarks.runner                  # N = 25, 50, 100, 200, and 20 on the L
    python -m benchmarks.runner --against REV    # the same with commit REV's runner, in turns

Each team cages a disc sized for it (a 32-gon whose cage holds N at the density of
`benchmarks/scale/hundred.toml`), lockstep, no laser, for `--ticks` ticks from the start: the
wall time per tick, and × real time. The fitted exponent is the slope of log(time per tick)
against log N over the discs (2: all to all; 1: grows as N). The L with 20 robots (Table II's
large band, dt 0.05) runs to the end of its task. With `--against`, each measurement runs in
a fresh interpreter, the two commits in turns, so the ratio holds on a noisy machine. Nothing is
asserted.
"""

from __future__ import annotations

import argparse
import json
import math
import os
import subprocess
import sys
import tarfile
import tempfile
import time
from pathlib import Path
from typing import Any

ROOT = Path(__file__).resolve().parents[1]
SIZES = (25, 50, 100, 200)
DENSITY = 0.097  # disc radius per robot (m): hundred.toml's 9.7 m for 100

_MEASURE = """
import json, sys, time
from swarm.run.inprocess import run_inprocess
from swarm.scenario.config import Scenario
spec, ticks = json.loads(sys.argv[1]), int(sys.argv[2])
sc = Scenario(**spec)
start = time.perf_counter()
results, _ = run_inprocess(sc, scans=False, max_ticks=ticks or None)
wall = time.perf_counter() - start
print(json.dumps({"wall": wall, "ticks": results["ticks"], "sim_time": results["sim_time"],
                  "success": results["success"]}))
"""


def disc(folder: Path, robots: int) -> Path:
    """A 32-gon of radius DENSITY × robots as an object file."""
    radius = DENSITY * robots
    angles = [2 * math.pi * k / 32 for k in range(32)]
    vertices = [[round(radius * math.cos(a), 4), round(radius * math.sin(a), 4)] for a in angles]
    path = folder / f"disc-{robots}.toml"
    path.write_text(f"[object]\nmass = {2.0 * robots}\nfriction = 0.5\nvertices = {vertices}\n")
    return path


def scenarios(folder: Path) -> list[tuple[str, int, dict[str, Any], int]]:
    """(label, N, scenario keys, ticks) for each measurement; 0 ticks: to the task's end."""
    out: list[tuple[str, int, dict[str, Any], int]] = []
    for n in SIZES:
        spec = {
            "object": str(disc(folder, n)),
            "robots": n,
            "dt": 0.1,
            "seed": 1,
            "spawn_inner": 1.0,
            "spawn_outer": 3.0,
            "laser": False,
            "controller": {"workspace_radius": DENSITY * n + 10.0},
        }
        out.append((f"disc, N = {n}", n, spec, 40))
    out.append(("L, N = 20", 20, {"object": "L", "robots": 20, "seed": 3, "laser": False}, 0))
    return out


def tree_at(rev: str, folder: Path) -> Path:
    """Commit `rev`'s `swarm/` package, unpacked under `folder`."""
    archive = subprocess.run(
        ["git", "-C", str(ROOT), "archive", rev, "swarm"], check=True, capture_output=True
    ).stdout
    where = folder / f"tree-{rev}"
    where.mkdir()
    with tempfile.TemporaryFile() as tmp:
        tmp.write(archive)
        tmp.seek(0)
        with tarfile.open(fileobj=tmp) as tar:
            tar.extractall(where, filter="data")
    return where


def measure(spec: dict[str, Any], ticks: int, tree: Path) -> dict[str, Any]:
    env = {**os.environ, "PYTHONPATH": str(tree)}
    done = subprocess.run(
        [sys.executable, "-c", _MEASURE, json.dumps(spec), str(ticks)],
        check=True,
        capture_output=True,
        text=True,
        env=env,
        cwd=tree,
    )
    row: dict[str, Any] = json.loads(done.stdout.strip().splitlines()[-1])
    row["per_tick_ms"] = row["wall"] / max(1, row["ticks"]) * 1e3
    row["x_real_time"] = row["sim_time"] / row["wall"]
    return row


def exponent(rows: list[tuple[int, float]]) -> float:
    """The least-squares slope of log(cost) against log(N)."""
    xs = [math.log(n) for n, _ in rows]
    ys = [math.log(c) for _, c in rows]
    mx, my = sum(xs) / len(xs), sum(ys) / len(ys)
    return sum((x - mx) * (y - my) for x, y in zip(xs, ys, strict=True)) / sum(
        (x - mx) ** 2 for x in xs
    )


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--against", metavar="REV", help="also measure commit REV's runner")
    parser.add_argument("--json", default=str(ROOT / "benchmarks/runner-last.json"))
    args = parser.parse_args()
    out: dict[str, Any] = {"date": time.strftime("%Y-%m-%d %H:%M UTC", time.gmtime()), "rows": []}
    with tempfile.TemporaryDirectory() as folder:
        trees = {"now": ROOT}
        if args.against:
            trees = {args.against: tree_at(args.against, Path(folder)), "now": ROOT}
        print("| team | " + " | ".join(f"{name}: per tick, × real time" for name in trees) + " |")
        print("|---|" + "---:|" * len(trees))
        for label, n, spec, ticks in scenarios(Path(folder)):
            row: dict[str, Any] = {"label": label, "n": n, "ticks": ticks}
            for name, tree in trees.items():
                row[name] = measure(spec, ticks, tree)
            out["rows"].append(row)
            cells = " | ".join(
                f"{row[name]['per_tick_ms']:.1f} ms, {row[name]['x_real_time']:.2f}×"
                for name in trees
            )
            print(f"| {label} | {cells} |", flush=True)
    for name in trees:
        discs = [(r["n"], r[name]["per_tick_ms"]) for r in out["rows"] if r["n"] in SIZES]
        out[f"exponent_{name}"] = exponent(discs)
        print(f"fitted exponent ({name}, N = {', '.join(map(str, SIZES))}): {exponent(discs):.2f}")
    Path(args.json).write_text(json.dumps(out, indent=2))
    print(f"written: {args.json}")


if __name__ == "__main__":
    main()
