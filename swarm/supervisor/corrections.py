"""The supervisor's two robustness measures and the paper's overhead closure, as pure
decisions on what the overhead tracker gives: each returns the trajectory to broadcast, or
nothing. Named, switchable and reported (README, "Deviations from the paper")."""

from __future__ import annotations

import logging
import math
from dataclasses import dataclass

import msgspec
import numpy as np

from swarm.control.cage import Cage
from swarm.control.trajectory import final_point, reference
from swarm.protocol.messages import TrackerView, Trajectory
from swarm.scenario.config import CLOSURE_RULES

log = logging.getLogger("swarm.supervisor")

DEFAULT_GOVERNOR = (0.6, 0.4, 10.0)  # hold above 0.6 r_cage, resume below 0.4 r_cage or after 10 s
RING_TOLERANCE = 0.4  # m: how far from the caging circle a robot may stand for overhead closure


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


class GoalCorrector:
    """`GoalCorrection` at work: nudge the robots' reference so the cage pushes the object home.

    `nominal` is the trajectory judged by while a correction is in force (None before the
    first)."""

    def __init__(self, config: GoalCorrection, cage: Cage, offset: float) -> None:
        self.config, self.cage, self.offset = config, cage, offset
        self.nominal: Trajectory | None = None
        self.count = 0
        self._goal_offset = np.zeros(2)
        self._last_correction = -math.inf
        self._object_track: list[tuple[float, float, float]] = []

    def reset(self) -> None:
        """A new path from the operator: judge it, not the corrected end of the old one."""
        self.nominal, self._goal_offset = None, np.zeros(2)

    def step(
        self, obj: np.ndarray, nominal: Trajectory, running: Trajectory, now: float
    ) -> Trajectory | None:
        """One tick with the tracked object `obj`, the `nominal` path and the `running` one (what
        the robots follow); the path to broadcast when a correction is due."""
        gc = self.config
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
            return None
        xy = np.array([(x, y) for _, x, y in track])
        estimate = xy.mean(axis=0)
        second = max(1, int(len(xy) / gc.still_s))  # about a second of samples
        drift = float(np.hypot(*(xy[-second:].mean(axis=0) - xy[:second].mean(axis=0))))
        spread = float(np.sqrt(np.mean(np.sum((xy - estimate) ** 2, axis=1))))
        if drift > gc.still_m or spread > gc.spread_m:
            return None  # still moving (or shaking more than the tracker's noise)
        if float(np.hypot(*(goal - estimate))) <= self.cage.eps + self.offset:
            return None  # home, as far as the tracker can tell
        offset = self._goal_offset + gc.gain * (goal - estimate)
        limit = gc.limit * self.cage.radius
        size = float(np.hypot(*offset))
        if size > limit:
            offset *= limit / size
        self._goal_offset = offset
        self._last_correction = now
        self.nominal = nominal
        c_now, _ = reference(running, now)
        assert c_now is not None
        target = goal + offset
        self.count += 1
        log.info(
            "goal correction %d: object %.3f m from the goal (tracked); reference to goal + "
            "(%.3f, %.3f)",
            self.count,
            float(np.hypot(*(goal - estimate))),
            float(offset[0]),
            float(offset[1]),
        )
        return Trajectory(
            kind="waypoint",
            speed=nominal.speed,
            goal=(float(target[0]), float(target[1])),
            origin=(float(c_now[0]), float(c_now[1])),
            t0=now,
        )


class ReferenceGovernor:
    """Robustness measure: hold c(t) while the tracked object lags it by more than
    `hold_above`·r_cage, resuming below `resume_below`·r_cage or after `max_hold` s on hold (a
    concave object may rest off-centre in its cage for good), so a cage that regressed to
    SURROUND is not left behind by a reference that kept running."""

    def __init__(self, setting: tuple[float, float, float], cage: Cage) -> None:
        self.hold_above, self.resume_below, self.max_hold = setting
        self.cage = cage
        self.holding = False

    def step(self, err: float, traj: Trajectory, now: float) -> Trajectory | None:
        """One tick with the object `err` m from the running reference; the path to broadcast
        when the hold starts or ends."""
        r = self.cage.radius
        if not self.holding and err > self.hold_above * r and traj.held_since is None:
            self.holding = True
            return msgspec.structs.replace(traj, held_since=now)
        if (
            self.holding
            and traj.held_since is not None
            and (err < self.resume_below * r or now - traj.held_since >= self.max_hold)
        ):
            self.holding = False
            return msgspec.structs.replace(
                traj, paused=traj.paused + now - traj.held_since, held_since=None
            )
        return None


def overhead_closure(
    view: TrackerView,
    cage: Cage,
    robot_radius: float,
    rule: str = "gaps",
    margin: float = 0.0,
) -> bool:
    """The paper's hardware runs: closure from the overhead view — every robot within
    `RING_TOLERANCE` (+ `margin`) of the caging circle about the object, and no gap on the ring
    the object passes through (surface gap < d_min + `margin`).

    `rule` "object": each gap is the chord of the caging circle between angularly adjacent robots
    about the object; "gaps": the robots' own surface distance (an object off the cage centre,
    as it is while it is carried, skews angles about it but not the distances).
    """
    obj = np.array([view.object.x, view.object.y])
    pos = np.array([[r.x, r.y] for r in view.robots]) if view.robots else np.zeros((0, 2))
    if len(pos) < 3:
        return False
    rel = pos - obj
    if np.any(np.abs(np.hypot(*rel.T) - cage.radius) > RING_TOLERANCE + margin):
        return False
    order = np.argsort(np.arctan2(rel[:, 1], rel[:, 0]))
    if rule == "gaps":
        ring = pos[order]
        gap = np.hypot(*(np.roll(ring, -1, axis=0) - ring).T) - 2 * robot_radius
    else:
        ang = np.arctan2(rel[:, 1], rel[:, 0])[order]
        arcs = np.diff(np.concatenate([ang, [ang[0] + 2 * math.pi]]))
        gap = 2 * cage.radius * np.sin(arcs / 2) - 2 * robot_radius
    return bool(np.all(gap < cage.d_min + margin))


class OverheadClosure:
    """Closure from overhead with hysteresis: once closed, the ring is declared open only when
    the test fails with `hysteresis` (m) added to its tolerances (0: the test as it is)."""

    def __init__(self, cage: Cage, robot_radius: float, rule: str, hysteresis: float) -> None:
        if rule not in CLOSURE_RULES:
            raise ValueError(f"global_closure_rule must be one of {CLOSURE_RULES}, got {rule!r}")
        if not (math.isfinite(hysteresis) and hysteresis >= 0):
            raise ValueError(f"global_closure_hysteresis must be >= 0 (m), got {hysteresis}")
        self.cage, self.robot_radius = cage, robot_radius
        self.rule, self.hysteresis = rule, hysteresis
        self.closed = False

    def update(self, view: TrackerView) -> bool:
        """Whether the ring is closed, from this tick's view."""
        margin = self.hysteresis if self.closed else 0.0
        self.closed = overhead_closure(view, self.cage, self.robot_radius, self.rule, margin)
        return self.closed
