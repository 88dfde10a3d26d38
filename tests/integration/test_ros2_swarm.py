"""A lab rehearsal: the world server plays the lab (robots and motion capture, as ROS 2 topics,
no ground truth of its own), and the rest is deployed as for real robots: agents with the SCARAB
HAL, the tracker bridge making the truth from the motion-capture topics, the supervisor judging
from it. They cage the torus and carry it to the goal."""

import json
import time

import pytest
import zenoh

from swarm.protocol import bus, zenoh_config
from tests.support.swarm_run import toml

pytestmark = pytest.mark.timeout(400)


def ros_graph(endpoint: str) -> set[str]:
    session = zenoh.open(zenoh_config.client_config(endpoint, wait_for_router=False))
    try:
        replies = session.liveliness().get("@ros2_lv/0/**", timeout=2.0)
        return {str(r.ok.key_expr) for r in replies if r.ok is not None}
    finally:
        bus.close_quietly(session)


def test_scarab_agents_cage_and_transport_the_torus_as_in_a_lab(procs, router, run_id, tmp_path):
    scenario = tmp_path / "scenario.toml"
    scenario.write_text(
        toml(
            {
                "object": "torus",
                "robots": 4,
                "clock": "realtime",
                "trajectory": "waypoint",
                "goal": [0.5, 0.3],
                "seed": 1,
                "duration": 300.0,
            }
        )
    )
    common = ["--connect", router, "--run", run_id, "--scenario", str(scenario)]
    procs.start("lab", "world", *common, "--ros2", "--no-truth")
    report = tmp_path / "report.json"
    host = tmp_path / "host.toml"  # the simulated tracker's 2.5 cm noise (swarm/sim/tracker.py)
    host.write_text("[tracker]\nsmoothing = 2.0\n")
    up = procs.start(
        "up",
        "up",
        *common,
        "--roles",
        "tracker,supervisor,agents",
        "--hal",
        "scarab",
        "--host-config",
        str(host),
        "--runs-dir",
        str(tmp_path / "runs"),
        "--report",
        str(report),
    )
    graph: set[str] = set()
    deadline = time.monotonic() + 60
    while time.monotonic() < deadline and up.poll() is None:
        time.sleep(2.0)
        graph = ros_graph(router)
        if sum("/NN/" in t for t in graph) >= 10:  # 4 bases, 4 agents, mocap, truth bridge
            break
    nodes = sorted(t.rsplit("/", 1)[-1] for t in graph if "/NN/" in t)
    assert nodes == ["scarab_base"] * 4 + ["swarm_agent"] * 4 + ["swarm_tracker", "swarm_truth"]
    cmd_pubs = [t for t in graph if "/MP/" in t and "%cmd_vel/" in t]
    assert len(cmd_pubs) == 4 and all("geometry_msgs::msg::dds_::Twist_" in t for t in cmd_pubs)
    assert up.wait(330) == 0, procs.log("up")[-3000:]
    data = json.loads(report.read_text())
    assert data["success"] and data["overlaps"] == 0
    assert data["t_first_closure"] is not None and data["t_all_transport"] is not None
    run_logs = next((tmp_path / "runs").iterdir())
    assert "tracking robot r003" in (run_logs / "tracker.log").read_text()
    assert "ROS 2 face" in procs.log("lab")
