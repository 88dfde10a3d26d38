"""The simulated lab floor: pymunk physics of SCARAB robots and an object, and what their sensors
read of it (the sensor models themselves are swarm/sim/sensors.py).

No I/O: `swarm/world_server.py` serves this over Zenoh, and tests or an in-process runner can
drive it directly. Top-down, no gravity. A robot is an 8 kg disc (the 0.30 m fender) pulled by a
kinematic control body through force- and torque-capped joints, so it tracks (v, ω) like a
differential drive and stalls against a load heavier than its ≈ 55 N of traction. The object
slides on the floor with Coulomb friction μ m g (a pivot and a gear joint to the static body,
force-capped: pymunk has no ground friction in a top-down world)."""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Literal

import numpy as np
import pymunk
from pymunk.autogeometry import convex_decomposition

from swarm.protocol.messages import (
    MOTOR_WATCHDOG_S,
    LaserScan,
    Odometry,
    Pose2D,
    Power,
    RobotTruth,
    TrackedPose,
    TrackerView,
    WorldTruth,
)
from swarm.scenario.shapes import ObjectShape
from swarm.scenario.streams import Streams
from swarm.sim.sensors import SensorSpec, laser_scan, tracked, wrap

G = 9.81

ROBOT_CATEGORY = 0b01
OBJECT_CATEGORY = 0b10


@dataclass(frozen=True)
class RobotSpec:
    """The SCARAB as the simulator builds it (docs/CONTROLLER.md, the robot)."""

    radius: float = 0.15  # fender
    mass: float = 8.0
    traction: float = 55.0  # N: 28.2 kg·cm holding torque / 5 cm wheel radius
    torque: float = 6.0  # N·m cap on turning
    v_max: float = 0.3
    w_max: float = 2.9
    accel_max: float = 1.0  # m/s²
    alpha_max: float = 10.0  # rad/s²
    battery_wh: float = 40.0  # ≈ two hours of experiments
    idle_power_w: float = 15.0
    drive_power_w: float = 20.0  # extra at full speed
    watchdog_s: float = MOTOR_WATCHDOG_S  # the motors stop when no command reached them this long


@dataclass(frozen=True)
class WorldConfig:
    dt: float = 0.05  # control period (s)
    substeps: int = 10
    seed: int = 0
    robot: RobotSpec = field(default_factory=RobotSpec)
    sensors: SensorSpec = field(default_factory=SensorSpec)
    arena: float | None = None  # side of a square walled arena centred on the origin, or open
    collision_slop: float = 0.0005  # m of contact penetration the solver tolerates

    def __post_init__(self) -> None:
        if not (0 < self.dt <= 1.0):
            raise ValueError(f"dt must be in (0, 1] s, got {self.dt}")
        if self.substeps < 1:
            raise ValueError(f"substeps must be >= 1, got {self.substeps}")


@dataclass
class _Robot:
    key: str
    slot: int
    body: pymunk.Body
    shape: pymunk.Circle
    control: pymunk.Body
    rng: np.random.Generator
    v_cmd: float = 0.0
    w_cmd: float = 0.0
    v_act: float = 0.0  # after acceleration limits
    w_act: float = 0.0
    odom: list[float] = field(default_factory=lambda: [0.0, 0.0, 0.0])
    energy_wh: float = 0.0


class World:
    """Robots, one object, optional walls; stepped one control period at a time."""

    def __init__(self, config: WorldConfig, obj: ObjectShape, object_pose: Pose2D) -> None:
        self.config = config
        self.shape = obj
        self.time = 0.0
        self.tick = 0
        self.space = pymunk.Space()
        self.space.gravity = (0.0, 0.0)
        # Chipmunk's default slop (0.1) is meant for pixels: in metres it lets contacts sink 10 cm
        # before being pushed apart. Keep penetration below the 1 mm overlap metric.
        self.space.collision_slop = config.collision_slop
        self.robots: dict[str, _Robot] = {}
        self._slots = 0
        self.streams = Streams(config.seed)
        self._tracker_rng = self.streams.rng("object_tracker")
        self._supervisor_rng = self.streams.rng("supervisor_tracker")
        self.object_body = self._build_object(obj, object_pose)
        if config.arena:
            self._build_walls(config.arena)

    # --- construction ----------------------------------------------------------------------

    def _build_object(self, obj: ObjectShape, pose: Pose2D) -> pymunk.Body:
        body = pymunk.Body()
        # Place the body so the object's reference point (enclosing-circle centre) is at pose.
        ref = obj.centre
        shapes: list[pymunk.Shape] = []
        if obj.hole is not None:  # ring: segments along the mid-line of the wall
            outer = np.hypot(*obj.outline.T).max()
            inner = np.hypot(*obj.hole.T).max()
            mid, half = (outer + inner) / 2, (outer - inner) / 2
            k = len(obj.outline)
            a = np.linspace(0, 2 * math.pi, k, endpoint=False)
            pts = mid * np.c_[np.cos(a), np.sin(a)] - ref
            for i in range(k):
                shapes.append(pymunk.Segment(body, tuple(pts[i]), tuple(pts[(i + 1) % k]), half))
        else:
            line = [tuple(p - ref) for p in obj.outline]
            pieces = convex_decomposition([*line, line[0]], 0.001)
            for piece in pieces:
                shapes.append(pymunk.Poly(body, piece))
        total = sum(_shape_area(s) for s in shapes)
        for s in shapes:
            s.mass = obj.mass * _shape_area(s) / total
            s.friction = 0.6
            s.filter = pymunk.ShapeFilter(categories=OBJECT_CATEGORY)
        body.position = (pose.x, pose.y)
        body.angle = pose.theta
        self.space.add(body, *shapes)
        self._object_shapes = shapes
        # Floor friction: pivot (linear) and gear (angular) joints with capped force, no bias.
        radius_of_gyration = math.sqrt(body.moment / body.mass)
        pivot = pymunk.PivotJoint(self.space.static_body, body, (0, 0), body.center_of_gravity)
        gear = pymunk.GearJoint(self.space.static_body, body, 0.0, 1.0)
        for joint, cap in ((pivot, 1.0), (gear, radius_of_gyration)):
            joint.max_bias = 0.0
            joint.max_force = obj.friction * obj.mass * G * cap
        self.space.add(pivot, gear)
        return body

    def _build_walls(self, side: float) -> None:
        h = side / 2
        corners = [(-h, -h), (h, -h), (h, h), (-h, h)]
        for a, b in zip(corners, corners[1:] + corners[:1], strict=True):
            wall = pymunk.Segment(self.space.static_body, a, b, 0.02)
            wall.friction = 0.6
            self.space.add(wall)

    def add_robot(self, key: str, pose: Pose2D) -> None:
        """Put a robot on the floor; its noise stream depends on the seed and its key only."""
        if key in self.robots:
            raise ValueError(f"robot {key!r} already exists")
        spec = self.config.robot
        body = pymunk.Body(spec.mass, pymunk.moment_for_circle(spec.mass, 0, spec.radius))
        body.position = (pose.x, pose.y)
        body.angle = pose.theta
        shape = pymunk.Circle(body, spec.radius)
        shape.friction = 0.6
        slot = self._slots
        # A group per robot, so its own laser never sees its own fender.
        shape.filter = pymunk.ShapeFilter(group=slot + 1, categories=ROBOT_CATEGORY)
        control = pymunk.Body(body_type=pymunk.Body.KINEMATIC)
        control.position = body.position
        pivot = pymunk.PivotJoint(control, body, (0, 0), (0, 0))
        pivot.max_bias = 0.0
        pivot.max_force = spec.traction
        gear = pymunk.GearJoint(control, body, 0.0, 1.0)
        gear.max_bias = 0.0
        gear.max_force = spec.torque
        self.space.add(body, shape, control, pivot, gear)
        self._slots += 1
        self.robots[key] = _Robot(
            key,
            slot,
            body,
            shape,
            control,
            self.streams.rng("robot_tracker", key),
            odom=[pose.x, pose.y, pose.theta],
        )

    def place_robot(self, key: str, pose: Pose2D) -> None:
        """Teleport a robot (at rest); its odometry restarts at the new pose."""
        r = self.robots[key]
        for body in (r.body, r.control):
            body.position = (pose.x, pose.y)
            body.angle = pose.theta
            body.velocity = (0.0, 0.0)
            body.angular_velocity = 0.0
        r.v_act = r.w_act = r.v_cmd = r.w_cmd = 0.0
        r.odom = [pose.x, pose.y, pose.theta]
        self.space.reindex_shapes_for_body(r.body)

    def remove_robot(self, key: str) -> None:
        robot = self.robots.pop(key)
        self.space.remove(*robot.body.constraints)
        self.space.remove(robot.body, robot.shape, robot.control)

    # --- stepping --------------------------------------------------------------------------

    def set_command(self, key: str, v: float, w: float) -> tuple[float, float]:
        """Saturate (v, ω) to the robot's limits by scaling both, and latch it."""
        if not (math.isfinite(v) and math.isfinite(w)):
            raise ValueError(f"command for {key!r} is not finite: v={v}, w={w}")
        spec = self.config.robot
        scale = min(
            1.0,
            spec.v_max / abs(v) if abs(v) > spec.v_max else 1.0,
            spec.w_max / abs(w) if abs(w) > spec.w_max else 1.0,
        )
        robot = self.robots[key]
        robot.v_cmd, robot.w_cmd = v * scale, w * scale
        return robot.v_cmd, robot.w_cmd

    def step(self) -> None:
        """Advance one control period (in `substeps` physics steps)."""
        cfg = self.config
        h = cfg.dt / cfg.substeps
        spec = cfg.robot
        for _ in range(cfg.substeps):
            dv_max, dw_max = spec.accel_max * h, spec.alpha_max * h
            for r in self.robots.values():
                r.v_act += min(max(r.v_cmd - r.v_act, -dv_max), dv_max)  # acceleration limits
                r.w_act += min(max(r.w_cmd - r.w_act, -dw_max), dw_max)
                heading = r.body.angle
                r.control.velocity = (r.v_act * math.cos(heading), r.v_act * math.sin(heading))
                r.control.angular_velocity = r.w_act
                # Stepper odometry counts commanded steps, so it drifts when the robot stalls.
                r.odom[0] += r.v_act * math.cos(r.odom[2]) * h
                r.odom[1] += r.v_act * math.sin(r.odom[2]) * h
                r.odom[2] += r.w_act * h
                power = spec.idle_power_w + spec.drive_power_w * abs(r.v_act) / spec.v_max
                r.energy_wh += power * h / 3600.0
            self.space.step(h)
        self.time = round(self.time + cfg.dt, 9)
        self.tick += 1

    # --- sensors ---------------------------------------------------------------------------

    def tracker_pose(self, key: str) -> Pose2D:
        """The overhead tracker's noisy pose of a robot's axle centre."""
        r = self.robots[key]
        true = Pose2D(float(r.body.position.x), float(r.body.position.y), float(r.body.angle))
        return self._tracked(true, r.rng)

    def object_observation(self, key: str) -> Pose2D:
        """The tracker's view of the object's reference point, as told to one robot."""
        return self._tracked(self.object_pose(), self.robots[key].rng)

    def object_tracker_pose(self) -> Pose2D:
        """The tracker's one noisy view of the object's reference point per call (for a tracker
        that publishes a single object pose, as the ROS 2 face does)."""
        return self._tracked(self.object_pose(), self._tracker_rng)

    def tracker_view(self) -> TrackerView:
        """What the overhead tracker shows the supervisor this tick: the object's reference point
        and every robot's axle centre, each with the tracker's noise (its own stream)."""
        rng = self._supervisor_rng
        robots = []
        for key in sorted(self.robots):
            body = self.robots[key].body
            p = self._tracked(
                Pose2D(float(body.position.x), float(body.position.y), float(body.angle)), rng
            )
            robots.append(TrackedPose(key, p.x, p.y, p.theta))
        return TrackerView(object=self._tracked(self.object_pose(), rng), robots=robots)

    def _tracked(self, true: Pose2D, rng: np.random.Generator) -> Pose2D:
        return tracked(true, rng, self.config.sensors)

    def odometry(self, key: str) -> Odometry:
        r = self.robots[key]
        return Odometry(r.odom[0], r.odom[1], wrap(r.odom[2]), r.v_act, r.w_act)

    def power(self, key: str) -> Power:
        r = self.robots[key]
        charge = max(0.0, 1.0 - r.energy_wh / self.config.robot.battery_wh)
        return Power(voltage=10.8 + 1.8 * charge, charge=charge)

    def scan(self, key: str) -> LaserScan:
        """A URG-04LX scan by ray casting from the robot's centre (its own fender excluded)."""
        r = self.robots[key]
        return laser_scan(self.space, r.body, r.shape, self.config.sensors, self.time)

    # --- ground truth ----------------------------------------------------------------------

    def object_pose(self) -> Pose2D:
        """The object's reference point (enclosing-circle centre) and heading, exactly."""
        p = self.object_body.position  # the body origin sits at the reference point
        return Pose2D(float(p.x), float(p.y), wrap(float(self.object_body.angle)))

    def robot_truth(self) -> list[RobotTruth]:
        return [
            RobotTruth(
                r.key,
                float(r.body.position.x),
                float(r.body.position.y),
                wrap(float(r.body.angle)),
                r.v_act,
                r.w_act,
            )
            for r in self.robots.values()
        ]

    def robot_positions(self) -> np.ndarray:
        if not self.robots:
            return np.zeros((0, 2))
        return np.array([tuple(r.body.position) for r in self.robots.values()])

    def gaps(self) -> tuple[int, float]:
        """(pairs interpenetrating by > 1 mm, smallest fender-to-fender distance)."""
        return robot_gaps(self.robot_positions(), self.config.robot.radius)

    def object_contacts(self) -> int:
        """Robots touching the object (within 5 mm of its surface)."""
        count = 0
        margin = self.config.robot.radius + 0.005
        centre = self.object_body.position
        reach = self.shape.enclosing_radius + margin
        for r in self.robots.values():
            p = r.body.position
            if (p - centre).length > reach:
                continue
            if any(s.point_query(p).distance < margin for s in self._object_shapes):
                count += 1
        return count

    def truth(
        self,
        clock: Literal["realtime", "lockstep"],
        rejected: dict[str, int] | None = None,
        dropped: list[str] | None = None,
    ) -> WorldTruth:
        """The exact state of the floor (for the judge and displays) with the tracker's view of
        it (for the supervisor's decisions)."""
        overlaps, min_gap = self.gaps()
        return WorldTruth(
            tick=self.tick,
            stamp=self.time,
            clock=clock,
            robots=self.robot_truth(),
            object=self.object_pose(),
            object_contacts=self.object_contacts(),
            overlaps=overlaps,
            min_robot_gap=min_gap,
            rejected=dict(rejected or {}),
            dropped_robots=list(dropped or []),
            tracker=self.tracker_view(),
        )


def _shape_area(s: pymunk.Shape) -> float:
    if isinstance(s, pymunk.Segment):
        return 2 * s.radius * (s.b - s.a).length + math.pi * s.radius**2
    return pymunk.area_for_poly(s.get_vertices())


def robot_gaps(pos: np.ndarray, radius: float, tolerance: float = 0.001) -> tuple[int, float]:
    """(pairs of round robots at `pos` (n×2) interpenetrating by more than `tolerance`, the
    smallest fender-to-fender distance; 1e6 with fewer than two robots)."""
    if len(pos) < 2:
        return 0, 1e6
    d = np.sqrt(((pos[:, None, :] - pos[None, :, :]) ** 2).sum(-1))
    gap = d[np.triu_indices(len(pos), 1)] - 2 * radius
    return int(np.sum(gap < -tolerance)), float(gap.min())
