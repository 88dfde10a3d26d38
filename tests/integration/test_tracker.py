"""The tracker bridge: motion-capture poses over ROS 2 become the run's ground truth."""

import threading
import time

import msgspec
import pytest

from swarm.protocol import bus
from swarm.protocol import scarab_ros2 as ri
from swarm.protocol.messages import Pose2D, WorldInfo, WorldTruth
from swarm.protocol.ros2 import Node
from swarm.protocol.scarab_ros2 import ScarabConfig
from swarm.sim.tracker import TrackerBridge


def test_tracked_robots_and_object_become_world_truth(session, run_id):
    keys = bus.Keys(run_id)
    info = WorldInfo(object_name="torus", outline=[(0.0, 0.0), (1.0, 0.0), (0.0, 1.0)])
    bridge = TrackerBridge(session, keys, ScarabConfig(), info, rate=20.0)
    truths: list[WorldTruth] = []
    dec = msgspec.msgpack.Decoder(WorldTruth)
    sub = session.declare_subscriber(
        keys.truth, lambda s: truths.append(dec.decode(s.payload.to_bytes()))
    )
    mocap = Node(session, ScarabConfig().ros2, "/", "mocap")
    pubs = {k: mocap.publisher(f"/{k}/pose", ri.POSE_STAMPED) for k in ("ra", "rb", "rc")}
    obj = mocap.publisher("/object/pose", ri.POSE_STAMPED)
    tokens = [session.liveliness().declare_token(keys.alive(k)) for k in ("ra", "rb")]
    stop = threading.Event()
    thread = threading.Thread(target=bridge.run, args=(stop,))
    thread.start()
    try:
        time.sleep(0.5)  # the bridge subscribes to ra's and rb's poses, not rc's (no agent)
        for i in range(20):
            t = 100.0 + 0.05 * i
            obj.publish(ri.pose_msg(t, Pose2D(1.0, 1.0, 0.2)))
            pubs["ra"].publish(ri.pose_msg(t, Pose2D(0.0, 0.0, 0.0)))
            pubs["rb"].publish(ri.pose_msg(t, Pose2D(0.2, 0.0, 0.0)))  # fenders 0.15: overlap
            pubs["rc"].publish(ri.pose_msg(t, Pose2D(5.0, 5.0, 0.0)))
            time.sleep(0.05)
        time.sleep(0.2)
        last = truths[-1]
        assert [r.key for r in last.robots] == ["ra", "rb"]
        assert last.object == Pose2D(1.0, 1.0, pytest.approx(0.2))
        assert last.stamp == pytest.approx(100.95) and last.clock == "realtime"
        assert last.overlaps == 1 and last.min_robot_gap == pytest.approx(-0.1)
        replies = list(session.get(keys.world_info, timeout=1.0))
        got = msgspec.msgpack.decode(replies[0].ok.payload.to_bytes(), type=WorldInfo)
        assert got.object_name == "torus"
    finally:
        stop.set()
        thread.join(5)
        for token in tokens:
            token.undeclare()
        mocap.close()
        sub.undeclare()


def test_smoothing_averages_the_object_over_its_window(session, run_id):
    info = WorldInfo(object_name="torus", outline=[(0.0, 0.0), (1.0, 0.0), (0.0, 1.0)])
    bridge = TrackerBridge(session, bus.Keys(run_id), ScarabConfig(), info, smoothing=0.5)
    try:
        for i, x in enumerate([1.0, 1.2, 0.8, 1.0]):
            bridge._on_object(ri.pose_msg(10.0 + 0.1 * i, Pose2D(x, 0.0, 0.0)))
        assert bridge.truth().object.x == pytest.approx(1.0)
        bridge._on_object(ri.pose_msg(11.0, Pose2D(2.0, 0.0, 0.0)))  # the others are too old
        assert bridge.truth().object.x == pytest.approx(2.0)
    finally:
        bridge.node.close()
    with pytest.raises(ValueError, match="smoothing"):
        TrackerBridge(session, bus.Keys(run_id), ScarabConfig(), info, smoothing=-1.0)
