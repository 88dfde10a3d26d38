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
from swarm.scenario.config import ESCAPE_TESTS, ESCAPE_VERDICTS

SUCCESS_HOLD_S = 2.0  # the object within eps + l of the goal for this long: success
# Lost, a failure: once the path is anchored, the object farther than 2 r_cage + this from every
# robot still running (nobody has it). A cage that carries it behind schedule has not lost it.
LOST_MARGIN = 0.5
LOST_RULE = "farther than 2 r_cage + 0.5 m from every running robot, once anchored"
# An escape is the object leaving form closure: its reference point outside the polygon of the
# robot bodies around it (every body within ESCAPE_RING r_cage, ordered by their angle about the
# point) and more than eps from where it last was inside, for ESCAPE_HOLD_S, once the cage has
# held it. Measured whatever the robots' modes. A ring that breaks around an object at rest
# (robots lost, or orbiting off to one side) is no escape until the object moves out.
ESCAPE_RING = 2.0
ESCAPE_HOLD_S = 0.5
ESCAPE_RULES = {  # the run report's words for each of ESCAPE_TESTS
    "moved": (
        f"reference point outside the polygon of the robots within {ESCAPE_RING:g} r_cage and "
        f"eps from where it was last inside, for {ESCAPE_HOLD_S:g} s, once caged"
    ),
    "left": (
        f"reference point outside the polygon of the robots within {ESCAPE_RING:g} r_cage, "
        f"eps from where it was last inside and that place inside it, for {ESCAPE_HOLD_S:g} s, "
        "once caged"
    ),
}
ESCAPE_RULE = ESCAPE_RULES["moved"]  # the default test's
# The excursion is a diagnostic kept beside it: the reference point beyond the disc of radius
# r_cage about the centroid of the robots in TRANSPORT, while at least n_min of them (and 3) are.
EXCURSION_MIN_ROBOTS = 3
EXCURSION_RULE = "disc of radius r_cage about the centroid of the robots in TRANSPORT (>= n_min)"


def outside_ring(point: np.ndarray, centres: np.ndarray) -> bool:
    """Whether `point` lies outside (or on) the polygon of `centres` ordered by their angle about
    it: true when fewer than three surround it or some angular gap between consecutive centres
    is π or more (then a line through the point has every centre on one side)."""
    if len(centres) < 3:
        return True
    d = centres - point
    angles = np.sort(np.arctan2(d[:, 1], d[:, 0]))
    gaps = np.diff(np.concatenate([angles, angles[:1] + 2 * math.pi]))
    return bool(gaps.max() >= math.pi)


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
    lost: bool = False  # the failure of LOST_RULE
    escapes: int = 0  # times the object left form closure (ESCAPE_RULE)
    escape_time: float = 0.0  # simulated seconds it spent outside the ring once caged
    t_first_escape: float | None = None  # run time of the first escape (its hold met)
    escape_rule: str = ESCAPE_RULE  # the test the escapes were counted by (ESCAPE_RULES)
    excursions: int = 0  # times the object left the disc of EXCURSION_RULE (a diagnostic)
    max_excursion: float = 0.0  # farthest it went beyond that disc's rim (m)
    excursion_time: float = 0.0  # simulated seconds it spent outside that disc
    goal_distance: float | None = None  # the object's distance from the goal, last measured
    min_goal_distance: float | None = None  # ... and the smallest it got
    regressions_by_robot: dict[str, dict[str, int]] = field(default_factory=dict)
    _caged: bool = False  # the ring has held the object (escapes are measured from then)
    _escape_since: float | None = None  # stamp of the first tick of the present exit
    _escape_last: float | None = None  # stamp of the last tick measured outside the ring
    _escape_counted: bool = False  # the present exit is counted already
    _inside_at: tuple[float, float] = (0.0, 0.0)  # where the object last was inside the ring
    _excursion: bool = False
    _excursion_since: float | None = None  # stamp of the last tick measured outside the disc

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
            "lost": self.lost,
            "escapes": self.escapes,
            "escape_time": self.escape_time,
            "t_first_escape": self.t_first_escape,
            "escape_rule": self.escape_rule,
            "lost_rule": LOST_RULE,
            "excursions": self.excursions,
            "max_excursion": self.max_excursion,
            "excursion_time": self.excursion_time,
            "excursion_rule": EXCURSION_RULE,
            "goal_distance": self.goal_distance,
            "min_goal_distance": self.min_goal_distance,
            "mse": float(np.mean(e**2)) if len(e) else None,
            "rmse": rms(e),
            "mean_error": float(np.mean(e)) if len(e) else None,
            "mse_nominal": float(np.mean(en**2)) if len(en) else None,
            "rmse_nominal": rms(en),
            "mean_error_nominal": float(np.mean(en)) if len(en) else None,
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

    def __init__(
        self,
        cage: Cage,
        offset: float,
        duration: float,
        escape_verdict: str = "failure",
        escape_test: str = "moved",
    ) -> None:
        if escape_test not in ESCAPE_TESTS:
            raise ValueError(
                f"escape_test must be one of {', '.join(ESCAPE_TESTS)}, got {escape_test!r}"
            )
        if escape_verdict not in ESCAPE_VERDICTS:
            raise ValueError(
                f"escape_verdict must be one of {', '.join(ESCAPE_VERDICTS)}, "
                f"got {escape_verdict!r}"
            )
        self.cage, self.offset, self.duration = cage, offset, duration
        self.escape_verdict, self.escape_test = escape_verdict, escape_test
        self.metrics = Metrics(escape_rule=ESCAPE_RULES[escape_test])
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
        self._measure_excursion(truth, used, obj)
        if self._measure_escape(truth, used, obj, elapsed) and self.escape_verdict == "failure":
            return Verdict("failure", f"object escaped the cage at {elapsed:.1f} s")
        if judged.origin is not None:
            c, _ = reference(judged, truth.stamp)
            c_nominal, _ = reference(nominal_reference(judged), truth.stamp)
            assert c is not None and c_nominal is not None
            err = float(np.hypot(*(obj - c)))
            m.errors.append(err)
            m.errors_nominal.append(float(np.hypot(*(obj - c_nominal))))
            m.crosstrack.append(crosstrack_distance(judged, obj))
            running = [(r.x, r.y) for r in truth.robots if r.key in used]
            nearest = min(
                (math.hypot(x - obj[0], y - obj[1]) for x, y in running), default=math.inf
            )
            # No running robot heard (a router restart drops every token at once): nobody to
            # have lost it, and nothing to judge the cage by until they are heard again.
            if running and nearest > 2 * self.cage.radius + LOST_MARGIN:
                m.lost = True
                return Verdict(
                    "failure",
                    f"object lost by the cage (nearest running robot {nearest:.2f} m away, "
                    f"error {err:.2f} m)",
                )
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
                    if m.escapes:  # counted only (escape_verdict "count"): still no success
                        return Verdict(
                            "failure", f"object held at the goal after {m.escapes} escape(s)"
                        )
                    return Verdict("success", "object held at the goal")
            else:
                self._near_goal_since = None
        if elapsed > self.duration:
            return Verdict("failure", f"timeout after {self.duration:.0f} s")
        return None

    def _measure_escape(
        self, truth: WorldTruth, used: dict[str, RobotState], obj: np.ndarray, elapsed: float
    ) -> bool:
        """ESCAPE_RULE: whether the object has just left form closure (its exit held for
        ESCAPE_HOLD_S); the exits and the time outside are counted."""
        m = self.metrics
        centres = np.array([(r.x, r.y) for r in truth.robots], dtype=float).reshape(-1, 2)
        near = centres[np.hypot(*(centres - obj).T) <= ESCAPE_RING * self.cage.radius]
        outside = outside_ring(obj, near)
        if not m._caged:
            # Caged: the object inside the ring while some robot carries it.
            m._caged = not outside and any(s.mode == Mode.TRANSPORT for s in used.values())
            if m._caged:
                m._inside_at = (float(obj[0]), float(obj[1]))
            return False
        if not outside:
            m._inside_at = (float(obj[0]), float(obj[1]))
        moved = math.dist(m._inside_at, (float(obj[0]), float(obj[1]))) > self.cage.eps
        if moved and outside and self.escape_test == "left":  # the ring where it was stands
            was = np.asarray(m._inside_at)
            ring = centres[np.hypot(*(centres - was).T) <= ESCAPE_RING * self.cage.radius]
            moved = not outside_ring(was, ring)
        if not (outside and moved):
            m._escape_since = m._escape_last = None
            m._escape_counted = False
            return False
        if m._escape_last is not None:
            m.escape_time += truth.stamp - m._escape_last
        m._escape_last = truth.stamp
        if m._escape_since is None:
            m._escape_since = truth.stamp
        if m._escape_counted or truth.stamp - m._escape_since < ESCAPE_HOLD_S - 1e-9:
            return False
        m._escape_counted = True  # one escape per exit, counted the tick its hold is met
        m.escapes += 1
        if m.t_first_escape is None:
            m.t_first_escape = elapsed
        return True

    def _measure_excursion(
        self, truth: WorldTruth, used: dict[str, RobotState], obj: np.ndarray
    ) -> None:
        """EXCURSION_RULE: count the object's exits from that disc and how far it got."""
        m = self.metrics
        caging = [
            (r.x, r.y) for r in truth.robots if r.key in used and used[r.key].mode == Mode.TRANSPORT
        ]
        if len(caging) < max(EXCURSION_MIN_ROBOTS, self.cage.n_min):
            return  # no cage to leave; an exit in progress stays one exit
        centre = np.mean(np.asarray(caging), axis=0)
        beyond = float(np.hypot(*(obj - centre))) - self.cage.radius
        outside = beyond > 0.0
        if outside and not m._excursion:
            m.excursions += 1
        elif outside and m._excursion_since is not None:
            m.excursion_time += truth.stamp - m._excursion_since
        m._excursion, m._excursion_since = outside, truth.stamp if outside else None
        m.max_excursion = max(m.max_excursion, beyond)
