"""The world server's ROS 2 face: each simulated robot as the SCARAB's ROS 2 topics.

With `swarm world --ros2`, a robot on the floor is one ROS namespace (its key) with the topics
of `swarm/protocol/scarab_ros2.py`: the world publishes `odom`, `scan`, `battery_state` and the
tracker's `pose` of each robot and of the object, and listens to each robot's `cmd_vel`. So the
SCARAB HAL runs against the physics exactly as against a robot, and ROS 2 tools on a machine that
has them (`RMW_IMPLEMENTATION=rmw_zenoh_cpp`, connected to our router) can watch the simulation.
Time stamps are the simulation's clock (as with `use_sim_time`).
"""

from __future__ import annotations

import itertools
import logging
from collections.abc import Callable
from typing import Any

import zenoh

from swarm.protocol import scarab_ros2 as ri
from swarm.protocol.ros2 import COMMAND_QOS, SENSOR_QOS, Node, Publisher
from swarm.protocol.scarab_ros2 import ScarabConfig
from swarm.sim.physics import World

log = logging.getLogger("swarm.world.ros2")

BATTERY_PERIOD = 1.0  # s, as a base's power board reports


class _RobotTopics:
    def __init__(self, node: Node, topics: ri.RobotTopics, on_cmd: Callable[[Any], None]) -> None:
        self.node = node
        self.pose = node.publisher(topics.pose, ri.POSE_STAMPED, SENSOR_QOS)
        # A relative object topic is a tracker view per robot namespace.
        self.object = (
            None
            if topics.object_pose.startswith("/")
            else node.publisher(topics.object_pose, ri.POSE_STAMPED, SENSOR_QOS)
        )
        self.odom = node.publisher(topics.odom, ri.ODOMETRY, SENSOR_QOS)
        self.scan = node.publisher(topics.scan, ri.LASER_SCAN, SENSOR_QOS)
        self.battery = node.publisher(topics.battery_state, ri.BATTERY_STATE, SENSOR_QOS)
        self.cmd = node.subscription(topics.cmd_vel, ri.TWIST, on_cmd, COMMAND_QOS)
        self.battery_sent = -1e9


class Ros2Face:
    """ROS 2 topics for every robot of one `World` (realtime clock only)."""

    def __init__(
        self,
        session: zenoh.Session,
        config: ScarabConfig,
        on_cmd: Callable[[str, float, float], None],
    ) -> None:
        self.session, self.config, self.on_cmd = session, config, on_cmd
        self.dist = config.ros2.distribution
        self.robots: dict[str, _RobotTopics] = {}
        self.tracker = Node(session, config.ros2, "/", "swarm_tracker")
        self._object: Publisher | None = None
        if config.topics.object_pose.startswith("/"):
            self._object = self.tracker.publisher(
                config.topics.object_pose, ri.POSE_STAMPED, SENSOR_QOS
            )
        self._seq = itertools.count(1)
        log.info(
            "ROS 2 face: %s layout, domain %d; object pose on %s",
            config.ros2.style,
            config.ros2.domain_id,
            self._object.key if self._object else f"<robot>/{config.topics.object_pose}",
        )

    def add(self, robot: str) -> None:
        if robot in self.robots:
            return
        node = Node(self.session, self.config.ros2, robot, "scarab_base")

        def on_cmd(msg: Any) -> None:
            v, w = ri.twist_from_msg(msg)  # ValueError: counted and logged by the subscription
            self.on_cmd(robot, v, w)

        self.robots[robot] = _RobotTopics(node, self.config.topics, on_cmd)
        log.info("ROS 2 face: robot %s on %s", robot, self.robots[robot].cmd.key)

    def remove(self, robot: str) -> None:
        topics = self.robots.pop(robot, None)
        if topics is not None:
            topics.node.close()

    def rejected(self) -> dict[str, int]:
        return {
            f"cmd_vel {robot}": t.cmd.rejected for robot, t in self.robots.items() if t.cmd.rejected
        }

    def publish(self, world: World, with_scan: bool) -> None:
        """This tick's tracker poses, odometry, battery states and (with `with_scan`) scans."""
        stamp, dist = world.time, self.dist
        object_pose = ri.pose_msg(stamp, world.object_tracker_pose(), "map", dist)
        if self._object is not None:
            self._object.publish(object_pose)
        for robot, topics in list(self.robots.items()):
            if robot not in world.robots:
                continue
            topics.pose.publish(ri.pose_msg(stamp, world.tracker_pose(robot), "map", dist))
            if topics.object is not None:
                topics.object.publish(object_pose)
            topics.odom.publish(ri.odometry_msg(stamp, world.odometry(robot), "base_link", dist))
            if stamp - topics.battery_sent >= BATTERY_PERIOD - 1e-9:
                topics.battery_sent = stamp
                topics.battery.publish(ri.battery_msg(stamp, world.power(robot), dist))
            if with_scan:
                topics.scan.publish(ri.scan_msg(world.scan(robot), "laser", dist))

    def close(self) -> None:
        for robot in list(self.robots):
            self.remove(robot)
        self.tracker.close()
