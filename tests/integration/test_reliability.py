"""Faults and hostile input, with real processes: each promise of docs/RELIABILITY.md tested."""

import math
import re
import signal
import threading
import time

import msgspec
import pytest
import zenoh

from swarm.control.modes import Mode
from swarm.protocol import bus, zenoh_config
from swarm.protocol import scarab_ros2 as ri
from swarm.protocol.messages import MotorCommand, SupervisorAck, encode
from swarm.protocol.ros2 import deserialize
from swarm.run.inprocess import run_inprocess
from swarm.run.processes import free_port
from swarm.scenario.config import Scenario
from tests.support.fuzzer import Fuzzer
from tests.support.swarm_run import agent_keys

pytestmark = pytest.mark.timeout(400)

V_MAX, W_MAX = 0.3, 2.9
TORUS_TO_GOAL = {"object": "torus", "trajectory": "waypoint", "goal": [1.0, 0.6], "seed": 1}


def test_fuzzing_every_key_changes_nothing(swarm, procs, router):
    scenario = dict(**TORUS_TO_GOAL, robots=4, clock="lockstep", duration=300.0)
    expected, _ = run_inprocess(Scenario(**{**scenario, "goal": (1.0, 0.6)}), keys=agent_keys(4))
    run = swarm(**scenario)
    session = zenoh.open(zenoh_config.client_config(router))
    fuzzer = Fuzzer(session, run.keys, seed=7)
    commands: list[MotorCommand] = []
    cmd_decoder = msgspec.msgpack.Decoder(MotorCommand)

    def on_cmd(sample):
        payload = sample.payload.to_bytes()
        if payload not in fuzzer.sent_payloads:
            commands.append(cmd_decoder.decode(payload))

    cmd_sub = session.declare_subscriber(run.keys.all_cmds, on_cmd)
    stop = threading.Event()
    spray = threading.Thread(target=fuzzer.run, args=(stop,))
    try:
        run.start(4)
        run.wait_phase({"approach", "surround"}, 60)
        spray.start()
        data = run.wait_report(300)
        stop.set()
        spray.join(5)
        for name, proc in procs.procs.items():
            if name.startswith(("world", "agent")):
                assert proc.poll() is None, f"{name} crashed:\n{procs.log(name)[-2000:]}"
        assert run.supervisor.returncode == 0
    finally:
        stop.set()
        cmd_sub.undeclare()
        fuzzer.close()
        bus.close_quietly(session)
    # Nothing was lost: the very run an undisturbed in-process run gives.
    assert data["success"] and data["overlaps"] == 0
    assert data["t_success"] == pytest.approx(expected["t_success"])
    assert data["mode_regressions"] == expected["mode_regressions"]
    # Every kind was sent, and every real command is finite and within the limits.
    assert set(fuzzer.sent) == {
        "malformed",
        "wrong type",
        "nan",
        "huge",
        "unknown field",
        "out of range",
        "replay",
    }, fuzzer.sent
    assert commands and all(
        math.isfinite(c.v)
        and math.isfinite(c.w)
        and abs(c.v) <= V_MAX + 1e-9
        and abs(c.w) <= W_MAX + 1e-9
        for c in commands
    )
    # Each bad message counted (the world's counts travel in its truth) and logged, rate-limited.
    rejected = run.truth[-1].rejected
    for what in (
        "MotorCommand malformed",
        "MotorCommand invalid",
        "MotorCommand held",  # replays, sent without the HAL's source info (bus.Freshness)
        "MotorCommand payload too large",
        "WorldCommand invalid",
        "SupervisorAck invalid",
    ):
        assert rejected.get(what, 0) > 0, (what, rejected)
    # ... and the robots' own drops reach the report too, added up from their states.
    robots = data["robots_rejected"]
    for kind in ("SensorFrame", "RobotState", "Task"):
        assert any(k.startswith(f"{kind} ") and n > 0 for k, n in robots.items()), (kind, robots)
    agent_log = procs.log("agent-r01")
    for pattern in (
        r"dropped SensorFrame on \S+/robot/r01/sensors \((malformed|invalid|stale)",
        r"dropped RobotState on \S+/robot/r0\d/state \((malformed|invalid|stale|held)",
        r"dropped Task on \S+/task \((malformed|invalid|stale|held)",
    ):
        assert re.search(pattern, agent_log), pattern
    supervisor_log = procs.log(f"supervisor-{run.run}")
    assert re.search(r"dropped WorldTruth on \S+/world/truth \(stale", supervisor_log)
    assert re.search(r"dropped SupervisorControl on \S+/supervisor/control", supervisor_log)
    lines = agent_log.count("dropped ")
    # At most one line per key and reason per 5 s: 11 keys, 5 reasons.
    assert lines <= 11 * 5 * (data["wall_time"] / 5 + 2), lines
    print(f"fuzz: sent {dict(fuzzer.sent)}; world rejected {rejected}; agent r01 logged {lines}")


def test_killed_robots_are_survived(swarm):
    # Six on the tube with the chord rule's n_min = 4 [A7]: killing two during TRANSPORT opens
    # gaps the object could pass through; the four left re-cage and finish.
    run = swarm(
        object="torus",
        robots=6,
        trajectory="linear",
        length=2.0,
        controller={"n_min_rule": "chord"},
        clock="lockstep",
        seed=1,
        duration=300.0,
    )
    run.start(6)
    run.wait_all_in("TRANSPORT", 6, 200)
    killed_at = run.latest_status().stamp
    run.kill_agent("r01")
    run.kill_agent("r04")
    data = run.wait_report(280)
    assert data["success"] and data["overlaps"] == 0, data
    after = [k for k, s in run.states if s.stamp > killed_at + 5.0]
    assert after and not {"r01", "r04"} & set(after)
    print(f"killed 2 of 6 at t={killed_at:.1f} s: success at {data['t_success']:.1f} s")


def test_realtime_faults_hung_robot_router_restart_and_dashboard(swarm, procs, router):
    """Realtime, six robots: the dashboard is killed (nobody notices), a robot hangs (SIGSTOP:
    its token stays until the lease runs out) and the router is killed and restarted. The task
    still succeeds."""
    # One of six hangs mid-transport: with the default spacing the five left can leave a hole the
    # torus slips out of in some runs (issue 33; docs/RELIABILITY.md), which is not what this test
    # is about. The ring's spacing closes it.
    ring = {"spacing_neighbours": "ring"}
    run = swarm(**TORUS_TO_GOAL, robots=6, clock="realtime", duration=400.0, controller=ring)
    run.start(6)
    dashboard = procs.start(
        "dashboard",
        "dashboard",
        "--connect",
        router,
        "--run",
        run.run,
        "--port",
        str(free_port()),
    )
    run.wait_all_in("TRANSPORT", 6, 200)
    dashboard.send_signal(signal.SIGKILL)
    dashboard.wait()

    # A hung robot: neighbours and supervisor drop it when its liveliness lease runs out.
    hung = run.agents["r05"]
    hung.send_signal(signal.SIGSTOP)
    stopped = time.monotonic()
    run.wait_for(
        lambda: (s := run.latest_status()) and s.robots_alive == 5, 5.0, "the hung robot dropped"
    )
    dropped_after = time.monotonic() - stopped
    assert dropped_after <= 2.5, dropped_after  # lease 1.5 s, status every 0.5 s
    with run._lock:
        before = len(run.states)
    time.sleep(1.0)
    with run._lock:
        later = run.states[before:]
    assert later and all("r05" not in (s.i_plus, s.i_minus) for _, s in later)  # neighbours too
    hung.send_signal(signal.SIGKILL)
    hung.wait()

    # The router dies and comes back on the same endpoint.
    procs.procs["router"].send_signal(signal.SIGKILL)
    procs.procs["router"].wait()
    time.sleep(2.0)
    with run._lock:
        n_status, n_states = len(run.status), len(run.states)
    procs.start("router", "router", "--listen", router)
    restarted = time.monotonic()

    def resumed():
        with run._lock:
            robots = {k for k, _ in run.states[n_states:]}
            return len(run.status) > n_status and robots >= {f"r{i:02d}" for i in range(5)}

    run.wait_for(resumed, 10.0, "status and every robot's state after the router restart")
    resumed_after = time.monotonic() - restarted
    assert resumed_after <= 2.0, resumed_after

    data = run.wait_report(300)
    keys = ("reason", "overlaps", "escapes", "mode_regressions", "sim_time")
    assert data["success"] and data["overlaps"] == 0, {k: data.get(k) for k in keys}
    world_log = procs.log(f"world-{run.run}")
    assert "r00 left" not in world_log and "r01 left" not in world_log  # bodies kept
    for name in (f"supervisor-{run.run}", f"world-{run.run}", "agent-r00"):
        assert "Traceback" not in procs.log(name), name
    print(
        f"hung robot dropped after {dropped_after:.2f} s; swarm resumed "
        f"{resumed_after:.2f} s after the router restart; success at {data['t_success']:.1f} s"
    )


def test_world_server_death_stops_motors_and_its_return_ends_the_run_cleanly(swarm, procs):
    """SCARAB HAL over the world's ROS 2 face: when the world dies, every robot's motor watchdog
    sends zero; when a new world comes up, the supervisor ends the run with a clear reason."""
    run = swarm(object="torus", robots=5, clock="realtime", seed=1, duration=400.0)
    twists: dict[str, tuple[float, float, float]] = {}

    def on_twist(sample):
        robot = str(sample.key_expr).split("/")[1]
        msg = deserialize(sample.payload.to_bytes(), ri.TWIST)
        twists[robot] = (time.monotonic(), msg.linear.x, msg.angular.z)

    sub = run.session.declare_subscriber("0/*/cmd_vel/**", on_twist)
    world_args = ["world", *run.common(), "--ros2"]
    procs.start("world", *world_args)
    run.start_supervisor()
    for i in range(5):
        key = f"r{i:02d}"
        run.agents[key] = procs.start(
            f"agent-{key}", "agent", *run.common(), "--key", key, "--hal", "scarab"
        )
    try:
        run.wait_phase({"surround", "transport"}, 120)
        assert any(v != 0.0 for _, v, _ in twists.values())
        procs.procs["world"].send_signal(signal.SIGKILL)
        procs.procs["world"].wait()
        killed = time.monotonic()
        time.sleep(2.0)
        for robot, (t, v, w) in twists.items():
            assert t > killed and (v, w) == (0.0, 0.0), (robot, t - killed, v, w)
        for key, proc in run.agents.items():
            assert proc.poll() is None, key
        assert "motors stopped (watchdog)" in procs.log("agent-r00")

        procs.start("world", *world_args)  # a new world: a new floor
        data = run.wait_report(60)
    finally:
        sub.undeclare()
    assert data["phase"] == "failure" and "world server restarted" in data["reason"], data
    assert run.supervisor.returncode == 0
    for key, proc in run.agents.items():
        assert proc.poll() is None, key
    print(f"world killed: every robot sent zero; the run ended: {data['reason']}")


def test_two_runs_on_one_router_never_meet(swarm):
    """Same robot keys, same seed, one router, at the same time: each run is exactly the run it
    is alone (lockstep makes any cross-talk visible as a different trajectory)."""
    scenario = dict(
        object="torus", robots=4, clock="lockstep", seed=3, duration=50.0, trajectory="sinusoidal"
    )
    alone, _ = run_inprocess(Scenario(**scenario), keys=agent_keys(4))
    runs = [swarm(suffix, **scenario) for suffix in ("a", "b")]
    for run in runs:
        run.start(4)
    reports = [run.wait_report(200) for run in runs]
    for data in reports:
        for key in ("phase", "t_first_closure", "rmse", "mode_regressions", "sim_time"):
            assert data[key] == pytest.approx(alone[key]), key


def test_a_robot_added_mid_task_joins_the_cage(swarm):
    run = swarm(**TORUS_TO_GOAL, robots=6, clock="lockstep", duration=300.0)
    run.start(6)
    run.wait_all_in("TRANSPORT", 6, 200)
    joined_at = run.latest_status().stamp
    run.start_agent("r06")
    data = run.wait_report(280)
    assert data["success"] and data["overlaps"] == 0, data
    modes = {s.mode for k, s in run.states if k == "r06"}
    assert Mode.TRANSPORT in modes, modes  # it found the cage, joined it and carried
    print(f"r06 joined at t={joined_at:.1f} s; success at {data['t_success']:.1f} s")


def test_one_forged_message_takes_no_key_over(swarm, session):
    """With security off, one schema-valid message with a huge counter on each of the keys that
    order by one (the supervisor's ack, a robot's state, the task) changes nothing: each run is
    the run it is undisturbed (bus.Freshness holds the jump until its publisher confirms it)."""
    scenario = dict(
        object="torus", robots=4, clock="lockstep", seed=3, duration=50.0, trajectory="sinusoidal"
    )
    alone, _ = run_inprocess(Scenario(**scenario), keys=agent_keys(4))
    runs = {name: swarm(name, **scenario) for name in ("ack", "state", "task")}
    for run in runs.values():
        run.start(4)
    for run in runs.values():
        run.wait_for(lambda run=run: len(run.states) > 40 and run.tasks, 60, "robots stepping")
    huge = 2**62
    task = runs["task"].tasks[-1]
    forged_task = msgspec.structs.replace(task, seq=huge, flag="abort")
    state = next(s for k, s in runs["state"].states if k == "r01")
    session.put(runs["ack"].keys.supervisor_ack, encode(SupervisorAck(judged=huge, task_seq=1)))
    session.put(runs["state"].keys.state("r01"), encode(msgspec.structs.replace(state, seq=huge)))
    session.put(runs["task"].keys.task, encode(forged_task))
    for name, run in runs.items():
        data = run.wait_report(200)
        for key in ("phase", "t_first_closure", "rmse", "mode_regressions", "sim_time"):
            assert data[key] == pytest.approx(alone[key]), (name, key)
    # The forged state reached the supervisor too, which held it and said so.
    assert runs["state"].wait_report(1)["rejected"].get("RobotState held", 0) >= 1
    # ... and the world's count of the forged ack reached the report.
    assert runs["ack"].wait_report(1)["world_rejected"].get("SupervisorAck held", 0) >= 1
