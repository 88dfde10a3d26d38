"""The supervisor process (§II-D): `SupervisorCore` on the bus. It broadcasts the task, never
enumerating or addressing robots, and judges completion from the overhead view.

It serves the current task to late joiners (a queryable) and re-broadcasts it on every change.
It anchors the trajectory at the object's position when it first sees a robot in TRANSPORT (so
c(t) does not jump), and reports status and, at the end, the run report.
"""

from __future__ import annotations

import logging
import math
import queue
import threading
import time
from collections import Counter
from collections.abc import Callable
from typing import Any

import msgspec
import zenoh

from swarm.control.modes import Mode
from swarm.protocol import bus
from swarm.protocol.messages import (
    RobotState,
    SupervisorAck,
    SupervisorControl,
    Task,
    TaskStatus,
    WorldTruth,
    encode,
)
from swarm.supervisor.core import SupervisorCore
from swarm.supervisor.setup import SupervisorSetup

log = logging.getLogger("swarm.supervisor")


class Supervisor:
    """The supervisor process: a `SupervisorCore` on the bus. It serves the task to late joiners,
    re-broadcasts it, publishes status, and in lockstep acknowledges every judged tick."""

    def __init__(
        self,
        session: zenoh.Session,
        keys: bus.Keys,
        setup: SupervisorSetup,
        autostart: bool = True,
        trace: bool = False,
    ) -> None:
        """The bus session and key space, then `SupervisorCore`'s arguments (this node is where
        its task changes go)."""
        self._clock: str | None = None  # the world's, from its truth
        self.core = SupervisorCore(setup, autostart, trace, announce=self._announce)
        self.session, self.keys = session, keys
        self.truth_inbox = bus.Inbox(WorldTruth, "supervisor")
        self.state_inbox = bus.Inbox(RobotState, "supervisor")
        self.control_inbox = bus.Inbox(SupervisorControl, "supervisor")
        self.states: dict[str, RobotState] = {}
        self.alive: set[str] = set()
        self._lock = threading.Lock()
        self._inbox: queue.Queue[WorldTruth | SupervisorControl | str] = queue.Queue()
        self._epoch: str | None = None  # the world process whose truth this run follows
        self._last_tick = -1
        self._history: dict[str, list[RobotState]] = {}  # last states per robot (lockstep)
        self._world_link: dict[str, int] = {}  # the link model's counts at the world's end
        self._final_link: list[dict[str, int]] | None = None  # every end's, at the verdict
        self._state_cond = threading.Condition(self._lock)
        self._status_seq = 0
        self._fresh = bus.FreshnessBook("RobotState")  # per robot, by its state's seq
        # Publishers that name the supervisor's tasks and acks (`bus.named`), declared by `run`.
        self._task_pub: zenoh.Publisher | None = None
        self._ack_pub: zenoh.Publisher | None = None

    def _announce(self, task: Task) -> None:
        """Broadcast a task the core put in force."""
        # Lockstep, or the clock not known yet: every robot must have it for its tick. In
        # realtime the 1 s re-broadcast and the robots' task queryable make up for a lost one.
        self.session.put(
            self.keys.task,
            encode(task),
            **bus.qos("task", self._clock != "realtime"),
            source_info=self._named(self._task_pub, task.seq),
        )

    def _named(self, pub: zenoh.Publisher | None, sn: int) -> zenoh.SourceInfo | None:
        return None if pub is None else bus.named(pub, sn)

    # --- bus ---------------------------------------------------------------------------------

    def _on_truth(self, sample: zenoh.Sample) -> None:
        key_expr = str(sample.key_expr)
        truth = self.truth_inbox.decode(key_expr, bus.payload_of(sample))
        if truth is None:
            return
        with self._lock:
            if self._epoch is None:
                self._epoch = truth.epoch
            elif truth.epoch != self._epoch:
                # A new world process: a new floor. Ends the run (once) with a clear reason.
                self._inbox.put(f"the world server restarted (epoch {self._epoch} → {truth.epoch})")
                self._epoch = truth.epoch
                return
            if truth.tick <= self._last_tick:
                self.truth_inbox.reject(
                    key_expr, "stale", f"tick {truth.tick} <= {self._last_tick}"
                )
                return
            self._last_tick = truth.tick
            if truth.link:
                self._world_link = dict(truth.link)
        self._inbox.put(truth)

    def _on_state(self, sample: zenoh.Sample) -> None:
        key_expr = str(sample.key_expr)
        state = self.state_inbox.decode(key_expr, bus.payload_of(sample))
        if state is None:
            return
        robot = bus.Keys.robot_of(key_expr)
        with self._lock:
            why = self._fresh.check(robot, state.seq, bus.source_of(sample))
            if why is not None:
                self.state_inbox.reject_stale(key_expr, why)
                return
            self.states[robot] = state
            hist = self._history.setdefault(robot, [])
            hist.append(state)
            del hist[:-4]
            self._state_cond.notify_all()

    def _on_alive(self, sample: zenoh.Sample) -> None:
        robot = bus.Keys.robot_of(str(sample.key_expr))
        with self._lock:
            if sample.kind == zenoh.SampleKind.PUT:
                self.alive.add(robot)
            else:
                self.alive.discard(robot)
                self.states.pop(robot, None)
                self._fresh.forget(robot)  # if it comes back, it starts fresh

    def _on_control(self, sample: zenoh.Sample) -> None:
        msg = self.control_inbox.decode(str(sample.key_expr), bus.payload_of(sample))
        if msg is None:
            return
        self._inbox.put(msg)

    def _on_task_query(self, query: zenoh.Query) -> None:
        query.reply(self.keys.task, encode(self.core.task))

    def _states_for(self, truth: WorldTruth) -> dict[str, RobotState]:
        """The robots' states to judge `truth` by. In lockstep: exactly each robot's state of the
        previous tick (waiting briefly for it), so the verdict does not depend on timing."""
        with self._lock:
            if truth.clock != "lockstep":
                return {k: s for k, s in self.states.items() if k in self.alive or not self.alive}
            want = truth.tick - 1
            robots = [r.key for r in truth.robots]
            # Through a link model only the robots that answered the last tick sent a state of it.
            awaited = robots if truth.answered is None else truth.answered
            deadline = time.monotonic() + 2.0
            while True:
                missing = [
                    k
                    for k in awaited
                    if not self._history.get(k) or self._history[k][-1].answered_tick < want
                ]
                remaining = deadline - time.monotonic()
                if not missing or remaining <= 0 or want < 0:
                    break
                self._state_cond.wait(remaining)
            used = {}
            for k in robots:
                for s in reversed(self._history.get(k, [])):
                    if s.answered_tick <= want:
                        used[k] = s
                        break
            return used

    def _ack(self, judged: int) -> None:
        self._judged = judged
        self.session.put(
            self.keys.supervisor_ack,
            encode(SupervisorAck(judged=judged, task_seq=self.core.task.seq)),
            **bus.qos("supervisor_ack"),
            source_info=self._named(self._ack_pub, judged + 1),
        )

    def status(self) -> TaskStatus:
        with self._lock:
            modes = Counter(Mode(s.mode).name for s in self.states.values())
        n, sq = self.core._tracked_sq
        self._status_seq += 1
        return TaskStatus(
            seq=self._status_seq,
            stamp=self.core.now,
            phase=self.core.phase,  # type: ignore[arg-type]
            robots_alive=len(self.alive),
            modes=dict(modes),
            t_first_closure=self.core.metrics.t_first_closure,
            t_all_transport=self.core.metrics.t_all_transport,
            t_success=self.core.metrics.t_success,
            # The operator sees what the supervisor sees: the tracked object against c(t).
            tracking_error=self.core.tracked_error,
            rmse=math.sqrt(sq / n) if n else None,
            reason=self.core.reason,
            estop=self.core.estop,
            alerts=list(self.core.alerts.latest),
        )

    def results(self) -> dict[str, Any]:
        # What the supervisor dropped, and what the world did (its counts travel in its truth).
        world = Counter(self.core.last_truth.rejected if self.core.last_truth is not None else {})
        return {
            **self.core.results(),
            "rejected": dict(
                self.truth_inbox.rejected + self.state_inbox.rejected + self.control_inbox.rejected
            ),
            "world_rejected": dict(world),
            "robots_rejected": self.robots_rejected(),
        }

    def robots_rejected(self) -> dict[str, int]:
        """Every robot process's drops, added up from their newest states (counts are totals)."""
        total: Counter[str] = Counter()
        for state in self._newest_states():
            total.update(state.rejected)
        return dict(total)

    def robots_link(self) -> list[dict[str, int]]:
        """The link model's counts at every end, totals: each robot's, from its newest state,
        and (lockstep) the world's, from the newest truth."""
        if self._final_link is not None:
            return self._final_link
        ends = [state.link for state in self._newest_states() if state.link]
        return ends + ([self._world_link] if self._world_link else [])

    def _newest_states(self) -> list[RobotState]:
        with self._lock:
            newest = {k: h[-1] for k, h in self._history.items() if h}
            newest.update(self.states)
            return list(newest.values())

    # --- loop --------------------------------------------------------------------------------

    def resume_task_in_force(self, timeout: float = 1.0) -> bool:
        """A restarted supervisor picks up the task the robots hold instead of restarting it."""
        held: Task | None = None
        decoder = msgspec.msgpack.Decoder(Task)
        try:
            for reply in self.session.get(self.keys.task, timeout=timeout):
                if reply.ok is None:
                    continue
                try:
                    task = decoder.decode(reply.ok.payload.to_bytes())
                except msgspec.DecodeError as exc:
                    log.warning("ignored a malformed task in a robot's reply: %s", exc)
                    continue
                if held is None or task.seq > held.seq:
                    held = task
        except zenoh.ZError as exc:
            log.info("no robot answered for the task in force: %s", exc)
        if held is None or held.flag == "abort":
            return False
        self.core.task = held
        self.core.phase = "approach" if held.flag != "idle" else "idle"
        if self.core.governor is not None:
            self.core.governor.holding = (
                held.trajectory.held_since is not None and held.flag != "hold"
            )
        log.info(
            "resuming the task in force (seq %d, flag %s, trajectory anchored %s)",
            held.seq,
            held.flag,
            held.trajectory.origin is not None,
        )
        return True

    def run(
        self, stop: threading.Event, linger: float = 0.0, on_done: Callable[[], None] | None = None
    ) -> None:
        """Serve until `stop`, or until `linger` seconds after the task ended (`on_done` is
        called once, when it ends)."""
        self.resume_task_in_force()  # before our own queryable exists, so only robots answer
        self._task_pub = self.session.declare_publisher(self.keys.task)
        self._ack_pub = self.session.declare_publisher(self.keys.supervisor_ack)
        entities = [
            self._task_pub,
            self._ack_pub,
            self.session.declare_queryable(self.keys.task, self._on_task_query),
            self.session.declare_subscriber(self.keys.truth, self._on_truth),
            self.session.declare_subscriber(self.keys.all_states, self._on_state),
            self.session.declare_subscriber(self.keys.supervisor_control, self._on_control),
            self.session.liveliness().declare_subscriber(
                self.keys.all_alive, self._on_alive, history=True
            ),
        ]
        token = self.session.liveliness().declare_token(self.keys.supervisor_alive)
        entities.append(token)
        self.core.start()
        self._ack(-1)
        last_status = 0.0
        last_rebroadcast = time.monotonic()
        finished_at: float | None = None
        try:
            while not stop.is_set():
                try:
                    item = self._inbox.get(timeout=0.05)
                except queue.Empty:
                    item = None
                if isinstance(item, str):
                    self.core._finish("failure", item)
                elif isinstance(item, SupervisorControl):
                    self.core.apply_control(item)
                    if not self.core.done.is_set():  # re-armed: a new run, which ends on its own
                        finished_at, self._final_link = None, None
                elif item is not None:
                    self._clock = item.clock
                    used = self._states_for(item)
                    self.core.tick(item, used)
                    if self.core.done.is_set() and self._final_link is None:
                        # The counts as the verdict saw them, not those of the ticks after it.
                        ends = [s.link for s in used.values() if s.link]
                        self._final_link = ends + ([dict(item.link)] if item.link else [])
                    if item.clock == "lockstep":
                        self._ack(item.tick)
                wall = time.monotonic()
                if wall - last_status >= 0.5 or (item is not None and self.core.done.is_set()):
                    self.session.put(self.keys.status, encode(self.status()), **bus.qos("status"))
                    last_status = wall
                if wall - last_rebroadcast >= 1.0:
                    # Re-broadcast so a robot that missed a change catches up (same seq: no-op).
                    self.session.put(
                        self.keys.task,
                        encode(self.core.task),
                        **bus.qos("task", self._clock != "realtime"),
                        source_info=self._named(self._task_pub, self.core.task.seq),
                    )
                    if self._clock != "realtime":
                        self._ack(self._judged)  # for a world that subscribed after the last ack
                    last_rebroadcast = wall
                if self.core.done.is_set():
                    if finished_at is None and on_done is not None:
                        on_done()
                    finished_at = finished_at or wall
                    if wall - finished_at >= linger:
                        break
        finally:
            self.session.put(self.keys.status, encode(self.status()))
            bus.undeclare_all(*entities)
