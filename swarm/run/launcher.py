"""`swarm up`: start router, world, supervisor and N agent processes; watch; stop them all by PID.

Each process logs to its own file in the run folder. The launcher subscribes to the supervisor's
status for its live table, and ends when the task ends (or on Ctrl-C), leaving nothing running.
"""

from __future__ import annotations

import argparse
import json
import logging
import os
import threading
import time
from dataclasses import dataclass, field, replace
from pathlib import Path
from typing import Any, Literal

import msgspec
import zenoh

from swarm.protocol import bus, security, zenoh_config
from swarm.protocol.messages import LauncherCommand, TaskStatus
from swarm.run.processes import ProcessGroup, free_port
from swarm.scenario.config import Scenario

log = logging.getLogger("swarm.launcher")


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


def role_args(run: str, endpoint: str, sc_path: Path) -> list[str]:
    return ["--connect", endpoint, "--run", run, "--scenario", str(sc_path)]


def dashboard_args(endpoint: str, run: str, port: int) -> list[str]:
    """`swarm dashboard` for one run on one port."""
    return ["dashboard", "--connect", endpoint, "--run", run, "--port", str(port)]


ROLES = ("router", "world", "tracker", "supervisor", "agents", "dashboard")
DEFAULT_ROLES = ["router", "world", "supervisor", "agents", "dashboard"]


class HostFile(msgspec.Struct, forbid_unknown_fields=True):
    """A host's deployment file (deploy/*.toml): every key optional, each with its type."""

    run: str | msgspec.UnsetType = msgspec.UNSET
    roles: list[str] | msgspec.UnsetType = msgspec.UNSET
    listen: list[str] | msgspec.UnsetType = msgspec.UNSET
    peers: list[str] | msgspec.UnsetType = msgspec.UNSET
    connect: str | msgspec.UnsetType = msgspec.UNSET
    robot_keys: list[str] | msgspec.UnsetType = msgspec.UNSET
    hal: Literal["simulated", "scarab"] | msgspec.UnsetType = msgspec.UNSET
    hal_config: str | msgspec.UnsetType = msgspec.UNSET
    ros2_config: str | msgspec.UnsetType = msgspec.UNSET
    scenario: str | msgspec.UnsetType = msgspec.UNSET
    dashboard_port: int | msgspec.UnsetType = msgspec.UNSET
    tracker_smoothing: float | msgspec.UnsetType = msgspec.UNSET
    security: dict[str, str] | msgspec.UnsetType = msgspec.UNSET


@dataclass
class HostPlan:
    """What `swarm up` runs on this host: which roles, which robots, and where they connect."""

    run: str
    roles: list[str]
    listen: list[str]  # this host's router endpoints (with the router role)
    peers: list[str]  # other hosts' routers that ours connects to
    connect: str  # where this host's processes connect
    robot_keys: list[str]
    hal: str = "simulated"
    hal_config: str | None = None
    ros2_config: str | None = None  # the world's ROS 2 face (default: the HAL's config)
    tracker_smoothing: float = 0.0
    # Role (router, world, tracker, supervisor, dashboard, launcher, agents) → security file;
    # the agents' may contain {key}, e.g. "robot-{key}.toml" (swarm/protocol/security.py).
    security: dict[str, str] = field(default_factory=dict)

    def env(self, role: str, key: str = "") -> dict[str, str] | None:
        """The environment that gives one process its own credential, if any."""
        path = self.security.get(role)
        return {security.ENV: path.format(key=key)} if path else None


def load_host_config(path: str | Path) -> dict[str, Any]:
    """A host's deployment file (TOML, the keys of `HostFile`), relative paths against the
    file's folder. An unknown key or a wrong type is an error naming the file, the key and the
    type expected."""
    path = Path(path)
    try:
        decoded = msgspec.toml.decode(path.read_bytes(), type=HostFile)
    except (OSError, msgspec.DecodeError) as exc:
        raise ValueError(f"{path}: {exc}") from exc
    data = {
        key: getattr(decoded, key)
        for key in decoded.__struct_fields__
        if getattr(decoded, key) is not msgspec.UNSET
    }
    for key in ("hal_config", "ros2_config", "scenario"):
        if key in data and not Path(data[key]).is_absolute():
            data[key] = str((path.parent / data[key]).resolve())
    for role, file in data.get("security", {}).items():
        if role not in (*ROLES, "launcher"):
            raise ValueError(f"{path}: [security] {role!r} is not a role ({list(ROLES)})")
        data["security"][role] = file if Path(file).is_absolute() else str(path.parent / file)
    return data


def host_plan(args: argparse.Namespace, sc: Scenario, host: dict[str, Any]) -> HostPlan:
    """Command-line options over the host file over the defaults (every role, loopback)."""

    def pick(name: str, default: Any) -> Any:
        value = getattr(args, name, None)
        return value if value not in (None, []) else host.get(name, default)

    roles = pick("roles", list(DEFAULT_ROLES))
    if isinstance(roles, str):
        roles = [r.strip() for r in roles.split(",") if r.strip()]
    bad = sorted(set(roles) - set(ROLES))
    if bad or not roles:
        raise ValueError(f"roles must be some of {list(ROLES)}, got {roles}")
    if "world" in roles and "tracker" in roles:
        raise ValueError("roles world and tracker both publish the truth: choose one")
    if args.no_dashboard and "dashboard" in roles:
        roles = [r for r in roles if r != "dashboard"]
    run = args.run if args.run != "demo" else host.get("run")
    if run is None:  # `swarm up` namespaces its run itself unless told one
        run = f"{time.strftime('%Y%m%d-%H%M%S')}-{os.getpid()}"
    listen = pick("listen", [])
    if "router" in roles and not listen:
        listen = [f"tcp/127.0.0.1:{args.port or free_port()}"]
    connect = pick("connect", listen[0] if "router" in roles else zenoh_config.DEFAULT_ENDPOINT)
    keys = pick("robot_keys", [bus.robot_key(i) for i in range(sc.robots)])
    if isinstance(keys, str):
        keys = [k.strip() for k in keys.split(",") if k.strip()]
    hal = pick("hal", "simulated")
    if hal not in ("simulated", "scarab"):
        raise ValueError(f"hal must be simulated or scarab, got {hal!r}")
    return HostPlan(
        run=run,
        roles=list(roles),
        listen=list(listen),
        peers=list(pick("peers", [])),
        connect=connect,
        robot_keys=list(keys),
        hal=hal,
        hal_config=pick("hal_config", None),
        ros2_config=pick("ros2_config", None),
        tracker_smoothing=float(pick("tracker_smoothing", 0.0)),
        security=dict(host.get("security", {})),
    )


def launch(args: argparse.Namespace, sc: Scenario, host: dict[str, Any] | None = None) -> int:
    plan = host_plan(args, sc, host or {})
    run, roles = plan.run, plan.roles
    folder = Path(args.runs_dir) / run
    folder.mkdir(parents=True, exist_ok=True)
    sc_path = folder / "scenario.json"
    sc_path.write_text(json.dumps(sc.as_dict(), indent=2))
    endpoint = plan.connect
    report = Path(args.report) if args.report else folder / "report.json"
    group = ProcessGroup(folder)
    stop = threading.Event()
    bus.install_stop_handlers(stop)
    common = role_args(run, endpoint, sc_path)
    print(
        f"run {run}: roles {','.join(roles)}; robots {','.join(plan.robot_keys) or '-'}; "
        f"object {sc.object}, clock {sc.clock}, seed {sc.seed}, HAL {plan.hal}; logs in {folder}",
        flush=True,
    )
    status = StatusBoard()
    session = None
    world_args = ["world", *common, "--supervised"]
    agent_extra: list[str] = []
    if plan.hal == "scarab":
        ros2_config = plan.ros2_config or plan.hal_config
        world_args += ["--ros2", *([ros2_config] if ros2_config else [])]
        agent_extra = [
            "--hal",
            "scarab",
            *(["--hal-config", plan.hal_config] if plan.hal_config else []),
        ]
    try:
        if "router" in roles:
            router_args = ["router"]
            for ep in plan.listen:
                router_args += ["--listen", ep]
            for peer in plan.peers:
                router_args += ["--peer", peer]
            group.start("router", router_args, env=plan.env("router"))
        if plan.env("launcher"):
            os.environ.update(plan.env("launcher") or {})  # this process's own session
        session = bus.open_client(endpoint, "up")
        requests: list[LauncherCommand] = []
        launcher_inbox = bus.Inbox(LauncherCommand, "up")

        def on_request(sample: zenoh.Sample) -> None:
            msg = launcher_inbox.decode(str(sample.key_expr), bus.payload_of(sample))
            if msg is not None:
                requests.append(msg)

        sub = session.declare_subscriber(bus.Keys(run).status, status.on_sample)
        req_sub = session.declare_subscriber(bus.Keys(run).launcher_control, on_request)
        ready = session.liveliness().declare_token(bus.Keys(run).launcher_alive)
        bag = folder / "bag"
        # One bag per run: the host that runs the supervisor records it (a lab has one).
        if not args.no_record and "supervisor" in roles and not bag.exists():
            group.start(
                "record",
                ["record", "--connect", endpoint, "--run", run, "--out", str(bag)],
                env=plan.env("launcher"),
            )
            deadline = time.monotonic() + 10.0  # it subscribes, then opens the bag's folder
            while not bag.exists() and time.monotonic() < deadline:
                time.sleep(0.05)
            print(f"recording: {bag}", flush=True)
        if "world" in roles:
            group.start("world", world_args, env=plan.env("world"))
        if "tracker" in roles:
            tracker_config = plan.ros2_config or plan.hal_config
            tracker_args = ["tracker", *common, "--smoothing", str(plan.tracker_smoothing)]
            group.start(
                "tracker",
                tracker_args + (["--ros2", tracker_config] if tracker_config else []),
                env=plan.env("tracker"),
            )
        dashboard = "dashboard" in roles
        exit_when_done = args.exit_when_done or not dashboard
        sup_args = ["supervisor", *common, "--report", str(report)]
        if args.trace:
            sup_args += ["--trace", str(Path(args.trace).resolve())]
        if exit_when_done:
            sup_args.append("--exit-when-done")
        if args.wait_start:
            sup_args.append("--wait-start")
        if "supervisor" in roles:
            group.start("supervisor", sup_args, env=plan.env("supervisor"))
        agents: list[str] = []
        keys = list(plan.robot_keys) if "agents" in roles else []

        def add_agent(key: str | None = None) -> None:
            name = f"agent-{len(agents):03d}"
            key = key or bus.robot_key(len(agents))
            group.start(
                name, ["agent", *common, "--key", key, *agent_extra], env=plan.env("agents", key)
            )
            agents.append(name)

        for key in keys:
            add_agent(key)
        if dashboard:
            group.start(
                "dashboard",
                dashboard_args(endpoint, run, args.dashboard_port),
                env=plan.env("dashboard"),
            )
            print(f"dashboard: http://127.0.0.1:{args.dashboard_port}", flush=True)
        announced_end = False
        t0 = time.monotonic()
        last_print = 0.0
        while not stop.is_set():
            while requests:
                msg = requests.pop(0)
                if "world" not in roles:
                    continue  # operator requests are for the launcher that runs the world
                running = [a for a in agents if group.procs[a].poll() is None]
                if msg.action == "add":
                    if "agents" not in roles:
                        log.warning("add refused: this host runs no agents")
                        continue
                    add_agent()
                    print(f"started {agents[-1]}", flush=True)
                elif msg.action == "object":
                    phase = status.phase or "idle"
                    if phase != "idle" or not msg.object:
                        log.warning(
                            "object change refused: only before the start (phase %s)", phase
                        )
                        continue
                    try:
                        changed = replace(sc, object=msg.object)
                        if changed.robots:
                            changed.check_team()
                        else:
                            changed.shape()
                        sc = changed
                    except ValueError as exc:
                        log.warning("object change refused: %s", exc)
                        continue
                    sc_path.write_text(json.dumps(sc.as_dict(), indent=2))
                    group.stop(["world", "supervisor"])
                    group.start("world", world_args, env=plan.env("world"))
                    if "supervisor" in roles:
                        group.start("supervisor", sup_args, env=plan.env("supervisor"))
                    print(f"object is now {sc.object}", flush=True)
                elif running:
                    group.stop([running[-1]])
                    print(f"stopped {running[-1]}", flush=True)
            if "supervisor" in roles and group.procs["supervisor"].poll() is not None:
                break
            ended = status.phase in ("success", "failure", "aborted")
            if ended and "supervisor" not in roles and exit_when_done:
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
                log.error("%s exited (see its log in %s); stopping the run", dead, folder)
                break
            if time.monotonic() - last_print >= 1.0 and status:
                s = status.latest
                assert s is not None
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
        if "supervisor" not in roles and status.latest is not None:
            last = status.latest
            print(f"last status: {last.phase} at t={last.stamp:.1f} s", flush=True)
        group.stop(["supervisor"], grace=10.0)
        group.stop([n for n in group.procs if n.startswith(("agent", "dashboard"))])
        group.stop(["world", "tracker"])
        group.stop(["record"], grace=10.0)  # it finishes the bag on SIGTERM
        if session is not None:
            bus.close_quietly(session)
        group.stop(["router"])
    if report.exists():
        data = json.loads(report.read_text())
        shown = (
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
        print(json.dumps({k: data.get(k) for k in shown}, indent=2))
        print(f"report: {report}")
        return 0 if data.get("success") else 1
    if "supervisor" not in roles:
        return 0 if status.phase == "success" else 1
    print("no report was written (interrupted?)")
    return 1
