"""Faults and hostile input, with real processes: each promise of docs/RELIABILITY.md tested."""

import math
import re
import threading

import msgspec
import pytest
import zenoh

from swarm import bus
from swarm.inprocess import run_inprocess
from swarm.messages import MotorCommand
from swarm.scenario import Scenario
from tests.fuzzer import Fuzzer
from tests.swarm_run import SwarmRun

pytestmark = [pytest.mark.multiprocess, pytest.mark.timeout(400)]

V_MAX, W_MAX = 0.3, 2.9


@pytest.fixture
def swarm(procs, router, run_id, tmp_path):
    runs = []

    def make(suffix="", **scenario):
        run = SwarmRun(procs, router, run_id + suffix, tmp_path, **scenario)
        runs.append(run)
        return run

    yield make
    for run in runs:
        run.close()


def test_fuzzing_every_key_changes_nothing(swarm, procs, router):
    scenario = dict(
        object="torus",
        robots=4,
        clock="lockstep",
        seed=1,
        duration=300.0,
        trajectory="waypoint",
        goal=[1.0, 0.6],
    )
    expected, _ = run_inprocess(Scenario(**{**scenario, "goal": (1.0, 0.6)}))
    run = swarm(**scenario)
    session = zenoh.open(bus.client_config(router))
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
        "MotorCommand stale",
        "MotorCommand payload too large",
        "WorldCommand invalid",
        "SupervisorAck invalid",
    ):
        assert rejected.get(what, 0) > 0, (what, rejected)
    agent_log = procs.log("agent-r01")
    for pattern in (
        r"dropped SensorFrame on \S+/robot/r01/sensors \((malformed|invalid|stale)",
        r"dropped RobotState on \S+/robot/r0\d/state \((malformed|invalid|stale)",
        r"dropped Task on \S+/task \((malformed|invalid|stale)",
    ):
        assert re.search(pattern, agent_log), pattern
    supervisor_log = procs.log(f"supervisor-{run.run}")
    assert re.search(r"dropped WorldTruth on \S+/world/truth \(stale", supervisor_log)
    assert re.search(r"dropped SupervisorControl on \S+/supervisor/control", supervisor_log)
    lines = agent_log.count("dropped ")
    # At most one line per key and reason per 5 s: 11 keys, 5 reasons.
    assert lines <= 11 * 5 * (data["wall_time"] / 5 + 2), lines
    print(f"fuzz: sent {dict(fuzzer.sent)}; world rejected {rejected}; agent r01 logged {lines}")
