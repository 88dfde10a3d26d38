"""`swarm up`: start router, world, supervisor and N agent processes; watch; stop them all by PID.

Each process logs to its own file in the run folder. The launcher subscribes to the supervisor's
status for its live table, and ends when the task ends (or on Ctrl-C), leaving nothing running.
"""

from __future__ import annotations

import argparse
import json
import logging
import os
import signal
import socket
import subprocess
import sys
import threading
import time
from dataclasses import replace
from pathlib import Path

import msgspec
import zenoh

from swarm import bus
from swarm.messages import LauncherCommand, TaskStatus
from swarm.scenario import Scenario

log = logging.getLogger("swarm.launcher")


def free_port() -> int:
    """A free TCP port below the ephemeral range (STACK.md)."""
    for port in range(17000 + os.getpid() % 5000, 32000):
        with socket.socket() as s:
            try:
                s.bind(("127.0.0.1", port))
            except OSError:
                continue
            return port
    raise RuntimeError("no free port")


class ProcessGroup:
    """Processes started here, stopped here by PID: SIGTERM, then SIGKILL after a grace period.

    `procs` maps a name to its newest process; a name started again (a restart) keeps the older
    process on the books too, so `stop` never leaves one behind.
    """

    def __init__(self, folder: Path) -> None:
        self.folder = folder
        self.procs: dict[str, subprocess.Popen[bytes]] = {}
        self.started: list[tuple[str, subprocess.Popen[bytes]]] = []

    def start(self, name: str, argv: list[str], module: str = "swarm") -> subprocess.Popen[bytes]:
        """Run `python -m MODULE ARGV`, its output appended to FOLDER/NAME.log."""
        out = open(self.folder / f"{name}.log", "ab")
        proc = subprocess.Popen(
            [sys.executable, "-m", module, *argv],
            stdout=out,
            stderr=subprocess.STDOUT,
            stdin=subprocess.DEVNULL,
        )
        out.close()
        self.procs[name] = proc
        self.started.append((name, proc))
        return proc

    def log(self, name: str) -> str:
        return (self.folder / f"{name}.log").read_text(errors="replace")

    def stop(self, names: list[str] | None = None, grace: float = 5.0) -> None:
        targets = [(n, p) for n, p in self.started if names is None or n in names]
        for _, p in reversed(targets):
            if p.poll() is None:
                p.send_signal(signal.SIGTERM)
        deadline = time.monotonic() + grace
        for name, p in targets:
            try:
                p.wait(max(0.0, deadline - time.monotonic()))
            except subprocess.TimeoutExpired:
                log.warning("%s (pid %d) ignored SIGTERM; killing", name, p.pid)
                p.kill()
                p.wait()


def role_args(run: str, endpoint: str, sc_path: Path) -> list[str]:
    return ["--connect", endpoint, "--run", run, "--scenario", str(sc_path)]


def dashboard_args(endpoint: str, run: str, port: int) -> list[str]:
    """`swarm dashboard` for one run on one port."""
    return ["dashboard", "--connect", endpoint, "--run", run, "--port", str(port)]


def launch(args: argparse.Namespace, sc: Scenario) -> int:
    # `swarm up` namespaces its run itself unless given --run explicitly.
    run = args.run if args.run != "demo" else f"{time.strftime('%Y%m%d-%H%M%S')}-{os.getpid()}"
    folder = Path(args.runs_dir) / run
    folder.mkdir(parents=True, exist_ok=True)
    sc_path = folder / "scenario.json"
    sc_path.write_text(json.dumps(sc.as_dict(), indent=2))
    port = args.port or free_port()
    endpoint = f"tcp/127.0.0.1:{port}"
    report = Path(args.report) if args.report else folder / "report.json"
    group = ProcessGroup(folder)
    stop = threading.Event()
    bus.install_stop_handlers(stop)
    common = role_args(run, endpoint, sc_path)
    print(
        f"run {run}: {sc.robots} robots, object {sc.object}, clock {sc.clock}, seed {sc.seed}; "
        f"logs in {folder}",
        flush=True,
    )
    status: list[TaskStatus] = []
    decoder = msgspec.msgpack.Decoder(TaskStatus)
    session = None
    try:
        group.start("router", ["router", "--listen", endpoint])
        session = bus.open_client(endpoint, "up")
        requests: list[LauncherCommand] = []
        launcher_inbox = bus.Inbox(LauncherCommand, "up")

        def on_request(sample: zenoh.Sample) -> None:
            msg = launcher_inbox.decode(str(sample.key_expr), bus.payload_of(sample))
            if msg is not None:
                requests.append(msg)

        sub = session.declare_subscriber(
            bus.Keys(run).status, lambda s: status.append(decoder.decode(s.payload.to_bytes()))
        )
        req_sub = session.declare_subscriber(bus.Keys(run).launcher_control, on_request)
        ready = session.liveliness().declare_token(bus.Keys(run).launcher_alive)
        group.start("world", ["world", *common, "--supervised"])
        dashboard = not args.no_dashboard
        exit_when_done = args.exit_when_done or not dashboard
        sup_args = ["supervisor", *common, "--report", str(report)]
        if args.trace:
            sup_args += ["--trace", str(Path(args.trace).resolve())]
        if exit_when_done:
            sup_args.append("--exit-when-done")
        if args.wait_start:
            sup_args.append("--wait-start")
        group.start("supervisor", sup_args)
        agents: list[str] = []

        def add_agent() -> None:
            name = f"agent-{len(agents):03d}"
            group.start(name, ["agent", *common, "--key", f"r{len(agents):03d}"])
            agents.append(name)

        for _ in range(sc.robots):
            add_agent()
        if dashboard:
            group.start("dashboard", dashboard_args(endpoint, run, args.dashboard_port))
            print(f"dashboard: http://127.0.0.1:{args.dashboard_port}", flush=True)
        announced_end = False
        t0 = time.monotonic()
        last_print = 0.0
        while not stop.is_set():
            while requests:
                msg = requests.pop(0)
                running = [a for a in agents if group.procs[a].poll() is None]
                if msg.action == "add":
                    add_agent()
                    print(f"started {agents[-1]}", flush=True)
                elif msg.action == "object":
                    phase = status[-1].phase if status else "idle"
                    if phase != "idle" or not msg.object:
                        log.warning(
                            "object change refused: only before the start (phase %s)", phase
                        )
                        continue
                    try:
                        sc = replace(sc, object=msg.object)
                        sc.shape()
                    except ValueError as exc:
                        log.warning("object change refused: %s", exc)
                        continue
                    sc_path.write_text(json.dumps(sc.as_dict(), indent=2))
                    group.stop(["world", "supervisor"])
                    group.start("world", ["world", *common, "--supervised"])
                    group.start("supervisor", sup_args)
                    print(f"object is now {sc.object}", flush=True)
                elif running:
                    group.stop([running[-1]])
                    print(f"stopped {running[-1]}", flush=True)
            if group.procs["supervisor"].poll() is not None:
                break
            if (
                not announced_end
                and status
                and status[-1].phase in ("success", "failure", "aborted")
            ):
                print(f"task ended: {status[-1].phase}; Ctrl-C to stop everything", flush=True)
                announced_end = True
            dead = [n for n in ("router", "world") if group.procs[n].poll() is not None]
            if dead:
                log.error("%s exited (see its log in %s); stopping the run", dead, folder)
                break
            if time.monotonic() - last_print >= 1.0 and status:
                s = status[-1]
                modes = " ".join(f"{k}={v}" for k, v in sorted(s.modes.items()))
                err = f"{s.tracking_error:.3f}" if s.tracking_error is not None else "-"
                print(
                    f"t={s.stamp:7.1f}s  phase={s.phase:<9} alive={s.robots_alive:<3} "
                    f"{modes:<40} err={err}",
                    flush=True,
                )
                last_print = time.monotonic()
            if exit_when_done and time.monotonic() - t0 > sc.duration * 3 + 120:
                log.error("wall-clock limit reached; stopping")
                break
            stop.wait(0.1)
        for entity in (sub, req_sub, ready):
            entity.undeclare()
    finally:
        group.stop(["supervisor"], grace=10.0)
        group.stop([n for n in group.procs if n.startswith(("agent", "dashboard"))])
        group.stop(["world"])
        if session is not None:
            bus.close_quietly(session)
        group.stop(["router"])
    if report.exists():
        data = json.loads(report.read_text())
        keys = (
            "success",
            "phase",
            "t_first_closure",
            "t_all_transport",
            "t_success",
            "rmse",
            "overlaps",
            "min_robot_gap",
            "mode_regressions",
            "sim_time",
            "wall_time",
        )
        print(json.dumps({k: data.get(k) for k in keys}, indent=2))
        print(f"report: {report}")
        return 0 if data.get("success") else 1
    print("no report was written (interrupted?)")
    return 1
