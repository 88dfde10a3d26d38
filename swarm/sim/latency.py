"""The world server's control-latency meter: a frame's send time by tick, and the time from it to
each robot's command for that tick (what `swarm world --latency-report` writes and
benchmarks/ read)."""

from __future__ import annotations

import numpy as np

# Send times are kept for this many ticks: a command for an older frame is not counted.
KEPT_TICKS = 200
MAX_SAMPLES = 1_000_000


class LatencyMeter:
    """Counts only `warmup` s after the first frame, and only while at least `min_robots` robots
    are on the floor (a team that is still joining is not a steady state)."""

    def __init__(self, warmup: float = 3.0, min_robots: int = 0) -> None:
        self.warmup = warmup
        self.min_robots = min_robots
        self.latencies: list[float] = []
        self.frames_sent = 0
        self._sent_at: dict[int, float] = {}
        self._first: float | None = None

    def sent(self, tick: int, frames: int, robots: int, now: float) -> None:
        """`frames` frames of `tick` go out at `now` (monotonic s) with `robots` on the floor."""
        self._first = self._first or now
        self._sent_at.pop(tick - KEPT_TICKS, None)
        if robots >= self.min_robots and now - self._first >= self.warmup:
            self._sent_at[tick] = now
            self.frames_sent += frames

    def heard(self, tick: int, now: float) -> None:
        """A robot's command for `tick` arrived at `now`."""
        sent = self._sent_at.get(tick)
        if sent is not None and len(self.latencies) < MAX_SAMPLES:
            self.latencies.append(now - sent)

    def report(self) -> dict[str, float | int | None]:
        """Tracker sample (frame sent) → the robot's command for it at the world: p50/p99 (ms),
        and delivery (commands matched to a frame / frames sent). Applied at the next step."""
        lat = np.array(self.latencies) * 1e3
        return {
            "frames": self.frames_sent,
            "commands": len(lat),
            "delivery": len(lat) / self.frames_sent if self.frames_sent else None,
            "p50_ms": float(np.percentile(lat, 50)) if len(lat) else None,
            "p99_ms": float(np.percentile(lat, 99)) if len(lat) else None,
        }
