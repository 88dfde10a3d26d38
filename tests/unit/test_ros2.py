"""ROS 2 over Zenoh: CDR, type hashes, the rmw_zenoh key layout, attachments and tokens."""

import math
import struct

import numpy as np
import pytest

from swarm.protocol import scarab_ros2 as ri
from swarm.protocol.messages import LaserScan, Odometry, Pose2D, Power
from swarm.protocol.ros2 import (
    Attachment,
    Qos,
    Ros2Layout,
    dds_type_name,
    deserialize,
    entity_token,
    node_token,
    resolve,
    serialize,
    type_hash,
)
from swarm.protocol.scarab_ros2 import RobotTopics, ScarabConfig

CDR_LE = b"\x00\x01\x00\x00"


def test_type_hash_matches_the_published_values():
    # REP 2011's RIHS01 as ROS 2 Jazzy publishes it for these types.
    assert type_hash("std_msgs/msg/String") == (
        "RIHS01_df668c740482bbd48fb39d76a70dfd4bd59db1288021743503259e948f6b1a18"
    )
    assert type_hash("geometry_msgs/msg/Twist") == (
        "RIHS01_9c45bf16fe0983d80e3cfe750d6835843d265a9a6c46bd2e609fcddde6fb8d2a"
    )


def test_humble_keys_and_tokens_carry_the_placeholder_hash():
    """rmw_zenoh on Humble has no type hashes (REP 2011 came later): its data keys and tokens
    carry `TypeHashNotSupported`, as the Humble branch's design notes show; publishing there with
    an RIHS01 hash would reach no Humble subscriber."""
    humble = Ros2Layout(distribution="humble")
    assert type_hash(ri.TWIST, "humble") == "TypeHashNotSupported"
    key = humble.topic_key("/r01/cmd_vel", ri.TWIST, type_hash(ri.TWIST, "humble"))
    assert key == "0/r01/cmd_vel/geometry_msgs::msg::dds_::Twist_/TypeHashNotSupported"
    token = entity_token(
        humble, "ab" * 16, 0, 10, "MP", "/", "talker", "/chatter", "std_msgs/msg/String", Qos()
    )
    assert "/std_msgs::msg::dds_::String_/TypeHashNotSupported/" in token
    assert type_hash(ri.TWIST, "rolling").startswith("RIHS01_")
    with pytest.raises(KeyError):
        type_hash("geometry_msgs/msg/NoSuchType", "humble")


def test_twist_cdr_is_byte_exact():
    data = serialize(ri.twist_msg(0.25, -1.5), ri.TWIST)
    assert data == CDR_LE + struct.pack("<6d", 0.25, 0.0, 0.0, 0.0, 0.0, -1.5)


def test_pose_stamped_cdr_is_byte_exact():
    data = serialize(ri.pose_msg(12.5, Pose2D(1.0, -2.0, math.pi / 2), "map"), ri.POSE_STAMPED)
    half = math.sqrt(0.5)
    body = struct.pack("<iI", 12, 500_000_000) + struct.pack("<I", 4) + b"map\x00"
    assert data[:4] == CDR_LE
    assert data[4:20] == body  # 16 bytes: the doubles that follow need no padding
    assert len(data) == 20 + 7 * 8
    assert struct.unpack("<7d", data[20:]) == pytest.approx((1.0, -2.0, 0.0, 0.0, 0.0, half, half))


@pytest.mark.parametrize(
    "msgtype,msg,back",
    [
        (ri.POSE_STAMPED, ri.pose_msg(3.25, Pose2D(0.5, 1.5, -2.0)), ri.pose_from_msg),
        (
            ri.ODOMETRY,
            ri.odometry_msg(1.0, Odometry(1, 2, 0.3, 0.1, -0.2), "base_link"),
            ri.odometry_from_msg,
        ),
        (ri.BATTERY_STATE, ri.battery_msg(2.0, Power(12.5, 0.75)), ri.power_from_msg),
        (ri.TWIST, ri.twist_msg(0.1, 0.2), ri.twist_from_msg),
    ],
)
def test_cdr_round_trips_through_the_library(msgtype, msg, back):
    data = serialize(msg, msgtype)
    assert data[:4] == CDR_LE
    again = deserialize(data, msgtype)
    assert serialize(again, msgtype) == data
    assert back(again) == back(msg)


def test_scan_round_trip_and_no_return_readings():
    scan = LaserScan(1.0, -2.09, 2.09, 0.07, 0.02, 5.6, [0.5, 5.6, 1.25])
    msg = deserialize(serialize(ri.scan_msg(scan, "laser"), ri.LASER_SCAN), ri.LASER_SCAN)
    assert ri.scan_from_msg(msg).ranges == pytest.approx(scan.ranges)
    msg.ranges = np.array([np.inf, np.nan, 0.001], dtype=np.float32)  # REP 117: no returns
    assert ri.scan_from_msg(msg).ranges == pytest.approx([5.6, 5.6, 5.6])


def test_conversions_refuse_what_the_robot_must_not_act_on():
    bad = ri.pose_msg(1.0, Pose2D(0.0, 0.0, 0.0))
    bad.pose.position.x = float("nan")
    with pytest.raises(ValueError, match="pose"):
        ri.pose_from_msg(bad)
    skew = ri.pose_msg(1.0, Pose2D(0.0, 0.0, 0.0))
    skew.pose.orientation.w = 3.0
    with pytest.raises(ValueError, match="quaternion"):
        ri.pose_from_msg(skew)
    with pytest.raises(ValueError, match="cmd_vel"):
        ri.twist_from_msg(ri.twist_msg(float("inf"), 0.0))
    battery = ri.battery_msg(1.0, Power(12.0, 0.5))
    battery.percentage = float("nan")  # "unmeasured" in BatteryState
    assert ri.power_from_msg(battery).charge == 1.0


def test_rmw_zenoh_topic_keys():
    layout = Ros2Layout()
    twist_hash = type_hash(ri.TWIST)
    assert layout.topic_key("/r01/cmd_vel", ri.TWIST, twist_hash) == (
        f"0/r01/cmd_vel/geometry_msgs::msg::dds_::Twist_/{twist_hash}"
    )
    assert Ros2Layout(domain_id=7).topic_key("/object/pose", ri.POSE_STAMPED) == (
        "7/object/pose/geometry_msgs::msg::dds_::PoseStamped_/*"
    )
    assert Ros2Layout(style="bridge").topic_key("/r01/odom", ri.ODOMETRY) == "r01/odom"
    assert dds_type_name("sensor_msgs/msg/LaserScan") == "sensor_msgs::msg::dds_::LaserScan_"
    assert resolve("r01", "scan") == "/r01/scan" and resolve("/r01/", "/object/pose") == (
        "/object/pose"
    )
    for bad in ("relative", "/a//b", "/9lives", "/a/b c"):
        with pytest.raises(ValueError):
            Ros2Layout().topic_key(bad, ri.TWIST)
    with pytest.raises(ValueError, match="domain"):
        Ros2Layout(domain_id=300)


def test_liveliness_tokens_match_rmw_zenoh():
    # The examples in rmw_zenoh's design notes (Jazzy layout), rebuilt.
    layout = Ros2Layout()
    assert node_token(layout, "aac3178e146ba6f1fc6e6a4085e77f21", 0, "/", "listener") == (
        "@ros2_lv/0/aac3178e146ba6f1fc6e6a4085e77f21/0/0/NN/%/%/listener"
    )
    zid = "8b20917502ee955ac4476e0266340d5c"
    token = entity_token(
        layout, zid, 0, 10, "MP", "/", "talker", "/chatter", "std_msgs/msg/String", Qos(depth=7)
    )
    assert token == (
        f"@ros2_lv/0/{zid}/0/10/MP/%/%/talker/%chatter/std_msgs::msg::dds_::String_/"
        "RIHS01_df668c740482bbd48fb39d76a70dfd4bd59db1288021743503259e948f6b1a18/::,7:,:,:,,"
    )
    sensor = entity_token(
        layout,
        zid,
        0,
        3,
        "MS",
        "/r01",
        "swarm_agent",
        "/r01/scan",
        ri.LASER_SCAN,
        Qos("best_effort", 5),
    )
    assert "/MS/%/%r01/swarm_agent/%r01%scan/sensor_msgs::msg::dds_::LaserScan_/" in sensor
    assert sensor.endswith("/2::,5:,:,:,,")


def test_attachment_layout():
    gid = bytes(range(16))
    data = Attachment(5, 1_700_000_000_123_456_789, gid).encode()
    assert len(data) == 33
    assert struct.unpack("<qq", data[:16]) == (5, 1_700_000_000_123_456_789)
    assert data[16] == 16 and data[17:] == gid  # LEB128 length, then the GID
    assert Attachment.decode(data) == Attachment(5, 1_700_000_000_123_456_789, gid)
    for bad in (b"", data[:20], data[:16] + b"\x03abc"):
        with pytest.raises(ValueError):
            Attachment.decode(bad)


def test_scarab_config_from_toml(tmp_path):
    path = tmp_path / "robot.toml"
    path.write_text(
        'control_period = 0.1\n[ros2]\nstyle = "bridge"\ndomain_id = 3\n'
        '[topics]\npose = "/mocap/r7/pose"\n[limits]\nv_max = 0.2\nw_max = 1.0\n'
    )
    cfg = ScarabConfig.load(path).for_robot("r7")
    assert cfg.namespace == "r7" and cfg.control_period == 0.1
    assert cfg.ros2 == Ros2Layout("bridge", 3) and cfg.limits.v_max == 0.2
    assert cfg.topics == RobotTopics(pose="/mocap/r7/pose")
    path.write_text("[topics]\ncmdvel = 'x'\n")
    with pytest.raises(ValueError, match="cmdvel"):
        ScarabConfig.load(path)
    with pytest.raises(ValueError, match="watchdog"):
        ScarabConfig(watchdog=0.0)


def test_the_labelled_attachment_of_jazzy_up_to_0_2_3_is_written_and_both_are_read():
    """rmw_zenoh's attachment before its 2025-04 change: zenoh-ext strings naming each field
    (sequence_number, source_timestamp, source_gid) before it; the GID a length-prefixed buffer.
    Written by hand here from zenoh-ext's format (LEB128 lengths, little-endian int64)."""
    gid = bytes(range(16))

    def text(s: str) -> bytes:
        return bytes([len(s)]) + s.encode()

    by_hand = (
        text("sequence_number") + struct.pack("<q", 5)
        + text("source_timestamp") + struct.pack("<q", 1_700_000_000_123_456_789)
        + text("source_gid") + bytes([16]) + gid
    )  # fmt: skip
    sample = Attachment(5, 1_700_000_000_123_456_789, gid)
    assert sample.encode("labelled") == by_hand
    assert Attachment.decode(by_hand) == Attachment.decode(sample.encode()) == sample
    forged = by_hand.replace(b"source_gid", b"source_gix")
    with pytest.raises(ValueError, match="labels"):
        Attachment.decode(forged)


def test_a_robot_config_chooses_its_distributions_attachment(tmp_path):
    path = tmp_path / "robot.toml"
    path.write_text('[ros2]\ndistribution = "jazzy"\nattachment = "labelled"\n')
    assert ScarabConfig.load(path).ros2.attachment == "labelled"
    assert ScarabConfig().ros2.attachment == "positional"
    path.write_text('[ros2]\nattachment = "map"\n')
    with pytest.raises(ValueError, match="attachment must be positional or labelled"):
        ScarabConfig.load(path)
