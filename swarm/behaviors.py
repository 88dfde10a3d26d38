"""One robot's caging controller: Fig. 3 as a step function (sense -> mode rules -> eq 14 ->
(v, w)). Nothing here knows a robot's identity or the team size: neighbours arrive as arrays,
and their opaque ids serve only to remember who was a quorum neighbour (hysteresis)."""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass, field
from typing import Any

import numpy as np
from numpy.typing import NDArray

from swarm.control.cage import Cage
from swarm.control.fields import (
    control_velocity,
    guard_bound,
    guard_reach,
    saturate,
    unicycle_command,
)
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
    velocities: Array | None = None  # (m, 2) their published velocities of P, when known
    late: Array | None = None  # (m,) how much older than a control period each state is (s)

    @classmethod
    def empty(cls) -> NeighbourStates:
        return cls(np.zeros((0, 2)), np.zeros(0, dtype=np.int64), np.zeros(0, dtype=np.int64))

    @classmethod
    def from_rows(cls, rows: Sequence[tuple[Any, ...]]) -> NeighbourStates:
        """From (id, x, y, mode, quorum) rows, or (id, x, y, mode, quorum, vx, vy, late)."""
        if not rows:
            return cls.empty()
        columns = list(zip(*rows, strict=True))
        ids, xs, ys, modes, quorum = columns[:5]
        motion = columns[5:]
        return cls(
            np.array((xs, ys), dtype=float).T.copy(),
            np.array(modes, dtype=np.int64),
            np.array(quorum, dtype=np.int64),
            ids,
            np.array(motion[:2], dtype=float).T.copy() if motion else None,
            np.array(motion[2], dtype=float) if motion else None,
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


@dataclass(frozen=True)
class Adjacency:
    """The quorum stage's answer (eqs 17-22): this step's quorum value and closure estimate, the
    adjacent agents i+ and i− (ids, and positions when both exist), and the robots that counted
    as quorum neighbours (remembered for hysteresis)."""

    quorum: int = 0
    closed: bool = False
    plus_id: str | None = None
    minus_id: str | None = None
    at: tuple[Array, Array] | None = None  # positions of i+ and i−, when both exist
    members: frozenset[str] = frozenset()


@dataclass
class CagingController:
    """Fig. 3 for one robot: sense (own pose, object, neighbours) → mode rules → eq 14 → (v, ω).

    Holds only the robot's own memory: its mode (with debounce), its quorum value and which
    neighbours counted for quorum last step (hysteresis). A step runs in stages, each a method
    that returns what the next one needs: `_adjacency` (eqs 17-22), `_mode_step` (Fig. 3's
    rules), `_behaviour` (the mode's field, eqs 4-14), then the unicycle map (eq 2).
    """

    params: ControllerParams = field(default_factory=ControllerParams)
    mode_state: ModeState = field(default_factory=ModeState)
    quorum: int = 0
    _members: frozenset[str] = frozenset()
    regressions: dict[str, int] = field(default_factory=dict)  # TRANSPORT → SURROUND, by cause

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
        velocity: Array | None = None,
        latency: float = 0.0,
    ) -> Decision:
        """One control period.

        Args:
            q: this robot's point P (m).
            theta: its heading (rad).
            object_centre: the object's reference point as the tracker reports it.
            cage: the cage the task asks for (radius, team sizes; eqs 3, 15, 16).
            neighbours: what the robot knows of the others (their last published states).
            reference: the transport reference c(t) while the trajectory runs (None holds the
                cage on the object).
            reference_velocity: ċ(t), the feed-forward of TRANSPORT.
            global_closure: when given, replaces the local closure estimate (the paper's
                hardware runs, where a supervisor broadcast it).
            holding: the reference rests at the goal (`gain_orbit_hold`).
            obstacles: points the contact guard keeps clear of besides the neighbours
                (`departed_obstacle_s`).
            velocity: this robot's own velocity of P (from its odometry), for
                `contact_guard_reach`.
            latency: how much later than a control period its command takes effect (s), for
                `contact_guard_reach` (0 in lockstep).

        Returns:
            The command (v, ω) and what the robot publishes about itself.
        """
        p = self.params
        q = finite_point(q, "q")
        if not math.isfinite(theta):
            raise ValueError(f"theta must be finite, got {theta}")
        object_centre = finite_point(object_centre, "object_centre")
        mode = self.mode_state.mode

        # Sense: the control law's neighbours are those within sensing range.
        rel = neighbours.positions - q
        dist2 = np.add.reduce(rel * rel, axis=1)
        sensed = dist2 <= p.sensing_radius**2
        nbr_q = neighbours.positions[sensed]
        reach = bound = None
        moving = p.contact_guard_reach or p.contact_guard_brake
        if moving and velocity is not None and neighbours.velocities is not None:
            assert neighbours.late is not None
            late = latency + neighbours.late[sensed]
            v_nbrs = neighbours.velocities[sensed]
            if p.contact_guard_reach:
                reach = guard_reach(q, velocity, nbr_q, v_nbrs, late, p.accel_max)
            if p.contact_guard_brake:
                distance = 2 * p.element_radius + p.contact_guard_distance
                bound = guard_bound(q, velocity, nbr_q, v_nbrs, late, p.accel_max, distance)

        # Quorum and closure (eqs 17-22) about the centre of the mode the robot is in.
        centre = _cage_centre(mode, object_centre, reference)
        adjacency = self._adjacency(q, centre, cage, neighbours, np.sqrt(dist2))
        self._members = adjacency.members
        quorum, closure_flag = adjacency.quorum, adjacency.closed
        if global_closure is not None:
            closure_flag = bool(global_closure)
            quorum = cage.n_min if closure_flag else quorum

        # Mode rules (Fig. 3), then the behaviour of the (possibly new) mode about its centre.
        new_mode, left = self._mode_step(q, centre, cage, quorum, closure_flag, adjacency)
        if left is not None and global_closure is not None:
            left = "global_closure"
        if left is not None:
            self.regressions[left] = self.regressions.get(left, 0) + 1
        centre = _cage_centre(new_mode, object_centre, reference)
        self.quorum = quorum if new_mode != Mode.APPROACH else 0

        u, outside = self._behaviour(
            q,
            centre,
            cage,
            new_mode,
            nbr_q,
            reference_velocity,
            holding,
            self._spacing(q, centre, cage, new_mode, neighbours, dist2, adjacency.at),
            obstacles,
            reach,
            bound,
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
            i_plus=adjacency.plus_id,
            i_minus=adjacency.minus_id,
            outside_workspace=outside,
            left_transport=left,
        )

    def _mode_step(
        self,
        q: Array,
        centre: Array,
        cage: Cage,
        quorum: int,
        closed: bool,
        adjacency: Adjacency,
    ) -> tuple[Mode, str | None]:
        """Fig. 3's rules with debounce: the new mode, and why it left TRANSPORT if it did."""
        p = self.params
        mode = self.mode_state.mode
        d_obj = distance_to_cage(q, centre, cage.radius)
        quorate = quorum >= cage.n_min  # [A11]
        wanted = desired_mode(mode, d_obj <= p.d_near, d_obj > p.d_near_exit, quorate, closed)
        ticks = p.debounce_regress_ticks if mode == Mode.TRANSPORT else p.debounce_ticks
        self.mode_state = mode_transition(self.mode_state, wanted, ticks)
        new_mode = self.mode_state.mode
        if mode != Mode.TRANSPORT or new_mode != Mode.SURROUND:
            return new_mode, None
        if adjacency.plus_id is None or adjacency.minus_id is None:
            return new_mode, "no_adjacent"
        return new_mode, "quorum"

    def _behaviour(
        self,
        q: Array,
        centre: Array,
        cage: Cage,
        mode: Mode,
        nbr_q: Array,
        reference_velocity: Array | None,
        holding: bool,
        spacing: Array | None,
        obstacles: Array | None,
        reach: Array | None = None,
        bound: Array | None = None,
    ) -> tuple[Array, bool]:
        """The velocity of P in `mode` (eq 14 with the mode's gains, the feed-forward ċ in
        TRANSPORT only), and whether the robot is beyond the workspace disc."""
        p = self.params
        dx, dy = q[0] - centre[0], q[1] - centre[1]
        outside = dx * dx + dy * dy >= (0.99 * p.workspace_radius) ** 2
        if outside:
            # β0 ≤ 0 beyond the workspace disc (A1): head straight for the cage centre instead.
            return saturate((centre - q) * 1e3, p.v_max), True
        u = control_velocity(
            q,
            nbr_q,
            centre,
            cage.radius,
            p.gain(mode),
            p,
            reference_velocity if mode == Mode.TRANSPORT else None,
            p.orbit_gain(mode, holding),
            spacing,
            obstacles,
            reach,
            bound,
        )
        return u, False

    def _spacing(
        self,
        q: Array,
        centre: Array,
        cage: Cage,
        mode: Mode,
        neighbours: NeighbourStates,
        dist2: Array,
        adjacent_at: tuple[Array, Array] | None,
    ) -> Array | None:
        """The even-spacing velocity (`spacing_gain`): along t_i, towards the middle of the
        neighbours ahead and behind on the ring (`spacing_neighbours`); None when off, not
        caging, or no such pair."""
        p = self.params
        if not p.spacing_gain or mode == Mode.APPROACH:
            return None
        gaps = None
        if p.spacing_neighbours != "ring":
            gaps = self._quorum_gaps(q, centre, cage, adjacent_at)
        if gaps is None and p.spacing_neighbours != "quorum":
            gaps = ring_gaps(q, centre, cage.radius, neighbours, dist2, p)
        if gaps is None:
            return None
        plus, minus = gaps
        _, t_i = frame_vectors(q, centre)
        return t_i * (p.spacing_gain * cage.radius * (plus - minus) / 2)

    def _quorum_gaps(
        self, q: Array, centre: Array, cage: Cage, adjacent_at: tuple[Array, Array] | None
    ) -> tuple[float, float] | None:
        """Δ⁺, Δ⁻ to this step's quorum i± when both are on the ring and on their sides."""
        if adjacent_at is None:
            return None
        ahead, behind = adjacent_at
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

    def _adjacency(
        self, q: Array, centre: Array, cage: Cage, neighbours: NeighbourStates, dist: Array
    ) -> Adjacency:
        """Eqs 17-22 among the caging neighbours; `dist` holds their distances |q_k − q|."""
        p = self.params
        if self.mode_state.mode == Mode.APPROACH or len(neighbours) == 0:
            return Adjacency()
        ids = neighbours.ids or tuple(str(k) for k in range(len(neighbours)))
        members = self._members
        member = quorum_members(dist, cage.d_min, p, lambda k: ids[k] in members)
        member &= neighbours.modes != int(Mode.APPROACH)
        idx = member.nonzero()[0]
        n_i, t_i = frame_vectors(q, centre)
        rel = neighbours.positions[idx] - q
        a, b = adjacent_from_offsets(rel, dist[idx], n_i, t_i, p.adjacent_rule)
        q_plus = int(neighbours.quorum[idx[a]]) if a is not None else None
        q_minus = int(neighbours.quorum[idx[b]]) if b is not None else None
        quorum = quorum_update(q_plus, q_minus, cage.n_min)  # eq 21
        at = None
        if a is not None and b is not None:
            at = (neighbours.positions[idx[a]], neighbours.positions[idx[b]])
        return Adjacency(
            quorum=quorum,
            closed=closure(quorum, q_plus, q_minus, cage.n_min),  # eq 22
            plus_id=ids[idx[a]] if a is not None else None,
            minus_id=ids[idx[b]] if b is not None else None,
            at=at,
            members=frozenset([ids[k] for k in idx.tolist()]),
        )


def _cage_centre(mode: Mode, object_centre: Array, reference: Array | None) -> Array:
    """The centre a robot's cage is about: c(t) in TRANSPORT while the path runs (transport
    re-centres on the reference), else the object as the tracker reports it."""
    if mode == Mode.TRANSPORT and reference is not None:
        return finite_point(reference, "reference")
    return object_centre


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
