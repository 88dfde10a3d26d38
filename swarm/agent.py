"""One robot's process: identical in every robot, its only own datum a bus key for addressing.

The loop is Fig. 3: sense (HAL frame, neighbours' published states, the broadcast task) → decide
(mode rules, quorum, closure, eq 14) → act (v, ω to the HAL) → tell (publish own state).
"""

from __future__ import annotations

import logging
import math
import threading
import time
from dataclasses import dataclass

import numpy as np
import zenoh

from swarm import bus
from swarm.behaviors import Cage, CagingController, ControllerParams, Mode, NeighbourStates
from swarm.hal.base import RobotHAL
from swarm.messages import RobotState, SensorFrame, Task, encode
from swarm.trajectory import reference

log = logging.getLogger("swarm.agent")

STALE_PERIODS = 3  # trap 6: drop neighbours silent for longer than this many control periods
LOCKSTEP_WAIT_S = 2.0


@dataclass
class _Heard:
    state: RobotState
    received: float
    previous: RobotState | None = None  # lockstep may need the state one tick older


class Agent:
    """The agent: neighbours from the bus, the task from the supervisor, motion through the HAL."""

    def __init__(
        self,
        session: zenoh.Session,
        keys: bus.Keys,
        hal: RobotHAL,
        params: ControllerParams | None = None,
    ) -> None:
        self.session, self.keys, self.hal = session, keys, hal
        self.key = hal.key
        self.params = params or ControllerParams()
        self.controller = CagingController(self.params)
        self.state_inbox = bus.Inbox(RobotState, f"agent {self.key}")
        self.task_inbox = bus.Inbox(Task, f"agent {self.key}")
        self.task: Task | None = None
        self._tasks: dict[int, tuple[Task, Cage]] = {}  # recent tasks by seq (lockstep picks one)
        self.heard: dict[str, _Heard] = {}
        self.cage: Cage | None = None
        self._cond = threading.Condition()
        self._seq = 0
        self._last_flag = "idle"
        self._state_pub = session.declare_publisher(
            keys.state(self.key),
            congestion_control=zenoh.CongestionControl.BLOCK,
            express=True,
        )
        self._entities = [
            session.declare_subscriber(keys.all_states, self._on_state),
            session.declare_subscriber(keys.task, self._on_task),
            session.liveliness().declare_subscriber(keys.all_alive, self._on_alive),
            # Robots keep the task in force: a late robot or a restarted supervisor can ask them.
            session.declare_queryable(keys.task, self._on_task_query, complete=False),
        ]
        self._fetch_task()

    # --- bus callbacks -----------------------------------------------------------------------

    def _on_state(self, sample: zenoh.Sample) -> None:
        key_expr = str(sample.key_expr)
        robot = bus.Keys.robot_of(key_expr)
        if robot == self.key:
            return
        state = self.state_inbox.decode(key_expr, bus.payload_of(sample))
        if state is None:
            return
        with self._cond:
            prev = self.heard.get(robot)
            if prev is not None and state.seq <= prev.state.seq:
                self.state_inbox.reject(key_expr, "stale", f"seq {state.seq} <= {prev.state.seq}")
                return
            self.heard[robot] = _Heard(state, time.monotonic(), prev.state if prev else None)
            self._cond.notify_all()

    def _on_alive(self, sample: zenoh.Sample) -> None:
        if sample.kind == zenoh.SampleKind.DELETE:
            robot = bus.Keys.robot_of(str(sample.key_expr))
            with self._cond:
                self.heard.pop(robot, None)

    def _on_task(self, sample: zenoh.Sample) -> None:
        self._accept_task(str(sample.key_expr), bus.payload_of(sample))

    def _accept_task(self, key_expr: str, payload: bytes) -> None:
        task = self.task_inbox.decode(key_expr, payload)
        if task is None:
            return
        if task.object.d_max < task.object.d_min:
            self.task_inbox.reject(key_expr, "invalid", "d_max < d_min")
            return
        with self._cond:
            if self.task is not None and task.seq <= self.task.seq:
                return  # an older or repeated broadcast
            try:
                cage = Cage.for_object(
                    task.object.d_min,
                    task.object.d_max,
                    task.object.eps,
                    self.params,
                    task.object.enclosing_radius,
                )
            except ValueError as exc:
                self.task_inbox.reject(key_expr, "invalid", str(exc))
                return
            self.task, self.cage = task, cage
            self._tasks[task.seq] = (task, cage)
            for old in sorted(self._tasks)[:-16]:
                del self._tasks[old]
            self._cond.notify_all()

    def _on_task_query(self, query: zenoh.Query) -> None:
        with self._cond:
            task = self.task
        if task is not None:
            query.reply(self.keys.task, encode(task))

    def _fetch_task(self) -> None:
        """A late joiner asks for the current task (the supervisor and every robot answer)."""
        try:
            for reply in self.session.get(self.keys.task, timeout=2.0):
                if reply.ok is not None:
                    self._accept_task(str(reply.ok.key_expr), reply.ok.payload.to_bytes())
        except Exception as exc:
            log.info("no task yet (%s); waiting for the supervisor's broadcast", exc)

    # --- the loop ----------------------------------------------------------------------------

    def run(self, stop: threading.Event) -> None:
        idle_warned = False
        while not stop.is_set():
            frame = self.hal.wait_frame(timeout=1.0)
            if frame is None:
                if not idle_warned:
                    log.warning("no sensor frame for 1 s (world server gone?); motors stopped")
                    idle_warned = True
                continue
            idle_warned = False
            try:
                self.step(frame)
            except Exception:
                log.exception("control step failed at tick %d; motors stopped", frame.tick)
                self.hal.stop()

    def step(self, frame: SensorFrame) -> None:
        """One control period: Fig. 3."""
        task, cage = self._task_for(frame)
        p = self.params
        theta = frame.pose.theta
        q = np.array(
            [frame.pose.x + p.offset * math.cos(theta), frame.pose.y + p.offset * math.sin(theta)]
        )
        if frame.lockstep:
            self._await_neighbours(frame)
        if task is None or cage is None or frame.object is None or task.flag in ("idle", "abort"):
            if task is not None and task.flag != self._last_flag and task.flag == "abort":
                log.info("abort: motors stopped")
            if task is not None and task.flag == "abort":
                self.controller.reset()
            self._last_flag = task.flag if task is not None else "idle"
            self._publish(frame, q, theta, 0.0, 0.0, None)
            self.hal.stop()
            return
        self._last_flag = task.flag
        neighbours = self._neighbours(frame, q)
        c_ref, c_dot = reference(task.trajectory, frame.stamp)
        try:
            decision = self.controller.step(
                q,
                theta,
                np.array([frame.object.x, frame.object.y]),
                cage,
                neighbours,
                reference=c_ref,
                reference_velocity=c_dot,
                global_closure=task.global_closure,
            )
        except ValueError as exc:
            log.error("controller rejected its input (%s); motors stopped this period", exc)
            self._publish(frame, q, theta, 0.0, 0.0, None)
            self.hal.stop()
            return
        vx, vy = decision.u
        self._publish(frame, q, theta, float(vx), float(vy), decision)
        self.hal.set_velocity(decision.v, decision.w)

    def _task_for(self, frame: SensorFrame) -> tuple[Task | None, Cage | None]:
        """The task in force. Lockstep: exactly the one the frame names (waiting briefly for it),
        so a task change lands on the same tick in every run."""
        with self._cond:
            if not frame.lockstep or frame.task_seq == 0:
                return self.task, self.cage
            deadline = time.monotonic() + LOCKSTEP_WAIT_S
            while (self.task is None or self.task.seq < frame.task_seq) and (
                remaining := deadline - time.monotonic()
            ) > 0:
                self._cond.wait(remaining)
            usable = [seq for seq in self._tasks if seq <= frame.task_seq]
            if not usable:
                log.warning("lockstep tick %d: task %d never arrived", frame.tick, frame.task_seq)
                return self.task, self.cage
            return self._tasks[max(usable)]

    def _await_neighbours(self, frame: SensorFrame) -> None:
        """Lockstep barrier: wait until every expected robot's state for the previous tick is in."""
        if frame.tick == 0 or not frame.expect:
            return
        deadline = time.monotonic() + LOCKSTEP_WAIT_S
        want = frame.tick - 1
        with self._cond:
            while True:
                missing = [
                    k
                    for k in frame.expect
                    if k not in self.heard or self.heard[k].state.tick < want
                ]
                remaining = deadline - time.monotonic()
                if not missing or remaining <= 0:
                    break
                self._cond.wait(remaining)
        if missing:
            log.warning("lockstep tick %d: no state from %s; going on without", frame.tick, missing)

    def _neighbours(self, frame: SensorFrame, q: np.ndarray) -> NeighbourStates:
        """Fresh neighbours' last states, in range, sorted by position (order-independent sums)."""
        oldest = frame.stamp - STALE_PERIODS * frame.dt - 1e-9
        rows = []
        with self._cond:
            for robot, heard in list(self.heard.items()):
                s = heard.state
                if frame.lockstep and s.tick >= frame.tick:
                    # Already from this tick: not every robot would have seen it yet.
                    if heard.previous is None or heard.previous.tick >= frame.tick:
                        continue
                    s = heard.previous
                if s.stamp < oldest:
                    if s.stamp < oldest - 10.0:
                        del self.heard[robot]
                    continue
                if math.hypot(s.x - q[0], s.y - q[1]) > self.params.sensing_radius:
                    continue
                rows.append((robot, s.x, s.y, s.mode, s.quorum))
        rows.sort(key=lambda r: (r[1], r[2], r[0]))
        return NeighbourStates.from_rows(rows)

    def _publish(
        self,
        frame: SensorFrame,
        q: np.ndarray,
        theta: float,
        vx: float,
        vy: float,
        decision: object | None,
    ) -> None:
        self._seq += 1
        mode = int(decision.mode) if decision is not None else int(Mode.APPROACH)  # type: ignore[attr-defined]
        state = RobotState(
            seq=self._seq,
            tick=frame.tick,
            stamp=frame.stamp,
            x=float(q[0]),
            y=float(q[1]),
            theta=theta,
            vx=vx,
            vy=vy,
            mode=mode,
            quorum=int(decision.quorum) if decision is not None else 0,  # type: ignore[attr-defined]
            closure=bool(decision.closure) if decision is not None else False,  # type: ignore[attr-defined]
            battery=frame.power.charge,
            i_plus=getattr(decision, "i_plus", None),
            i_minus=getattr(decision, "i_minus", None),
        )
        self._state_pub.put(encode(state))

    def close(self) -> None:
        self.hal.close()
        for entity in [*self._entities, self._state_pub]:
            try:
                entity.undeclare()
            except Exception as exc:
                log.debug("undeclare failed: %s", exc)
