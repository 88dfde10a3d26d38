"""The SCARAB's ROS 2 interface: its topics, and their messages as the HAL's messages.

One robot is one ROS namespace with `cmd_vel` (geometry_msgs/msg/Twist, to the robot), `odom`
(nav_msgs/msg/Odometry), `scan` (sensor_msgs/msg/LaserScan, the Hokuyo) and `battery_state`
(sensor_msgs/msg/BatteryState); the motion-capture system publishes the robot's pose and the
object's (geometry_msgs/msg/PoseStamped). Relative names resolve in the robot's namespace.

Both ends use this module: the SCARAB HAL (`swarm/hal/scarab.py`) and the world server's ROS 2
face, so the simulator speaks exactly what the robot speaks. Conversions from ROS raise
ValueError on content the HAL must not act on (NaN pose, out-of-range values).
"""

from __future__ import annotations

import math
import tomllib
from dataclasses import dataclass, field, fields, replace
from pathlib import Path
from typing import Any

import numpy as np

from swarm.protocol.messages import LaserScan, MotorLimits, Odometry, Pose2D, Power
from swarm.protocol.ros2 import Ros2Layout, message

TWIST = "geometry_msgs/msg/Twist"
ODOMETRY = "nav_msgs/msg/Odometry"
LASER_SCAN = "sensor_msgs/msg/LaserScan"
BATTERY_STATE = "sensor_msgs/msg/BatteryState"
POSE_STAMPED = "geometry_msgs/msg/PoseStamped"

COORDINATE_LIMIT = 1e4  # m, as the bus messages bound them
SPEED_LIMIT = 100.0


@dataclass(frozen=True)
class RobotTopics:
    """Topic names (relative ones resolve in the robot's namespace)."""

    cmd_vel: str = "cmd_vel"
    odom: str = "odom"
    scan: str = "scan"
    battery_state: str = "battery_state"
    pose: str = "pose"  # the tracker's pose of this robot
    object_pose: str = "/object/pose"  # the tracker's pose of the object's reference point


@dataclass(frozen=True)
class ScarabConfig:
    """Everything that points an agent at one robot; read from a TOML file (`load`)."""

    namespace: str = ""  # the robot's ROS namespace; empty: the agent's key
    ros2: Ros2Layout = field(default_factory=Ros2Layout)
    topics: RobotTopics = field(default_factory=RobotTopics)
    limits: MotorLimits = field(default_factory=MotorLimits)
    control_period: float = 0.05  # s: a frame per fresh tracker pose, at most this often
    watchdog: float = 0.5  # s without a command → the HAL sends zero velocity
    pose_timeout: float = 0.5  # s: an older tracker pose is no pose (no frame, motors stop)
    startup_timeout: float = 5.0  # s to wait for each topic before saying which one is missing

    def __post_init__(self) -> None:
        for name in ("control_period", "watchdog", "pose_timeout", "startup_timeout"):
            value = getattr(self, name)
            if not (math.isfinite(value) and 0.0 < value <= 60.0):
                raise ValueError(f"scarab config: {name} must be in (0, 60] s, got {value}")
        if not (0 < self.limits.v_max <= 5.0 and 0 < self.limits.w_max <= 50.0):
            raise ValueError(f"scarab config: limits out of range: {self.limits}")

    @classmethod
    def load(cls, path: str | Path, **overrides: Any) -> ScarabConfig:
        """Read `[ros2]`, `[topics]`, `[limits]` tables and top-level keys; unknown keys are an
        error that names them."""
        data = tomllib.loads(Path(path).read_text())
        return cls.from_dict(data, where=str(path), **overrides)

    @classmethod
    def from_dict(
        cls, data: dict[str, Any], where: str = "config", **overrides: Any
    ) -> ScarabConfig:
        data = {**data, **{k: v for k, v in overrides.items() if v is not None}}
        tables = {"ros2": Ros2Layout, "topics": RobotTopics, "limits": MotorLimits}
        known = {f.name for f in fields(cls)}
        unknown = sorted(set(data) - known)
        if unknown:
            raise ValueError(f"{where}: unknown keys {unknown} (known: {sorted(known)})")
        kwargs: dict[str, Any] = {}
        for key, value in data.items():
            if key in tables:
                if isinstance(value, tables[key]):
                    kwargs[key] = value
                    continue
                allowed = {f.name for f in fields(tables[key])}
                bad = sorted(set(value) - allowed)
                if bad:
                    raise ValueError(
                        f"{where}: unknown keys {bad} in [{key}] (known: {sorted(allowed)})"
                    )
                kwargs[key] = tables[key](**value)
            else:
                kwargs[key] = float(value) if key != "namespace" else str(value)
        return cls(**kwargs)

    def for_robot(self, key: str) -> ScarabConfig:
        """This configuration with the namespace defaulted to the agent's key."""
        return self if self.namespace else replace(self, namespace=key)


# --- ROS → HAL ---------------------------------------------------------------------------------


def stamp_seconds(header: Any) -> float:
    return float(header.stamp.sec) + 1e-9 * float(header.stamp.nanosec)


def yaw_of(q: Any) -> float:
    """Heading (rotation about z) of a unit quaternion."""
    return math.atan2(2.0 * (q.w * q.z + q.x * q.y), 1.0 - 2.0 * (q.y * q.y + q.z * q.z))


def _finite(what: str, *values: float, limit: float = COORDINATE_LIMIT) -> None:
    for v in values:
        if not (math.isfinite(v) and abs(v) <= limit):
            raise ValueError(f"{what} is not finite or out of range: {values}")


def pose_from_msg(msg: Any) -> tuple[float, Pose2D]:
    """PoseStamped → (stamp s, planar pose)."""
    p, q = msg.pose.position, msg.pose.orientation
    _finite("pose", p.x, p.y, q.x, q.y, q.z, q.w)
    if abs(q.x * q.x + q.y * q.y + q.z * q.z + q.w * q.w - 1.0) > 0.05:
        raise ValueError(f"pose orientation is not a unit quaternion: {q}")
    return stamp_seconds(msg.header), Pose2D(float(p.x), float(p.y), yaw_of(q))


def odometry_from_msg(msg: Any) -> Odometry:
    p, q = msg.pose.pose.position, msg.pose.pose.orientation
    v, w = msg.twist.twist.linear.x, msg.twist.twist.angular.z
    _finite("odometry pose", p.x, p.y, q.x, q.y, q.z, q.w)
    _finite("odometry twist", v, w, limit=SPEED_LIMIT)
    return Odometry(float(p.x), float(p.y), yaw_of(q), float(v), float(w))


def scan_from_msg(msg: Any) -> LaserScan:
    """LaserScan → the HAL's scan. REP 117: NaN, ±inf and out-of-limits readings mean no return,
    which the HAL reports as `range_max`."""
    _finite("scan angles", msg.angle_min, msg.angle_max, msg.angle_increment, limit=1e3)
    _finite("scan limits", msg.range_min, msg.range_max, limit=1e6)
    ranges = np.asarray(msg.ranges, dtype=np.float64)
    no_return = ~np.isfinite(ranges) | (ranges < msg.range_min) | (ranges > msg.range_max)
    ranges = np.where(no_return, msg.range_max, ranges)
    return LaserScan(
        stamp=max(0.0, stamp_seconds(msg.header)),
        angle_min=float(msg.angle_min),
        angle_max=float(msg.angle_max),
        angle_increment=float(msg.angle_increment),
        range_min=float(msg.range_min),
        range_max=float(msg.range_max),
        ranges=ranges.tolist(),
    )


def power_from_msg(msg: Any) -> Power:
    """BatteryState → voltage and charge. An unmeasured percentage (NaN, per the message's
    definition) is reported as full charge; a NaN voltage is an error."""
    _finite("battery voltage", msg.voltage, limit=100.0)
    charge = float(msg.percentage) if math.isfinite(msg.percentage) else 1.0
    return Power(voltage=max(0.0, float(msg.voltage)), charge=min(1.0, max(0.0, charge)))


def twist_from_msg(msg: Any) -> tuple[float, float]:
    """Twist → (v, ω); non-finite components are a ValueError (never a motion)."""
    v, w = float(msg.linear.x), float(msg.angular.z)
    _finite("cmd_vel", v, w, limit=SPEED_LIMIT)
    return v, w


# --- HAL → ROS ---------------------------------------------------------------------------------


def _header(stamp: float, frame_id: str, distribution: str) -> Any:
    sec = math.floor(stamp)
    nanosec = min(999_999_999, round((stamp - sec) * 1e9))
    time_msg = message("builtin_interfaces/msg/Time", distribution, sec=int(sec), nanosec=nanosec)
    return message("std_msgs/msg/Header", distribution, stamp=time_msg, frame_id=frame_id)


def _quaternion(yaw: float, distribution: str) -> Any:
    return message(
        "geometry_msgs/msg/Quaternion",
        distribution,
        x=0.0,
        y=0.0,
        z=math.sin(yaw / 2.0),
        w=math.cos(yaw / 2.0),
    )


def _point(x: float, y: float, distribution: str) -> Any:
    return message("geometry_msgs/msg/Point", distribution, x=float(x), y=float(y), z=0.0)


def _vector(x: float, z: float, distribution: str) -> Any:
    return message("geometry_msgs/msg/Vector3", distribution, x=float(x), y=0.0, z=float(z))


def twist_msg(v: float, w: float, distribution: str = "jazzy") -> Any:
    return message(
        TWIST,
        distribution,
        linear=_vector(v, 0.0, distribution),
        angular=_vector(0.0, w, distribution),
    )


def pose_msg(stamp: float, pose: Pose2D, frame_id: str = "map", distribution: str = "jazzy") -> Any:
    body = message(
        "geometry_msgs/msg/Pose",
        distribution,
        position=_point(pose.x, pose.y, distribution),
        orientation=_quaternion(pose.theta, distribution),
    )
    return message(
        POSE_STAMPED, distribution, header=_header(stamp, frame_id, distribution), pose=body
    )


def odometry_msg(
    stamp: float, odom: Odometry, child_frame_id: str, distribution: str = "jazzy"
) -> Any:
    pose = message(
        "geometry_msgs/msg/Pose",
        distribution,
        position=_point(odom.x, odom.y, distribution),
        orientation=_quaternion(odom.theta, distribution),
    )
    twist = twist_msg(odom.v, odom.w, distribution)
    zeros = np.zeros(36, dtype=np.float64)
    return message(
        ODOMETRY,
        distribution,
        header=_header(stamp, "odom", distribution),
        child_frame_id=child_frame_id,
        pose=message(
            "geometry_msgs/msg/PoseWithCovariance", distribution, pose=pose, covariance=zeros
        ),
        twist=message(
            "geometry_msgs/msg/TwistWithCovariance", distribution, twist=twist, covariance=zeros
        ),
    )


def scan_msg(scan: LaserScan, frame_id: str, distribution: str = "jazzy") -> Any:
    return message(
        LASER_SCAN,
        distribution,
        header=_header(scan.stamp, frame_id, distribution),
        angle_min=scan.angle_min,
        angle_max=scan.angle_max,
        angle_increment=scan.angle_increment,
        time_increment=0.0,
        scan_time=0.1,
        range_min=scan.range_min,
        range_max=scan.range_max,
        ranges=np.asarray(scan.ranges, dtype=np.float32),
        intensities=np.zeros(0, dtype=np.float32),
    )


def battery_msg(stamp: float, power: Power, distribution: str = "jazzy") -> Any:
    nan = float("nan")
    return message(
        BATTERY_STATE,
        distribution,
        header=_header(stamp, "", distribution),
        voltage=power.voltage,
        temperature=nan,
        current=nan,
        charge=nan,
        capacity=nan,
        design_capacity=nan,
        percentage=power.charge,
        power_supply_status=2,  # DISCHARGING
        power_supply_health=0,
        power_supply_technology=2,  # LION
        present=True,
        cell_voltage=np.zeros(0, dtype=np.float32),
        cell_temperature=np.zeros(0, dtype=np.float32),
        location="",
        serial_number="",
    )
