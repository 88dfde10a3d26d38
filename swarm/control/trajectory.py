"""The object's reference trajectory c(t), evaluated by every robot and the supervisor alike."""

from __future__ import annotations

import math
from typing import NamedTuple

import numpy as np

from swarm.protocol.messages import Trajectory


def path_points(traj: Trajectory) -> np.ndarray:
    """The reference path relative to its origin, as a dense polyline (k, 2)."""
    c, s = math.cos(traj.heading), math.sin(traj.heading)
    if traj.kind == "waypoint":
        goal = (
            np.zeros(2)
            if traj.goal is None or traj.origin is None
            else (np.asarray(traj.goal) - np.asarray(traj.origin))
        )
        return np.array([[0.0, 0.0], goal])
    if traj.kind == "linear":
        return np.array([[0.0, 0.0], [traj.length * c, traj.length * s]])
    if traj.kind == "sinusoidal":
        x = np.linspace(0.0, traj.length, max(2, int(traj.length / 0.01) + 1))
        y = traj.amplitude * np.sin(2 * math.pi * x / traj.wavelength)
        points: np.ndarray = np.c_[x * c - y * s, x * s + y * c]
        return points
    return np.array([[0.0, 0.0], *traj.points], dtype=float)


def reference_time(traj: Trajectory, now: float) -> float:
    """Seconds of reference motion so far (time on hold excluded)."""
    if traj.t0 is None:
        return 0.0
    held = traj.paused + (now - traj.held_since if traj.held_since is not None else 0.0)
    return max(0.0, now - traj.t0 - held)


class _Polyline(NamedTuple):
    """A path's points, its segments, their lengths and the arc length at each point."""

    pts: np.ndarray
    seg: np.ndarray
    lengths: np.ndarray
    cum: np.ndarray


_POLYLINES: dict[tuple[object, ...], _Polyline] = {}


def _polyline(traj: Trajectory) -> _Polyline:
    """The path's geometry, computed once per shape: every robot asks for c(t) every tick."""
    key = (
        traj.kind,
        traj.heading,
        traj.goal,
        traj.origin,
        traj.length,
        traj.amplitude,
        traj.wavelength,
        tuple(tuple(p) for p in traj.points),
    )
    line = _POLYLINES.get(key)
    if line is None:
        if len(_POLYLINES) >= 64:
            _POLYLINES.clear()
        pts = path_points(traj)
        seg = np.diff(pts, axis=0)
        lengths = np.hypot(*seg.T)
        cum = np.concatenate([[0.0], np.cumsum(lengths)])
        for arr in (pts, seg, lengths, cum):
            arr.flags.writeable = False  # shared by every caller
        line = _POLYLINES[key] = _Polyline(pts, seg, lengths, cum)
    return line


def reference(traj: Trajectory, now: float) -> tuple[np.ndarray | None, np.ndarray]:
    """(c(t), ċ(t)) in world coordinates; c is None until the trajectory is anchored."""
    if traj.origin is None or traj.t0 is None:
        return None, np.zeros(2)
    return reference_at(traj, reference_time(traj, now))


def reference_at(traj: Trajectory, tau: float) -> tuple[np.ndarray | None, np.ndarray]:
    """(c, ċ) after `tau` seconds of reference motion (a robot's own clock on the path)."""
    if traj.origin is None or traj.t0 is None:
        return None, np.zeros(2)
    pts, seg, lengths, cum = _polyline(traj)
    s = traj.speed * tau
    origin = np.asarray(traj.origin, dtype=float)
    if cum[-1] <= 0.0 or s >= cum[-1]:
        return origin + pts[-1], np.zeros(2)
    k = int(np.searchsorted(cum, s, side="right") - 1)
    k = min(max(k, 0), len(seg) - 1)
    frac = (s - cum[k]) / lengths[k] if lengths[k] > 0 else 0.0
    moving = traj.held_since is None
    velocity = seg[k] / lengths[k] * traj.speed if (moving and lengths[k] > 0) else np.zeros(2)
    return origin + pts[k] + frac * seg[k], velocity


def path_done(traj: Trajectory, tau: float) -> bool:
    """Whether `tau` seconds of reference motion reach the end of the path (anchored only)."""
    if traj.origin is None or traj.t0 is None:
        return False
    return bool(traj.speed * tau >= _polyline(traj).cum[-1])


def path_length(traj: Trajectory) -> float:
    """The path's length (m): its nominal duration is this over its speed."""
    return float(_polyline(traj).cum[-1])


def final_point(traj: Trajectory) -> np.ndarray | None:
    if traj.origin is None:
        return None
    end: np.ndarray = np.asarray(traj.origin, dtype=float) + path_points(traj)[-1]
    return end


def crosstrack_distance(traj: Trajectory, p: np.ndarray) -> float:
    """Distance from p to the reference path (for the cross-track metric)."""
    if traj.origin is None:
        return 0.0
    pts = path_points(traj) + np.asarray(traj.origin)
    a, b = pts[:-1], pts[1:]
    ab = b - a
    denom = np.maximum((ab * ab).sum(1), 1e-12)
    t = np.clip(((p - a) * ab).sum(1) / denom, 0.0, 1.0)
    closest = a + t[:, None] * ab
    return float(np.min(np.hypot(*(closest - p).T)))
