"""What a robot's sensors make of the simulated floor: the overhead tracker's noise and the
URG-04LX laser's ray casting, as pure functions of the world's bodies and a random stream.

`World` (swarm/sim/physics.py) calls them with each robot's own stream, so every robot's noise
is its own and the same for the same seed.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
import pymunk

from swarm.protocol.messages import LaserScan, Pose2D

URG_INCREMENT = 2 * math.pi / 1024  # 0.3515625°
URG_FIRST, URG_FRONT, URG_LAST = 44, 384, 725


@dataclass(frozen=True)
class SensorSpec:
    tracker_sigma_xy: float = 0.025  # m
    tracker_sigma_theta: float = math.radians(5.0)
    laser_beams: int = 61  # of the URG's 682 steps, spread over its 239.77°
    laser_range_min: float = 0.02
    laser_range_max: float = 5.6
    laser_period: float = 0.1  # s (10 Hz)
    laser: bool = True  # off: frames carry no scan (the caging controller reads none)

    def __post_init__(self) -> None:
        if self.tracker_sigma_xy < 0 or self.tracker_sigma_theta < 0:
            raise ValueError("tracker noise must be >= 0")
        if not 2 <= self.laser_beams <= URG_LAST - URG_FIRST + 1:
            raise ValueError(f"laser_beams must be in [2, 682], got {self.laser_beams}")

    def scan_due(self, now: float, last_scan: float) -> bool:
        """Whether this tick's frames carry a scan: the laser is on and a period has passed."""
        return self.laser and now - last_scan >= self.laser_period - 1e-9


def tracked(true: Pose2D, rng: np.random.Generator, spec: SensorSpec) -> Pose2D:
    """The tracker's view of a pose: Gaussian noise on x, y and the heading (one draw of three)."""
    nx, ny, nt = rng.standard_normal(3)
    return Pose2D(
        float(true.x + spec.tracker_sigma_xy * nx),
        float(true.y + spec.tracker_sigma_xy * ny),
        wrap(float(true.theta + spec.tracker_sigma_theta * nt)),
    )


def laser_scan(
    space: pymunk.Space, body: pymunk.Body, shape: pymunk.Shape, spec: SensorSpec, now: float
) -> LaserScan:
    """A URG-04LX scan by ray casting from `body`'s centre, its own `shape` excluded."""
    first = (URG_FIRST - URG_FRONT) * URG_INCREMENT
    last = (URG_LAST - URG_FRONT) * URG_INCREMENT
    angles = np.linspace(first, last, spec.laser_beams)
    origin = body.position
    query = pymunk.ShapeFilter(group=shape.filter.group)
    ranges = []
    ox, oy = origin
    for a in angles:
        heading = body.angle + a
        end = (
            ox + spec.laser_range_max * math.cos(heading),
            oy + spec.laser_range_max * math.sin(heading),
        )
        info = space.segment_query_first(origin, end, 0.0, query)
        dist = spec.laser_range_max if info is None else info.alpha * spec.laser_range_max
        ranges.append(float(dist if dist >= spec.laser_range_min else spec.laser_range_max))
    return LaserScan(
        stamp=now,
        angle_min=float(first),
        angle_max=float(last),
        angle_increment=float(angles[1] - angles[0]),
        range_min=spec.laser_range_min,
        range_max=spec.laser_range_max,
        ranges=ranges,
    )


def wrap(a: float) -> float:
    """An angle in [-π, π)."""
    return (a + math.pi) % (2 * math.pi) - math.pi
