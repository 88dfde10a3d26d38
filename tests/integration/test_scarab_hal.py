"""The SCARAB HAL over real Zenoh against a robot made of ROS 2 publishers in this test."""

import logging
import math
import threading
import time

import pytest

from swarm.hal.scarab import ScarabHAL
from swarm.protocol import bus
from swarm.protocol import scarab_ros2 as ri
from swarm.protocol.messages import Odometry, Pose2D, Power
from swarm.protocol.ros2 import Attachment, Node, Ros2Layout, deserialize, type_hash
from swarm.protocol.scarab_ros2 import ScarabConfig


class FakeRobot:
    """The robot's side of the topics: pose, object, odometry, battery out; cmd_vel in."""

    def __init__(self, session, namespace="r01", layout=None):
        self.node = Node(session, layout or ScarabConfig().ros2, namespace, "fake_base")
        self.pose = self.node.publisher("pose", ri.POSE_STAMPED)
        self.object = self.node.publisher("/object/pose", ri.POSE_STAMPED)
        self.odom = self.node.publisher("odom", ri.ODOMETRY)
        self.battery = self.node.publisher("battery_state", ri.BATTERY_STATE)
        self.cmds: list[tuple[float, float, float]] = []
        self.node.subscription("cmd_vel", ri.TWIST, self._on_cmd)

    def _on_cmd(self, msg):
        self.cmds.append((time.monotonic(), *ri.twist_from_msg(msg)))

    def publish(self, stamp, x=1.0, theta=0.5):
        self.pose.publish(ri.pose_msg(stamp, Pose2D(x, 2.0, theta)))
        self.object.publish(ri.pose_msg(stamp, Pose2D(3.0, 3.0, 0.0)))
        self.odom.publish(ri.odometry_msg(stamp, Odometry(x, 2.0, theta, 0.0, 0.0), "base_link"))
        self.battery.publish(ri.battery_msg(stamp, Power(12.0, 0.8)))


@pytest.fixture
def keys(run_id):
    return bus.Keys(run_id)


def test_the_hal_is_a_node_in_the_ros_graph_and_commands_carry_the_attachment(session, keys):
    samples = []
    sub = session.declare_subscriber("0/r01/cmd_vel/**", samples.append)
    hal = ScarabHAL(session, keys, "r01", ScarabConfig())
    try:
        time.sleep(0.3)
        replies = session.liveliness().get("@ros2_lv/0/**")
        tokens = sorted({str(r.ok.key_expr) for r in replies if r.ok})  # local and routed
        zid = str(session.zid())
        assert f"@ros2_lv/0/{zid}/0/0/NN/%/%r01/swarm_agent" in tokens
        cmd_token = [t for t in tokens if "/MP/" in t]
        assert (
            len(cmd_token) == 1
            and "/%r01%cmd_vel/geometry_msgs::msg::dds_::Twist_/" in (cmd_token[0])
        )
        assert sum("/MS/" in t for t in tokens) == 5
        assert hal.set_velocity(1.0, 0.0) == pytest.approx((0.3, 0.0))  # v_max 0.3
        hal.set_velocity(0.1, 5.8)  # ω over w_max 2.9 → both halved
        deadline = time.monotonic() + 3
        while len(samples) < 2 and time.monotonic() < deadline:
            time.sleep(0.02)
        assert len(samples) >= 2
        key = str(samples[0].key_expr)
        assert key == f"0/r01/cmd_vel/geometry_msgs::msg::dds_::Twist_/{type_hash(ri.TWIST)}"
        seqs = [Attachment.decode(s.attachment.to_bytes()).sequence_number for s in samples[:2]]
        assert seqs == [1, 2]
        stamp = Attachment.decode(samples[0].attachment.to_bytes()).source_timestamp
        assert abs(stamp / 1e9 - time.time()) < 5
        twist = deserialize(samples[1].payload.to_bytes(), ri.TWIST)
        assert (twist.linear.x, twist.angular.z) == pytest.approx((0.05, 2.9))
    finally:
        hal.close()
        sub.undeclare()


def test_silent_topics_are_named_with_their_keys(session, keys, caplog):
    hal = ScarabHAL(session, keys, "r02", ScarabConfig(startup_timeout=0.2))
    try:
        with caplog.at_level(logging.ERROR, logger="swarm.hal.scarab"):
            assert hal.wait_frame(0.5) is None
        text = caplog.text
        assert "/r02/pose (key 0/r02/pose/geometry_msgs::msg::dds_::PoseStamped_/*)" in text
        assert "/r02/odom" in text and "/object/pose" in text and "/r02/battery_state" in text
    finally:
        hal.close()


def test_frames_follow_the_tracker_and_bad_poses_are_dropped(session, keys):
    robot = FakeRobot(session)
    hal = ScarabHAL(session, keys, "r01", ScarabConfig(control_period=0.1))
    try:
        time.sleep(0.3)
        robot.publish(10.0)
        first = hal.wait_frame(2.0)
        assert first is not None and first.stamp == pytest.approx(10.0)
        assert (first.pose.x, first.pose.theta) == pytest.approx((1.0, 0.5))
        assert first.object == Pose2D(3.0, 3.0, 0.0) and first.power.charge == pytest.approx(0.8)
        robot.publish(10.05)  # within one control period: no frame
        assert hal.wait_frame(0.3) is None
        robot.publish(10.1, x=1.1)
        second = hal.wait_frame(2.0)
        assert second is not None and second.tick == first.tick + 1
        assert second.dt == pytest.approx(0.1) and second.pose.x == pytest.approx(1.1)
        bad = ri.pose_msg(10.3, Pose2D(1.0, 2.0, 0.0))
        bad.pose.position.y = math.nan
        robot.pose.publish(bad)
        assert hal.wait_frame(0.3) is None
        assert hal._subs["pose"].rejected == 1
    finally:
        hal.close()
        robot.node.close()


def test_watchdog_and_close_stop_the_motors(session, keys):
    robot = FakeRobot(session, "r03")
    hal = ScarabHAL(session, keys, "r03", ScarabConfig(watchdog=0.3))
    try:
        time.sleep(0.3)
        hal.set_velocity(0.2, 0.0)
        sent = time.monotonic()
        deadline = sent + 3
        while (
            not any(v == 0.0 and t > sent for t, v, _ in robot.cmds) and time.monotonic() < deadline
        ):
            time.sleep(0.02)
        stops = [t for t, v, w in robot.cmds if t > sent and v == 0.0 and w == 0.0]
        assert stops, robot.cmds
        assert 0.25 <= stops[0] - sent <= 1.0
        assert hal.watchdog_stops == 1
    finally:
        n = len(robot.cmds)
        hal.close()
        threading.Event().wait(0.3)
        assert robot.cmds[n:] and robot.cmds[-1][1:] == (0.0, 0.0)
        robot.node.close()


def test_bridge_layout_uses_plain_topic_keys(session, keys):
    layout = Ros2Layout(style="bridge")
    samples = []
    sub = session.declare_subscriber("r06/cmd_vel", samples.append)
    robot = FakeRobot(session, "r06", layout)
    hal = ScarabHAL(session, keys, "r06", ScarabConfig(ros2=layout))
    try:
        time.sleep(0.3)
        robot.publish(5.0)
        frame = hal.wait_frame(2.0)
        assert frame is not None and frame.stamp == pytest.approx(5.0)
        hal.set_velocity(0.1, 0.0)
        deadline = time.monotonic() + 3
        while not samples and time.monotonic() < deadline:
            time.sleep(0.02)
        assert samples and samples[0].attachment is None  # the bridge adds no rmw attachment
        assert deserialize(samples[0].payload.to_bytes(), ri.TWIST).linear.x == pytest.approx(0.1)
        assert not [r for r in session.liveliness().get("@ros2_lv/**") if r.ok]  # no rmw tokens
    finally:
        hal.close()
        robot.node.close()
        sub.undeclare()
