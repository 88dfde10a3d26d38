"""The vector fields of the controller: the navigation function of eq 4 and its rotational
part, the pairwise interaction of eqs 6-13, the control law of eq 14 with its saturation and
the contact guard, and the unicycle map of the regulated point P (Fig. 4).

Pair terms measure lengths in `ControllerParams.length_unit` (trap 3 of docs/CONTROLLER.md).
"""

from __future__ import annotations

import math
from collections.abc import Sequence

import numpy as np
from numpy.typing import NDArray

from swarm.control.params import ControllerParams, finite_point

Array = NDArray[np.float64]


def shape_function(q: Array, c: Array, r_cage: float) -> Array:
    """γ = s(q) = |q − c|² − r_cage² (< 0 inside the circle, > 0 outside)."""
    d = np.asarray(q, dtype=float) - c
    gamma: Array = np.sum(d * d, axis=-1) - r_cage * r_cage
    return gamma


def workspace_function(q: Array, c: Array, workspace_radius: float, rule: str = "centred") -> Array:
    """[A1] β0 = R0² − |q − c|² (centred, default) or R0² − |q|² (origin)."""
    q = np.asarray(q, dtype=float)
    d = q - c if rule == "centred" else q
    beta0: Array = workspace_radius * workspace_radius - np.sum(d * d, axis=-1)
    return beta0


def navigation_function(
    q: Array, c: Array, r_cage: float, workspace_radius: float, rule: str = "centred"
) -> Array:
    """Eq 4: φ = γ² / (γ² + β0)."""
    g = shape_function(q, c, r_cage)
    b = workspace_function(q, c, workspace_radius, rule)
    _require_inside_workspace(b)
    return g * g / (g * g + b)


def grad_navigation(
    q: Array, c: Array, r_cage: float, workspace_radius: float, rule: str = "centred"
) -> Array:
    """∇φ of eq 4: γ(2β0∇γ − γ∇β0)/(γ² + β0)²; centred: 2γ(2β0 + γ)(q − c)/(γ² + β0)²."""
    q = np.asarray(q, dtype=float)
    rel = q - c
    rel2 = np.add.reduce(rel * rel, axis=-1)  # = .sum(axis=-1), without its Python wrapper
    g = rel2 - r_cage * r_cage
    if rule == "centred":
        b = workspace_radius * workspace_radius - rel2
        _require_inside_workspace(b)
        scale = 2 * g * (2 * b + g) / (g * g + b) ** 2
        grad: Array = scale[..., None] * rel
        return grad
    b = workspace_radius * workspace_radius - np.sum(q * q, axis=-1)
    _require_inside_workspace(b)
    grad_g = 2 * rel
    grad_b = -2 * q
    num = g[..., None] * (2 * b[..., None] * grad_g - g[..., None] * grad_b)
    grad_origin: Array = num / ((g * g + b) ** 2)[..., None]
    return grad_origin


_CURL_SIGN = np.array([2.0, -2.0])


def curl_stream(q: Array, c: Array) -> Array:
    """∇×ψ for ψ = [0, 0, γ]: [∂γ/∂y, −∂γ/∂x] = [2(y − y_c), −2(x − x_c)].

    The law uses −∇×ψ, which orbits counter-clockwise at speed 2|q − c|.
    """
    rel = np.asarray(q, dtype=float) - c
    curl: Array = rel[..., ::-1] * _CURL_SIGN
    return curl


def expit(x: Array | float) -> Array:
    """The logistic function 1/(1 + e^−x) elementwise, through the C library's exp: numpy's
    dispatched exp differs in the last bit from one CPU to the next, this does not."""
    arr = np.asarray(x, dtype=float)
    return np.array([expit_scalar(v) for v in arr.ravel().tolist()]).reshape(arr.shape)


def sigma_plus(w: Array | float) -> Array:
    """Eq 8: σ⁺(w) = 1/(1 + e^{1−w}), evaluated stably (trap 2)."""
    return expit(np.asarray(w, dtype=float) - 1.0)


def sigma_minus(w: Array | float) -> Array:
    """Eq 9: σ⁻(w) = 1/(1 + e^{w−1}) = 1 − σ⁺(w)."""
    return expit(1.0 - np.asarray(w, dtype=float))


def pair_denominators(distance: Array, contact: float, margin: float) -> tuple[Array, Array]:
    """d^k − D^k for k = 2, 4, clamped at (D + δ)^k − D^k so contact or overlap (trap 1) never
    flips the sign of the pair terms."""
    d = np.maximum(distance, contact + margin)
    d2 = d * d
    D2 = contact * contact
    return d2 - D2, d2 * d2 - D2 * D2


def pair_terms(
    q_i: Array, q_j: Array, fields_j: Array, contact: float, margin: float
) -> tuple[Array, Array, Array, Array]:
    """Eqs 6-7: X_ij(k) = (q_i − q_j)ᵀ F_j / (|q_i − q_j|^k − (r_i + r_j)^k) for k = 2, 4.

    `fields_j` is (m, 2) for one field or (F, m, 2) for several at once (−∇φ_j for N, −∇×ψ_j for
    T), one row per neighbour. All lengths here are in the caller's unit.
    Returns (X(2), X(4), den2, den4), X shaped (m,) or (F, m).
    """
    diff = q_i - q_j
    dist = np.sqrt(np.add.reduce(diff * diff, axis=-1))
    den2, den4 = pair_denominators(dist, contact, margin)
    proj = np.add.reduce(diff * fields_j, axis=-1)
    return proj / den2, proj / den4, den2, den4


def interaction_sum(
    q_i: Array, q_j: Array, fields_j: Array, contact: float, margin: float
) -> Array:
    """Eqs 12-13: Σ_j [σ⁺(X_ij(2))/(d² − D²) − σ⁻(X_ij(4))/(d⁴ − D⁴)], per field."""
    if len(q_j) == 0:
        return np.zeros(np.shape(fields_j)[:-2])
    x2, x4, den2, den4 = pair_terms(q_i, q_j, fields_j, contact, margin)
    total: Array = np.add.reduce(sigma_plus(x2) / den2 - sigma_minus(x4) / den4, axis=-1)
    return total


def fields_at(points: Array, c: Array, r_cage: float, params: ControllerParams) -> Array:
    """Eq 14's two fields at each of k points, shaped (2, k, 2): −∇φ (row 0) and −∇×ψ (row 1)."""
    points = np.asarray(points, dtype=float).reshape(-1, 2)
    out = np.empty((2, *points.shape))
    out[0] = grad_navigation(points, c, r_cage, params.workspace_radius, params.beta0_rule)
    out[1] = curl_stream(points, c)
    return np.negative(out, out=out)


def modulation(
    q_i: Array,
    q_nbrs: Array,
    c: Array,
    r_cage: float,
    params: ControllerParams,
) -> tuple[float, float]:
    """f(N_i) (eq 10) and g(T_i) (eq 11) from the neighbours' positions.

    Pair terms measure lengths in `params.length_unit` (trap 3); the fields are evaluated at the
    neighbour [A3 literal] or at q_i, in SI.
    """
    q_nbrs = np.asarray(q_nbrs, dtype=float).reshape(-1, 2)
    at = q_nbrs if params.pair_field_at == "neighbour" else np.broadcast_to(q_i, q_nbrs.shape)
    return _modulation(q_i, q_nbrs, fields_at(at, c, r_cage, params), params)


def _modulation(
    q_i: Array, q_nbrs: Array, nbr_fields: Array, params: ControllerParams
) -> tuple[float, float]:
    """Eqs 10-13 given the neighbours' fields (2, m, 2)."""
    if len(q_nbrs) == 0:
        n_sum = t_sum = 0.0
    else:
        unit = params.length_unit
        sums = interaction_sum(
            q_i / unit,
            q_nbrs / unit,
            nbr_fields,
            2 * params.element_radius / unit,
            params.contact_margin / unit,
        )
        n_sum, t_sum = sums.tolist()
    f = expit_scalar(n_sum - 1.0)  # eq 10: σ⁺(N_i)
    g = 1.0 - expit_scalar(1.0 - t_sum)  # eq 11: 1 − σ⁻(T_i)
    return f, g


def expit_scalar(x: float) -> float:
    """`expit` for one float (1/(1 + e^−x)) without a ufunc call."""
    try:
        return 1.0 / (1.0 + math.exp(-x))
    except OverflowError:
        return 0.0


def control_velocity(
    q_i: Array,
    q_nbrs: Array,
    c: Array,
    r_cage: float,
    gain: float,
    params: ControllerParams,
    c_dot: Array | None = None,
    orbit_gain: float | None = None,
    spacing: Array | None = None,
    obstacles: Array | None = None,
    reach: Array | None = None,
    bound: Array | None = None,
) -> Array:
    """Eq 14: u_i = −K_N ∇φ_i f(N_i) − K_T ∇×ψ_i g(T_i) (+ ċ when the feed-forward is on, + the
    even-spacing velocity when given); the contact guard acts on the sum, keeping clear of the
    neighbours and of `obstacles` (points P of robots no longer heard, `departed_obstacle_s`),
    reaching `reach` (m, per neighbour; `guard_reach`) farther towards each neighbour and
    closing on each no faster than `bound` (m/s, per neighbour; `guard_bound`)."""
    q_i = finite_point(q_i, "q_i")
    c = finite_point(c, "c")
    q_nbrs = np.asarray(q_nbrs, dtype=float).reshape(-1, 2)
    m = len(q_nbrs)
    # The fields at q_i and at every neighbour in one evaluation: elementwise, so each point's
    # value is what `fields_at` gives for that point alone (array squares, never 0-d `pow`).
    if params.pair_field_at == "neighbour" and m:
        at = _within_workspace(q_nbrs, c, params)
        both = fields_at(np.concatenate((q_i[None], at)), c, r_cage, params)
        nbr_fields = both[:, 1:]
    else:
        both = fields_at(q_i, c, r_cage, params)
        nbr_fields = both[:, :1]  # [A3] "self": q_i's fields, broadcast over the neighbours
    f, g = _modulation(q_i, q_nbrs, nbr_fields, params)
    (nx, ny), (tx, ty) = both[:, 0].tolist()
    k_t = params.gain_orbit if orbit_gain is None else orbit_gain
    u = np.array([gain * nx * f + k_t * tx * g, gain * ny * f + k_t * ty * g])
    if params.feedforward and c_dot is not None:
        u = u + finite_point(c_dot, "c_dot")
    if spacing is not None:
        u = u + spacing
    if params.contact_guard:
        distance: float | Array = 2 * params.element_radius + params.contact_guard_distance
        near = q_nbrs if obstacles is None or not len(obstacles) else np.vstack((q_nbrs, obstacles))
        extra = len(near) - m
        if reach is not None:
            distance = distance + np.concatenate((reach, np.zeros(extra)))
        if bound is not None:
            bound = np.concatenate((bound, np.full(extra, np.inf)))
        u = contact_guard(u, q_i, near, distance, params.contact_guard_rule, bound)
    return u


def _within_workspace(points: Array, c: Array, params: ControllerParams) -> Array:
    """Points beyond 0.99 R0 (where β0 of eq 4 vanishes) pulled in radially to it: a neighbour
    outside the workspace still repels, and never stops the robot that senses it ([A3])."""
    centre = c if params.beta0_rule == "centred" else np.zeros(2)
    rel = points - centre
    dist = np.sqrt(np.add.reduce(rel * rel, axis=-1))
    edge = 0.99 * params.workspace_radius
    outside = dist > edge
    if not outside.any():
        return points
    pulled = points.copy()
    pulled[outside] = centre + rel[outside] * (edge / dist[outside])[:, None]
    return pulled


def guard_reach(
    q_i: Array, v_i: Array, q_nbrs: Array, v_nbrs: Array, late: Array, accel_max: float
) -> Array:
    """How much farther the contact guard reaches towards each neighbour
    (`contact_guard_reach`): with s the speed at which the two close, the distance the robot
    travels while its information is `late` (s, per neighbour) and its braking distance,
    s late + s² / (2 accel_max). Dot products written out (never BLAS)."""
    rel = np.asarray(q_nbrs, dtype=float).reshape(-1, 2) - q_i
    dist = np.sqrt(np.add.reduce(rel * rel, axis=1))
    dv = np.asarray(v_i, dtype=float) - np.asarray(v_nbrs, dtype=float).reshape(-1, 2)
    along = (dv[:, 0] * rel[:, 0] + dv[:, 1] * rel[:, 1]) / np.maximum(dist, 1e-9)
    closing: Array = np.maximum(along, 0.0)
    reach: Array = closing * np.asarray(late, dtype=float) + closing * closing / (2 * accel_max)
    return reach


def guard_bound(
    q_i: Array,
    v_i: Array,
    q_nbrs: Array,
    v_nbrs: Array,
    late: Array,
    accel_max: float,
    distance: float,
) -> Array:
    """`contact_guard_brake`: the speed at which the robot may close on each neighbour and still
    stop short of `distance` braking at `accel_max`: the neighbour's own speed away plus
    sqrt(2 accel_max g), g the gap beyond `distance` less what the two close while the robot's
    information is `late` (s, per neighbour). Dot products written out (never BLAS)."""
    rel = np.asarray(q_nbrs, dtype=float).reshape(-1, 2) - q_i
    dist = np.sqrt(np.add.reduce(rel * rel, axis=1))
    ex, ey = rel[:, 0] / np.maximum(dist, 1e-9), rel[:, 1] / np.maximum(dist, 1e-9)
    v_nbrs = np.asarray(v_nbrs, dtype=float).reshape(-1, 2)
    away = v_nbrs[:, 0] * ex + v_nbrs[:, 1] * ey
    closing = np.maximum((v_i[0] - v_nbrs[:, 0]) * ex + (v_i[1] - v_nbrs[:, 1]) * ey, 0.0)
    gap = np.maximum(dist - distance - closing * np.asarray(late, dtype=float), 0.0)
    bound: Array = away + np.sqrt(2 * accel_max * gap)
    return bound


def contact_guard(
    u: Array,
    q_i: Array,
    q_nbrs: Array,
    distance: float | Array,
    rule: str = "stop",
    bound: Array | None = None,
) -> Array:
    """Keep u from closing the distance to any neighbour nearer than `distance` (one for all,
    or one per neighbour), and with `bound` (m/s, per neighbour) from closing on any faster
    than that (`contact_guard_brake`; within `distance`, no faster than min(bound, 0)).

    "stop" zeroes u (it never invents motion the fields did not ask for, e.g. into the cage).
    "project" returns the u' nearest to u with u'·e_j ≤ 0 for every such neighbour's direction
    e_j (the exact minimum-norm correction for one or two active constraints; zero if none fits).
    Dot products are written out (never BLAS, whose fused multiply-adds differ by CPU).
    """
    q_nbrs = np.asarray(q_nbrs, dtype=float).reshape(-1, 2)
    if len(q_nbrs) == 0:
        return u
    if bound is not None:
        return _bounded_guard(u, q_i, q_nbrs, distance, rule, bound)
    rel = q_nbrs - q_i
    dist2 = np.add.reduce(rel * rel, axis=1)
    # A neighbour exactly at q_i gives no direction to guard (the pair terms separate them).
    close = ((dist2 < distance * distance) & (dist2 > 1e-18)).nonzero()[0]
    if len(close) == 0:
        return u
    e = (rel[close] / np.sqrt(dist2[close])[:, None]).tolist()
    ux, uy = float(u[0]), float(u[1])
    if not any(ex * ux + ey * uy > 0 for ex, ey in e):
        return u
    if rule == "stop":
        return np.zeros(2)
    # Candidates: u projected off each single constraint and off each pair; keep the nearest
    # feasible one (in 2-D the optimum has at most two active constraints).
    candidates = []
    for ex, ey in e:
        along = max(0.0, ex * ux + ey * uy)
        candidates.append((ux - along * ex, uy - along * ey))
    for a in range(len(e)):
        for b in range(a + 1, len(e)):
            candidates.append(_project_pair(ux, uy, e[a], e[b]))
    best, best_cost = (0.0, 0.0), ux * ux + uy * uy
    for cx, cy in candidates:
        if any(ex * cx + ey * cy > 1e-12 for ex, ey in e):
            continue
        cost = (cx - ux) * (cx - ux) + (cy - uy) * (cy - uy)
        if cost < best_cost:
            best, best_cost = (cx, cy), cost
    return np.array(best)


def _bounded_guard(
    u: Array, q_i: Array, q_nbrs: Array, distance: float | Array, rule: str, bound: Array
) -> Array:
    """`contact_guard` with per-neighbour speed bounds: the u' nearest to u with u'·e_j ≤ b_j
    for every neighbour that can bind (b_j below |u|, or nearer than `distance`, where
    b_j = min(bound_j, 0)); candidates are u projected onto one constraint's line or onto the
    meeting point of two, and zero; if none is feasible, the least violating one."""
    rel = q_nbrs - q_i
    dist2 = np.add.reduce(rel * rel, axis=1)
    ux, uy = float(u[0]), float(u[1])
    speed = math.sqrt(ux * ux + uy * uy)
    within = dist2 < np.asarray(distance) * np.asarray(distance)
    b = np.where(within, np.minimum(bound, 0.0), bound)
    binding = ((b < speed) & (dist2 > 1e-18)).nonzero()[0]
    if len(binding) == 0:
        return u
    norms = np.sqrt(dist2[binding])
    rows = zip(rel[binding].tolist(), norms.tolist(), b[binding].tolist(), strict=True)
    cons: list[tuple[float, float, float]] = [(ex / n, ey / n, bj) for (ex, ey), n, bj in rows]

    def violation(x: float, y: float) -> float:
        return max(ex * x + ey * y - bj for ex, ey, bj in cons)

    if violation(ux, uy) <= 1e-12:
        return u
    if rule == "stop":
        return np.zeros(2)
    candidates = [(0.0, 0.0)]
    for ex, ey, bj in cons:
        over = ex * ux + ey * uy - bj
        candidates.append((ux - over * ex, uy - over * ey))
    for a in range(len(cons)):
        for c in range(a + 1, len(cons)):
            (ax, ay, ab), (cx, cy, cb) = cons[a], cons[c]
            det = ax * cy - ay * cx
            if abs(det) > 1e-9:
                candidates.append(((ab * cy - ay * cb) / det, (ax * cb - ab * cx) / det))
    feasible = [(x, y) for x, y in candidates if violation(x, y) <= 1e-12]
    if not feasible:
        return np.array(min(candidates, key=lambda xy: violation(*xy)))
    best = min(feasible, key=lambda xy: (xy[0] - ux) ** 2 + (xy[1] - uy) ** 2)
    return np.array(best)


def _project_pair(
    ux: float, uy: float, e1: Sequence[float], e2: Sequence[float]
) -> tuple[float, float]:
    """u projected onto {x : x·e1 = 0, x·e2 = 0}: zero unless e1 ∥ e2, then off their line."""
    if abs(e1[0] * e2[1] - e1[1] * e2[0]) > 1e-9:
        return 0.0, 0.0
    along = e1[0] * ux + e1[1] * uy
    return ux - along * e1[0], uy - along * e1[1]


def saturate(u: Array, limit: float) -> Array:
    """Scale the whole vector down to |u| ≤ limit (never clip components: that bends the path)."""
    speed = float(math.hypot(u[0], u[1]))
    return u if speed <= limit else u * (limit / speed)


def unicycle_command(
    u: Array, theta: float, offset: float, v_max: float, w_max: float
) -> tuple[float, float]:
    """Invert eq 2 for the point P a distance l ahead of the axle, then scale (v, ω) together so
    both respect the robot's limits."""
    if not offset > 0:
        raise ValueError(f"offset l must be > 0 to invert eq 2, got {offset}")
    u = saturate(np.asarray(u, dtype=float), v_max)
    cos_t, sin_t = math.cos(theta), math.sin(theta)
    v = cos_t * u[0] + sin_t * u[1]
    w = (-sin_t * u[0] + cos_t * u[1]) / offset
    scale = min(
        1.0, v_max / abs(v) if abs(v) > v_max else 1.0, w_max / abs(w) if abs(w) > w_max else 1.0
    )
    return float(v * scale), float(w * scale)


def point_velocity(v: float, w: float, theta: float, offset: float) -> Array:
    """Eq 2: the velocity of P for a unicycle command (v, ω)."""
    return np.array(
        [
            math.cos(theta) * v - offset * math.sin(theta) * w,
            math.sin(theta) * v + offset * math.cos(theta) * w,
        ]
    )


def _require_inside_workspace(beta0: Array) -> None:
    if (beta0 <= 0).any():
        raise ValueError(
            "workspace_radius R0 too small for the workspace: β0 = R0² − |q − c|² ≤ 0 at a queried "
            "point (eq 4 needs β0 > 0 wherever a robot can be)"
        )
