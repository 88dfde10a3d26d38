"""A kinematic point-robot sketch of the controller, for tests only.

Robots are their points P (single integrators, eq 1) moving at the controller's commanded u,
with every robot seeing every other (the sketch has no sensing limits beyond the controller's).
It shows convergence of the fields; it cannot reproduce the tables (trap 7: no contact physics).
"""

from __future__ import annotations

from collections.abc import Callable

import numpy as np

from swarm.control.cage import Cage
from swarm.control.fields import control_velocity, saturate
from swarm.control.params import ControllerParams


def simulate(
    start: np.ndarray,
    cage: Cage,
    params: ControllerParams,
    steps: int,
    dt: float = 0.01,
    centre: Callable[[float], np.ndarray] | None = None,
    gain: float | None = None,
) -> tuple[np.ndarray, float]:
    """Integrate point robots under eq 14; returns (trajectory (steps+1, n, 2), min surface gap)."""
    q = np.array(start, dtype=float)
    n = len(q)
    traj = [q.copy()]
    min_gap = np.inf
    centre = centre or (lambda t: np.zeros(2))
    g = gain if gain is not None else params.gain_surround

    for k in range(steps):
        c = centre(k * dt)
        u = np.empty_like(q)
        for i in range(n):
            others = np.delete(q, i, axis=0)
            u[i] = saturate(control_velocity(q[i], others, c, cage.radius, g, params), params.v_max)
        q = q + u * dt
        traj.append(q.copy())
        if n > 1:
            d = np.hypot(*(q[:, None, :] - q[None, :, :]).transpose(2, 0, 1))
            d[np.diag_indices(n)] = np.inf
            min_gap = min(min_gap, float(d.min()) - 2 * params.element_radius)
    return np.array(traj), min_gap
