"""Fig. 3 for one robot, without I/O: sense (HAL frame, neighbours' published states, the
broadcast task) → decide (mode rules, quorum, closure, eq 14) → act (v, ω) → tell (its state).

`Agent` (swarm/agent.py) feeds this core from Zenoh and a HAL; the in-process runner
(swarm/run/inprocess.py) feeds the very same core directly.
"""

from __future__ import annotations

import collections
import logging
import math
from dataclasses import dataclass
from typing import Any

import numpy as np

from swarm.behaviors import CagingController, Decision, NeighbourStates
from swarm.control.cage import Cage
from swarm.control.modes import Mode
from swarm.control.params import ControllerParams
from swarm.control.reference import LocalReference
from swarm.protocol import bus
from swarm.protocol.messages import RobotState, SensorFrame, Task

log = logging.getLogger("swarm.agent")

STALE_PERIODS = (
    3  # docs/CONTROLLER.md trap 6: drop neighbours silent for longer than this many control periods
)
TASKS_KEPT = 16


@dataclass
class _Heard:
    state: RobotState
    received: float
    previous: RobotState | None = None  # lockstep may need the state one tick older


class LoopLatency:
    """How much later than a period a realtime robot's command takes effect, from its own clock:
    each frame's stamp (world time) against when it arrived and when its command left. The
    arrival offset's minimum over the last `window` frames stands for the best transit, so a
    command's lateness is (sent − stamp) − that minimum; the estimate is the largest of the
    last `recent` commands' (a robot falls behind in bursts)."""

    def __init__(self, window: int = 200, recent: int = 10) -> None:
        self._offsets: collections.deque[float] = collections.deque(maxlen=window)
        self._late: collections.deque[float] = collections.deque(maxlen=recent)

    def frame(self, stamp: float, received: float) -> None:
        self._offsets.append(received - stamp)

    def command(self, stamp: float, sent: float) -> None:
        if self._offsets:
            self._late.append(max(0.0, sent - stamp - min(self._offsets)))

    def estimate(self) -> float:
        """The latency (s) to allow for now; 0 before any command."""
        return max(self._late, default=0.0)


class AgentCore:
    """Fig. 3 for one robot, without I/O: tasks and neighbour states in, state and (v, ω) out.

    Not thread-safe: `Agent` serialises the calls.
    """

    def __init__(self, key: str, params: ControllerParams | None = None) -> None:
        """Args:
        key: this robot's name on the bus (its own state is not a neighbour's).
        params: the controller's parameters (default: `ControllerParams()`).
        """
        self.key = key
        self.params = params or ControllerParams()
        self.controller = CagingController(self.params)
        self.own_reference = LocalReference(self.params)
        self.task: Task | None = None
        self.cage: Cage | None = None
        self._tasks: dict[int, tuple[Task, Cage]] = {}  # recent tasks by seq (lockstep picks one)
        self.heard: dict[str, _Heard] = {}
        self.departed: dict[str, RobotState] = {}  # last states of neighbours whose token went
        self._fresh = bus.FreshnessBook("RobotState")  # per neighbour, by its state's seq
        self._task_fresh = bus.freshness("Task")
        self._seq = 0
        self._last_flag = "idle"

    # --- inputs ------------------------------------------------------------------------------

    def accept_task(self, task: Task, source: str | None = None) -> str | None:
        """Take a broadcast task from `source` (its publisher, `bus.source_of`); returns why it
        was rejected, or None (also for a repeat)."""
        if task.object.d_max < task.object.d_min:
            return "d_max < d_min"
        why = self._task_fresh.check(task.seq, source)
        if why is not None:
            return why
        if self.task is not None and task.seq == self.task.seq:
            return None  # the supervisor's periodic re-broadcast
        try:
            cage = Cage.for_object(
                task.object.d_min,
                task.object.d_max,
                task.object.eps,
                self.params,
                task.object.enclosing_radius,
            )
        except ValueError as exc:
            return str(exc)
        self.task, self.cage = task, cage
        self._tasks[task.seq] = (task, cage)
        for old in sorted(self._tasks)[:-TASKS_KEPT]:
            del self._tasks[old]
        return None

    def task_for(self, task_seq: int) -> tuple[Task | None, Cage | None]:
        """The newest task not newer than `task_seq` (0: the newest there is)."""
        if task_seq == 0:
            return self.task, self.cage
        usable = [seq for seq in self._tasks if seq <= task_seq]
        if not usable:
            return self.task, self.cage
        return self._tasks[max(usable)]

    def hear(
        self, robot: str, state: RobotState, received: float, source: str | None = None
    ) -> str | None:
        """A neighbour's published state from `source` (its publisher); returns why it is not
        news, or None."""
        if robot == self.key:
            return "own state"
        prev = self.heard.get(robot)
        if prev is not None and state.seq == prev.state.seq and state == prev.state:
            return None  # the same message by a second subscription (neighbour cells)
        why = self._fresh.check(robot, state.seq, source)
        if why is not None:
            return why
        self.heard[robot] = _Heard(state, received, prev.state if prev else None)
        return None

    def forget(self, robot: str) -> None:
        """A neighbour's liveliness token went away: if it comes back, it starts fresh (with
        `departed_obstacle_s`, its last point stays an obstacle for that long)."""
        heard = self.heard.pop(robot, None)
        self._fresh.forget(robot)
        if heard is not None and self.params.departed_obstacle_s:
            self.departed[robot] = heard.state

    def obstacles(self, frame: SensorFrame) -> np.ndarray | None:
        """`departed_obstacle_s`: the last points P of neighbours gone or silent past their age
        limit, for at most that long after their last state; None when off."""
        horizon = self.params.departed_obstacle_s
        if not horizon:
            return None
        max_age = self._max_age(frame)
        points = []
        for robot, s in list(self.departed.items()):
            if frame.stamp - s.stamp > horizon:
                del self.departed[robot]
            else:
                points.append((s.x, s.y))
        for heard in self.heard.values():
            age = frame.stamp - heard.state.stamp
            if max_age < age <= horizon:
                points.append((heard.state.x, heard.state.y))
        return np.array(points, dtype=float).reshape(-1, 2)

    def _max_age(self, frame: SensorFrame) -> float:
        p = self.params
        return p.neighbour_max_age if p.neighbour_max_age is not None else STALE_PERIODS * frame.dt

    def missing(self, frame: SensorFrame) -> list[str]:
        """Lockstep: robots the frame expects whose state for the previous tick is not in."""
        want = frame.tick - 1
        return [k for k in frame.expect if k not in self.heard or self.heard[k].state.tick < want]

    # --- Fig. 3 ------------------------------------------------------------------------------

    def step(
        self, frame: SensorFrame, task: Task | None, cage: Cage | None, latency: float = 0.0
    ) -> tuple[RobotState, tuple[float, float] | None]:
        """One control period: this robot's state to publish and (v, ω), or None to stop.
        `latency`: how much later than a period its command takes effect (s; realtime, as its
        shell measures it), for `contact_guard_reach`."""
        p = self.params
        theta = frame.pose.theta
        q = np.array(
            [frame.pose.x + p.offset * math.cos(theta), frame.pose.y + p.offset * math.sin(theta)]
        )
        if task is None or cage is None or frame.object is None or task.flag in ("idle", "abort"):
            if task is not None and task.flag != self._last_flag and task.flag == "abort":
                log.info("abort: motors stopped")
            if task is not None and task.flag == "abort":
                self.controller.reset()
                self.own_reference.reset()
            self._last_flag = task.flag if task is not None else "idle"
            return self._state(frame, q, theta, None), None
        self._last_flag = task.flag
        neighbours = self.neighbours(frame, q)
        observed = np.array([frame.object.x, frame.object.y])
        c_ref, c_dot = self.own_reference.reference(task.trajectory, frame.stamp, observed, cage)
        try:
            decision = self.controller.step(
                q,
                theta,
                observed,
                cage,
                neighbours,
                reference=c_ref,
                reference_velocity=c_dot,
                global_closure=task.global_closure,
                holding=self.own_reference.holding,
                obstacles=self.obstacles(frame),
                velocity=self._velocity(frame) if p.moves_guard else None,
                latency=latency,
            )
        except ValueError as exc:
            log.error("controller rejected its input (%s); motors stopped this period", exc)
            return self._state(frame, q, theta, None), None
        return self._state(frame, q, theta, decision), (decision.v, decision.w)

    def _velocity(self, frame: SensorFrame) -> np.ndarray:
        """This robot's velocity of P from its odometry's rates (eq 2 forward)."""
        theta, odom, offset = frame.pose.theta, frame.odom, self.params.offset
        c, s = math.cos(theta), math.sin(theta)
        return np.array([odom.v * c - odom.w * offset * s, odom.v * s + odom.w * offset * c])

    def neighbours(self, frame: SensorFrame, q: np.ndarray) -> NeighbourStates:
        """Fresh neighbours' last states, in range, sorted by position (order-independent sums);
        with `neighbour_extrapolate`, each advanced by its velocity over its age."""
        p = self.params
        max_age = self._max_age(frame)
        oldest = frame.stamp - max_age - 1e-9
        qx, qy = q.tolist()
        rows: list[tuple[Any, ...]] = []
        for robot, heard in list(self.heard.items()):
            s = heard.state
            if frame.lockstep and s.tick >= frame.tick:
                # Already from this tick: not every robot would have seen it yet.
                if heard.previous is None or heard.previous.tick >= frame.tick:
                    continue
                s = heard.previous
            if s.stamp < oldest:
                if s.stamp < oldest - max(10.0, p.departed_obstacle_s):
                    del self.heard[robot]
                continue
            x, y = s.x, s.y
            age = frame.stamp - s.stamp
            if p.neighbour_extrapolate and age > 0:
                x, y = x + s.vx * age, y + s.vy * age
            if math.hypot(x - qx, y - qy) > p.sensing_radius:
                continue
            if p.moves_guard:  # a state of the last period is not late
                late = age - frame.dt if age > 1.5 * frame.dt else 0.0
                rows.append((robot, x, y, s.mode, s.quorum, s.vx, s.vy, late))
            else:
                rows.append((robot, x, y, s.mode, s.quorum))
        rows.sort(key=lambda r: (r[1], r[2], r[0]))
        return NeighbourStates.from_rows(rows)

    def _state(
        self, frame: SensorFrame, q: np.ndarray, theta: float, decision: Decision | None
    ) -> RobotState:
        self._seq += 1
        vx, vy = (float(decision.u[0]), float(decision.u[1])) if decision else (0.0, 0.0)
        return RobotState(
            seq=self._seq,
            tick=frame.tick,
            stamp=frame.stamp,
            x=float(q[0]),
            y=float(q[1]),
            theta=theta,
            vx=vx,
            vy=vy,
            mode=int(decision.mode) if decision else int(Mode.APPROACH),
            quorum=int(decision.quorum) if decision else 0,
            closure=bool(decision.closure) if decision else False,
            battery=frame.power.charge,
            i_plus=decision.i_plus if decision else None,
            i_minus=decision.i_minus if decision else None,
            regressions=dict(self.controller.regressions),  # type: ignore[arg-type]
        )
