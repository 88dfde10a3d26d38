"""The supervisor's decisions without I/O (§II-D): the task in force and its changes, from the
tracker's view of the floor and the robots' published states; beside it the `Judge`, which alone
reads the truth. The bus node (`swarm/supervisor/node.py`) and the in-process runner feed it."""

from __future__ import annotations

import logging
import threading
import time
from collections.abc import Callable
from typing import Any

import msgspec
import numpy as np

from swarm.control.modes import Mode
from swarm.control.trajectory import reference
from swarm.protocol.messages import (
    EStop,
    RobotState,
    SupervisorControl,
    Task,
    TrackerView,
    Trajectory,
    WorldTruth,
)
from swarm.supervisor.alerts import AlertBook
from swarm.supervisor.corrections import GoalCorrector, OverheadClosure, ReferenceGovernor
from swarm.supervisor.judge import Judge, Metrics
from swarm.supervisor.setup import SupervisorSetup

log = logging.getLogger("swarm.supervisor")

POSE_SOURCE = "tracker"  # what the supervisor's decisions read (the run report says so)


class SupervisorCore:
    """The supervisor's decisions without I/O: the task in force and its changes, from the
    tracker's view of the floor and the robots' published states; beside it the `Judge`, which
    alone reads the truth.

    `Supervisor` feeds it from the bus; the in-process runner feeds it directly. Task changes go
    out through `_announce`.
    """

    def __init__(
        self,
        setup: SupervisorSetup,
        autostart: bool = True,
        trace: bool = False,
        announce: Callable[[Task], None] | None = None,
    ) -> None:
        """`setup`: what the scenario gives (`supervisor_setup`); `autostart`: start the task at
        once (else wait for a start flag); `trace`: keep a per-tick trace; `announce`: where
        task changes go (the bus node's broadcast)."""
        self.setup = setup
        cage, offset = setup.cage, setup.offset
        self.cage, self.offset, self.duration = cage, offset, setup.duration
        self.robot_radius = setup.robot_radius
        self.announce = announce
        self.task = Task(
            # Wall-clock based, so a restarted supervisor's task outranks the one robots hold.
            seq=int(time.time() * 1000),
            stamp=0.0,
            object=setup.obj,
            trajectory=setup.trajectory,
            flag="start" if autostart else "idle",
            global_closure=False if setup.global_closure else None,
            cage_radius=cage.radius,
        )
        self.now = 0.0
        self.estop: EStop | None = None  # the E-STOP latch, until an operator re-arms
        self.refused = 0  # operator requests refused while the E-STOP was latched
        self.last_truth: WorldTruth | None = None
        self.trace: list[dict[str, Any]] | None = [] if trace else None
        self.alerts = AlertBook()  # for the operator, across the runs of this supervisor
        self._new_run("idle" if not autostart else "approach")

    def _new_run(self, phase: str) -> None:
        """What one task's run measures and corrects, from the start: the judge, the
        supervisor's corrections, the clocks and the verdict."""
        setup, cage, offset = self.setup, self.cage, self.offset
        self.corrector = (
            None
            if setup.goal_correction is None
            else GoalCorrector(setup.goal_correction, cage, offset)
        )
        self.overhead = (
            OverheadClosure(
                cage,
                setup.robot_radius,
                setup.global_closure_rule,
                setup.global_closure_hysteresis,
            )
            if setup.global_closure
            else None
        )
        self.governor = None if setup.governor is None else ReferenceGovernor(setup.governor, cage)
        self.judge = Judge(cage, offset, setup.duration, setup.escape_verdict, setup.escape_test)
        self.phase = phase
        self.reason = ""
        self.t_start: float | None = None
        self.t_end: float | None = None
        self._wall_start = time.monotonic()
        self.done = threading.Event()
        self.tracked_error: float | None = None  # the tracked object's distance from c(t)
        self._tracked_sq = (0, 0.0)  # ticks and sum of squared tracked errors
        self.no_view = 0  # ticks without a tracker view: nothing decided on them

    @property
    def metrics(self) -> Metrics:
        return self.judge.metrics

    @property
    def corrections(self) -> int:
        """Goal corrections broadcast so far."""
        return 0 if self.corrector is None else self.corrector.count

    @property
    def _nominal(self) -> Trajectory | None:
        """The trajectory judged by while a goal correction is in force."""
        return None if self.corrector is None else self.corrector.nominal

    def _announce(self, task: Task) -> None:
        """A new task is in force: `announce` sends it (the bus node broadcasts it)."""
        if self.announce is not None:
            self.announce(task)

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
        """An operator's order: a new trajectory, hold, resume, abort or start. Abort is the
        E-STOP: it latches, and until an operator's `rearm` every other order is refused."""
        who = f" by {msg.operator}" if msg.operator else ""
        if self.estop is not None:
            if msg.flag == "rearm":
                self._rearm(who)
            else:
                self.refused += 1
                log.warning(
                    "refused %s%s: the E-STOP is latched (t=%.1f s%s); re-arm first",
                    msg.flag or "a trajectory",
                    who,
                    self.estop.stamp,
                    f", by {self.estop.operator}" if self.estop.operator else "",
                )
            return
        if msg.flag == "rearm":
            log.info("re-arm%s ignored: the E-STOP is not latched", who)
            return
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
            if self.corrector is not None:  # a corrected end of the old path: judge the new one
                self.corrector.reset()
            changes["trajectory"] = traj = new
            self.judge.reset_goal()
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
            wall = time.strftime("%Y-%m-%d %H:%M:%S UTC", time.gmtime())
            self.estop = EStop(stamp=self.now, wall=wall, operator=msg.operator)
            log.warning("E-STOP latched at t=%.1f s%s: every robot stops", self.now, who)
            self._finish("aborted", f"E-STOP{who}")
        elif msg.flag == "start" and self.task.flag in ("idle",):
            changes["flag"] = "start"
            self.phase = "approach"
        if changes:
            self._broadcast(**changes)

    def _rearm(self, who: str) -> None:
        """Clear the E-STOP latch: a new task, idle, on the same path but not anchored (a start
        anchors it where the object then is), judged as a run of its own."""
        log.warning("E-STOP re-armed%s: idle until a start", who)
        self.estop = None
        self._new_run("idle")
        traj = msgspec.structs.replace(
            self.task.trajectory, origin=None, t0=None, paused=0.0, held_since=None
        )
        self._broadcast(flag="idle", trajectory=traj)

    # --- one tick ----------------------------------------------------------------------------

    def tick(self, truth: WorldTruth, used: dict[str, RobotState]) -> None:
        """One tick of the floor, with the robots' states of the previous tick: the judge
        measures the truth, the supervisor decides from `truth.tracker` alone."""
        self.now = truth.stamp
        self.last_truth = truth
        if self.trace is not None and not self.done.is_set():
            self._record(truth, used)
        self.judge.measure(truth, used)
        self.alerts.observe(truth.stamp, used, truth.tracker is not None)
        for alert in self.alerts.take_new():
            log.warning("alert at t=%.1f s: %s (%s)", alert.stamp, alert.text, alert.kind)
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
        verdict = self.judge.judge(truth, used, self._nominal or self.task.trajectory, elapsed)
        if verdict is not None:
            self._finish(verdict.phase, verdict.reason)

    def _decide(self, view: TrackerView, used: dict[str, RobotState]) -> None:
        """Everything the supervisor does, from the tracker's view: closure from overhead,
        anchoring c(t), the governor, the goal correction, the phase shown."""
        modes = [s.mode for s in used.values()]
        obj = np.array([view.object.x, view.object.y])
        if self.overhead is not None:
            closed = self.overhead.update(view)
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
            held = self.governor.step(float(np.hypot(*(obj - c_robots))), traj, self.now)
            if held is not None:
                self._broadcast(trajectory=held)
        if self.corrector is not None:
            corrected = self.corrector.step(obj, nominal, self.task.trajectory, self.now)
            if corrected is not None:
                self._broadcast(trajectory=corrected)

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
            "alerts": dict(sorted(self.alerts.counts.items())),
            **self._estop_report(),
        }

    def _estop_report(self) -> dict[str, Any]:
        """The E-STOP's part of the run report, in a run that had one."""
        if self.estop is None and not self.refused:
            return {}
        latch = None if self.estop is None else msgspec.structs.asdict(self.estop)
        return {"estop": latch, "refused_while_latched": self.refused}
