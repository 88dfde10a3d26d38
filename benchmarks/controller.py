"""Cost of one control step per robot vs the number of neighbours.

    python -m benchmarks.controller

Prints a table; numbers are medians over repeated runs on this machine (no assertions anywhere).
"""

from __future__ import annotations

import math
import time

import numpy as np

from swarm.behaviors import (
    Cage,
    CagingController,
    ControllerParams,
    Mode,
    ModeState,
    NeighbourStates,
)
from swarm.shapes import torus


def neighbours_on_ring(m: int, radius: float, rng: np.random.Generator) -> NeighbourStates:
    a = np.sort(rng.uniform(0.2, 2 * math.pi - 0.2, m))
    r = radius + rng.uniform(0.0, 1.5, m)
    rows = [
        (f"n{k}", r[k] * math.cos(a[k]), r[k] * math.sin(a[k]), int(Mode.SURROUND), 2)
        for k in range(m)
    ]
    return NeighbourStates.from_rows(rows)


def time_step(m: int, repeats: int = 7, inner: int = 400) -> float:
    """Median seconds per `CagingController.step` with m neighbours."""
    params = ControllerParams(sensing_radius=10.0)  # every neighbour enters the sums
    t = torus()
    cage = Cage.for_object(t.d_min, t.d_max, 0.08, params, t.enclosing_radius)
    nb = neighbours_on_ring(m, cage.radius, np.random.default_rng(m))
    q = np.array([cage.radius, 0.0])
    ctrl = CagingController(params, ModeState(Mode.SURROUND))
    samples = []
    for _ in range(repeats):
        t0 = time.perf_counter()
        for _ in range(inner):
            ctrl.step(q, 1.5, np.zeros(2), cage, nb)
        samples.append((time.perf_counter() - t0) / inner)
    return float(np.median(samples))


def main() -> None:
    base = time_step(0)
    print("| neighbours | step (µs) | vs 0 neighbours |")
    print("|---:|---:|---:|")
    for m in (0, 5, 20, 50):
        t = time_step(m)
        print(f"| {m} | {t * 1e6:.1f} | {t / base:.2f}× |")


if __name__ == "__main__":
    main()
