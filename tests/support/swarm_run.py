"""A swarm of real processes for end-to-end tests, with handles to watch and poke it."""

from __future__ import annotations

import json
import signal
import threading
import time
from pathlib import Path
from typing import Any

import msgspec
import zenoh

from swarm.protocol import bus, zenoh_config
from swarm.protocol.messages import (
    RobotState,
    SupervisorControl,
    Task,
    TaskStatus,
    WorldTruth,
    encode,
)
from tests.support.procs import Procs


def toml_value(v: Any) -> str:
    """A TOML literal for scenario values (JSON's scalars and arrays are TOML's too)."""
    if isinstance(v, dict):
        return "{ " + ", ".join(f"{k} = {toml_value(x)}" for k, x in v.items()) + " }"
    return json.dumps(v)


def toml(data: dict[str, Any]) -> str:
    """A flat TOML file (scenario or deployment) of top-level keys."""
    return "".join(f"{k} = {toml_value(v)}\n" for k, v in data.items())


def swarm_up_report(
    scenario: Path, runs: Path, duration: float, timeout: float
) -> tuple[dict[str, Any], str, str]:
    """`swarm up --scenario FILE` in real time on a free port (no dashboard, no bag), to its end:
    (the run report, the launcher's output, the run id)."""
    import subprocess
    import sys

    from swarm.run.processes import free_port

    port = free_port()
    run = scenario.stem + str(port)
    argv = [sys.executable, "-m", "swarm", "up", "--scenario", str(scenario), "--run", run]
    argv += ["--clock", "realtime", "--duration", str(duration), "--no-dashboard", "--no-record"]
    argv += ["--port", str(port), "--runs-dir", str(runs)]
    done = subprocess.run(argv, capture_output=True, text=True, timeout=timeout)
    out = done.stdout + done.stderr
    report = runs / run / "report.json"
    assert report.exists(), out
    return json.loads(report.read_text()), out, run


def agent_keys(count: int) -> list[str]:
    """The keys `SwarmRun.start` gives its agents. A robot's tracker noise comes from a stream
    keyed by its name, so an in-process run matches this one only with these names."""
    return [f"r{i:02d}" for i in range(count)]


class SwarmRun:
    """Router (already up), world, supervisor and agents of one scenario."""

    def __init__(self, procs: Procs, router: str, run: str, folder: Path, **scenario: Any):
        self.procs, self.router, self.run, self.folder = procs, router, run, folder
        self.keys = bus.Keys(run)
        path = folder / f"{run}.toml"
        path.write_text(toml(scenario))
        self.scenario = path
        self.report = folder / f"{run}-report.json"
        self.agents: dict[str, Any] = {}
        self.env: dict[str, dict[str, str]] = {}  # per role ("world", "supervisor") or robot key
        self.session = zenoh.open(zenoh_config.client_config(router))
        self.status: list[TaskStatus] = []
        self.states: list[tuple[str, RobotState]] = []
        self.state_keys: set[str] = set()
        self.truth: list[WorldTruth] = []
        self.tasks: list[Task] = []
        self._lock = threading.Lock()
        dec_status = msgspec.msgpack.Decoder(TaskStatus)
        dec_state = msgspec.msgpack.Decoder(RobotState)
        dec_truth = msgspec.msgpack.Decoder(WorldTruth)
        dec_task = msgspec.msgpack.Decoder(Task)
        self._subs = [
            self.session.declare_subscriber(
                self.keys.status, lambda s: self._add(self.status, dec_status, s)
            ),
            self.session.declare_subscriber(
                self.keys.all_states,
                lambda s: (
                    self.state_keys.add(str(s.key_expr)),
                    self._add(self.states, dec_state, s, bus.Keys.robot_of(str(s.key_expr))),
                ),
            ),
            self.session.declare_subscriber(
                self.keys.truth, lambda s: self._add(self.truth, dec_truth, s)
            ),
            self.session.declare_subscriber(
                self.keys.task, lambda s: self._add(self.tasks, dec_task, s)
            ),
        ]
        self._seq = 0
        self.undecodable = 0

    def _add(self, into: list, dec: Any, sample: zenoh.Sample, tag: str | None = None) -> None:
        try:
            msg = dec.decode(sample.payload.to_bytes())
        except msgspec.MsgspecError:
            self.undecodable += 1  # a fuzzing test's junk
            return
        with self._lock:
            into.append((tag, msg) if tag is not None else msg)

    def common(self) -> list[str]:
        return ["--connect", self.router, "--run", self.run, "--scenario", str(self.scenario)]

    def start_world(self) -> None:
        self.world = self.procs.start(
            f"world-{self.run}", "world", *self.common(), "--supervised", env=self.env.get("world")
        )

    def start_supervisor(self, *extra: str, exit_when_done: bool = True) -> None:
        """The supervisor; `exit_when_done=False` keeps it serving after the task ends, as under
        a dashboard (an E-STOP can then be re-armed)."""
        self.supervisor = self.procs.start(
            f"supervisor-{self.run}",
            "supervisor",
            *self.common(),
            "--report",
            str(self.report),
            *(["--exit-when-done"] if exit_when_done else []),
            *extra,
            env=self.env.get("supervisor"),
        )

    def start_agent(self, key: str) -> None:
        self.agents[key] = self.procs.start(
            f"agent-{key}", "agent", *self.common(), "--key", key, env=self.env.get(key)
        )

    def start(self, robots: int) -> None:
        self.start_world()
        self.start_supervisor()
        for key in agent_keys(robots):
            self.start_agent(key)

    def kill_agent(self, key: str) -> None:
        self.agents[key].send_signal(signal.SIGKILL)
        self.agents[key].wait()

    def control(self, **fields: Any) -> None:
        self._seq += 1
        self.session.put(
            self.keys.supervisor_control, encode(SupervisorControl(seq=self._seq, **fields))
        )

    def latest_status(self) -> TaskStatus | None:
        with self._lock:
            return self.status[-1] if self.status else None

    def wait_for(self, predicate: Any, timeout: float, what: str) -> None:
        deadline = time.monotonic() + timeout
        while time.monotonic() < deadline:
            if predicate():
                return
            time.sleep(0.05)
        raise AssertionError(f"timed out waiting for {what}; last status {self.latest_status()}")

    def wait_all_in(self, mode: str, robots: int, timeout: float) -> TaskStatus:
        """Until the supervisor counts `robots` robots in `mode` (e.g. "TRANSPORT")."""
        self.wait_for(
            lambda: (s := self.latest_status()) is not None and s.modes.get(mode, 0) == robots,
            timeout,
            f"{robots} robots in {mode}",
        )
        status = self.latest_status()
        assert status is not None
        return status

    def wait_phase(self, phases: set[str], timeout: float) -> TaskStatus:
        self.wait_for(
            lambda: (s := self.latest_status()) is not None and s.phase in phases,
            timeout,
            f"phase in {phases}",
        )
        status = self.latest_status()
        assert status is not None
        return status

    def wait_report(self, timeout: float) -> dict[str, Any]:
        self.supervisor.wait(timeout)
        return json.loads(self.report.read_text())

    def close(self) -> None:
        for sub in self._subs:
            sub.undeclare()
        bus.close_quietly(self.session)
