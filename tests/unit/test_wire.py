"""What travels on the bus is written once (swarm/protocol/wire.py): every key of a run has its
message and QoS in `WIRE`, and no publisher sets a priority or a congestion rule of its own."""

import inspect
import re
from pathlib import Path

import zenoh

from swarm.protocol import messages
from swarm.protocol.wire import WIRE, Keys, qos

ROOT = Path(__file__).resolve().parents[2]
# Not keys of their own: the run's root, wildcards, cell arithmetic, parsing.
NOT_KEYS = {"root", "cell_of", "robot_of", "states_in_cell", "run"}
# ROS 2 topics carry rmw_zenoh's QoS; a replay plays every key back as recorded, lockstep-safe.
OWN_QOS = {"swarm/protocol/wire.py", "swarm/protocol/ros2.py", "swarm/record/replay.py"}


def test_every_key_of_a_run_has_its_message_and_qos_in_the_table():
    members = {
        name
        for name, _ in inspect.getmembers(Keys)
        if not name.startswith("_") and not name.startswith("all_") and name not in NOT_KEYS
    }
    assert members == set(WIRE), members ^ set(WIRE)
    for name, wire in WIRE.items():
        assert wire.message is type(None) or issubclass(wire.message, messages.Message), name


def test_the_congestion_rule_follows_the_clock_where_the_table_says_so():
    assert qos("sensors", lockstep=True)["congestion_control"] == zenoh.CongestionControl.BLOCK
    assert qos("sensors", lockstep=False)["congestion_control"] == zenoh.CongestionControl.DROP
    assert qos("cmd", lockstep=False)["congestion_control"] == zenoh.CongestionControl.BLOCK
    assert qos("status", lockstep=True)["congestion_control"] == zenoh.CongestionControl.DROP
    assert qos("task")["priority"] == zenoh.Priority.REAL_TIME and qos("task")["express"]


def test_no_publisher_sets_its_own_qos():
    pattern = re.compile(r"\b(priority|congestion_control|express)=")
    for folder in ("swarm", "dashboard"):
        for path in sorted((ROOT / folder).rglob("*.py")):
            rel = str(path.relative_to(ROOT))
            if rel in OWN_QOS:
                continue
            for number, line in enumerate(path.read_text().splitlines(), 1):
                assert not pattern.search(line), f"{rel}:{number} sets QoS; use wire.qos()"
