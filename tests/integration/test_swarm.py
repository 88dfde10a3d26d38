"""The swarm end to end: real agent, world, supervisor and router processes."""

import json
import math
import re
import signal
import subprocess
import sys
import time

import pytest

from swarm.control.modes import Mode
from swarm.protocol.messages import Trajectory
from swarm.run.inprocess import run_inprocess
from swarm.scenario.config import Scenario
from tests.support.swarm_run import agent_keys

pytestmark = pytest.mark.timeout(300)

LOCKSTEP = {"clock": "lockstep", "seed": 1, "duration": 300.0}


def test_swarm_up_four_robots_carry_the_torus_to_a_waypoint(tmp_path):
    report = tmp_path / "report.json"
    out = subprocess.run(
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
            "1.5,1.0",
            "--clock",
            "lockstep",
            "--seed",
            "1",
            "--duration",
            "300",
            "--no-dashboard",
            "--runs-dir",
            str(tmp_path / "runs"),
            "--report",
            str(report),
        ],
        capture_output=True,
        text=True,
        timeout=280,
    )
    assert report.exists(), out.stdout + out.stderr
    data = json.loads(report.read_text())
    assert data["seed"] == 1 and data["controller"]["length_unit"] == 0.4
    assert data["scenario"]["goal"] == [1.5, 1.0]
    assert data["success"], data
    assert data["overlaps"] == 0
    assert data["t_first_closure"] is not None and data["t_all_transport"] is not None
    assert "phase=" in out.stdout  # the live status table
    assert out.returncode == 0
    # Each agent says, when it stops, what its control steps cost in CPU.
    logs = sorted((tmp_path / "runs").glob("*/agent-*.log"))
    assert len(logs) == 4
    for log in logs:
        assert re.search(r"\d+ control steps; CPU per step .* decide \d+ / \d+", log.read_text())


def test_six_robots_carry_the_l_to_a_waypoint(swarm):
    # Six is the L's n_min by the chord rule (eq 15 says 7): a marginal cage that loses closure
    # now and then, and whose reference point can rest off-centre; the goal correction brings it
    # home. Six on the L take 200-370 s of simulated time on seeds 10-13.
    scenario = {
        "object": "L",
        "robots": 6,
        "trajectory": "waypoint",
        "goal": [1.2, 0.6],
        **{**LOCKSTEP, "seed": 10, "duration": 400.0},
    }
    run = swarm(**scenario)
    run.start(6)
    data = run.wait_report(280)
    assert data["success"], data
    assert data["overlaps"] == 0 and not data["lost"] and data["escapes"] == 0
    assert data["supervisor_pose_source"] == "tracker"
    # What any success must show: closure, then transport (anchored after closure), then the
    # goal held, in that order.
    assert 0 < data["t_first_closure"] <= data["t_all_transport"] <= data["t_success"] <= 400
    assert data["t_success"] >= data["t_first_closure"] + data["t_goal"]
    assert data["t_goal"] > 0 and data["t_goal_nominal"] > 0
    # ... and the same run as the in-process runner makes it from the same seed.
    alone, _ = run_inprocess(
        Scenario(**{**scenario, "goal": (1.2, 0.6)}),
        scans=False,
        keys=agent_keys(6),  # the names this fixture gives its agents
    )
    for key in ("t_success", "t_first_closure", "goal_corrections", "mode_regressions"):
        assert data[key] == alone[key], key


def test_late_robot_gets_the_task_in_realtime(swarm):
    run = swarm(object="torus", robots=0, clock="realtime", seed=2, duration=600.0)
    run.start_world()
    run.start_supervisor()
    time.sleep(2.0)  # the task was broadcast before this robot existed
    run.start_agent("late")
    run.wait_for(
        lambda: any(k == "late" and math.hypot(s.vx, s.vy) > 0.05 for k, s in run.states),
        20,
        "the late robot moving under the task",
    )
    run.wait_for(
        lambda: any(k == "late" and s.mode == Mode.SURROUND for k, s in run.states),
        40,
        "the late robot reaching the cage",
    )


def test_trajectory_change_and_abort(swarm):
    # Seven robots: the turn comes at whatever simulated time this process sees TRANSPORT, and
    # five (the torus's n_min) let the torus out of the turn in some runs, which is not what this
    # test is about.
    run = swarm(object="torus", robots=7, trajectory="waypoint", goal=[3.0, 0.0], **LOCKSTEP)
    run.start(7)
    run.wait_phase({"transport"}, 200)
    # A new goal far enough that the abort lands on the way there, however late this process
    # sees the object turn (lockstep runs many times faster than real time).
    run.control(trajectory=Trajectory(kind="waypoint", goal=(0.0, 4.0), speed=0.05))
    run.wait_for(
        lambda: run.truth and run.truth[-1].object.y > 0.3,
        150,
        "the object heading to the new goal",
    )
    run.control(flag="abort")
    data = run.wait_report(60)
    assert data["phase"] == "aborted"
    stamp = run.truth[-1].stamp
    time.sleep(0.5)
    # Within a period (dt = 0.05 s) of the last ground truth, every robot commands zero.
    late = [s for _, s in run.states if s.stamp >= stamp + 0.1]
    assert late and all(s.vx == 0.0 and s.vy == 0.0 for s in late)


def test_malformed_task_is_rejected_and_the_swarm_keeps_its_task(swarm, procs):
    run = swarm(object="torus", robots=4, trajectory="linear", length=1.0, **LOCKSTEP)
    run.start(4)
    run.wait_phase({"surround", "transport"}, 200)
    for payload in (b"\x01\x02garbage", json.dumps({"seq": 999}).encode()):
        run.session.put(run.keys.task, payload)
    data = run.wait_report(280)
    assert data["success"], data
    assert "dropped Task" in procs.log("agent-r00")


def test_a_restarted_supervisor_picks_up_the_task_in_force(swarm):
    run = swarm(
        object="torus",
        robots=4,
        clock="realtime",
        seed=4,
        trajectory="linear",
        length=3.0,
        duration=600.0,
    )
    run.start(4)
    run.wait_for(
        lambda: run.tasks and run.tasks[-1].trajectory.origin is not None,
        150,
        "transport to begin (the trajectory anchored)",
    )
    anchored = run.tasks[-1].trajectory
    run.supervisor.send_signal(signal.SIGKILL)
    run.supervisor.wait()
    # Without a supervisor the robots keep their task: no new orders, no stop.
    time.sleep(2.0)
    recent = [s for _, s in run.states[-20:]]
    assert any(abs(s.vx) + abs(s.vy) > 0.02 for s in recent)
    run.start_supervisor()
    count = len(run.tasks)
    run.wait_for(lambda: len(run.tasks) > count, 10, "the new supervisor's broadcast")
    resumed = run.tasks[-1].trajectory
    assert (resumed.origin, resumed.t0, resumed.kind) == (
        anchored.origin,
        anchored.t0,
        anchored.kind,
    )
