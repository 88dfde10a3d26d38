"""`swarm up` as an operator uses it: robots added and removed, the object swapped before the
start, and everything stopped by PID when the task ends."""

import json
import signal
import subprocess
import sys
import time

import msgspec
import pytest
import zenoh

from swarm.protocol import bus, zenoh_config
from swarm.protocol.messages import LauncherCommand, SupervisorControl, WorldInfo, encode
from swarm.run.processes import free_port

pytestmark = pytest.mark.timeout(120)


def alive_robots(session: zenoh.Session, keys: bus.Keys) -> set[str]:
    return {
        bus.Keys.robot_of(str(r.ok.key_expr))
        for r in session.liveliness().get(keys.all_alive, timeout=1.0)
        if r.ok is not None
    }


def world_object(session: zenoh.Session, keys: bus.Keys) -> str | None:
    for reply in session.get(keys.world_info, timeout=1.0):
        if reply.ok is not None:
            return msgspec.msgpack.decode(reply.ok.payload.to_bytes(), type=WorldInfo).object_name
    return None


def wait_until(predicate, timeout: float, what: str) -> None:
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        if predicate():
            return
        time.sleep(0.2)
    raise AssertionError(f"timed out waiting for {what}")


def test_operator_adds_removes_robots_and_swaps_the_object(tmp_path):
    port = free_port()
    run = "launch" + str(port)
    up = subprocess.Popen(
        [
            sys.executable,
            "-m",
            "swarm",
            "up",
            "--robots",
            "4",
            "--clock",
            "realtime",
            "--no-dashboard",
            "--wait-start",
            "--run",
            run,
            "--port",
            str(port),
            "--runs-dir",
            str(tmp_path),
        ],
        stdout=subprocess.PIPE,
        stderr=subprocess.STDOUT,
        text=True,
    )
    keys = bus.Keys(run)
    session = None
    try:
        time.sleep(1.0)
        session = zenoh.open(zenoh_config.client_config(f"tcp/127.0.0.1:{port}"))
        wait_until(lambda: len(alive_robots(session, keys)) == 4, 20, "four robots")
        session.put(keys.launcher_control, encode(LauncherCommand(seq=1, action="add")))
        wait_until(lambda: len(alive_robots(session, keys)) == 5, 20, "a fifth robot")
        session.put(keys.launcher_control, encode(LauncherCommand(seq=2, action="remove")))
        wait_until(lambda: len(alive_robots(session, keys)) == 4, 20, "back to four")
        assert world_object(session, keys) == "torus"
        # The L's cage needs six robots: refused, the torus stays; the T's takes four.
        session.put(
            keys.launcher_control, encode(LauncherCommand(seq=3, action="object", object="L"))
        )
        session.put(
            keys.launcher_control, encode(LauncherCommand(seq=4, action="object", object="tee"))
        )
        wait_until(lambda: world_object(session, keys) == "tee", 30, "the T on the floor")
        time.sleep(2.0)  # the new supervisor is up
        session.put(keys.supervisor_control, encode(SupervisorControl(seq=1, flag="abort")))
        out, _ = up.communicate(timeout=40)
        assert "object change refused: scenario: 4 robots on 'L'" in out
        assert "object is now tee" in out
        assert '"phase": "aborted"' in out
    finally:
        _stop(up, session)
    # Nothing left behind: no process on this machine still carries the run's id.
    assert processes_of(run) == []
    assert processes_of(f"tcp/127.0.0.1:{port}") == []  # the router and every client
    logs = {p.stem for p in tmp_path.glob("*/*.log")}
    assert logs >= {"router", "world", "supervisor", "agent-000", "agent-002"}


def _stop(up: subprocess.Popen, session: zenoh.Session | None) -> None:
    """The test's session closed, and `swarm up` stopped as Ctrl-C stops it (by its PID)."""
    if session is not None:
        bus.close_quietly(session)
    if up.poll() is None:
        up.send_signal(signal.SIGINT)
        up.wait(20)


def processes_of(run: str) -> list[int]:
    from pathlib import Path

    pids = []
    for proc in Path("/proc").iterdir():
        if not proc.name.isdigit():
            continue
        try:
            cmdline = (proc / "cmdline").read_bytes().split(b"\0")
        except OSError:
            continue
        if run.encode() in cmdline:
            pids.append(int(proc.name))
    return pids


def test_deployment_examples_are_valid(tmp_path):
    from pathlib import Path

    from swarm.protocol.scarab_ros2 import ScarabConfig
    from swarm.run.host_plan import UpOptions, host_plan, load_host_config
    from swarm.scenario.config import load_scenario

    deploy = Path(__file__).resolve().parents[2] / "deploy"
    assert ScarabConfig.load(deploy / "robot.toml") == ScarabConfig()  # it documents the defaults
    plans = {}
    for path in sorted((deploy / "lab").glob("*.toml")):
        if path.name == "scenario.toml":
            continue
        host = load_host_config(path)
        sc = load_scenario(Path(host.scenario))
        plans[path.stem] = host_plan(UpOptions(), sc, host)
        assert plans[path.stem].run == "lab" and plans[path.stem].agent.hal == "scarab"
        assert Path(plans[path.stem].agent.hal_config) == deploy / "robot.toml"
    assert plans["operator"].roles == ["router", "tracker", "supervisor", "dashboard"]
    assert plans["operator"].connect == "tcp/127.0.0.1:7447"
    assert plans["robot-r01"].robot_keys == ["r01"] and plans["robot-r01"].roles == ["agents"]
    bad = tmp_path / "host.toml"
    bad.write_text('listen_on = ["tcp/127.0.0.1:7447"]\n')
    with pytest.raises(ValueError, match="listen_on"):
        load_host_config(bad)
    bad.write_text('roles = "agents"\n')
    wrong_type = r"host.toml: Expected `array \| null`, got `str` - at `\$.roles`"
    with pytest.raises(ValueError, match=wrong_type):
        load_host_config(bad)


def test_each_process_gets_its_own_credential(tmp_path):
    from swarm.protocol import security
    from swarm.run.host_plan import UpOptions, host_plan, load_host_config
    from swarm.scenario.config import Scenario

    path = tmp_path / "host.toml"
    path.write_text(
        'robot_keys = ["r01", "r02"]\n[tracker]\nsmoothing = 2\n'
        '[security]\nagents = "robot-{key}.toml"\nsupervisor = "/etc/swarm/supervisor.toml"\n'
    )
    plan = host_plan(UpOptions(no_dashboard=True), Scenario(), load_host_config(path))
    assert plan.env("agents", "r02") == {security.ENV: str(tmp_path / "robot-r02.toml")}
    assert plan.env("supervisor") == {security.ENV: "/etc/swarm/supervisor.toml"}
    assert plan.env("world") is None
    assert plan.tracker.smoothing == 2.0  # a TOML integer is a number too
    path.write_text('[security]\nrobots = "x.toml"\n')
    with pytest.raises(ValueError, match="robots"):
        load_host_config(path)


def test_an_operator_pauses_resumes_and_kills_a_robot_and_the_alerts_say_so(tmp_path):
    """Faults on purpose, as the dashboard's buttons ask them: the launcher that runs the robot's
    agent stops, continues and kills it by PID; the supervisor's status carries the alerts and
    faults.json lists what the operator did."""
    from swarm.protocol.messages import TaskStatus

    port = free_port()
    run = "faults" + str(port)
    argv = [sys.executable, "-m", "swarm", "up", "--robots", "5", "--clock", "realtime"]
    argv += ["--no-dashboard", "--no-record", "--run", run, "--port", str(port)]
    argv += ["--runs-dir", str(tmp_path), "--duration", "120"]
    up = subprocess.Popen(argv, stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True)
    keys = bus.Keys(run)
    session = None
    alerts: list[tuple[str, str | None]] = []

    def on_status(sample: zenoh.Sample) -> None:
        status = msgspec.msgpack.decode(bus.payload_of(sample), type=TaskStatus)
        for alert in status.alerts:
            if (alert.kind, alert.robot) not in alerts:
                alerts.append((alert.kind, alert.robot))

    try:
        time.sleep(1.0)
        session = zenoh.open(zenoh_config.client_config(f"tcp/127.0.0.1:{port}"))
        session.declare_subscriber(keys.status, on_status)
        wait_until(lambda: len(alive_robots(session, keys)) == 5, 20, "five robots")
        time.sleep(2.0)
        for seq, action in enumerate(("pause", "resume"), start=1):
            command = LauncherCommand(seq=seq, action=action, robot="r001")
            session.put(keys.launcher_control, encode(command))
            want = ("robot_silent" if action == "pause" else "robot_back", "r001")
            wait_until(lambda want=want: want in alerts, 20, f"the alert {want}")
        kill = LauncherCommand(seq=3, action="kill", robot="r002")
        session.put(keys.launcher_control, encode(kill))
        wait_until(lambda: ("robot_gone", "r002") in alerts, 20, "r002 gone")
        session.put(keys.supervisor_control, encode(SupervisorControl(seq=1, flag="abort")))
        out, _ = up.communicate(timeout=40)
        assert "operator: pause r001" in out and "operator: kill r002" in out
    finally:
        _stop(up, session)
    (faults,) = tmp_path.glob("*/faults.json")
    done = [(f["kind"], f["key"]) for f in json.loads(faults.read_text()) if f["by"] == "operator"]
    assert done == [("pause", "r001"), ("resume", "r001"), ("kill", "r002")]
    assert processes_of(run) == []
