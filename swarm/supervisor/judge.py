"""The judge: the experimenter's measurement of a run, from the floor's exact state.

Only the judge reads simulator truth. It measures what the run report says (tracking errors,
overlaps, mode regressions, escapes from the cage, time to the goal) and gives the verdict
(success, lost, timeout); the supervisor's own decisions read the tracker's view only
(swarm/supervisor/node.py). docs/RESULTS.md defines every metric.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Any, Literal

import msgspec
import numpy as np

from swarm.control.cage import Cage
from swarm.control.modes import REGRESSION_CAUSES, Mode
from swarm.control.trajectory import crosstrack_distance, final_point, path_length, reference
from swarm.protocol.messages import RobotState, Trajectory, WorldTruth

SUCCESS_HOLD_S = 2.0  # the object within eps + l of the goal for this long: success
LOST_MARGIN = 0.5  # the object farther than 2 r_cage + this from the reference: lost, a failure
# Escapes are measured while at least n_min robots (and 3) are in TRANSPORT: fewer do not make a
# cage (eq 15), and a few neighbours on one side of the ring have their centroid off the object.
ESCAPE_MIN_ROBOTS = 3
ESCAPE_RULE = "disc of radius r_cage about the centroid of the robots in TRANSPORT (>= n_min)"


@dataclass(frozen=True)
class Verdict:
    phase: Literal["success", "failure"]
    reason: str


def nominal_reference(traj: Trajectory) -> Trajectory:
    """The time-based reference the paper measures against: the same path from the same anchor,
    never held (no governor pauses)."""
    return msgspec.structs.replace(traj, paused=0.0, held_since=None)


@dataclass
class Metrics:
    """What the run report collects over a run."""

    errors: list[float] = field(default_factory=list)  # against the reference as held
    errors_nominal: list[float] = field(default_factory=list)  # against the time-based one
    crosstrack: list[float] = field(default_factory=list)
    overlap_ticks: int = 0
    max_overlaps: int = 0
    min_robot_gap: float = math.inf
    mode_regressions: int = 0
    t_first_closure: float | None = None
    t_all_transport: float | None = None
    t_success: float | None = None
    t_goal: float | None = None  # from the trajectory's anchor to success, simulated s
    t_goal_nominal: float | None = None  # the path's length over its speed
    escaped: bool = False  # lost: the failure, see LOST_MARGIN
    escapes: int = 0  # times the object left the disc of ESCAPE_RULE
    max_escape: float = 0.0  # farthest it went beyond that disc's rim (m)
    escape_time: float = 0.0  # simulated seconds it spent outside that disc
    goal_distance: float | None = None  # the object's distance from the goal, last measured
    min_goal_distance: float | None = None  # ... and the smallest it got
    regressions_by_robot: dict[str, dict[str, int]] = field(default_factory=dict)
    _outside: bool = False
    _outside_since: float | None = None  # stamp of the last tick measured outside

    def summary(self) -> dict[str, Any]:
        e, en, ct = (np.asarray(v) for v in (self.errors, self.errors_nominal, self.crosstrack))

        def rms(a: np.ndarray) -> float | None:
            return float(np.sqrt(np.mean(a**2))) if len(a) else None

        return {
            "t_first_closure": self.t_first_closure,
            "t_all_transport": self.t_all_transport,
            "t_success": self.t_success,
            "t_goal": self.t_goal,
            "t_goal_nominal": self.t_goal_nominal,
            "escaped": self.escaped,
            "escapes": self.escapes,
            "max_escape": self.max_escape,
            "escape_time": self.escape_time,
            "escape_rule": ESCAPE_RULE,
            "goal_distance": self.goal_distance,
            "min_goal_distance": self.min_goal_distance,
            "mse": float(np.mean(e**2)) if len(e) else None,
            "rmse": rms(e),
            "rmse_nominal": rms(en),
            "mean_error": float(np.mean(e)) if len(e) else None,
            "crosstrack_rms": rms(ct),
            "overlaps": self.overlap_ticks,
            "max_simultaneous_overlaps": self.max_overlaps,
            "min_robot_gap": None if math.isinf(self.min_robot_gap) else self.min_robot_gap,
            "mode_regressions": self.mode_regressions,
            "regressions_by_cause": self.regressions_by_cause(),
        }

    def regressions_by_cause(self) -> dict[str, int]:
        """The robots' own counts of leaving TRANSPORT, by cause, summed over the team."""
        total = dict.fromkeys(REGRESSION_CAUSES, 0)
        for counts in self.regressions_by_robot.values():
            for cause, k in counts.items():
                total[cause] = total.get(cause, 0) + k
        return total


class Judge:
    """Measures one run tick by tick from the truth and the robots' published states."""

    def __init__(self, cage: Cage, offset: float, duration: float) -> None:
        self.cage, self.offset, self.duration = cage, offset, duration
        self.metrics = Metrics()
        self._last_mode: dict[str, int] = {}
        self._near_goal_since: float | None = None

    def reset_goal(self) -> None:
        """A new path is judged: the time at the goal restarts."""
        self._near_goal_since = None

    def measure(self, truth: WorldTruth, used: dict[str, RobotState]) -> None:
        """What is measured on every tick, running or not: contact between robots."""
        m = self.metrics
        if truth.overlaps:
            m.overlap_ticks += 1
            m.max_overlaps = max(m.max_overlaps, truth.overlaps)
        if len(truth.robots) >= 2:
            m.min_robot_gap = min(m.min_robot_gap, truth.min_robot_gap)

    def judge(
        self,
        truth: WorldTruth,
        used: dict[str, RobotState],
        judged: Trajectory,
        elapsed: float,
    ) -> Verdict | None:
        """One tick of a running task, judged against `judged` (the nominal path, with the
        governor's holds); a verdict ends the run."""
        m = self.metrics
        for robot, s in used.items():
            if self._last_mode.get(robot) == Mode.TRANSPORT and s.mode == Mode.SURROUND:
                m.mode_regressions += 1
            self._last_mode[robot] = s.mode
            m.regressions_by_robot[robot] = {str(k): v for k, v in s.regressions.items()}
        modes = [s.mode for s in used.values()]
        if m.t_first_closure is None and any(s.closure for s in used.values()):
            m.t_first_closure = elapsed
        if modes and all(mo == Mode.TRANSPORT for mo in modes) and m.t_all_transport is None:
            m.t_all_transport = elapsed
        obj = np.array([truth.object.x, truth.object.y])
        self._measure_escape(truth, used, obj)
        if judged.origin is not None:
            c, _ = reference(judged, truth.stamp)
            c_nominal, _ = reference(nominal_reference(judged), truth.stamp)
            assert c is not None and c_nominal is not None
            err = float(np.hypot(*(obj - c)))
            m.errors.append(err)
            m.errors_nominal.append(float(np.hypot(*(obj - c_nominal))))
            m.crosstrack.append(crosstrack_distance(judged, obj))
            if err > 2 * self.cage.radius + LOST_MARGIN:
                m.escaped = True
                return Verdict("failure", f"object lost by the cage (error {err:.2f} m)")
            goal = final_point(judged)
            assert goal is not None
            m.goal_distance = float(np.hypot(*(obj - goal)))
            if m.min_goal_distance is None or m.goal_distance < m.min_goal_distance:
                m.min_goal_distance = m.goal_distance
            if m.goal_distance <= self.cage.eps + self.offset:
                self._near_goal_since = self._near_goal_since or truth.stamp
                if truth.stamp - self._near_goal_since >= SUCCESS_HOLD_S:
                    m.t_success = elapsed
                    assert judged.t0 is not None
                    m.t_goal = truth.stamp - judged.t0
                    m.t_goal_nominal = path_length(judged) / judged.speed
                    return Verdict("success", "object held at the goal")
            else:
                self._near_goal_since = None
        if elapsed > self.duration:
            return Verdict("failure", f"timeout after {self.duration:.0f} s")
        return None

    def _measure_escape(
        self, truth: WorldTruth, used: dict[str, RobotState], obj: np.ndarray
    ) -> None:
        """ESCAPE_RULE: count the object's exits from the cage and how far it got."""
        m = self.metrics
        caging = [
            (r.x, r.y) for r in truth.robots if r.key in used and used[r.key].mode == Mode.TRANSPORT
        ]
        if len(caging) < max(ESCAPE_MIN_ROBOTS, self.cage.n_min):
            return  # no cage to escape from; an exit in progress stays one exit
        centre = np.mean(np.asarray(caging), axis=0)
        beyond = float(np.hypot(*(obj - centre))) - self.cage.radius
        outside = beyond > 0.0
        if outside and not m._outside:
            m.escapes += 1
        elif outside and m._outside_since is not None:
            m.escape_time += truth.stamp - m._outside_since
        m._outside, m._outside_since = outside, truth.stamp if outside else None
        m.max_escape = max(m.max_escape, beyond)
