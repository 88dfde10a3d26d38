"""The HAL of a real SCARAB-class robot: its ROS 2 topics reached directly over Zenoh.

The robot (or the world server's `--ros2` face, which speaks the same topics) publishes odometry,
laser scans and battery state; the motion-capture system publishes the robot's and the object's
pose; the HAL sends `cmd_vel`. No ROS installation and no bridge process: `swarm.protocol.ros2`
lays the topics out as rmw_zenoh does (or as zenoh-bridge-ros2dds does, by configuration).

The clock is the tracker's: a frame is made when a fresh robot pose arrives and at least one
control period (in the tracker's time) has passed since the last frame. Safety as on the
hardware: commands saturated to the configured limits; zero velocity on stop, close and error; a
motor watchdog that sends zero when no command came for `watchdog` seconds (and keeps sending it);
a frame only from a pose younger than `pose_timeout`; and an error log that names each topic and
key still silent after `startup_timeout`.
"""

from __future__ import annotations

import logging
import threading
import time
from dataclasses import dataclass
from typing import Any

import zenoh

from swarm.hal.base import RobotHAL
from swarm.protocol import bus
from swarm.protocol import scarab_ros2 as ri
from swarm.protocol.messages import LaserScan, Odometry, Pose2D, Power, SensorFrame
from swarm.protocol.ros2 import COMMAND_QOS, SENSOR_QOS, Node, Subscription
from swarm.protocol.scarab_ros2 import ScarabConfig

log = logging.getLogger("swarm.hal.scarab")

MISSING_LOG_INTERVAL = 10.0


@dataclass
class _Latest:
    value: Any = None
    stamp: float = 0.0  # the message's own time stamp (s)
    received: float = -1e9  # time.monotonic() on arrival
    count: int = 0


class ScarabHAL(RobotHAL):
    """One SCARAB over ROS 2. `key` is the agent's bus key; the robot's ROS namespace defaults
    to it (`ScarabConfig.namespace` overrides)."""

    def __init__(
        self, session: zenoh.Session, keys: bus.Keys, key: str, config: ScarabConfig | None = None
    ) -> None:
        self.session, self.keys, self.key = session, keys, key
        self.config = (config or ScarabConfig()).for_robot(key)
        self.limits = self.config.limits
        cfg, topics = self.config, self.config.topics
        dist = cfg.ros2.distribution
        self._dist = dist
        self._cond = threading.Condition()
        self._latest = {name: _Latest() for name in ("pose", "object", "odom", "scan", "battery")}
        self._frame: SensorFrame | None = None
        self._frame_pose_count = 0
        self._tick = 0
        self._scan_used = 0
        self._started = time.monotonic()
        self._last_missing_log = -1e9
        self._last_cmd = time.monotonic()
        self._moving = False  # the last command sent was not a stop
        self._stopped_by_watchdog = False
        self._closed = threading.Event()
        self.watchdog_stops = 0

        self.node = Node(session, cfg.ros2, self.config.namespace, "swarm_agent")
        self._cmd = self.node.publisher(topics.cmd_vel, ri.TWIST, COMMAND_QOS)
        self._subs: dict[str, Subscription] = {
            "pose": self.node.subscription(topics.pose, ri.POSE_STAMPED, self._on_pose, SENSOR_QOS),
            "object": self.node.subscription(
                topics.object_pose, ri.POSE_STAMPED, self._on_object, SENSOR_QOS
            ),
            "odom": self.node.subscription(topics.odom, ri.ODOMETRY, self._on_odom, SENSOR_QOS),
            "scan": self.node.subscription(topics.scan, ri.LASER_SCAN, self._on_scan, SENSOR_QOS),
            "battery": self.node.subscription(
                topics.battery_state, ri.BATTERY_STATE, self._on_battery, SENSOR_QOS
            ),
        }
        # The swarm membership token (neighbours and the supervisor count on it; the simulator's
        # ROS 2 face puts a body on the floor for it, a real robot is already standing there).
        self._token = session.liveliness().declare_token(keys.alive(key))
        self._watchdog = threading.Thread(target=self._watch, name=f"watchdog-{key}", daemon=True)
        self._watchdog.start()
        log.info(
            "scarab HAL for %s: namespace /%s, %s layout, domain %d; cmd_vel on %s",
            key,
            self.config.namespace,
            cfg.ros2.style,
            cfg.ros2.domain_id,
            self._cmd.key,
        )

    # --- subscriptions (zenoh threads) ----------------------------------------------------------

    def _store(self, name: str, value: Any, stamp: float) -> None:
        with self._cond:
            latest = self._latest[name]
            latest.value, latest.stamp = value, stamp
            latest.received = time.monotonic()
            latest.count += 1
            self._cond.notify_all()

    def _on_pose(self, msg: Any) -> None:
        stamp, pose = ri.pose_from_msg(msg)
        if stamp < 0:
            raise ValueError(f"negative time stamp {stamp}")
        prev = self._latest["pose"]
        if prev.count and stamp < prev.stamp:
            raise ValueError(f"stale pose: stamp {stamp:.3f} < {prev.stamp:.3f}")
        self._store("pose", pose, stamp)

    def _on_object(self, msg: Any) -> None:
        stamp, pose = ri.pose_from_msg(msg)
        self._store("object", pose, stamp)

    def _on_odom(self, msg: Any) -> None:
        self._store("odom", ri.odometry_from_msg(msg), ri.stamp_seconds(msg.header))

    def _on_scan(self, msg: Any) -> None:
        scan = ri.scan_from_msg(msg)
        self._store("scan", scan, scan.stamp)

    def _on_battery(self, msg: Any) -> None:
        self._store("battery", ri.power_from_msg(msg), ri.stamp_seconds(msg.header))

    # --- frames -----------------------------------------------------------------------------------

    def missing(self) -> list[tuple[str, str]]:
        """(topic, key) of every required input that has never arrived."""
        with self._cond:
            return [
                (self._subs[name].topic, self._subs[name].key)
                for name in ("pose", "odom", "battery", "object")
                if self._latest[name].count == 0
            ]

    def _report_missing(self) -> None:
        now = time.monotonic()
        if now - self._started < self.config.startup_timeout:
            return
        if now - self._last_missing_log < MISSING_LOG_INTERVAL:
            return
        silent = self.missing()
        if not silent:
            return
        self._last_missing_log = now
        log.error(
            "robot %s: nothing received after %.1f s on %s; is the robot on, and is its Zenoh "
            "router connected to ours (domain %d, %s layout)?",
            self.key,
            now - self._started,
            "; ".join(f"{topic} (key {key})" for topic, key in silent),
            self.config.ros2.domain_id,
            self.config.ros2.style,
        )

    def _ready(self) -> bool:
        """Lock held: a fresh pose, a period after the last frame's, odometry and power known."""
        pose, odom, battery = self._latest["pose"], self._latest["odom"], self._latest["battery"]
        if pose.count == self._frame_pose_count or odom.count == 0 or battery.count == 0:
            return False
        if time.monotonic() - pose.received > self.config.pose_timeout:
            return False
        if (
            self._frame is not None
            and pose.stamp < self._frame.stamp + self.config.control_period - 1e-6
        ):
            return False
        return True

    def wait_frame(self, timeout: float) -> SensorFrame | None:
        deadline = time.monotonic() + timeout
        with self._cond:
            while not self._ready():
                remaining = deadline - time.monotonic()
                if remaining <= 0:
                    break
                self._cond.wait(min(remaining, 0.5))
            else:
                return self._make_frame()
        self._report_missing()
        return None

    def _make_frame(self) -> SensorFrame:
        """Lock held."""
        cfg = self.config
        pose = self._latest["pose"]
        self.received_at = pose.received
        obj, scan = self._latest["object"], self._latest["scan"]
        now = time.monotonic()
        prev = self._frame
        dt = cfg.control_period if prev is None else pose.stamp - prev.stamp
        object_pose: Pose2D | None = obj.value if now - obj.received <= cfg.pose_timeout else None
        scan_msg: LaserScan | None = None
        if scan.count > self._scan_used and now - scan.received <= cfg.pose_timeout:
            scan_msg, self._scan_used = scan.value, scan.count
        odom: Odometry = self._latest["odom"].value
        power: Power = self._latest["battery"].value
        frame = SensorFrame(
            tick=self._tick,
            stamp=pose.stamp,
            dt=min(10.0, dt if dt > 0 else cfg.control_period),
            pose=pose.value,
            odom=odom,
            power=power,
            object=object_pose,
            scan=scan_msg,
        )
        self._tick += 1
        self._frame, self._frame_pose_count = frame, pose.count
        return frame

    # --- motors -----------------------------------------------------------------------------------

    def set_velocity(self, v: float, w: float) -> tuple[float, float]:
        v, w = self.limits.saturate(v, w)
        self._cmd.publish(ri.twist_msg(v, w, self._dist))
        self._last_cmd = time.monotonic()
        self._moving = v != 0.0 or w != 0.0
        self._stopped_by_watchdog = False
        return v, w

    def _watch(self) -> None:
        """Motor watchdog: no command for `watchdog` s after a motion → zero velocity, repeated
        every half period until the next command."""
        period = self.config.watchdog
        while not self._closed.wait(period / 2):
            if not (self._moving or self._stopped_by_watchdog):
                continue
            if time.monotonic() - self._last_cmd <= period:
                continue
            if not self._stopped_by_watchdog:
                log.warning(
                    "robot %s: no command for %.2f s; motors stopped (watchdog)", self.key, period
                )
                self._stopped_by_watchdog = True
                self.watchdog_stops += 1
            try:
                self._cmd.publish(ri.twist_msg(0.0, 0.0, self._dist))
            except Exception as exc:
                log.debug("watchdog stop not sent: %s", exc)

    def close(self) -> None:
        try:
            self.stop()
        except Exception as exc:
            log.warning("could not send the final stop to %s: %s", self.key, exc)
        self._closed.set()
        self.node.close()
        try:
            self._token.undeclare()
        except Exception as exc:
            log.debug("undeclare failed: %s", exc)
