"""A run recorded as a rosbag2 bag (MCAP) and read back by an independent reader.

`swarm up` records by default; the bag is read with the `mcap` package (not rosbags, which wrote
it): its channels, their ros2msg schemas, the counts and the time order, and one robot state from
the raw channel, its CDR taken apart by hand here, is byte for byte what the agent published.
"""

import struct
import subprocess
import sys
import threading
import time

import msgspec
import pytest
import zenoh
from mcap.reader import make_reader

from swarm.protocol import bus, zenoh_config
from swarm.protocol.messages import RobotState
from swarm.run.processes import free_port

pytestmark = pytest.mark.timeout(240)


def bus_sample(cdr: bytes) -> tuple[str, bytes]:
    """swarm_msgs/msg/BusSample (string key, uint8[] payload) from its CDR bytes, by hand:
    the 4-byte encapsulation header, the string's length (with its NUL) and bytes, padding to 4,
    the sequence's length and bytes."""
    assert cdr[:2] == b"\x00\x01"  # CDR, little-endian
    body = cdr[4:]
    (n,) = struct.unpack_from("<I", body, 0)
    key = body[4 : 4 + n - 1].decode()
    at = 4 + n
    at += -at % 4
    (m,) = struct.unpack_from("<I", body, at)
    return key, bytes(body[at + 4 : at + 4 + m])


def test_swarm_up_leaves_a_bag_that_an_independent_reader_opens(tmp_path):
    port = free_port()
    run = f"rec{port}"
    endpoint = f"tcp/127.0.0.1:{port}"
    heard: list[bytes] = []
    up = subprocess.Popen(
        [
            *(sys.executable, "-m", "swarm", "up", "--robots", "4", "--clock", "lockstep"),
            *("--no-dashboard", "--exit-when-done", "--run", run, "--port", str(port)),
            *("--runs-dir", str(tmp_path), "--duration", "20"),
        ],
        stdout=subprocess.PIPE,
        stderr=subprocess.STDOUT,
    )
    try:
        deadline = time.monotonic() + 20
        session = None
        while session is None and time.monotonic() < deadline:
            try:
                session = zenoh.open(zenoh_config.client_config(endpoint))
            except zenoh.ZError:
                time.sleep(0.2)
        assert session is not None, "no router"
        lock = threading.Lock()

        def on_state(sample: zenoh.Sample) -> None:
            with lock:
                heard.append(bus.payload_of(sample))

        sub = session.declare_subscriber(bus.Keys(run).all_states, on_state)
        out, _ = up.communicate(timeout=200)
        bus.close_quietly(session, sub)
    finally:
        if up.poll() is None:
            up.kill()
            up.wait()
    bag = tmp_path / run / "bag"
    assert (bag / "metadata.yaml").exists(), out.decode(errors="replace")[-2000:]
    (mcap_file,) = bag.glob("*.mcap")
    with open(mcap_file, "rb") as f:
        reader = make_reader(f)
        summary = reader.get_summary()
        assert summary is not None
        topics = {
            c.topic: (summary.schemas[c.schema_id], c.message_encoding)
            for c in summary.channels.values()
        }
        counts = {
            summary.channels[cid].topic: n
            for cid, n in summary.statistics.channel_message_counts.items()
        }
        for topic, msgtype in [
            ("/tf", "tf2_msgs/msg/TFMessage"),
            ("/swarm/markers", "visualization_msgs/msg/MarkerArray"),
            ("/object/pose", "geometry_msgs/msg/PoseStamped"),
            ("/robots/r000/cmd_vel", "geometry_msgs/msg/Twist"),
            ("/swarm/task", "std_msgs/msg/String"),
            ("/swarm/status", "std_msgs/msg/String"),
            ("/swarm/bus", "swarm_msgs/msg/BusSample"),
        ]:
            schema, encoding = topics[topic]
            assert (schema.name, schema.encoding, encoding) == (msgtype, "ros2msg", "cdr"), topic
            assert counts[topic] > 0, topic
        assert counts["/tf"] == counts["/object/pose"] >= 100  # one per truth of 20 s at 20 Hz
        assert {f"/robots/r00{i}/pose" for i in range(4)} <= set(topics)
        assert counts["/swarm/tracking"] > 0  # the Foxglove layout's plots (deploy/foxglove)
        times, states = [], []
        f.seek(0)
        for _, channel, message in make_reader(f).iter_messages(log_time_order=False):
            times.append(message.log_time)
            if channel.topic == "/swarm/bus":
                key, payload = bus_sample(message.data)
                if "/state" in key:
                    states.append(payload)
    assert times == sorted(times), "a bag's messages are written in time order"
    assert states, "no robot state on the raw channel"
    recorded = msgspec.msgpack.decode(states[len(states) // 2], type=RobotState)
    assert recorded.tick > 0
    assert states[len(states) // 2] in set(heard), "the recorded state is not one the agent sent"
