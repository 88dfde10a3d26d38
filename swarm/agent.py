"""One robot's process: identical in every robot, its only own datum a bus key for addressing.

The loop is Fig. 3: sense (HAL frame, neighbours' published states, the broadcast task) → decide
(mode rules, quorum, closure, eq 14) → act (v, ω to the HAL) → tell (publish own state).

`AgentCore` (swarm/agent_core.py) is that loop without I/O; `Agent` here feeds it from Zenoh
and a HAL, and the in-process runner (`swarm/run/inprocess.py`) feeds the very same core.
"""

from __future__ import annotations

import logging
import queue
import threading
import time
from collections import deque
from collections.abc import Callable
from functools import partial

import msgspec
import numpy as np
import zenoh

from swarm.agent_core import AgentCore, LoopLatency
from swarm.control.params import ControllerParams
from swarm.hal.base import RobotHAL
from swarm.protocol import bus
from swarm.protocol.link import DelayLine, Links, SimLink
from swarm.protocol.messages import RobotState, SensorFrame, Task, encode

log = logging.getLogger("swarm.agent")

LOCKSTEP_WAIT_S = 2.0
# A message sent to this robot, lockstep through the link model, before its tick comes: (sent
# at, kind, sender, seq, message, the sender's publisher).
_Sent = tuple[float, str, str, int, RobotState | Task, str | None]


class StepCost:
    """The CPU time (this thread's) each control step spends deciding and telling, over the last
    `keep` steps: what a lab engineer checks on a robot's own computer."""

    def __init__(self, keep: int = 4096) -> None:
        self.steps = 0
        self.decide: deque[float] = deque(maxlen=keep)  # barrier, core step (Fig. 3's decide)
        self.tell: deque[float] = deque(maxlen=keep)  # state published, command to the HAL

    def add(self, decide: float, tell: float) -> None:
        self.steps += 1
        self.decide.append(decide)
        self.tell.append(tell)

    def summary(self) -> str:
        if not self.steps:
            return "no control steps"
        decide = np.percentile(self.decide, [50, 99]) * 1e6
        tell = np.percentile(self.tell, [50, 99]) * 1e6
        return (
            f"{self.steps} control steps; CPU per step (µs, p50 / p99 of the last "
            f"{len(self.decide)}): decide {decide[0]:.0f} / {decide[1]:.0f}, "
            f"tell {tell[0]:.0f} / {tell[1]:.0f}"
        )


class Agent:
    """The agent process: `AgentCore` fed from the bus and the HAL.

    With a link model (`links`, swarm/protocol/link.py) what reaches this robot goes through it
    at its receiving end. In real time: neighbours' states, tasks, the HAL's frames and its own
    motor commands, each lost or handed on after its delay by a `DelayLine`. In lockstep
    (`clock`): neighbours' states and tasks, in simulated time (`SimLink`), each released at the
    first tick at or after its arrival, while the world server runs the model for frames and
    commands (swarm/sim/tick.py); the barrier waits for what was sent, not for what arrived.
    """

    def __init__(
        self,
        session: zenoh.Session,
        keys: bus.Keys,
        hal: RobotHAL,
        params: ControllerParams | None = None,
        state_cells: float = 0.0,
        links: Links | None = None,
        clock: str = "realtime",
    ) -> None:
        """Args:
        session: this process's Zenoh session.
        keys: the run's key space.
        hal: the robot this agent drives (simulated or a SCARAB).
        params: the controller's parameters (default: `ControllerParams()`).
        state_cells: hear only the states of the spatial cells around the robot (m; 0:
            every state of the run).
        links: the link model at this robot's receiving end (None: off).
        clock: the world's clock, "realtime" or "lockstep" (a lockstep link model holds
            messages in simulated time).
        """
        self.session, self.keys, self.hal = session, keys, hal
        self.links = links
        self._link_lock = threading.Lock()
        self._hal_lock = threading.Lock()
        self._t0 = time.monotonic()  # the link model's clock starts with the process
        lockstep = links is not None and clock == "lockstep"
        self._delay = DelayLine(f"link-{hal.key}") if links and not lockstep else None
        self._held = SimLink(links) if links is not None and lockstep else None
        # Lockstep through the link: what was sent to this robot until its tick comes, and what
        # the barrier has seen sent.
        self._sent: list[_Sent] = []
        self._sent_ticks: dict[str, int] = {}  # each robot's newest answered tick
        self._sent_seqs: dict[tuple[str, str | None], int] = {}  # by robot and publisher
        self._sent_task = 0
        self._arrived: queue.Queue[SensorFrame] = queue.Queue()  # frames through the link
        # Neighbour discovery by cells (Scenario.state_cells): subscribe to the 3 x 3 cells around
        # one's own. A cell is wider than the sensing radius and the lockstep barrier's radius by
        # more than a robot moves in a period (CELL_MARGIN), so a robot that matters is heard
        # before and after either robot changes cell.
        self.state_cells = state_cells
        self._cell: tuple[int, int] | None = None
        self._cell_subs: list[zenoh.Subscriber] = []
        self.key = hal.key
        self.core = AgentCore(hal.key, params)
        self.params = self.core.params
        self.state_inbox = bus.Inbox(RobotState, f"agent {self.key}")
        self.task_inbox = bus.Inbox(Task, f"agent {self.key}")
        self._cond = threading.Condition()
        self._state_pub: zenoh.Publisher | None = None  # declared at the first frame
        # With cells, everyone's states are heard until the cell subscriptions have been in place
        # for a full period (the first states go out before anyone knows its cell).
        self._all_states: zenoh.Subscriber | None = session.declare_subscriber(
            keys.all_states, self._on_state
        )
        self._steps = 0
        self.cost = StepCost()
        self.latency = LoopLatency()  # realtime: how late its commands take effect
        self._entities = [
            session.declare_subscriber(keys.task, self._on_task),
            session.liveliness().declare_subscriber(keys.all_alive, self._on_alive),
            # Robots keep the task in force: a late robot or a restarted supervisor can ask them.
            session.declare_queryable(keys.task, self._on_task_query, complete=False),
        ]
        self._fetch_task()

    @property
    def task(self) -> Task | None:
        return self.core.task

    # --- bus callbacks -----------------------------------------------------------------------

    def _on_state(self, sample: zenoh.Sample) -> None:
        key_expr = str(sample.key_expr)
        robot = bus.Keys.robot_of(key_expr)
        if robot == self.key:
            return
        state = self.state_inbox.decode(key_expr, bus.payload_of(sample))
        if state is None:
            return
        source = bus.source_of(sample)
        if self._held is not None:
            with self._cond:
                # Not a second copy (cells); a restarted robot's publisher counts afresh.
                if state.seq > self._sent_seqs.get((robot, source), -1):
                    self._sent_seqs[(robot, source)] = state.seq
                    self._sent_ticks[robot] = state.answered_tick
                    at = state.stamp if state.sent_stamp is None else state.sent_stamp
                    self._sent.append((at, "state", robot, state.seq, state, source))
                    self._cond.notify_all()
            return

        def hear() -> None:
            with self._cond:
                why = self.core.hear(robot, state, time.monotonic(), source)
                if why is not None:
                    self.state_inbox.reject_stale(key_expr, why)
                    return
                self._cond.notify_all()

        self._through("state", robot, self.key, hear)

    def _through(self, kind: str, sender: str, receiver: str, deliver: Callable[[], None]) -> None:
        """`deliver` now, later or never, as the link model says (now without one)."""
        if self.links is None or self._delay is None:
            deliver()
            return
        now = time.monotonic() - self._t0
        with self._link_lock:
            at = self.links.send(kind, sender, receiver, now)
        if at is None:
            return
        if at <= now:
            deliver()
        else:
            self._delay.put(at + self._t0, deliver)

    def _on_alive(self, sample: zenoh.Sample) -> None:
        if sample.kind == zenoh.SampleKind.DELETE:
            with self._cond:
                self.core.forget(bus.Keys.robot_of(str(sample.key_expr)))

    def _on_task(self, sample: zenoh.Sample) -> None:
        key_expr, payload, source = (
            str(sample.key_expr),
            bus.payload_of(sample),
            bus.source_of(sample),
        )
        self._through(
            "task", "supervisor", self.key, lambda: self._accept_task(key_expr, payload, source)
        )

    def _accept_task(self, key_expr: str, payload: bytes, source: str | None = None) -> None:
        task = self.task_inbox.decode(key_expr, payload)
        if task is None:
            return
        with self._cond:
            if self._held is not None:
                if task.seq > self._sent_task:  # each once (re-broadcasts, query replies)
                    self._sent_task = task.seq
                    self._sent.append((task.stamp, "task", "supervisor", task.seq, task, source))
                    self._cond.notify_all()
                return
            self._take_task(key_expr, task, source)

    def _take_task(self, key_expr: str, task: Task, source: str | None) -> None:
        """(lock held) `task` to the core; a refusal is counted."""
        why = self.core.accept_task(task, source)
        if why is not None:
            kind = why.split(":")[0]
            self.task_inbox.reject(key_expr, kind if kind in ("stale", "held") else "invalid", why)
            return
        self._cond.notify_all()

    def _on_task_query(self, query: zenoh.Query) -> None:
        with self._cond:
            task = self.core.task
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
        if self._delay is not None:
            threading.Thread(target=self._pump_frames, args=(stop,), daemon=True).start()
        while not stop.is_set():
            frame = self._next_frame(timeout=1.0)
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

    def _pump_frames(self, stop: threading.Event) -> None:
        """The HAL's frames through the link model into `_arrived`."""
        while not stop.is_set():
            frame = self.hal.wait_frame(timeout=0.2)
            if frame is not None:
                self._through("sensors", "world", self.key, partial(self._arrived.put, frame))

    def _next_frame(self, timeout: float) -> SensorFrame | None:
        """The newest frame that has reached this robot (with a link model in real time, through
        it; in lockstep the world server sends only what reached it)."""
        if self._delay is None:
            return self.hal.wait_frame(timeout)
        try:
            frame = self._arrived.get(timeout=timeout)
        except queue.Empty:
            return None
        while True:  # only the newest frame matters (realtime)
            try:
                frame = self._arrived.get_nowait()
            except queue.Empty:
                return frame

    def rejected(self) -> dict[str, int]:
        """What this robot's process dropped so far: its inboxes' and its HAL's counts."""
        counts = self.state_inbox.rejected + self.task_inbox.rejected
        counts.update(self.hal.rejected())
        return dict(counts)

    def step(self, frame: SensorFrame) -> None:
        """One control period: Fig. 3 (sense → decide → act → tell)."""
        t0 = time.thread_time()
        lockstep = frame.lockstep
        with self._cond:
            if lockstep and self._held is not None:
                state, command = self._step_through_link(frame)
            else:
                if lockstep:
                    self._await_lockstep_inputs(frame)
                task, cage = self.core.task_for(frame.task_seq if lockstep else 0)
                latency = 0.0
                if self._measures_latency(lockstep):
                    assert self.hal.received_at is not None
                    self.latency.frame(frame.stamp, self.hal.received_at)
                    latency = self.latency.estimate()
                state, command = self.core.step(frame, task, cage, latency)
        dropped = self.rejected()
        if dropped:  # the report counts every process's drops (the supervisor adds them up)
            state = msgspec.structs.replace(state, rejected=dropped)
        if self.links is not None:
            with self._link_lock:
                state = msgspec.structs.replace(state, link=self.links.totals())
        t1 = time.thread_time()
        if self.state_cells:
            self._publish_by_cell(state, lockstep)
        else:
            pub = self._publisher(lockstep)
            pub.put(encode(state), source_info=bus.named(pub, state.seq))
        self._through("command", self.key, "world", lambda: self._command(command))
        if self._measures_latency(lockstep):
            self.latency.command(frame.stamp, time.monotonic())
        self.cost.add(t1 - t0, time.thread_time() - t1)

    def _measures_latency(self, lockstep: bool) -> bool:
        """Realtime, with a guard that reads it, and a HAL that says when frames arrived."""
        return not lockstep and self.params.moves_guard and self.hal.received_at is not None

    def _command(self, command: tuple[float, float] | None) -> None:
        """To the motors (a delayed command comes from the delay line's thread)."""
        with self._hal_lock:
            if command is None:
                self.hal.stop()
            else:
                self.hal.set_velocity(*command)

    def _publish_by_cell(self, state: RobotState, lockstep: bool) -> None:
        self._steps += 1
        if self._steps > 2 and self._all_states is not None:
            self._all_states.undeclare()
            self._all_states = None
        cell = bus.Keys.cell_of(state.x, state.y, self.state_cells)
        if cell != self._cell:
            # New subscriptions first, old ones after: a gap would lose a neighbour's state, and
            # lockstep would then silently use an older one (duplicates are dropped in `hear`).
            old = self._cell_subs
            self._cell_subs = [
                self.session.declare_subscriber(
                    self.keys.states_in_cell((cell[0] + i, cell[1] + j)), self._on_state
                )
                for i in range(-1, 2)
                for j in range(-1, 2)
            ]
            for sub in old:
                sub.undeclare()
            self._cell = cell
        self.session.put(
            self.keys.state_in_cell(self.key, cell),
            encode(state),
            **bus.qos("state_in_cell", lockstep),
            # The own-key publisher names this robot's states on every key they go out on.
            source_info=bus.named(self._publisher(lockstep), state.seq),
        )

    def _publisher(self, lockstep: bool) -> zenoh.Publisher:
        """The state publisher, declared at the first frame (which tells the clock)."""
        if self._state_pub is None:
            self._state_pub = self.session.declare_publisher(
                self.keys.state(self.key), **bus.qos("state", lockstep)
            )
        return self._state_pub

    def _step_through_link(
        self, frame: SensorFrame
    ) -> tuple[RobotState, tuple[float, float] | None]:
        """Lockstep through the link model (lock held): what was sent before this tick goes
        through it at the time it was sent, what it held and has arrived by now comes out, and
        the core steps on the frame (maybe one the link delayed) by the realtime rules."""
        assert self._held is not None
        tick, now = frame.answers_tick, frame.answers_stamp
        self._await_lockstep_inputs(frame, tick)
        # Before this tick: states answering an earlier tick, tasks in force by this frame.
        before: list[_Sent] = []
        later: list[_Sent] = []
        for m in self._sent:
            message = m[4]
            if isinstance(message, RobotState):
                (before if message.answered_tick < tick else later).append(m)
            else:
                (before if message.seq <= frame.task_seq else later).append(m)
        self._sent = later
        for at, kind, sender, _, message, source in sorted(before, key=lambda m: m[:4]):
            if self._held.send(kind, sender, self.key, at, (message, source)):
                self._deliver(sender, message, at, source)
        for _, sender, _, (message, source) in self._held.due(now):
            self._deliver(sender, message, now, source)
        frame = msgspec.structs.replace(frame, lockstep=False)
        state, command = self.core.step(frame, *self.core.task_for(frame.task_seq))
        return msgspec.structs.replace(state, sent_tick=tick, sent_stamp=now), command

    def _deliver(
        self, sender: str, message: RobotState | Task, now: float, source: str | None
    ) -> None:
        """(lock held) A message the link model let through, to the core at `now`."""
        if isinstance(message, RobotState):
            why = self.core.hear(sender, message, now, source)
            if why is not None:
                self.state_inbox.reject_stale(self.keys.state(sender), why)
        else:
            self._take_task(self.keys.task, message, source)

    def _await_lockstep_inputs(self, frame: SensorFrame, tick: int | None = None) -> None:
        """Lockstep barrier (lock held): the task the frame names and every expected robot's
        state for the previous tick, so a run does not depend on message timing. Through the
        link model (`tick`: the tick the frame arrives at) it waits for what was sent."""
        deadline = time.monotonic() + LOCKSTEP_WAIT_S

        def wait(done: object) -> bool:
            while not done():  # type: ignore[operator]
                remaining = deadline - time.monotonic()
                if remaining <= 0:
                    return False
                self._cond.wait(remaining)
            return True

        core = self.core
        if tick is None:
            tick = frame.tick

            def task_in() -> bool:
                return core.task is not None and core.task.seq >= frame.task_seq

            def missing() -> list[str]:
                return core.missing(frame)
        else:

            def task_in() -> bool:
                return self._sent_task >= frame.task_seq

            def missing() -> list[str]:
                return [k for k in frame.expect if self._sent_ticks.get(k, -1) < tick - 1]

        if frame.task_seq and not wait(task_in):
            log.warning("lockstep tick %d: task %d never arrived", tick, frame.task_seq)
        if tick > 0 and frame.expect and not wait(lambda: not missing()):
            log.warning("lockstep tick %d: no state from %s; going on without", tick, missing())

    def close(self) -> None:
        log.info("%s", self.cost.summary())
        if self._delay is not None:
            self._delay.close()
        if self.links is not None:
            log.info("link model at this end: %s", self.links.totals())
        self.hal.close()
        extra = [e for e in (self._state_pub, self._all_states) if e is not None]
        bus.undeclare_all(*self._entities, *extra, *self._cell_subs)
