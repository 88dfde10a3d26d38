"""Every tunable of the caging controller (docs/CONTROLLER.md has the defaults and the [A#]
readings), and the checks its inputs share."""

from __future__ import annotations

import functools
import math
import typing
from typing import Literal

import msgspec
import numpy as np
from numpy.typing import NDArray

from swarm.control.modes import Mode

Array = NDArray[np.float64]


class ControllerParams(msgspec.Struct, frozen=True, kw_only=True, forbid_unknown_fields=True):
    """Every tunable of the controller, with docs/CONTROLLER.md's defaults and every [A#] switch.

    Frozen and serialisable (`as_dict`) so a run report records exactly what ran; checked
    whenever made (`__post_init__`), from code or from a mapping (`from_dict`).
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
    # an isolated robot already orbits near v_max, so saturation leaves leaders no headroom to
    # pull away and robots bunch instead of spreading (docs/CONTROLLER.md, docs/RESULTS.md).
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
    # The surface gap of the "surface" test: between the element discs about P ("element",
    # |q_j - q_i| - 2 r_elem, which the bodies' real gap can exceed by up to 4 l when both face
    # the object), or the widest gap the two bodies can leave ("widest", |q_j - q_i| + 2 l - 2 r:
    # the object can never pass a gap the test calls closed). A deviation switch, off by default.
    quorum_gap_rule: Literal["element", "widest"] = "element"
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
    # Deviation (named): add the reference velocity ċ in TRANSPORT, so the cage moves with c(t)
    # instead of lagging it by what its rear robots need to push (the paper: no ċ term).
    feedforward: bool = True
    # Deviation (named): even spacing on the ring. Eqs 12-13 let followers queue behind a
    # leader, so a team near n_min leaves one wide gap and closure flickers. With a gain > 0 a
    # caging robot whose adjacent agents i± are on the ring also moves along t_i by
    # k_s r_cage (Δ⁺ − Δ⁻)/2, Δ± the angles about c to i+ ahead and i− behind (k_s, 1/s; 0:
    # the paper).
    spacing_gain: float = 0.5
    # Which neighbours the even spacing measures Δ± to: the adjacent agents i± of the quorum
    # ("quorum": members only, so a ring with a gap wider than D_min never spreads across it),
    # the nearest caging neighbours on the ring ahead and behind about c, whatever the gap
    # ("ring": survivors of a cage that lost members spread to close the hole), or i± where the
    # quorum has both and the ring's otherwise ("ends": only the ends of a broken ring spread).
    # A deviation switch, off by default.
    spacing_neighbours: Literal["quorum", "ring", "ends"] = "quorum"
    # Deviations (named): the robot's own reference (swarm/control/reference.py). The paper's
    # robots follow the broadcast c(t) as it is. `local_governor`: each robot's clock on the
    # path runs at a rate that falls from 1 to 0 as the error between c and its view of the
    # object grows from `local_governor_resume` to `local_governor_hold` r_cage. `endgame`
    # "integral": once the path is done, each robot moves its centre by k ∫ (goal − its view of
    # the object) dt, |offset| ≤ λ r_cage, resting within `endgame_deadband` (eps + l).
    # `endgame_cap` (a deviation switch, "offset" by default) says what λ r_cage bounds: the
    # offset, or ("object") the distance from the moved centre to the robot's view of the object,
    # so that a cage whose object rests far off its centre (the L, the tee) pushes it all the way
    # home and still never leaves it.
    local_governor: bool = True
    local_governor_resume: float = 0.4
    local_governor_hold: float = 0.6
    local_filter_s: float = 1.0  # time constant of the robot's low-pass of the object (s)
    endgame: Literal["off", "integral"] = "integral"
    endgame_gain: float = 0.1  # k (1/s)
    endgame_limit: float = 0.5  # λ
    endgame_cap: Literal["offset", "object"] = "offset"
    endgame_deadband: float = 0.5
    # Deviations (named, on by default): recapture. A robot whose view of the object lies farther
    # than this many r_cage from its own centre (the object has left the ring) moves its centre
    # onto the object: `endgame_recapture` once the path is done (the end-game then carries it
    # back to the goal), `transport_recapture` while it is under way (the offset then returns to
    # the path at `endgame_gain`). None: off (the paper's robots never look for the object again).
    endgame_recapture: float | None = 1.0
    transport_recapture: float | None = 1.0
    # Deviation (named, off by default): the hold orbit gain also while the local governor has
    # stopped this robot's clock (a ring that spins while it waits carries the object around).
    governor_hold_orbit: bool = False
    # Robustness measure (named, on by default, reported): keep u from closing on a neighbour
    # nearer than r_i + r_j + contact_guard_distance. Eqs 12-13 alone let a robot squeezed between
    # a leader and a follower push into the follower (+1/(d²-D²) outweighs -1/(d⁴-D⁴)).
    # "stop": zero u; "project": the nearest u that closes on none of them (a safety filter).
    contact_guard: bool = True
    contact_guard_distance: float = 0.02
    contact_guard_rule: Literal["stop", "project"] = "project"
    # Robustness measure (named, off by default): the guard reaches farther ahead the faster the
    # robot closes on a neighbour: by its braking distance s²/(2 accel_max) and by what it
    # travels while its information is late (the neighbour's state older than a period, its own
    # frame-to-command latency), s × age. Lockstep on a clean link has no late information.
    contact_guard_reach: bool = False
    # Robustness measure (named, off by default): the guard also bounds the speed at which the
    # robot closes on each neighbour so that braking at accel_max it stops short of the guard's
    # distance, less what it covers while its information is late: the neighbour's speed away
    # plus sqrt(2 accel_max gap) (a braking barrier).
    contact_guard_brake: bool = False
    accel_max: float = 1.0  # m/s², the braking the guard counts on (the SCARAB's)
    # Deviations (named, off by default) for late information over a slow or lossy link
    # (swarm/protocol/link.py): each neighbour's published point P advanced by its published
    # velocity over the state's age (`neighbour_extrapolate`), and the age past which a
    # neighbour is dropped (`neighbour_max_age`, s; None: STALE_PERIODS control periods,
    # swarm/agent_core.py, docs/CONTROLLER.md trap 6).
    neighbour_extrapolate: bool = False
    neighbour_max_age: float | None = None
    # Deviation (named, off by default): a neighbour no longer heard (its token gone, or its
    # state past its age) stays an obstacle to the contact guard at its last point P for this
    # many seconds (0: off). A robot whose battery died or whose computer hung still stands
    # there, and without a laser in the loop nothing else tells its neighbours so.
    departed_obstacle_s: float = 0.0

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
            "accel_max",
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
        for name in ("endgame_recapture", "transport_recapture"):
            value = getattr(self, name)
            if value is not None and not (
                isinstance(value, int | float) and math.isfinite(value) and value > 0
            ):
                raise ValueError(
                    f"ControllerParams.{name} must be None or a finite number > 0 (a "
                    f"fraction of r_cage), got {value}"
                )
        if not (math.isfinite(self.departed_obstacle_s) and 0 <= self.departed_obstacle_s <= 600):
            raise ValueError(
                "ControllerParams.departed_obstacle_s must be in [0, 600] s, "
                f"got {self.departed_obstacle_s}"
            )
        age = self.neighbour_max_age
        if age is not None and not (isinstance(age, int | float) and 0 < age <= 10.0):
            raise ValueError(
                f"ControllerParams.neighbour_max_age must be None or in (0, 10] s, got {age}"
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
        for name, allowed in _choices().items():  # each switch's readings, from its Literal
            if getattr(self, name) not in allowed:
                raise ValueError(
                    f"ControllerParams.{name} must be one of {allowed}, got {getattr(self, name)!r}"
                )

    @property
    def moves_guard(self) -> bool:
        """The contact guard reads the robots' velocities and their information's lateness."""
        return self.contact_guard_reach or self.contact_guard_brake

    @property
    def quorum_contact(self) -> float:
        """What the [A8] "surface" test takes off the distance between two points P: 2 r_elem, or
        2 r − 2 l for the widest gap of `quorum_gap_rule`; 0 for the "centre" test."""
        if self.quorum_neighbour_test != "surface":
            return 0.0
        if self.quorum_gap_rule == "widest":
            return 2 * self.robot_radius - 2 * self.offset
        return 2 * self.element_radius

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
        return msgspec.structs.asdict(self)

    def replace(self, **changes: object) -> ControllerParams:
        """A copy with `changes` (checked as any new parameters are)."""
        return msgspec.structs.replace(self, **changes)

    @classmethod
    def from_dict(cls, values: dict[str, object]) -> ControllerParams:
        """Build from a mapping (a scenario's [controller] table, a results file's record): an
        unknown name, a value of the wrong type or out of range is an error that names it."""
        known = set(cls.__struct_fields__)
        unknown = set(values) - known
        if unknown:
            raise ValueError(f"ControllerParams: unknown parameter(s) {sorted(unknown)}")
        try:
            return msgspec.convert(values, cls)
        except msgspec.ValidationError as exc:
            raise ValueError(f"ControllerParams: {exc}") from exc


@functools.cache
def _choices() -> dict[str, tuple[str, ...]]:
    """The switches of `ControllerParams` (its `Literal` fields) and the readings each allows."""
    hints = typing.get_type_hints(ControllerParams)
    return {
        name: typing.get_args(hint)
        for name, hint in hints.items()
        if typing.get_origin(hint) is typing.Literal
    }


def finite_point(x: Array, name: str) -> Array:
    arr = np.asarray(x, dtype=float)
    if arr.shape != (2,) or not (math.isfinite(arr[0]) and math.isfinite(arr[1])):
        raise ValueError(f"{name} must be a finite 2-vector, got {x!r}")
    return arr


def require_positive(**values: float) -> None:
    for name, value in values.items():
        if not (math.isfinite(value) and value > 0):
            raise ValueError(f"{name} must be a finite number > 0, got {value}")


def require_nonnegative(**values: float) -> None:
    for name, value in values.items():
        if not (math.isfinite(value) and value >= 0):
            raise ValueError(f"{name} must be a finite number >= 0, got {value}")
