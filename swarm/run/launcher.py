"""`swarm up`: start router, world, supervisor and N agent processes; watch; stop them all by PID.

Each process logs to its own file in the run folder. The launcher subscribes to the supervisor's
status for its live table, and ends when the task ends (or on Ctrl-C), leaving nothing running.
"""

from __future__ import annotations

import json
import logging
import os
import signal
import threading
import time
from dataclasses import dataclass, replace
from pathlib import Path

import zenoh
from msgspec.structs import replace as replace_struct

from swarm.protocol import bus
from swarm.protocol.messages import LauncherCommand, TaskStatus, WorldCommand, encode
from swarm.run.host_plan import HostPlan, HostSettings, UpOptions, host_plan
from swarm.run.processes import ProcessGroup
from swarm.run.role_spec import (
    DashboardOptions,
    RecordOptions,
    RoleOptions,
    RoleSpec,
    RouterOptions,
    write_spec,
)
from swarm.scenario.config import Scenario
from swarm.scenario.faults import FaultSchedule
from swarm.supervisor.report import summary

log = logging.getLogger("swarm.launcher")
# How long a stopping recorder may take to write what it queued while the run had the CPU.
RECORDER_GRACE_S = 60.0


class StatusBoard:
    """The supervisor's latest status, for the launcher's live line. A malformed status is
    counted and logged, never raised; an old one replayed (or a forged jump ahead) never shows
    as current (`bus.Freshness` on its simulated time)."""

    def __init__(self) -> None:
        self.inbox = bus.Inbox(TaskStatus, "up")
        self.freshness = bus.freshness("TaskStatus")
        self.latest: TaskStatus | None = None

    def __bool__(self) -> bool:
        return self.latest is not None

    @property
    def phase(self) -> str | None:
        """The task's phase in the latest status, None before the first."""
        return None if self.latest is None else self.latest.phase

    def on_sample(self, sample: zenoh.Sample) -> None:
        key_expr = str(sample.key_expr)
        msg = self.inbox.decode(key_expr, bus.payload_of(sample))
        if msg is not None:
            self.offer(key_expr, msg, bus.source_of(sample))

    def offer(self, key_expr: str, msg: TaskStatus, source: str | None = None) -> bool:
        """Take `msg` if it is news; returns whether it was."""
        why = self.freshness.check(msg.stamp, source)
        if why is not None:
            self.inbox.reject_stale(key_expr, why)
            return False
        self.latest = msg
        return True


def dashboard_args(endpoint: str, run: str, port: int) -> list[str]:
    """`swarm dashboard` for one run on one port, as a person would type it."""
    return ["dashboard", "--connect", endpoint, "--run", run, "--port", str(port)]


@dataclass(frozen=True)
class RoleCommands:
    """Each role process's spec for one host plan, made here only and written to
    FOLDER/specs/NAME.json; the process starts as `swarm ROLE --spec FILE`
    (swarm/run/role_spec.py)."""

    plan: HostPlan
    options: UpOptions
    scenario: Scenario
    report: Path
    folder: Path  # the run's folder

    def spec(self, options: RoleOptions, scenario: bool = True) -> RoleSpec:
        """The spec of a process with these role options on this host."""
        return RoleSpec(
            options=options,
            connect=self.plan.connect,
            run=self.plan.run,
            scenario=self.scenario if scenario else None,
        )

    def argv(self, name: str, spec: RoleSpec) -> list[str]:
        """`swarm ROLE --spec FILE` for the process `name`, its spec written to FILE."""
        return [spec.role, "--spec", str(write_spec(self.folder / "specs" / f"{name}.json", spec))]

    def router(self) -> RoleSpec:
        return self.spec(RouterOptions(listen=self.plan.listen, peer=self.plan.peers), False)

    def record(self, bag: Path) -> RoleSpec:
        return self.spec(RecordOptions(out=str(bag)), False)

    def world(self) -> RoleSpec:
        world, agent = self.plan.world, self.plan.agent
        ros2 = world.ros2
        if ros2 is None and agent.hal == "scarab":  # the robots' ROS 2 face, as their HAL's
            ros2 = agent.hal_config or ""
        # A killed robot's body stays on the floor when a fault says so.
        keep = any(f.body == "stays" for f in self.scenario.faults)
        departed = "keep" if keep else world.departed
        return self.spec(replace_struct(world, supervised=True, ros2=ros2, departed=departed))

    def tracker(self) -> RoleSpec:
        tracker = self.plan.tracker
        config = tracker.ros2 or self.plan.world.ros2 or self.plan.agent.hal_config
        return self.spec(replace_struct(tracker, ros2=config))

    def supervisor(self, exit_when_done: bool) -> RoleSpec:
        trace = self.plan.supervisor.trace
        return self.spec(
            replace_struct(
                self.plan.supervisor,
                report=str(self.report),
                trace=str(Path(trace).resolve()) if trace else None,
                exit_when_done=exit_when_done,
            )
        )

    def agent(self, key: str) -> RoleSpec:
        agent = self.plan.agent
        hal_config = agent.hal_config if agent.hal == "scarab" else None
        return self.spec(replace_struct(agent, key=key, hal_config=hal_config))

    def dashboard(self) -> RoleSpec:
        return self.spec(DashboardOptions(port=self.plan.dashboard_port), False)


class Launch:
    """One host's part of a run: its processes, the operator's requests, the live status line."""

    def __init__(self, options: UpOptions, sc: Scenario, plan: HostPlan) -> None:
        self.options, self.sc, self.plan = options, sc, plan
        self.roles = plan.roles
        self.folder = Path(options.runs_dir) / plan.run
        self.folder.mkdir(parents=True, exist_ok=True)
        report = plan.supervisor.report
        self.report = Path(report) if report else self.folder / "report.json"
        self.commands = RoleCommands(plan, options, sc, self.report, self.folder)
        # Without a dashboard nobody can stop the run but the task's end.
        self.exit_when_done = plan.supervisor.exit_when_done or "dashboard" not in self.roles
        self.group = ProcessGroup(self.folder)
        self.status = StatusBoard()
        self.requests: list[LauncherCommand] = []
        self.agents: list[str] = []
        self.agent_keys: dict[str, str] = {}  # robot key -> its agent's process name
        self._inbox = bus.Inbox(LauncherCommand, "up")
        self.faults = FaultSchedule(sc.faults)
        self.frozen: list[str] = []  # agents stopped with SIGSTOP (continued before the stop)
        self._transport_began: float | None = None
        self._session: zenoh.Session | None = None

    def run(self, stop: threading.Event) -> int:
        """Start the roles, watch until the task ends (or `stop`), stop everything; the exit
        code (0: success)."""
        plan, sc = self.plan, self.sc
        print(
            f"run {plan.run}: roles {','.join(self.roles)}; "
            f"robots {','.join(plan.robot_keys) or '-'}; object {sc.object}, clock {sc.clock}, "
            f"seed {sc.seed}, HAL {plan.agent.hal}; logs in {self.folder}",
            flush=True,
        )
        session = None
        try:
            if "router" in self.roles:
                self._start("router", self.commands.router(), plan.env("router"))
            if plan.env("launcher"):
                os.environ.update(plan.env("launcher") or {})  # this process's own session
            session = bus.open_client(plan.connect, "up")
            self._session = session
            keys = bus.Keys(plan.run)
            entities = [
                session.declare_subscriber(keys.status, self.status.on_sample),
                session.declare_subscriber(keys.launcher_control, self._on_request),
                session.liveliness().declare_token(keys.launcher_alive),
            ]
            self._start_roles()
            self._watch(stop)
            bus.undeclare_all(*entities)
        finally:
            self._stop_all(session)
        return self._summary()

    def _on_request(self, sample: zenoh.Sample) -> None:
        msg = self._inbox.decode(str(sample.key_expr), bus.payload_of(sample))
        if msg is not None:
            self.requests.append(msg)

    def _start_roles(self) -> None:
        plan, roles, commands = self.plan, self.roles, self.commands
        bag = self.folder / "bag"
        # One bag per run: the host that runs the supervisor records it (a lab has one).
        if self.options.record and "supervisor" in roles and not bag.exists():
            self._start("record", commands.record(bag), plan.env("launcher"))
            deadline = time.monotonic() + 10.0  # it subscribes, then opens the bag's folder
            while not bag.exists() and time.monotonic() < deadline:
                time.sleep(0.05)
            print(f"recording: {bag}", flush=True)
        if "world" in roles:
            self._start("world", commands.world(), plan.env("world"))
        if "tracker" in roles:
            self._start("tracker", commands.tracker(), plan.env("tracker"))
        if "supervisor" in roles:
            self._start(
                "supervisor", commands.supervisor(self.exit_when_done), plan.env("supervisor")
            )
        for key in plan.robot_keys if "agents" in roles else []:
            self._add_agent(key)
        if "dashboard" in roles:
            self._start("dashboard", commands.dashboard(), plan.env("dashboard"))
            print(f"dashboard: http://127.0.0.1:{self.plan.dashboard_port}", flush=True)

    def _start(self, name: str, spec: RoleSpec, env: dict[str, str] | None) -> None:
        """Start one process from its spec (written to FOLDER/specs/NAME.json)."""
        self.group.start(name, self.commands.argv(name, spec), env=env)

    def _add_agent(self, key: str | None = None) -> None:
        name = f"agent-{len(self.agents):03d}"
        key = key or bus.robot_key(len(self.agents))
        self._start(name, self.commands.agent(key), self.plan.env("agents", key))
        self.agents.append(name)
        self.agent_keys[key] = name

    def _handle(self, msg: LauncherCommand) -> None:
        """An operator's request (the dashboard's add / remove / object buttons, and its faults
        on purpose, which the launcher that runs the robot's agent carries out)."""
        if msg.action in ("pause", "resume", "kill"):
            self._operator_fault(msg.action, msg.robot)
            return
        if "world" not in self.roles:
            return  # operator requests are for the launcher that runs the world
        running = [a for a in self.agents if self.group.procs[a].poll() is None]
        if msg.action == "add":
            if "agents" not in self.roles:
                log.warning("add refused: this host runs no agents")
                return
            self._add_agent()
            print(f"started {self.agents[-1]}", flush=True)
        elif msg.action == "object":
            self._change_object(msg.object)
        elif running:
            self.group.stop([running[-1]])
            print(f"stopped {running[-1]}", flush=True)

    def _operator_fault(self, action: str, robot: str | None) -> None:
        """Pause (SIGSTOP), resume (SIGCONT) or kill (SIGKILL) one of this host's agents by
        PID, listed with the scenario's faults in the report and `faults.json`."""
        name = self.agent_keys.get(robot or "")
        if name is None:
            return  # another host's robot, or none: its launcher carries it out
        proc = self.group.procs[name]
        if proc.poll() is not None:
            log.warning("%s refused: %s has exited", action, name)
            return
        if action == "kill":
            proc.kill()
        elif action == "pause" and name not in self.frozen:
            os.kill(proc.pid, signal.SIGSTOP)
            self.frozen.append(name)
        elif action == "resume" and name in self.frozen:
            os.kill(proc.pid, signal.SIGCONT)
            self.frozen.remove(name)
        else:
            return
        t = self.status.latest.stamp if self.status.latest is not None else None
        self.faults.applied.append({"kind": action, "key": robot, "t": t, "by": "operator"})
        (self.folder / "faults.json").write_text(json.dumps(self.faults.applied, indent=2))
        print(f"operator: {action} {robot} (pid {proc.pid})", flush=True)

    def _change_object(self, name: str | None) -> None:
        phase = self.status.phase or "idle"
        if phase != "idle" or not name:
            log.warning("object change refused: only before the start (phase %s)", phase)
            return
        try:
            changed = self.sc.replace(object=name)
            if changed.robots:
                changed.check_team()
            else:
                changed.shape()
        except ValueError as exc:
            log.warning("object change refused: %s", exc)
            return
        self.sc = changed
        self.commands = replace(self.commands, scenario=changed)
        self.group.stop(["world", "supervisor"])
        self._start("world", self.commands.world(), self.plan.env("world"))
        if "supervisor" in self.roles:
            spec = self.commands.supervisor(self.exit_when_done)
            self._start("supervisor", spec, self.plan.env("supervisor"))
        print(f"object is now {changed.object}", flush=True)

    def _watch(self, stop: threading.Event) -> None:
        roles, group, status = self.roles, self.group, self.status
        announced_end = False
        t0 = time.monotonic()
        last_print = 0.0
        while not stop.is_set():
            while self.requests:
                self._handle(self.requests.pop(0))
            if "supervisor" in roles and group.procs["supervisor"].poll() is not None:
                break
            ended = status.phase in ("success", "failure", "aborted")
            if ended and "supervisor" not in roles and self.exit_when_done:
                print(f"task ended: {status.phase}", flush=True)
                break
            if not announced_end and ended:
                print(f"task ended: {status.phase}; Ctrl-C to stop everything", flush=True)
                announced_end = True
            dead = [
                n
                for n in ("router", "world", "tracker")
                if n in group.procs and group.procs[n].poll() is not None
            ]
            if dead:
                log.error("%s exited (see its log in %s); stopping the run", dead, self.folder)
                break
            self._apply_faults()
            if time.monotonic() - last_print >= 1.0 and status.latest is not None:
                print(status_line(status.latest), flush=True)
                last_print = time.monotonic()
            if self.exit_when_done and time.monotonic() - t0 > self.sc.duration * 3 + 120:
                log.error("wall-clock limit reached; stopping")
                break
            stop.wait(0.1)

    def _apply_faults(self) -> None:
        """The scenario's faults that the supervisor's status says are due, on this host's
        agents: SIGKILL for a kill, SIGSTOP for a freeze (by PID); a removed body is taken off
        the floor by a world command. The run time is the status's (one status period late at
        most)."""
        last = self.status.latest
        if last is None or not self.faults.pending:
            return
        if self._transport_began is None and last.t_all_transport is not None:
            self._transport_began = last.stamp
        for fault in self.faults.due(last.stamp, self._transport_began):
            key = bus.robot_key(fault.robot)
            name = self.agent_keys.get(key)
            if name is None:
                continue  # another host's robot: its launcher applies it
            proc = self.group.procs[name]
            if fault.kind == "kill":
                proc.kill()
            else:
                os.kill(proc.pid, signal.SIGSTOP)
                self.frozen.append(name)
            if fault.body == "removed" and self._session is not None:
                keys = bus.Keys(self.plan.run)
                command = WorldCommand(seq=len(self.faults.applied) + 1, action="remove", key=key)
                self._session.put(keys.world_admin, encode(command), **bus.qos("world_admin"))
            self.faults.record(fault, key, last.stamp)
            print(f"fault: {fault.kind} {key} (pid {proc.pid}) at t={last.stamp:.1f} s", flush=True)
        (self.folder / "faults.json").write_text(json.dumps(self.faults.applied, indent=2))

    def _stop_all(self, session: zenoh.Session | None) -> None:
        for name in self.frozen:  # a stopped process cannot act on SIGTERM
            proc = self.group.procs[name]
            if proc.poll() is None:
                os.kill(proc.pid, signal.SIGCONT)
        if "supervisor" not in self.roles and self.status.latest is not None:
            last = self.status.latest
            print(f"last status: {last.phase} at t={last.stamp:.1f} s", flush=True)
        group = self.group
        group.stop(["supervisor"], grace=10.0)
        group.stop([n for n in group.procs if n.startswith(("agent", "dashboard"))])
        group.stop(["world", "tracker"])
        # It finishes the bag on SIGTERM, after the queue it may have let grow (niced).
        group.stop(["record"], grace=RECORDER_GRACE_S)
        if session is not None:
            bus.close_quietly(session)
        group.stop(["router"])

    def _summary(self) -> int:
        if self.report.exists():
            data = json.loads(self.report.read_text())
            if self.faults.applied:  # the faults this launcher applied go into the report
                data["faults"] = data.get("faults", []) + self.faults.applied
                self.report.write_text(json.dumps(data, indent=2, default=str))
            print(json.dumps(summary(data), indent=2))
            print(f"report: {self.report}")
            return 0 if data.get("success") else 1
        if "supervisor" not in self.roles:
            return 0 if self.status.phase == "success" else 1
        print("no report was written (interrupted?)")
        return 1


def status_line(s: TaskStatus) -> str:
    """The launcher's live line: time, phase, robots alive, their modes, the tracking error."""
    modes = " ".join(f"{k}={v}" for k, v in sorted(s.modes.items()))
    err = f"{s.tracking_error:.3f}" if s.tracking_error is not None else "-"
    return f"t={s.stamp:7.1f}s  phase={s.phase:<9} alive={s.robots_alive:<3} {modes:<40} err={err}"


def launch(options: UpOptions, sc: Scenario, host: HostSettings | None = None) -> int:
    """`swarm up` on this host: its plan from `options` over the `host` file, run to the end.

    Args:
        options: what `swarm up` was asked on its command line.
        sc: the run's scenario.
        host: this host's deployment file (`load_host_config`; None: every role, loopback).

    Returns:
        The exit code: 0 when the task succeeded.
    """
    launch_ = Launch(options, sc, host_plan(options, sc, host))
    stop = threading.Event()
    bus.install_stop_handlers(stop)
    return launch_.run(stop)
