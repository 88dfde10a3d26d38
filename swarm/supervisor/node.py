"""The supervisory agent (§II-D): broadcasts the task, never enumerating or addressing robots, and
judges completion from the overhead view.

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
from dataclasses import dataclass
from typing import Any

import msgspec
import numpy as np
import zenoh

from swarm.control.cage import Cage
from swarm.control.modes import Mode
from swarm.control.trajectory import final_point, reference
from swarm.protocol import bus
from swarm.protocol.messages import (
    ObjectSpec,
    RobotState,
    SupervisorAck,
    SupervisorControl,
    Task,
    TaskStatus,
    TrackerView,
    Trajectory,
    WorldTruth,
    encode,
)
from swarm.scenario.streams import Streams
from swarm.supervisor.judge import Judge, Metrics

log = logging.getLogger("swarm.supervisor")

DEFAULT_GOVERNOR = (0.6, 0.4, 10.0)  # hold above 0.6 r_cage, resume below 0.4 r_cage or after 10 s
POSE_SOURCE = "tracker"  # what the supervisor's decisions read (the run report says so)


@dataclass(frozen=True)
class GoalCorrection:
    """Robustness measure (named, switchable, reported): close the loop on the object at the end.

    A cage only bounds the object: the L's reference point can rest up to ≈ 0.4 m off the cage
    centre towards its hypotenuse, farther than the success radius eps + l. Once the reference has
    reached the goal and the tracked object has been still for `still_s`, the supervisor moves
    the robots' reference to goal + offset, offset += gain·(goal − object), |offset| ≤
    limit·r_cage, at most every `period_s`. The tracker is noisy, so the object's position is the
    mean of the window, and "still" means its first and last second's means lie within `still_m`
    and its samples within `spread_m` RMS of the mean (the simulated tracker's 2.5 cm per axis
    alone give 3.5 cm).
    Success and errors are still judged against the nominal goal.
    """

    gain: float = 1.0
    limit: float = 0.35
    still_s: float = 3.0
    still_m: float = 0.02
    spread_m: float = 0.045
    period_s: float = 8.0


class SupervisorCore:
    """The supervisor's decisions without I/O: the task in force and its changes, from the
    tracker's view of the floor and the robots' published states; beside it the `Judge`, which
    alone reads the truth.

    `Supervisor` feeds it from the bus; the in-process runner feeds it directly. Task changes go
    out through `_announce`.
    """

    def __init__(
        self,
        obj: ObjectSpec,
        trajectory: Trajectory,
        cage: Cage,
        offset: float = 0.05,
        duration: float = 600.0,
        global_closure: bool = False,
        autostart: bool = True,
        governor: tuple[float, float, float] | None = DEFAULT_GOVERNOR,
        trace: bool = False,
        goal_correction: GoalCorrection | None = None,
    ) -> None:
        self.cage, self.offset, self.duration = cage, offset, duration
        self.goal_correction = goal_correction
        self._nominal: Trajectory | None = None  # the trajectory judged by, while corrected
        self._goal_offset = np.zeros(2)
        self._last_correction = -math.inf
        self._object_track: list[tuple[float, float, float]] = []
        self.corrections = 0
        self.global_closure_mode = global_closure
        # Robustness measure (named, switchable, reported): a reference governor that holds c(t)
        # while the tracked object lags it by more than governor[0]·r_cage, resuming below
        # governor[1]·r_cage or after governor[2] s on hold (a concave object may rest off-centre
        # in its cage for good), so a cage that regressed to SURROUND is not left behind by a
        # reference that kept running.
        self.governor = governor
        self._governor_hold = False
        self.task = Task(
            # Wall-clock based, so a restarted supervisor's task outranks the one robots hold.
            seq=int(time.time() * 1000),
            stamp=0.0,
            object=obj,
            trajectory=trajectory,
            flag="start" if autostart else "idle",
            global_closure=False if global_closure else None,
        )
        self.judge_ = Judge(cage, offset, duration)
        self.phase = "idle" if not autostart else "approach"
        self.reason = ""
        self.t_start: float | None = None
        self.t_end: float | None = None
        self.now = 0.0
        self._wall_start = time.monotonic()
        self.done = threading.Event()
        self.last_truth: WorldTruth | None = None
        self.tracked_error: float | None = None  # the tracked object's distance from c(t)
        self._tracked_sq = (0, 0.0)  # ticks and sum of squared tracked errors
        self.no_view = 0  # ticks without a tracker view: nothing decided on them
        self.trace: list[dict[str, Any]] | None = [] if trace else None

    @property
    def metrics(self) -> Metrics:
        return self.judge_.metrics

    def _announce(self, task: Task) -> None:
        """A new task is in force (the bus node broadcasts it)."""

    # --- task changes ------------------------------------------------------------------------

    def start(self) -> None:
        """Announce the task in force: the first broadcast of a run."""
        self._broadcast()

    def _broadcast(self, **changes: Any) -> None:
        self.task = msgspec.structs.replace(
            self.task, seq=self.task.seq + 1, stamp=self.now, **changes
        )
        self._announce(self.task)
        log.info(
            "task %d: flag=%s trajectory=%s anchored=%s",
            self.task.seq,
            self.task.flag,
            self.task.trajectory.kind,
            self.task.trajectory.origin is not None,
        )

    def apply_control(self, msg: SupervisorControl) -> None:
        """An operator's order: a new trajectory, hold, resume, abort or start."""
        traj = self.task.trajectory
        changes: dict[str, Any] = {}
        if msg.trajectory is not None:
            # Keep the anchor of a running trajectory: the new path starts where c(t) is now.
            new = msg.trajectory
            if traj.origin is not None:
                c, _ = reference(traj, self.now)
                assert c is not None
                new = msgspec.structs.replace(
                    new, origin=(float(c[0]), float(c[1])), t0=self.now, paused=0.0, held_since=None
                )
            if self._nominal is not None:  # a corrected end of the old path: judge the new one
                self._nominal, self._goal_offset = None, np.zeros(2)
            changes["trajectory"] = traj = new
            self.judge_.reset_goal()
        if msg.flag == "hold" and traj.held_since is None:
            changes["trajectory"] = msgspec.structs.replace(traj, held_since=self.now)
            changes["flag"] = "hold"
        elif msg.flag == "resume" and traj.held_since is not None:
            changes["trajectory"] = msgspec.structs.replace(
                traj, paused=traj.paused + self.now - traj.held_since, held_since=None
            )
            changes["flag"] = "start"
        elif msg.flag == "abort":
            changes["flag"] = "abort"
            self._finish("aborted", "abort requested")
        elif msg.flag == "start" and self.task.flag in ("idle",):
            changes["flag"] = "start"
            self.phase = "approach"
        if changes:
            self._broadcast(**changes)

    # --- one tick ----------------------------------------------------------------------------

    def judge(self, truth: WorldTruth, used: dict[str, RobotState]) -> None:
        """One tick of the floor, with the robots' states of the previous tick: the judge
        measures the truth, the supervisor decides from `truth.tracker` alone."""
        self.now = truth.stamp
        self.last_truth = truth
        if self.trace is not None and not self.done.is_set():
            self._record(truth, used)
        self.judge_.measure(truth, used)
        if self.phase in ("idle", "success", "failure", "aborted"):
            return
        if self.t_start is None:
            self.t_start = truth.stamp
        elapsed = truth.stamp - self.t_start
        if truth.tracker is None:
            self.no_view += 1
            if self.no_view == 1:
                log.warning("the truth of tick %d carries no tracker view: no decision", truth.tick)
        else:
            self._decide(truth.tracker, used)
        verdict = self.judge_.judge(truth, used, self._nominal or self.task.trajectory, elapsed)
        if verdict is not None:
            self._finish(verdict.phase, verdict.reason)

    def _decide(self, view: TrackerView, used: dict[str, RobotState]) -> None:
        """Everything the supervisor does, from the tracker's view: closure from overhead,
        anchoring c(t), the governor, the goal correction, the phase shown."""
        modes = [s.mode for s in used.values()]
        obj = np.array([view.object.x, view.object.y])
        if self.global_closure_mode:
            closed = self._global_closure(view)
            if closed != self.task.global_closure:
                self._broadcast(global_closure=closed)
        traj = self.task.trajectory
        if traj.origin is None and any(mo == Mode.TRANSPORT for mo in modes):
            self._broadcast(
                trajectory=msgspec.structs.replace(
                    traj, origin=(float(obj[0]), float(obj[1])), t0=self.now, goal=traj.goal
                )
            )
            traj = self.task.trajectory
        self.phase = (
            "holding"
            if traj.held_since is not None
            else "transport"
            if any(mo == Mode.TRANSPORT for mo in modes)
            else "surround"
            if any(mo == Mode.SURROUND for mo in modes)
            else "approach"
        )
        if traj.origin is None:
            return
        nominal = self._nominal or traj
        c, _ = reference(nominal, self.now)
        assert c is not None
        self.tracked_error = float(np.hypot(*(obj - c)))
        n, sq = self._tracked_sq
        self._tracked_sq = (n + 1, sq + self.tracked_error**2)
        if self.governor is not None:
            c_robots, _ = reference(traj, self.now)
            assert c_robots is not None
            self._govern(float(np.hypot(*(obj - c_robots))), traj)
        if self.goal_correction is not None:
            self._correct_goal(obj, nominal, self.now)

    def _record(self, truth: WorldTruth, used: dict[str, RobotState]) -> None:
        """One row of the trace: object, the nominal reference and the one the robots follow
        (they differ only under goal correction), each robot's true position and mode."""
        assert self.trace is not None
        c, _ = reference(self._nominal or self.task.trajectory, truth.stamp)
        cage, _ = reference(self.task.trajectory, truth.stamp)  # differs while corrected
        o = truth.object
        self.trace.append(
            {
                "t": truth.stamp,
                "object": [o.x, o.y, o.theta],
                "reference": None if c is None else [float(c[0]), float(c[1])],
                "cage_reference": None if cage is None else [float(cage[0]), float(cage[1])],
                "robots": {
                    r.key: [r.x, r.y, used[r.key].mode if r.key in used else -1]
                    for r in truth.robots
                },
            }
        )

    def _correct_goal(self, obj: np.ndarray, nominal: Trajectory, now: float) -> None:
        """`GoalCorrection`: nudge the robots' reference so the cage pushes the object home."""
        gc = self.goal_correction
        assert gc is not None
        goal = final_point(nominal)
        assert goal is not None
        track = self._object_track
        track.append((now, float(obj[0]), float(obj[1])))
        while track and track[0][0] < now - gc.still_s:
            track.pop(0)
        c_nominal, _ = reference(nominal, now)
        finished = c_nominal is not None and float(np.hypot(*(c_nominal - goal))) < 1e-9
        if (
            not finished
            or nominal.held_since is not None
            or now - self._last_correction < gc.period_s
            or now - track[0][0] < gc.still_s - 0.1  # not watched long enough
        ):
            return
        xy = np.array([(x, y) for _, x, y in track])
        estimate = xy.mean(axis=0)
        second = max(1, int(len(xy) / gc.still_s))  # about a second of samples
        drift = float(np.hypot(*(xy[-second:].mean(axis=0) - xy[:second].mean(axis=0))))
        spread = float(np.sqrt(np.mean(np.sum((xy - estimate) ** 2, axis=1))))
        if drift > gc.still_m or spread > gc.spread_m:
            return  # still moving (or shaking more than the tracker's noise)
        if float(np.hypot(*(goal - estimate))) <= self.cage.eps + self.offset:
            return  # home, as far as the tracker can tell
        offset = self._goal_offset + gc.gain * (goal - estimate)
        limit = gc.limit * self.cage.radius
        size = float(np.hypot(*offset))
        if size > limit:
            offset *= limit / size
        self._goal_offset = offset
        self._last_correction = now
        self._nominal = nominal
        c_now, _ = reference(self.task.trajectory, now)
        assert c_now is not None
        target = goal + offset
        self.corrections += 1
        log.info(
            "goal correction %d: object %.3f m from the goal (tracked); reference to goal + "
            "(%.3f, %.3f)",
            self.corrections,
            float(np.hypot(*(goal - estimate))),
            float(offset[0]),
            float(offset[1]),
        )
        self._broadcast(
            trajectory=Trajectory(
                kind="waypoint",
                speed=nominal.speed,
                goal=(float(target[0]), float(target[1])),
                origin=(float(c_now[0]), float(c_now[1])),
                t0=now,
            )
        )

    def _govern(self, err: float, traj: Trajectory) -> None:
        assert self.governor is not None
        hold_above, resume_below, max_hold = self.governor
        r = self.cage.radius
        if not self._governor_hold and err > hold_above * r and traj.held_since is None:
            self._governor_hold = True
            self._broadcast(trajectory=msgspec.structs.replace(traj, held_since=self.now))
        elif (
            self._governor_hold
            and traj.held_since is not None
            and (err < resume_below * r or self.now - traj.held_since >= max_hold)
        ):
            self._governor_hold = False
            self._broadcast(
                trajectory=msgspec.structs.replace(
                    traj, paused=traj.paused + self.now - traj.held_since, held_since=None
                )
            )

    def _global_closure(self, view: TrackerView) -> bool:
        """The paper's hardware runs: closure from the overhead view — no gap on the ring the
        object passes through, every robot near the cage."""
        obj = np.array([view.object.x, view.object.y])
        pos = np.array([[r.x, r.y] for r in view.robots]) if view.robots else np.zeros((0, 2))
        if len(pos) < 3:
            return False
        rel = pos - obj
        if np.any(np.abs(np.hypot(*rel.T) - self.cage.radius) > 0.4):
            return False
        ang = np.sort(np.arctan2(rel[:, 1], rel[:, 0]))
        gaps = np.diff(np.concatenate([ang, [ang[0] + 2 * math.pi]]))
        chord = 2 * self.cage.radius * np.sin(gaps / 2) - 0.30
        return bool(np.all(chord < self.cage.d_min))

    def _finish(self, phase: str, reason: str) -> None:
        if self.phase in ("success", "failure", "aborted"):
            return
        self.phase = phase
        self.reason = reason
        self.t_end = self.now
        log.info("task %s: %s", phase, reason)
        if phase != "aborted":
            self._broadcast(flag="abort" if phase == "failure" else "hold")
        self.done.set()

    def results(self) -> dict[str, Any]:
        return {
            "success": self.phase == "success",
            "phase": self.phase,
            "reason": self.reason,
            **self.metrics.summary(),
            "sim_time": ((self.t_end if self.t_end is not None else self.now) - self.t_start)
            if self.t_start is not None
            else 0.0,
            "wall_time": time.monotonic() - self._wall_start,
            "goal_corrections": self.corrections,
            "supervisor_pose_source": POSE_SOURCE,
            "ticks_without_tracker_view": self.no_view,
        }


class Supervisor(SupervisorCore):
    """The supervisor process: `SupervisorCore` on the bus. It serves the task to late joiners,
    re-broadcasts it, publishes status, and in lockstep acknowledges every judged tick."""

    def __init__(self, session: zenoh.Session, keys: bus.Keys, *args: Any, **kwargs: Any) -> None:
        """The bus session and key space, then `SupervisorCore`'s arguments."""
        self._clock: str | None = None  # the world's, from its truth
        super().__init__(*args, **kwargs)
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
        self._state_cond = threading.Condition(self._lock)
        self._status_seq = 0
        self._fresh = bus.FreshnessBook("RobotState")  # per robot, by its state's seq
        # Publishers that name the supervisor's tasks and acks (`bus.named`), declared by `run`.
        self._task_pub: zenoh.Publisher | None = None
        self._ack_pub: zenoh.Publisher | None = None

    def _announce(self, task: Task) -> None:
        # Lockstep (or not known yet): BLOCK, every robot must have it for its tick. Realtime:
        # DROP, as BLOCK would let one unreachable host stall a router; the 1 s re-broadcast and
        # the robots' task queryable make up for a lost message.
        self.session.put(
            self.keys.task,
            encode(task),
            priority=zenoh.Priority.REAL_TIME,
            express=True,
            congestion_control=zenoh.CongestionControl.DROP
            if self._clock == "realtime"
            else zenoh.CongestionControl.BLOCK,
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
        if msg.flag not in (None, "start", "hold", "resume", "abort"):
            self.control_inbox.reject(str(sample.key_expr), "invalid", f"flag {msg.flag!r}")
            return
        self._inbox.put(msg)

    def _on_task_query(self, query: zenoh.Query) -> None:
        query.reply(self.keys.task, encode(self.task))

    def _states_for(self, truth: WorldTruth) -> dict[str, RobotState]:
        """The robots' states to judge `truth` by. In lockstep: exactly each robot's state of the
        previous tick (waiting briefly for it), so the verdict does not depend on timing."""
        with self._lock:
            if truth.clock != "lockstep":
                return {k: s for k, s in self.states.items() if k in self.alive or not self.alive}
            want = truth.tick - 1
            robots = [r.key for r in truth.robots]
            deadline = time.monotonic() + 2.0
            while True:
                missing = [
                    k
                    for k in robots
                    if not self._history.get(k) or self._history[k][-1].tick < want
                ]
                remaining = deadline - time.monotonic()
                if not missing or remaining <= 0 or want < 0:
                    break
                self._state_cond.wait(remaining)
            used = {}
            for k in robots:
                for s in reversed(self._history.get(k, [])):
                    if s.tick <= want:
                        used[k] = s
                        break
            return used

    def _ack(self, judged: int) -> None:
        self._judged = judged
        self.session.put(
            self.keys.supervisor_ack,
            encode(SupervisorAck(judged=judged, task_seq=self.task.seq)),
            congestion_control=zenoh.CongestionControl.BLOCK,
            express=True,
            source_info=self._named(self._ack_pub, judged + 1),
        )

    def status(self) -> TaskStatus:
        with self._lock:
            modes = Counter(Mode(s.mode).name for s in self.states.values())
        n, sq = self._tracked_sq
        self._status_seq += 1
        return TaskStatus(
            seq=self._status_seq,
            stamp=self.now,
            phase=self.phase,  # type: ignore[arg-type]
            robots_alive=len(self.alive),
            modes=dict(modes),
            t_first_closure=self.metrics.t_first_closure,
            t_all_transport=self.metrics.t_all_transport,
            t_success=self.metrics.t_success,
            # The operator sees what the supervisor sees: the tracked object against c(t).
            tracking_error=self.tracked_error,
            rmse=math.sqrt(sq / n) if n else None,
            reason=self.reason,
        )

    def results(self) -> dict[str, Any]:
        # What the supervisor dropped, and what the world did (its counts travel in its truth).
        world = Counter(self.last_truth.rejected if self.last_truth is not None else {})
        return {
            **super().results(),
            "rejected": dict(
                self.truth_inbox.rejected + self.state_inbox.rejected + self.control_inbox.rejected
            ),
            "world_rejected": dict(world),
        }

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
        self.task = held
        self.phase = "approach" if held.flag != "idle" else "idle"
        self._governor_hold = held.trajectory.held_since is not None and held.flag != "hold"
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
        self.start()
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
                    self._finish("failure", item)
                elif isinstance(item, SupervisorControl):
                    self.apply_control(item)
                elif item is not None:
                    self._clock = item.clock
                    self.judge(item, self._states_for(item))
                    if item.clock == "lockstep":
                        self._ack(item.tick)
                wall = time.monotonic()
                if wall - last_status >= 0.5 or (item is not None and self.done.is_set()):
                    self.session.put(self.keys.status, encode(self.status()))
                    last_status = wall
                if wall - last_rebroadcast >= 1.0:
                    # Re-broadcast so a robot that missed a change catches up (same seq: no-op).
                    self.session.put(
                        self.keys.task,
                        encode(self.task),
                        source_info=self._named(self._task_pub, self.task.seq),
                    )
                    if self._clock != "realtime":
                        self._ack(self._judged)  # for a world that subscribed after the last ack
                    last_rebroadcast = wall
                if self.done.is_set():
                    if finished_at is None and on_done is not None:
                        on_done()
                    finished_at = finished_at or wall
                    if wall - finished_at >= linger:
                        break
        finally:
            self.session.put(self.keys.status, encode(self.status()))
            for entity in entities:
                try:
                    entity.undeclare()
                except Exception as exc:
                    log.debug("undeclare failed: %s", exc)


def governor_for(sc: Any) -> tuple[float, float, float] | None:
    """The reference governor a scenario asks for (its `reference_governor` switch)."""
    return DEFAULT_GOVERNOR if sc.reference_governor else None


def goal_correction_for(sc: Any) -> GoalCorrection | None:
    """The end-of-transport correction a scenario asks for (its `goal_correction` switch)."""
    return GoalCorrection() if sc.goal_correction else None


def build_task_parts(sc: Any) -> tuple[ObjectSpec, Trajectory, Cage]:
    """The broadcast object parameters and trajectory for a scenario."""
    shape = sc.shape()
    obj = ObjectSpec(
        d_min=shape.d_min, d_max=shape.d_max, eps=sc.eps, enclosing_radius=shape.enclosing_radius
    )
    goal = sc.goal
    if sc.trajectory == "waypoint" and goal is None:
        rng = Streams(sc.seed).rng("waypoint")
        a = rng.uniform(0, 2 * math.pi)
        goal = (sc.object_x + 2.0 * math.cos(a), sc.object_y + 2.0 * math.sin(a))
    traj = Trajectory(
        kind=sc.trajectory,
        speed=sc.speed,
        goal=goal,
        heading=sc.heading,
        length=sc.length,
        amplitude=sc.amplitude,
        wavelength=sc.wavelength,
        points=list(sc.points),
    )
    return obj, traj, sc.cage()


def write_trace(path: Any, trace: list[dict[str, Any]]) -> None:
    """The per-tick trace (object, reference, robots' positions and modes) as JSON."""
    import json
    from pathlib import Path

    Path(path).parent.mkdir(parents=True, exist_ok=True)
    Path(path).write_text(json.dumps(trace, separators=(",", ":")))


def run_report(sc: Any, results: dict[str, Any]) -> dict[str, Any]:
    """One run's report: the seed and every parameter, then the results."""
    return {
        "seed": sc.seed,
        "scenario": sc.as_dict(),
        "controller": sc.params().as_dict(),
        **results,
    }


def write_report(path: Any, sc: Any, results: dict[str, Any]) -> None:
    """The run report as one JSON object."""
    import json
    from pathlib import Path

    Path(path).parent.mkdir(parents=True, exist_ok=True)
    Path(path).write_text(json.dumps(run_report(sc, results), indent=2, default=str))
