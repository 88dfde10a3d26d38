"""Agents with the SCARAB HAL cage and carry the torus in the world server's ROS 2 face."""

import json
import subprocess
import sys
import time

import pytest
import zenoh

from swarm import bus
from tests.conftest import free_port

pytestmark = [pytest.mark.multiprocess, pytest.mark.timeout(400)]


def ros_graph(endpoint: str) -> set[str]:
    session = zenoh.open(bus.client_config(endpoint, wait_for_router=False))
    try:
        replies = session.liveliness().get("@ros2_lv/0/**", timeout=2.0)
        return {str(r.ok.key_expr) for r in replies if r.ok is not None}
    finally:
        bus.close_quietly(session)


def test_scarab_agents_cage_and_transport_the_torus_over_ros2(tmp_path):
    port = free_port()
    endpoint = f"tcp/127.0.0.1:{port}"
    report = tmp_path / "report.json"
    up = subprocess.Popen(
        [
            sys.executable,
            "-m",
            "swarm",
            "up",
            "--robots",
            "4",
            "--object",
            "torus",
            "--trajectory",
            "waypoint",
            "--goal",
            "1.0,0.6",
            "--clock",
            "realtime",
            "--seed",
            "1",
            "--duration",
            "300",
            "--hal",
            "scarab",
            "--no-dashboard",
            "--port",
            str(port),
            "--run",
            f"ros{port}",
            "--runs-dir",
            str(tmp_path / "runs"),
            "--report",
            str(report),
        ],
        stdout=subprocess.PIPE,
        stderr=subprocess.STDOUT,
        text=True,
    )
    try:
        graph: set[str] = set()
        deadline = time.monotonic() + 60
        while time.monotonic() < deadline and up.poll() is None:
            time.sleep(2.0)
            graph = ros_graph(endpoint)
            if sum("/NN/" in t for t in graph) >= 9:  # 4 bases, 4 agents, the tracker
                break
        nodes = {t.rsplit("/", 1)[-1] for t in graph if "/NN/" in t}
        assert nodes == {"scarab_base", "swarm_agent", "swarm_tracker"}, graph
        cmd_pubs = [t for t in graph if "/MP/" in t and "%cmd_vel/" in t]
        assert len(cmd_pubs) == 4 and all("geometry_msgs::msg::dds_::Twist_" in t for t in cmd_pubs)
        assert any("/MP/" in t and "%object%pose/" in t for t in graph)
        out, _ = up.communicate(timeout=330)
    finally:
        if up.poll() is None:
            up.terminate()
            up.wait(30)
    data = json.loads(report.read_text())
    assert data["success"], out[-3000:]
    assert data["overlaps"] == 0
    assert data["t_first_closure"] is not None and data["t_all_transport"] is not None
    world_log = next((tmp_path / "runs").glob("*/world.log")).read_text()
    assert "ROS 2 face" in world_log
    assert up.returncode == 0
