"""The bag a run leaves, without a bus: what `swarm run --record` writes, and what a recorder
does with samples that are not the run's or do not decode."""

import json
from pathlib import Path

import numpy as np
from rosbags.rosbag2 import Reader
from ruamel.yaml import YAML

from swarm.protocol.messages import RobotState, encode
from swarm.record.bag import BUS_SAMPLE, RAW_TOPIC, BagWriter, bus_sample_cdr, typestore
from swarm.record.replay import samples
from swarm.run.inprocess import run_inprocess
from swarm.scenario.config import Scenario

LAYOUT = Path(__file__).resolve().parents[2] / "deploy" / "foxglove" / "swarm.json"


def record(tmp_path: Path, **scenario) -> tuple[Path, dict]:
    bag = tmp_path / "bag"
    writer = BagWriter(bag, "run")
    try:
        results, _ = run_inprocess(
            Scenario(**scenario),
            scans=True,
            tap=lambda key, t, payload: writer.record(key, round(t * 1e9) + 1, payload),
        )
    finally:
        writer.close()
    return bag, results


def test_a_recorded_run_is_a_rosbag2_bag_with_the_standard_topics(tmp_path):
    bag, results = record(tmp_path, object="torus", robots=4, seed=5, duration=8.0)
    meta = YAML(typ="safe").load((bag / "metadata.yaml").read_text())
    meta = meta["rosbag2_bagfile_information"]
    assert meta["storage_identifier"] == "mcap" and meta["version"] == 9
    topics = {t["topic_metadata"]["name"]: t for t in meta["topics_with_message_count"]}
    for name, msgtype in [
        ("/tf", "tf2_msgs/msg/TFMessage"),
        ("/swarm/markers", "visualization_msgs/msg/MarkerArray"),
        ("/robots/r000/scan", "sensor_msgs/msg/LaserScan"),
        ("/robots/r003/cmd_vel", "geometry_msgs/msg/Twist"),
        ("/swarm/task", "std_msgs/msg/String"),
        (RAW_TOPIC, "swarm_msgs/msg/BusSample"),
    ]:
        assert topics[name]["topic_metadata"]["type"] == msgtype
    assert topics["/tf"]["message_count"] == results["ticks"]
    with Reader(bag) as reader:
        (task,) = [c for c in reader.connections if c.topic == "/swarm/task"]
        (_, _, raw) = next(reader.messages(connections=[task]))
        text = typestore().deserialize_cdr(raw, "std_msgs/msg/String").data
    assert json.loads(text)["object"]["d_min"] > 0


def test_the_foxglove_layout_shows_topics_a_bag_has(tmp_path):
    bag, _ = record(tmp_path, object="torus", robots=4, seed=5, duration=3.0)
    with Reader(bag) as reader:
        topics = {c.topic for c in reader.connections}
    layout = json.loads(LAYOUT.read_text())
    named = set()
    for panel in layout["configById"].values():
        named |= set(panel.get("topics", {}))
        named |= {p["value"].split(".")[0] for p in panel.get("paths", [])}
        if "topicPath" in panel:
            named.add(panel["topicPath"])
    live_only = {"/swarm/tracking", "/swarm/status"}  # from a live supervisor's status
    assert named - topics <= live_only, named - topics


def test_a_recorder_keeps_other_runs_out_and_bad_payloads_raw_only(tmp_path):
    bag = tmp_path / "bag"
    writer = BagWriter(bag, "mine")
    state = RobotState(
        seq=1, tick=1, stamp=0.05, x=0, y=0, theta=0, vx=0, vy=0, mode=0, quorum=0, closure=False
    )
    writer.record("swarm/other/robot/r0/state", 1, encode(state))
    writer.record("swarm/mine/replay/position", 2, b"\x00")
    writer.record("swarm/mine/world/truth", 3, b"not msgpack")
    writer.record("swarm/mine/robot/r0/state", 4, encode(state))
    writer.close()
    rows = samples(bag)
    assert [(t, key) for t, key, _ in rows] == [
        (3, "swarm/mine/world/truth"),
        (4, "swarm/mine/robot/r0/state"),
    ]
    assert rows[1][2] == encode(state)
    assert set(writer.counts) == {RAW_TOPIC}  # the bad truth made no /tf


def test_the_hand_written_raw_sample_is_the_cdr_rosbags_writes():
    store = typestore()
    for key, payload in [("k", b""), ("swarm/run/robot/r000/state", b"\x01\x02\x03"), ("ab", b"x")]:
        message = store.types[BUS_SAMPLE](key=key, payload=np.frombuffer(payload, dtype=np.uint8))
        assert bus_sample_cdr(key, payload) == bytes(store.serialize_cdr(message, BUS_SAMPLE))
        back = store.deserialize_cdr(bus_sample_cdr(key, payload), BUS_SAMPLE)
        assert back.key == key and bytes(back.payload) == payload
