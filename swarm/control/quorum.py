"""Quorum and closure (eqs 17-22): the frame of a robot on the ring, its adjacent neighbours
i+ and i-, the quorum value passed on around the ring, and form closure."""

from __future__ import annotations

import math
from collections.abc import Callable

import numpy as np
from numpy.typing import NDArray

from swarm.control.params import ControllerParams

Array = NDArray[np.float64]


def frame_vectors(q_i: Array, c: Array) -> tuple[Array, Array]:
    """[A9] n_i = −(q_i − c)/|q_i − c| (inward normal), t_i = −∇×ψ_i/|∇×ψ_i| (orbit direction)."""
    x, y = float(q_i[0] - c[0]), float(q_i[1] - c[1])
    norm = math.hypot(x, y)
    if norm == 0.0:
        return np.array([-1.0, 0.0]), np.array([0.0, -1.0])
    # −∇×ψ/|∇×ψ| = [−(y − y_c), x − x_c]/|q − c|
    return np.array([-x / norm, -y / norm]), np.array([-y / norm, x / norm])


def quorum_neighbour_mask(
    q_i: Array,
    q_nbrs: Array,
    d_min: float,
    params: ControllerParams,
    was_member: NDArray[np.bool_] | None = None,
) -> NDArray[np.bool_]:
    """N_i for quorum [A8]: the object cannot pass between i and j.

    "surface": |q_j − q_i| − (r_i + r_j) < D_min; "centre": |q_j − q_i| < D_min. A former member
    stays one while the test fails by less than `quorum_hysteresis`.
    """
    rel = np.asarray(q_nbrs, dtype=float).reshape(-1, 2) - q_i
    return quorum_members(np.sqrt((rel * rel).sum(axis=1)), d_min, params, was_member)


def quorum_members(
    dist: Array,
    d_min: float,
    params: ControllerParams,
    was_member: NDArray[np.bool_] | Callable[[int], bool] | None,
) -> NDArray[np.bool_]:
    """The [A8] test on distances; `was_member` is a mask or a test by index (asked only where
    hysteresis decides)."""
    gap = dist - params.quorum_contact
    member = gap < d_min
    if was_member is None or not params.quorum_hysteresis:
        return member
    undecided = ((gap < d_min + params.quorum_hysteresis) & ~member).nonzero()[0]
    for k in undecided.tolist():
        member[k] = was_member[k] if isinstance(was_member, np.ndarray) else was_member(k)
    return member


def adjacent_agents(
    q_i: Array, n_i: Array, t_i: Array, q_nbrs: Array, rule: str = "same_sign"
) -> tuple[int | None, int | None]:
    """Eqs 17-20: indices of i⁺ (ahead) and i⁻ (behind) among `q_nbrs`, or None when N_i± is empty.

    [A10] "same_sign": argmax (q_k − q_i)ᵀn_i/|q_k − q_i| on both sides; "literal": the printed
    signs (+ ahead, − behind); "tangent": argmax ±(q_k − q_i)ᵀt_i/|q_k − q_i|.
    """
    rel = np.asarray(q_nbrs, dtype=float).reshape(-1, 2) - q_i
    return adjacent_from_offsets(rel, np.sqrt((rel * rel).sum(axis=1)), n_i, t_i, rule)


def adjacent_from_offsets(
    rel: Array, dist: Array, n_i: Array, t_i: Array, rule: str
) -> tuple[int | None, int | None]:
    """`adjacent_agents` from the offsets q_k − q_i and their lengths."""
    if len(rel) == 0:
        return None, None
    dist = np.where(dist == 0, 1.0, dist)
    x, y = rel[:, 0], rel[:, 1]
    along = x * t_i[0] + y * t_i[1]  # written out: BLAS's fused multiply-adds differ by CPU
    inward = (x * n_i[0] + y * n_i[1]) / dist
    ahead = along > 0  # eq 17
    behind = along < 0  # eq 18
    if rule == "same_sign":
        score_plus, score_minus = inward, inward
    elif rule == "literal":
        score_plus, score_minus = inward, -inward
    else:
        score_plus, score_minus = along / dist, -along / dist
    return _argmax_where(score_plus, ahead), _argmax_where(score_minus, behind)


def quorum_update(quorum_plus: int | None, quorum_minus: int | None, n_min: int) -> int:
    """Eq 21: 0 if N_i⁺ or N_i⁻ is empty, else min(min(quorum_i⁺, quorum_i⁻) + 1, n_min)."""
    if quorum_plus is None or quorum_minus is None:
        return 0
    return min(min(quorum_plus, quorum_minus) + 1, n_min)


def closure(quorum_i: int, quorum_plus: int | None, quorum_minus: int | None, n_min: int) -> bool:
    """Eq 22: quorum_i ≥ n_min ∧ quorum_i = quorum_i⁺ ∧ quorum_i = quorum_i⁻."""
    return quorum_i >= n_min and quorum_i == quorum_plus and quorum_i == quorum_minus


def _argmax_where(score: Array, mask: NDArray[np.bool_]) -> int | None:
    candidates = mask.nonzero()[0]
    if len(candidates) == 0:
        return None
    return int(candidates[score[candidates].argmax()])
