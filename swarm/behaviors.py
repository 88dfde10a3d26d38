"""The caging controller of Fink, Michael & Kumar (RSS 2007): vector fields, quorum, closure, modes.

Pure numerics, no I/O: numpy in, numpy out. Equation numbers refer to the paper; the readings of
its ambiguous spots are marked [A#] as in docs/CONTROLLER.md, each behind a switch in
`ControllerParams`. Nothing here knows a robot's identity or the team size: neighbours arrive as
arrays, and their opaque ids serve only to remember who was a quorum neighbour (hysteresis).

Conventions: `q` is the regulated point P (a distance `l` ahead of the axle), `c` the cage centre,
arrays of points are (m, 2), lengths are metres unless a docstring says "units" (the interaction
length unit, trap 3).
"""

from __future__ import annotations

import math
from collections.abc import Callable, Sequence
from dataclasses import asdict, dataclass, field, fields
from enum import IntEnum
from typing import Literal

import numpy as np
from numpy.typing import NDArray
from scipy.special import expit

Array = NDArray[np.float64]


class Mode(IntEnum):
    """The behaviours of Fig. 3."""

    APPROACH = 0
    SURROUND = 1
    TRANSPORT = 2


# ---------------------------------------------------------------------------------------------
# Parameters
# ---------------------------------------------------------------------------------------------


@dataclass(frozen=True)
class ControllerParams:
    """Every tunable of the controller, with docs/CONTROLLER.md's defaults and every [A#] switch.

    Frozen and serialisable (`as_dict`) so a run report records exactly what ran.
    """

    # Robot (SCARAB): fender radius r, offset l of the regulated point P (Fig. 4).
    robot_radius: float = 0.15
    offset: float = 0.05
    v_max: float = 0.3  # m/s, speed of the axle centre
    w_max: float = 2.9  # rad/s
    # Workspace disc radius R0 of the navigation function (eq 4).
    workspace_radius: float = 5.0
    # Gains K_N per mode (eq 14). The paper gives none; tuned by experiment.
    gain_approach: float = 60.0
    gain_surround: float = 10.0
    gain_transport: float = 30.0
    # Deviation (named): K_T scales the rotational term of eq 14 (the paper's is 1). With K_T = 1
    # an isolated robot already orbits faster than v_max (2 r_cage f ≈ 0.31 m/s on the tube), so
    # saturation leaves leaders no headroom to pull away and robots bunch instead of spreading.
    gain_orbit: float = 0.35
    # K_T in TRANSPORT alone (None: gain_orbit). A lower one (a deviation, ablated in docs/
    # RESULTS.md) keeps robots from dragging a concave object round while the supervisor's goal
    # correction pushes it home; with the robots' own end-game the common K_T keeps the ring
    # spread, and the cage calm.
    gain_orbit_transport: float | None = None
    # Deviation (named): K_T in TRANSPORT once the robot's own reference rests at the goal (None:
    # as in TRANSPORT). An evenly spread ring orbiting at full K_T drags a round object about
    # inside it, so it never settles; holding needs no orbit.
    gain_orbit_hold: float | None = 0.05
    # Trap 3: the interaction length unit (metres) in which the pair terms measure distance.
    length_unit: float = 0.4
    # Trap 1: clamp of d^k - D^k at (D + delta)^k - D^k (metres).
    contact_margin: float = 0.001
    # Trap 5: neighbours farther than this (metres, P to P) are ignored by the control law.
    sensing_radius: float = 2.5
    # [A12] near-object test on d_obj = | |q - c| - r_cage |, with hysteresis.
    d_near: float = 0.4
    d_near_exit: float = 0.8
    # Mode switches must hold this many consecutive ticks (tracker noise would make them chatter).
    debounce_ticks: int = 3
    # Leaving TRANSPORT (closure lost) must hold longer: a gap that opens for a moment while the
    # cage moves should not drop the whole team back to SURROUND.
    debounce_regress_ticks: int = 20
    # [A8] quorum neighbours: "surface" gap |q_j - q_i| - (r_i + r_j) < D_min, or literal "centre"
    # distance < D_min; a member stays until the test fails by `quorum_hysteresis` metres.
    quorum_neighbour_test: Literal["surface", "centre"] = "surface"
    quorum_hysteresis: float = 0.05
    # [A1] beta0 = R0^2 - |q - c|^2 ("centred", default) or R0^2 - |q|^2 ("origin", literal).
    beta0_rule: Literal["centred", "origin"] = "centred"
    # [A3] pair terms evaluate the fields at the neighbour q_j (literal) or at q_i.
    pair_field_at: Literal["neighbour", "self"] = "neighbour"
    # [A7] n_min by eq 15 as written, or by the exact chord test.
    n_min_rule: Literal["eq15", "chord"] = "eq15"
    # [A10] i+/i-: "same_sign" (nearest the object on each side), "literal" (eqs 19-20 as
    # printed), or "tangent" (most directly ahead / behind).
    adjacent_rule: Literal["same_sign", "literal", "tangent"] = "same_sign"
    # [A4] the element radius r_i of the pair terms (eqs 6-7), the contact guard and the quorum
    # gap: "r+l" (every point of the robot lies within r + l of P), or "r" (the fender; P-to-P
    # distance equals axle-to-axle distance for robots heading along the ring, and only with r
    # does the ring hold the n_max = floor(π r_cage / r) robots of eq 16).
    element_radius_rule: Literal["r+l", "r"] = "r+l"
    # Cage radius: eq 3 with D_max/2 ("eq3"), or with the minimum enclosing radius when that is
    # larger ("enclosing"; identical for the torus and the L).
    cage_radius_rule: Literal["enclosing", "eq3"] = "enclosing"
    # Deviation (off in fidelity runs): add the reference velocity c-dot in TRANSPORT.
    feedforward: bool = False
    # Deviation (named): even spacing on the ring. Eqs 12-13 let followers queue behind a
    # leader, so a team near n_min leaves one wide gap and closure flickers. With a gain > 0 a
    # caging robot whose adjacent agents i± are on the ring also moves along t_i by
    # k_s r_cage (Δ⁺ − Δ⁻)/2, Δ± the angles about c to i+ ahead and i− behind (k_s, 1/s; 0:
    # the paper).
    spacing_gain: float = 0.5
    # Deviations (named): the robot's own reference (swarm/local_reference.py). The paper's
    # robots follow the broadcast c(t) as it is. `local_governor`: each robot's clock on the
    # path runs at a rate that falls from 1 to 0 as the error between c and its view of the
    # object grows from `local_governor_resume` to `local_governor_hold` r_cage. `endgame`
    # "integral": once the path is done, each robot moves its centre by k ∫ (goal − its view of
    # the object) dt, |offset| ≤ λ r_cage, resting within `endgame_deadband` (eps + l).
    local_governor: bool = True
    local_governor_resume: float = 0.4
    local_governor_hold: float = 0.6
    local_filter_s: float = 1.0  # time constant of the robot's low-pass of the object (s)
    endgame: Literal["off", "integral"] = "integral"
    endgame_gain: float = 0.1  # k (1/s)
    endgame_limit: float = 0.5  # λ
    endgame_deadband: float = 0.5
    # Robustness measure (named, on by default, reported): keep u from closing on a neighbour
    # nearer than r_i + r_j + contact_guard_distance. Eqs 12-13 alone let a robot squeezed between
    # a leader and a follower push into the follower (+1/(d²-D²) outweighs -1/(d⁴-D⁴)).
    # "stop": zero u; "project": the nearest u that closes on none of them (a safety filter).
    contact_guard: bool = True
    contact_guard_distance: float = 0.02
    contact_guard_rule: Literal["stop", "project"] = "project"

    def __post_init__(self) -> None:
        positive = (
            "robot_radius",
            "offset",
            "v_max",
            "w_max",
            "workspace_radius",
            "gain_approach",
            "gain_surround",
            "gain_transport",
            "gain_orbit",
            "length_unit",
            "contact_margin",
            "sensing_radius",
            "d_near",
            "contact_guard_distance",
            "endgame_gain",
            "endgame_limit",
            "local_filter_s",
            "local_governor_resume",
        )
        for name in positive:
            value = getattr(self, name)
            if not (isinstance(value, int | float) and math.isfinite(value) and value > 0):
                raise ValueError(
                    f"ControllerParams.{name} must be a finite number > 0, got {value}"
                )
        if not self.d_near_exit >= self.d_near:
            raise ValueError(
                f"ControllerParams.d_near_exit must be >= d_near ({self.d_near}), "
                f"got {self.d_near_exit}"
            )
        if not (math.isfinite(self.quorum_hysteresis) and self.quorum_hysteresis >= 0):
            raise ValueError(
                f"ControllerParams.quorum_hysteresis must be >= 0, got {self.quorum_hysteresis}"
            )
        for name in ("gain_orbit_transport", "gain_orbit_hold"):
            value = getattr(self, name)
            if value is not None and not (
                isinstance(value, int | float) and math.isfinite(value) and value >= 0
            ):
                raise ValueError(
                    f"ControllerParams.{name} must be None or a finite number >= 0, got {value}"
                )
        if not (math.isfinite(self.spacing_gain) and self.spacing_gain >= 0):
            raise ValueError(
                "ControllerParams.spacing_gain must be a finite number >= 0, "
                f"got {self.spacing_gain}"
            )
        if not self.local_governor_hold > self.local_governor_resume:
            raise ValueError(
                "ControllerParams.local_governor_hold must be > local_governor_resume "
                f"({self.local_governor_resume}), got {self.local_governor_hold}"
            )
        if not (math.isfinite(self.endgame_deadband) and 0 <= self.endgame_deadband < 1):
            raise ValueError(
                "ControllerParams.endgame_deadband must be in [0, 1) (a fraction of eps + l), "
                f"got {self.endgame_deadband}"
            )
        for name in ("debounce_ticks", "debounce_regress_ticks"):
            value = getattr(self, name)
            if not (isinstance(value, int) and value >= 1):
                raise ValueError(f"ControllerParams.{name} must be an int >= 1, got {value}")
        choices = {
            "quorum_neighbour_test": ("surface", "centre"),
            "beta0_rule": ("centred", "origin"),
            "pair_field_at": ("neighbour", "self"),
            "n_min_rule": ("eq15", "chord"),
            "adjacent_rule": ("same_sign", "literal", "tangent"),
            "cage_radius_rule": ("enclosing", "eq3"),
            "element_radius_rule": ("r+l", "r"),
            "contact_guard_rule": ("stop", "project"),
            "endgame": ("off", "integral"),
        }
        for name, allowed in choices.items():
            if getattr(self, name) not in allowed:
                raise ValueError(
                    f"ControllerParams.{name} must be one of {allowed}, got {getattr(self, name)!r}"
                )

    @property
    def element_radius(self) -> float:
        """[A4] r_i: r + l (every point of the robot lies within r + l of P) or r."""
        return self.robot_radius + (self.offset if self.element_radius_rule == "r+l" else 0.0)

    def gain(self, mode: Mode) -> float:
        """K_N for a mode (eq 14; §III-B, III-C)."""
        return {
            Mode.APPROACH: self.gain_approach,
            Mode.SURROUND: self.gain_surround,
            Mode.TRANSPORT: self.gain_transport,
        }[mode]

    def orbit_gain(self, mode: Mode, holding: bool = False) -> float:
        """K_T for a mode (the rotational term of eq 14; a deviation, see gain_orbit), and in
        TRANSPORT for a reference at rest at the goal (`holding`)."""
        if mode == Mode.TRANSPORT and holding and self.gain_orbit_hold is not None:
            return self.gain_orbit_hold
        if mode == Mode.TRANSPORT and self.gain_orbit_transport is not None:
            return self.gain_orbit_transport
        return self.gain_orbit

    def as_dict(self) -> dict[str, object]:
        return asdict(self)

    @classmethod
    def from_dict(cls, values: dict[str, object]) -> ControllerParams:
        """Build from a mapping, rejecting unknown names with a clear error."""
        known = {f.name for f in fields(cls)}
        unknown = set(values) - known
        if unknown:
            raise ValueError(f"ControllerParams: unknown parameter(s) {sorted(unknown)}")
        return cls(**values)  # type: ignore[arg-type]


# ---------------------------------------------------------------------------------------------
# Cage geometry (eqs 3, 15, 16)
# ---------------------------------------------------------------------------------------------


def cage_radius(d_max: float, robot_radius: float, offset: float, eps: float) -> float:
    """Eq 3: r_cage = D_max/2 + (r + l) + eps."""
    _require_positive(d_max=d_max, robot_radius=robot_radius)
    _require_nonnegative(offset=offset, eps=eps)
    return d_max / 2 + (robot_radius + offset) + eps


def n_min_eq15(r_cage: float, robot_radius: float, d_min: float) -> int:
    """Eq 15: n_min = ceil(2π r_cage / (2r + D_min))."""
    _require_positive(r_cage=r_cage, robot_radius=robot_radius, d_min=d_min)
    return math.ceil(2 * math.pi * r_cage / (2 * robot_radius + d_min) - 1e-12)


def n_min_chord(r_cage: float, robot_radius: float, d_min: float) -> int:
    """[A7] Smallest n with 2 r_cage sin(π/n) − 2r < D_min (the exact gap of n on the circle)."""
    _require_positive(r_cage=r_cage, robot_radius=robot_radius, d_min=d_min)
    n = 2
    while 2 * r_cage * math.sin(math.pi / n) - 2 * robot_radius >= d_min:
        n += 1
    return n


def n_ring_quorum(r_cage: float, d_min: float, params: ControllerParams) -> int:
    """Smallest n ≥ 3 whose evenly spaced robots on the circle pass the quorum neighbour test
    ([A8] with the [A4] element radius) with their neighbours: fewer leave a gap the object
    passes through."""
    _require_positive(r_cage=r_cage, d_min=d_min)
    contact = 2 * params.element_radius if params.quorum_neighbour_test == "surface" else 0.0
    n = 3
    while 2 * r_cage * math.sin(math.pi / n) - contact >= d_min:
        n += 1
    return n


def n_min_sensing(r_cage: float, sensing_radius: float) -> int:
    """Smallest n whose evenly spaced robots on the circle each sense the next one: the chord
    2 r_cage sin(π/n) within the sensing radius (quorum passes only between robots that hear
    each other)."""
    _require_positive(r_cage=r_cage, sensing_radius=sensing_radius)
    n = 3
    while 2 * r_cage * math.sin(math.pi / n) > sensing_radius:
        n += 1
    return n


def n_max(r_cage: float, robot_radius: float) -> int:
    """Eq 16: n_max = floor(π r_cage / r)."""
    _require_positive(r_cage=r_cage, robot_radius=robot_radius)
    return math.floor(math.pi * r_cage / robot_radius + 1e-12)


@dataclass(frozen=True)
class Cage:
    """The caging circle a task defines: radius and robot counts (eqs 3, 15, 16)."""

    d_min: float
    d_max: float
    eps: float
    radius: float
    n_min: int  # the quorum's threshold: eq 15 (or [A7]'s chord), and at least n_close
    n_max: int
    # The fewest robots that can close this cage at all: evenly spaced on the circle, their gaps
    # below D_min (the exact chord) and each within sensing range of the next; at least 3.
    n_close: int = 3

    @classmethod
    def for_object(
        cls,
        d_min: float,
        d_max: float,
        eps: float,
        params: ControllerParams,
        enclosing_radius: float | None = None,
    ) -> Cage:
        """The cage for an object's (D_min, D_max, eps), as the supervisor broadcasts them."""
        half = d_max / 2
        if params.cage_radius_rule == "enclosing" and enclosing_radius is not None:
            _require_positive(enclosing_radius=enclosing_radius)
            half = max(half, enclosing_radius)
        radius = cage_radius(2 * half, params.robot_radius, params.offset, eps)
        _require_positive(d_min=d_min)
        rule = n_min_eq15 if params.n_min_rule == "eq15" else n_min_chord
        sensing = n_min_sensing(radius, params.sensing_radius)
        return cls(
            d_min=d_min,
            d_max=d_max,
            eps=eps,
            radius=radius,
            n_min=max(rule(radius, params.robot_radius, d_min), sensing),
            n_max=n_max(radius, params.robot_radius),
            n_close=max(n_ring_quorum(radius, d_min, params), sensing),
        )


# ---------------------------------------------------------------------------------------------
# Vector fields (eq 4 and the rotational field)
# ---------------------------------------------------------------------------------------------


def shape_function(q: Array, c: Array, r_cage: float) -> Array:
    """γ = s(q) = |q − c|² − r_cage² (< 0 inside the circle, > 0 outside)."""
    d = np.asarray(q, dtype=float) - c
    return np.sum(d * d, axis=-1) - r_cage * r_cage


def workspace_function(q: Array, c: Array, workspace_radius: float, rule: str = "centred") -> Array:
    """[A1] β0 = R0² − |q − c|² (centred, default) or R0² − |q|² (origin)."""
    q = np.asarray(q, dtype=float)
    d = q - c if rule == "centred" else q
    return workspace_radius * workspace_radius - np.sum(d * d, axis=-1)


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
        return scale[..., None] * rel
    b = workspace_radius * workspace_radius - np.sum(q * q, axis=-1)
    _require_inside_workspace(b)
    grad_g = 2 * rel
    grad_b = -2 * q
    num = g[..., None] * (2 * b[..., None] * grad_g - g[..., None] * grad_b)
    return num / ((g * g + b) ** 2)[..., None]


_CURL_SIGN = np.array([2.0, -2.0])


def curl_stream(q: Array, c: Array) -> Array:
    """∇×ψ for ψ = [0, 0, γ]: [∂γ/∂y, −∂γ/∂x] = [2(y − y_c), −2(x − x_c)].

    The law uses −∇×ψ, which orbits counter-clockwise at speed 2|q − c|.
    """
    rel = np.asarray(q, dtype=float) - c
    return rel[..., ::-1] * _CURL_SIGN


# ---------------------------------------------------------------------------------------------
# Pairwise interaction (eqs 6-13)
# ---------------------------------------------------------------------------------------------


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
    return np.add.reduce(sigma_plus(x2) / den2 - sigma_minus(x4) / den4, axis=-1)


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
    f = _expit(n_sum - 1.0)  # eq 10: σ⁺(N_i)
    g = 1.0 - _expit(1.0 - t_sum)  # eq 11: 1 − σ⁻(T_i)
    return f, g


def _expit(x: float) -> float:
    """scipy's expit for one float, bit for bit (1/(1 + e^−x)), without a ufunc call."""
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
) -> Array:
    """Eq 14: u_i = −K_N ∇φ_i f(N_i) − K_T ∇×ψ_i g(T_i) (+ ċ when the feed-forward is on, + the
    even-spacing velocity when given); the contact guard acts on the sum."""
    q_i = _finite_point(q_i, "q_i")
    c = _finite_point(c, "c")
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
        u = u + _finite_point(c_dot, "c_dot")
    if spacing is not None:
        u = u + spacing
    if params.contact_guard:
        distance = 2 * params.element_radius + params.contact_guard_distance
        u = contact_guard(u, q_i, q_nbrs, distance, params.contact_guard_rule)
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


def contact_guard(
    u: Array, q_i: Array, q_nbrs: Array, distance: float, rule: str = "stop"
) -> Array:
    """Keep u from closing the distance to any neighbour nearer than `distance`.

    "stop" zeroes u (it never invents motion the fields did not ask for, e.g. into the cage).
    "project" returns the u' nearest to u with u'·e_j ≤ 0 for every such neighbour's direction
    e_j (the exact minimum-norm correction for one or two active constraints; zero if none fits).
    Dot products are written out (never BLAS, whose fused multiply-adds differ by CPU).
    """
    q_nbrs = np.asarray(q_nbrs, dtype=float).reshape(-1, 2)
    if len(q_nbrs) == 0:
        return u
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


# ---------------------------------------------------------------------------------------------
# Quorum and closure (eqs 17-22)
# ---------------------------------------------------------------------------------------------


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
    return _quorum_members(np.sqrt((rel * rel).sum(axis=1)), d_min, params, was_member)


def _quorum_members(
    dist: Array,
    d_min: float,
    params: ControllerParams,
    was_member: NDArray[np.bool_] | Callable[[int], bool] | None,
) -> NDArray[np.bool_]:
    """The [A8] test on distances; `was_member` is a mask or a test by index (asked only where
    hysteresis decides)."""
    gap = dist - 2 * params.element_radius if params.quorum_neighbour_test == "surface" else dist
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
    return _adjacent(rel, np.sqrt((rel * rel).sum(axis=1)), n_i, t_i, rule)


def _adjacent(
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


# ---------------------------------------------------------------------------------------------
# Modes (Fig. 3, §III-E)
# ---------------------------------------------------------------------------------------------


def distance_to_cage(q: Array, c: Array, r_cage: float) -> float:
    """[A12] d_obj = | |q − c| − r_cage |."""
    return abs(math.hypot(q[0] - c[0], q[1] - c[1]) - r_cage)


# Why a robot left TRANSPORT (the condition that held on the tick it switched back to SURROUND):
#   global_closure  the supervisor's overhead closure said open (the paper's hardware runs)
#   no_adjacent     no caging neighbour on one side (i+ or i− missing: a gap in the ring)
#   quorum          both adjacent neighbours there, but the quorum they pass on fell below n_min
REGRESSION_CAUSES = ("global_closure", "no_adjacent", "quorum")


@dataclass(frozen=True)
class ModeState:
    """The current mode plus the debounce of a pending switch."""

    mode: Mode = Mode.APPROACH
    pending: Mode | None = None
    count: int = 0


def desired_mode(
    mode: Mode, near_object: bool, far_from_object: bool, quorum_flag: bool, closure_flag: bool
) -> Mode:
    """Fig. 3's rules without debounce: APPROACH → SURROUND near the object, SURROUND → TRANSPORT on
    Quorum ∧ Closure [A11], TRANSPORT → SURROUND when closure is lost, SURROUND → APPROACH when
    far."""
    if mode == Mode.APPROACH:
        return Mode.SURROUND if near_object else Mode.APPROACH
    if mode == Mode.SURROUND:
        if quorum_flag and closure_flag:
            return Mode.TRANSPORT
        return Mode.APPROACH if far_from_object else Mode.SURROUND
    return Mode.TRANSPORT if (quorum_flag and closure_flag) else Mode.SURROUND


def mode_transition(state: ModeState, wanted: Mode, debounce_ticks: int) -> ModeState:
    """Switch to `wanted` only after it was wanted for `debounce_ticks` consecutive ticks."""
    if wanted == state.mode:
        return state if state.pending is None else ModeState(state.mode)
    count = state.count + 1 if wanted == state.pending else 1
    if count >= debounce_ticks:
        return ModeState(wanted)
    return ModeState(state.mode, wanted, count)


# ---------------------------------------------------------------------------------------------
# One robot's controller: Fig. 3 as a step function
# ---------------------------------------------------------------------------------------------


@dataclass(frozen=True)
class NeighbourStates:
    """What a robot knows of its neighbours: their last published states (local information)."""

    positions: Array  # (m, 2) positions of their points P
    modes: NDArray[np.int64]  # (m,) Mode values
    quorum: NDArray[np.int64]  # (m,) published quorum values
    ids: tuple[str, ...] = ()  # opaque; only used to remember quorum neighbours (hysteresis)

    @classmethod
    def empty(cls) -> NeighbourStates:
        return cls(np.zeros((0, 2)), np.zeros(0, dtype=np.int64), np.zeros(0, dtype=np.int64))

    @classmethod
    def from_rows(cls, rows: Sequence[tuple[str, float, float, int, int]]) -> NeighbourStates:
        """From (id, x, y, mode, quorum) rows."""
        if not rows:
            return cls.empty()
        ids, xs, ys, modes, quorum = zip(*rows, strict=True)
        return cls(
            np.array((xs, ys), dtype=float).T.copy(),
            np.array(modes, dtype=np.int64),
            np.array(quorum, dtype=np.int64),
            ids,
        )

    def __len__(self) -> int:
        return len(self.positions)


@dataclass(frozen=True)
class Decision:
    """One control step's output and what the robot publishes about itself."""

    v: float
    w: float
    u: Array  # commanded velocity of P (before the unicycle map)
    mode: Mode
    quorum: int
    closure: bool
    centre: Array  # the cage centre used this step
    i_plus: str | None = None  # ids of the adjacent agents (for display), when known
    i_minus: str | None = None
    outside_workspace: bool = False
    left_transport: str | None = None  # this step switched TRANSPORT → SURROUND, and why


@dataclass
class CagingController:
    """Fig. 3 for one robot: sense (own pose, object, neighbours) → mode rules → eq 14 → (v, ω).

    Holds only the robot's own memory: its mode (with debounce), its quorum value and which
    neighbours counted for quorum last step (hysteresis).
    """

    params: ControllerParams = field(default_factory=ControllerParams)
    mode_state: ModeState = field(default_factory=ModeState)
    quorum: int = 0
    _members: frozenset[str] = frozenset()
    regressions: dict[str, int] = field(default_factory=dict)  # TRANSPORT → SURROUND, by cause
    _adjacent_at: tuple[Array, Array] | None = None  # this step's i+ and i− positions

    @property
    def mode(self) -> Mode:
        return self.mode_state.mode

    def reset(self) -> None:
        """Back to APPROACH with no memory (a new task)."""
        self.mode_state = ModeState()
        self.quorum = 0
        self._members = frozenset()
        self.regressions = {}

    def step(
        self,
        q: Array,
        theta: float,
        object_centre: Array,
        cage: Cage,
        neighbours: NeighbourStates,
        reference: Array | None = None,
        reference_velocity: Array | None = None,
        global_closure: bool | None = None,
        holding: bool = False,
    ) -> Decision:
        """One control period.

        `q` is this robot's point P, `object_centre` the object's reference point as the tracker
        reports it, `reference` the transport reference c(t) when the trajectory is running (None
        holds the cage on the object). `global_closure`, when given, replaces the local closure
        estimate (the paper's hardware runs, where a supervisor broadcast it). `holding`: the
        reference rests at the goal (`gain_orbit_hold`).
        """
        p = self.params
        q = _finite_point(q, "q")
        if not math.isfinite(theta):
            raise ValueError(f"theta must be finite, got {theta}")
        object_centre = _finite_point(object_centre, "object_centre")
        mode = self.mode_state.mode
        centre = object_centre
        if mode == Mode.TRANSPORT and reference is not None:
            centre = _finite_point(reference, "reference")  # transport re-centres on c(t)

        # Local neighbourhood: the control law's neighbours are those within sensing range.
        rel = neighbours.positions - q
        dist2 = np.add.reduce(rel * rel, axis=1)
        nbr_q = neighbours.positions[dist2 <= p.sensing_radius**2]

        # Quorum and closure (eqs 17-22), among neighbours caging (SURROUND or TRANSPORT).
        self._adjacent_at = None
        quorum, closure_flag, i_plus, i_minus = self._quorum_step(
            q, centre, cage, neighbours, np.sqrt(dist2)
        )
        if global_closure is not None:
            closure_flag = bool(global_closure)
            quorum = cage.n_min if closure_flag else quorum
        quorum_flag = quorum >= cage.n_min  # [A11]

        # Mode rules (Fig. 3), then the field of the (possibly new) mode.
        d_obj = distance_to_cage(q, centre, cage.radius)
        wanted = desired_mode(
            mode, d_obj <= p.d_near, d_obj > p.d_near_exit, quorum_flag, closure_flag
        )
        ticks = p.debounce_regress_ticks if mode == Mode.TRANSPORT else p.debounce_ticks
        self.mode_state = mode_transition(self.mode_state, wanted, ticks)
        new_mode = self.mode_state.mode
        left = None
        if mode == Mode.TRANSPORT and new_mode == Mode.SURROUND:
            left = (
                "global_closure"
                if global_closure is not None
                else "no_adjacent"
                if i_plus is None or i_minus is None
                else "quorum"
            )
            self.regressions[left] = self.regressions.get(left, 0) + 1
        if new_mode != Mode.TRANSPORT:
            centre = object_centre
        elif reference is not None:
            centre = _finite_point(reference, "reference")
        self.quorum = quorum if new_mode != Mode.APPROACH else 0

        dx, dy = q[0] - centre[0], q[1] - centre[1]
        outside = dx * dx + dy * dy >= (0.99 * p.workspace_radius) ** 2
        if outside:
            # β0 ≤ 0 beyond the workspace disc (A1): head straight for the cage centre instead.
            u = saturate((centre - q) * 1e3, p.v_max)
        else:
            u = control_velocity(
                q,
                nbr_q,
                centre,
                cage.radius,
                p.gain(new_mode),
                p,
                reference_velocity if new_mode == Mode.TRANSPORT else None,
                p.orbit_gain(new_mode, holding),
                self._spacing(q, centre, cage, new_mode),
            )
        v, w = unicycle_command(u, theta, p.offset, p.v_max, p.w_max)
        return Decision(
            v=v,
            w=w,
            u=u,
            mode=new_mode,
            quorum=self.quorum,
            closure=closure_flag,
            centre=centre,
            i_plus=i_plus,
            i_minus=i_minus,
            outside_workspace=outside,
            left_transport=left,
        )

    def _spacing(self, q: Array, centre: Array, cage: Cage, mode: Mode) -> Array | None:
        """The even-spacing velocity (`spacing_gain`): along t_i, towards the middle of i± on the
        ring; None when off, not caging, or an adjacent agent is off the ring."""
        p = self.params
        if not p.spacing_gain or mode == Mode.APPROACH or self._adjacent_at is None:
            return None
        ahead, behind = self._adjacent_at
        if (
            max(
                distance_to_cage(ahead, centre, cage.radius),
                distance_to_cage(behind, centre, cage.radius),
            )
            > p.d_near
        ):
            return None
        angle = math.atan2(q[1] - centre[1], q[0] - centre[0])
        plus = _wrap_angle(math.atan2(ahead[1] - centre[1], ahead[0] - centre[0]) - angle)
        minus = _wrap_angle(angle - math.atan2(behind[1] - centre[1], behind[0] - centre[0]))
        if plus <= 0 or minus <= 0:
            return None  # i± not on their sides of the circle (a robot off the ring's order)
        _, t_i = frame_vectors(q, centre)
        return t_i * (p.spacing_gain * cage.radius * (plus - minus) / 2)

    def _quorum_step(
        self, q: Array, centre: Array, cage: Cage, neighbours: NeighbourStates, dist: Array
    ) -> tuple[int, bool, str | None, str | None]:
        """Eqs 17-22 among the caging neighbours; `dist` holds their distances |q_k − q|."""
        p = self.params
        if self.mode_state.mode == Mode.APPROACH or len(neighbours) == 0:
            self._members = frozenset()
            return 0, False, None, None
        ids = neighbours.ids or tuple(str(k) for k in range(len(neighbours)))
        members = self._members
        member = _quorum_members(dist, cage.d_min, p, lambda k: ids[k] in members)
        member &= neighbours.modes != int(Mode.APPROACH)
        idx = member.nonzero()[0]
        self._members = frozenset([ids[k] for k in idx.tolist()])
        n_i, t_i = frame_vectors(q, centre)
        rel = neighbours.positions[idx] - q
        a, b = _adjacent(rel, dist[idx], n_i, t_i, p.adjacent_rule)
        q_plus = int(neighbours.quorum[idx[a]]) if a is not None else None
        q_minus = int(neighbours.quorum[idx[b]]) if b is not None else None
        quorum = quorum_update(q_plus, q_minus, cage.n_min)  # eq 21
        closed = closure(quorum, q_plus, q_minus, cage.n_min)  # eq 22
        plus_id = ids[idx[a]] if a is not None else None
        minus_id = ids[idx[b]] if b is not None else None
        if a is not None and b is not None:
            self._adjacent_at = (neighbours.positions[idx[a]], neighbours.positions[idx[b]])
        return quorum, closed, plus_id, minus_id


# ---------------------------------------------------------------------------------------------
# Validation helpers
# ---------------------------------------------------------------------------------------------


def _wrap_angle(a: float) -> float:
    return (a + math.pi) % (2 * math.pi) - math.pi


def _argmax_where(score: Array, mask: NDArray[np.bool_]) -> int | None:
    candidates = mask.nonzero()[0]
    if len(candidates) == 0:
        return None
    return int(candidates[score[candidates].argmax()])


def _finite_point(x: Array, name: str) -> Array:
    arr = np.asarray(x, dtype=float)
    if arr.shape != (2,) or not (math.isfinite(arr[0]) and math.isfinite(arr[1])):
        raise ValueError(f"{name} must be a finite 2-vector, got {x!r}")
    return arr


def _require_inside_workspace(beta0: Array) -> None:
    if (beta0 <= 0).any():
        raise ValueError(
            "workspace_radius R0 too small for the workspace: β0 = R0² − |q − c|² ≤ 0 at a queried "
            "point (eq 4 needs β0 > 0 wherever a robot can be)"
        )


def _require_positive(**values: float) -> None:
    for name, value in values.items():
        if not (math.isfinite(value) and value > 0):
            raise ValueError(f"{name} must be a finite number > 0, got {value}")


def _require_nonnegative(**values: float) -> None:
    for name, value in values.items():
        if not (math.isfinite(value) and value >= 0):
            raise ValueError(f"{name} must be a finite number >= 0, got {value}")
