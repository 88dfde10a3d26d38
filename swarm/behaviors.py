"""One robot's caging controller: Fig. 3 as a step function (sense -> mode rules -> eq 14 ->
(v, w)). Nothing here knows a robot's identity or the team size: neighbours arrive as arrays,
and their opaque ids serve only to remember who was a quorum neighbour (hysteresis)."""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass, field

import numpy as np
from numpy.typing import NDArray

from swarm.control.cage import Cage
from swarm.control.fields import control_velocity, saturate, unicycle_command
from swarm.control.modes import Mode, ModeState, desired_mode, distance_to_cage, mode_transition
from swarm.control.params import ControllerParams, finite_point
from swarm.control.quorum import (
    adjacent_from_offsets,
    closure,
    frame_vectors,
    quorum_members,
    quorum_update,
)

Array = NDArray[np.float64]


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
        obstacles: Array | None = None,
    ) -> Decision:
        """One control period.

        `q` is this robot's point P, `object_centre` the object's reference point as the tracker
        reports it, `reference` the transport reference c(t) when the trajectory is running (None
        holds the cage on the object). `global_closure`, when given, replaces the local closure
        estimate (the paper's hardware runs, where a supervisor broadcast it). `holding`: the
        reference rests at the goal (`gain_orbit_hold`). `obstacles`: points the contact guard
        keeps clear of besides the neighbours (`departed_obstacle_s`).
        """
        p = self.params
        q = finite_point(q, "q")
        if not math.isfinite(theta):
            raise ValueError(f"theta must be finite, got {theta}")
        object_centre = finite_point(object_centre, "object_centre")
        mode = self.mode_state.mode
        centre = object_centre
        if mode == Mode.TRANSPORT and reference is not None:
            centre = finite_point(reference, "reference")  # transport re-centres on c(t)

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
            centre = finite_point(reference, "reference")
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
                self._spacing(q, centre, cage, new_mode, neighbours, dist2),
                obstacles,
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

    def _spacing(
        self,
        q: Array,
        centre: Array,
        cage: Cage,
        mode: Mode,
        neighbours: NeighbourStates,
        dist2: Array,
    ) -> Array | None:
        """The even-spacing velocity (`spacing_gain`): along t_i, towards the middle of the
        neighbours ahead and behind on the ring (`spacing_neighbours`); None when off, not
        caging, or no such pair."""
        p = self.params
        if not p.spacing_gain or mode == Mode.APPROACH:
            return None
        gaps = None
        if p.spacing_neighbours != "ring":
            gaps = self._quorum_gaps(q, centre, cage)
        if gaps is None and p.spacing_neighbours != "quorum":
            gaps = ring_gaps(q, centre, cage.radius, neighbours, dist2, p)
        if gaps is None:
            return None
        plus, minus = gaps
        _, t_i = frame_vectors(q, centre)
        return t_i * (p.spacing_gain * cage.radius * (plus - minus) / 2)

    def _quorum_gaps(self, q: Array, centre: Array, cage: Cage) -> tuple[float, float] | None:
        """Δ⁺, Δ⁻ to this step's quorum i± when both are on the ring and on their sides."""
        if self._adjacent_at is None:
            return None
        ahead, behind = self._adjacent_at
        if (
            max(
                distance_to_cage(ahead, centre, cage.radius),
                distance_to_cage(behind, centre, cage.radius),
            )
            > self.params.d_near
        ):
            return None
        angle = math.atan2(q[1] - centre[1], q[0] - centre[0])
        plus = _wrap_angle(math.atan2(ahead[1] - centre[1], ahead[0] - centre[0]) - angle)
        minus = _wrap_angle(angle - math.atan2(behind[1] - centre[1], behind[0] - centre[0]))
        if plus <= 0 or minus <= 0:
            return None  # i± not on their sides of the circle (a robot off the ring's order)
        return plus, minus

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
        member = quorum_members(dist, cage.d_min, p, lambda k: ids[k] in members)
        member &= neighbours.modes != int(Mode.APPROACH)
        idx = member.nonzero()[0]
        self._members = frozenset([ids[k] for k in idx.tolist()])
        n_i, t_i = frame_vectors(q, centre)
        rel = neighbours.positions[idx] - q
        a, b = adjacent_from_offsets(rel, dist[idx], n_i, t_i, p.adjacent_rule)
        q_plus = int(neighbours.quorum[idx[a]]) if a is not None else None
        q_minus = int(neighbours.quorum[idx[b]]) if b is not None else None
        quorum = quorum_update(q_plus, q_minus, cage.n_min)  # eq 21
        closed = closure(quorum, q_plus, q_minus, cage.n_min)  # eq 22
        plus_id = ids[idx[a]] if a is not None else None
        minus_id = ids[idx[b]] if b is not None else None
        if a is not None and b is not None:
            self._adjacent_at = (neighbours.positions[idx[a]], neighbours.positions[idx[b]])
        return quorum, closed, plus_id, minus_id


def ring_gaps(
    q: Array,
    centre: Array,
    radius: float,
    neighbours: NeighbourStates,
    dist2: Array,
    params: ControllerParams,
) -> tuple[float, float] | None:
    """Δ⁺, Δ⁻ for `spacing_neighbours = "ring"`: the angles about c to the nearest caging
    neighbour ahead (along t_i) and behind, among those in sensing range within d_near of the
    circle; None when there is none."""
    rel = neighbours.positions - centre
    on_ring = (
        (neighbours.modes != int(Mode.APPROACH))
        & (dist2 <= params.sensing_radius**2)
        & (np.abs(np.sqrt(np.add.reduce(rel * rel, axis=1)) - radius) <= params.d_near)
    )
    if not on_ring.any():
        return None
    angle = math.atan2(q[1] - centre[1], q[0] - centre[0])
    ahead = (np.arctan2(rel[on_ring, 1], rel[on_ring, 0]) - angle) % (2 * math.pi)
    ahead = ahead[ahead > 0]  # a neighbour at the robot's own angle is neither
    if len(ahead) == 0:
        return None
    return float(ahead.min()), float((2 * math.pi - ahead).min())


def _wrap_angle(a: float) -> float:
    return (a + math.pi) % (2 * math.pi) - math.pi
