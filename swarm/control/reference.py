"""A robot's own transport reference: the shared c(t), paced and finished from its own view.

The supervisor broadcasts one trajectory and every robot evaluates c(t) from it (eq 1's moving
centre). Two named deviations let each robot adapt that reference from the object's pose as its
own tracker reports it, with identical code, no identities and no new messages
(docs/CONTROLLER.md, "The robot's own reference"):

* **Local governor** (`local_governor`). Each robot keeps its own clock τ on the path and lets it
  run at the rate ρ(e) of the error e = |c(τ) − o_f| between the reference and its filtered view
  o_f of the object: ρ = 1 below `local_governor_resume` r_cage, 0 above `local_governor_hold`
  r_cage, linear between. A cage that falls behind is waited for instead of lost. Holds the
  supervisor broadcasts still pause every robot's clock alike.
* **End-game** (`endgame` = "integral"). A cage bounds the object but does not place it: the L's
  reference point rests where the ring leaves room, farther from the centre than eps + l. Once τ
  reaches the end of the path, the robot moves its own centre by an offset
      ȯff = k (g − o_f)  while |g − o_f| > b (eps + l),   |off| ≤ λ r_cage,
  so that the cage pushes the object home and holds it there. With `endgame_cap` = "object"
  the bound is |g + off − o_f| ≤ λ r_cage instead: the centre never leaves the object, and an
  object that rests far off the centre is still pushed all the way home.
* **Recapture** (`endgame_recapture` after the path, `transport_recapture` on it): a robot whose
  view of the object lies beyond that many r_cage of its own centre moves its centre onto the
  object (an object that slipped out of a closed ring is otherwise never caught again).

Every robot runs this on the same object from the same broadcast, so their clocks and offsets
agree up to their trackers' independent noise, which the filter (time constant τ_f) and the slow
integral average out; a robot whose clock runs ahead sees a larger error and slows down.
"""

from __future__ import annotations

import math

import numpy as np

from swarm.control.cage import Cage
from swarm.control.params import Array, ControllerParams
from swarm.control.trajectory import final_point, path_done, reference, reference_at, reference_time
from swarm.protocol.messages import Trajectory


def governor_rate(error: float, r_cage: float, params: ControllerParams) -> float:
    """ρ(e): 1 below resume·r_cage, 0 above hold·r_cage, linear between."""
    low = params.local_governor_resume * r_cage
    high = params.local_governor_hold * r_cage
    if error <= low:
        return 1.0
    if error >= high:
        return 0.0
    return (high - error) / (high - low)


class LocalReference:
    """One robot's memory of the reference: its clock on the path, its filtered view of the
    object, its end-game offset."""

    def __init__(self, params: ControllerParams) -> None:
        self.params = params
        self.reset()

    def reset(self) -> None:
        """Forget everything (a new task or path)."""
        self.offset = np.zeros(2)
        self.tau = 0.0  # this robot's seconds of motion along the path
        self._path: tuple[object, ...] | None = None
        self._shared = 0.0  # the broadcast's own reference time at the last step
        self._filtered: Array | None = None
        self._last: float | None = None
        self._holding = False
        self._waiting = False

    @property
    def adapts(self) -> bool:
        p = self.params
        return p.local_governor or p.endgame != "off" or p.transport_recapture is not None

    @property
    def holding(self) -> bool:
        """Whether this robot's reference rested at the goal at its last step (or, with
        `governor_hold_orbit`, its clock stood still)."""
        return self._holding or self._waiting

    def reference(
        self, traj: Trajectory, now: float, observed: Array, cage: Cage
    ) -> tuple[Array | None, Array]:
        """(c, ċ) for this robot this period, from the broadcast `traj` and its view `observed`
        of the object's reference point."""
        self._holding = self._waiting = False
        if not self.adapts or traj.origin is None or traj.t0 is None:
            c, c_dot = reference(traj, now)
            self._holding = c is not None and path_done(traj, reference_time(traj, now))
            return c, c_dot
        p = self.params
        shared = reference_time(traj, now)
        key = _path_key(traj)
        if key != self._path:
            self.reset()
            self._path = key
            self._shared = shared
            self.tau = _nearest_time(traj, shared, observed) if p.local_governor else shared
        dt = self._observe(observed, now)
        advance, self._shared = max(0.0, shared - self._shared), shared
        if p.local_governor:
            c, _ = reference_at(traj, self.tau)
            assert c is not None
            self._recapture(traj, c, dt, cage)
            error = float(np.hypot(*(c + self.offset - self._view())))
            rate = governor_rate(error, cage.radius, p)
            self._waiting = rate == 0.0 and p.governor_hold_orbit
            self.tau += rate * advance
            c, c_dot = reference_at(traj, self.tau)
            c_dot = c_dot * rate
        else:
            self.tau = shared
            c, c_dot = reference(traj, now)
            assert c is not None
            self._recapture(traj, c, dt, cage)
        assert c is not None
        if not path_done(traj, self.tau):
            return c + self.offset, c_dot
        self._holding = True
        if p.endgame == "off":
            return c + self.offset, c_dot  # the paper's robots stop where the path ends
        goal = final_point(traj)
        assert goal is not None
        self._integrate(goal, dt, cage)
        return goal + self.offset, np.zeros(2)

    def _observe(self, observed: Array, now: float) -> float:
        """Low-pass the object's observed position; the step (s) since the last frame, or 0."""
        obs = np.asarray(observed, dtype=float)
        if self._filtered is None or self._last is None:
            self._filtered, self._last = obs.copy(), now
            return 0.0
        dt = now - self._last
        self._last = now
        if not (0.0 < dt < 1.0):
            return 0.0  # a repeated or long-delayed frame: nothing to integrate over
        blend = 1.0 - math.exp(-dt / self.params.local_filter_s)
        self._filtered = self._filtered + blend * (obs - self._filtered)
        return dt

    def _view(self) -> Array:
        assert self._filtered is not None
        return self._filtered

    def _recapture(self, traj: Trajectory, c: Array, dt: float, cage: Cage) -> None:
        """Under way (`transport_recapture`): onto an object beyond that many r_cage of this
        robot's centre c + offset, else the offset returns to the path at `endgame_gain`."""
        beyond = self.params.transport_recapture
        if beyond is None or path_done(traj, self.tau):
            return
        view = self._view()
        if float(np.hypot(*(view - c - self.offset))) > beyond * cage.radius:
            self.offset = view - c
        elif dt > 0.0:
            self.offset = self.offset * (1.0 - self.params.endgame_gain * dt)

    def _integrate(self, goal: Array, dt: float, cage: Cage) -> None:
        p = self.params
        view = self._view()
        if p.endgame_recapture is not None:
            away = float(np.hypot(*(view - goal - self.offset)))
            if away > p.endgame_recapture * cage.radius:  # the object left the ring: onto it
                self.offset = view - goal
                return
        error = goal - view
        if dt == 0.0 or float(np.hypot(*error)) <= p.endgame_deadband * (cage.eps + p.offset):
            return
        offset = self.offset + p.endgame_gain * dt * error
        limit = p.endgame_limit * cage.radius
        if p.endgame_cap == "object":  # the centre g + off grows to λ r_cage from o_f at most
            from_object = _capped(goal + offset - view, goal + self.offset - view, limit)
            self.offset = view - goal + from_object
        else:  # |off| grows to λ r_cage at most
            self.offset = _capped(offset, self.offset, limit)


def _capped(new: Array, old: Array, limit: float) -> Array:
    """`new`, shortened to the larger of `limit` and |old| if it is longer than both: a bound
    that stops growth without snapping back a vector already beyond it."""
    size = float(np.hypot(*new))
    if size > limit and size > float(np.hypot(*old)):
        return new * (max(limit, float(np.hypot(*old))) / size)
    return new


def _nearest_time(traj: Trajectory, shared: float, observed: Array) -> float:
    """Where a robot that meets a path under way starts its clock: the point of the path so far
    nearest the object (0 for a path just anchored)."""
    if shared <= 0.0:
        return 0.0
    times = np.linspace(0.0, shared, max(2, int(shared / 0.1) + 1))
    points = np.array([reference_at(traj, t)[0] for t in times])
    return float(times[np.argmin(np.hypot(*(points - observed).T))])


def _path_key(traj: Trajectory) -> tuple[object, ...]:
    """What makes a broadcast a new path (holds and resumes keep it the same)."""
    return (
        traj.kind,
        traj.speed,
        traj.goal,
        traj.heading,
        traj.length,
        traj.amplitude,
        traj.wavelength,
        tuple(tuple(p) for p in traj.points),
        traj.origin,
        traj.t0,
    )
