"""A host's part of a run: its deployment file, `swarm up`'s options over it, and the plan they
make (roles, robots, endpoints, HAL, credentials), typed and checked before anything starts."""

from __future__ import annotations

import argparse
import os
import time
from pathlib import Path
from typing import Any

import msgspec

from swarm.protocol import bus, security, zenoh_config
from swarm.run.processes import free_port
from swarm.run.role_spec import HalKind
from swarm.scenario.config import Scenario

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
    hal: HalKind | msgspec.UnsetType = msgspec.UNSET
    hal_config: str | msgspec.UnsetType = msgspec.UNSET
    ros2_config: str | msgspec.UnsetType = msgspec.UNSET
    scenario: str | msgspec.UnsetType = msgspec.UNSET
    dashboard_port: int | msgspec.UnsetType = msgspec.UNSET
    tracker_smoothing: float | msgspec.UnsetType = msgspec.UNSET
    security: dict[str, str] | msgspec.UnsetType = msgspec.UNSET


class HostPlan(msgspec.Struct, kw_only=True):
    """What `swarm up` runs on this host: which roles, which robots, and where they connect."""

    run: str
    roles: list[str]
    listen: list[str]  # this host's router endpoints (with the router role)
    peers: list[str]  # other hosts' routers that ours connects to
    connect: str  # where this host's processes connect
    robot_keys: list[str]
    hal: HalKind = "simulated"
    hal_config: str | None = None
    ros2_config: str | None = None  # the world's ROS 2 face (default: the HAL's config)
    tracker_smoothing: float = 0.0
    # Role (router, world, tracker, supervisor, dashboard, launcher, agents) → security file;
    # the agents' may contain {key}, e.g. "robot-{key}.toml" (swarm/protocol/security.py).
    security: dict[str, str] = {}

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


class UpOptions(msgspec.Struct, frozen=True, kw_only=True):
    """What `swarm up` was asked on its command line; None (or empty) leaves a plan's key to the
    host file, then to the default (every role, on loopback)."""

    run: str | None = None  # None: the host file's, else a fresh name of date and PID
    roles: list[str] | None = None
    listen: list[str] | None = None
    peers: list[str] | None = None
    connect: str | None = None
    robot_keys: list[str] | None = None
    hal: str | None = None
    hal_config: str | None = None
    ros2_config: str | None = None
    tracker_smoothing: float | None = None
    port: int | None = None  # the router's, with the router role and no endpoint given
    no_dashboard: bool = False
    dashboard_port: int = 8080
    runs_dir: str = "runs"
    report: str | None = None  # default RUNS/RUN/report.json
    trace: str | None = None
    record: bool = True
    exit_when_done: bool = False
    wait_start: bool = False

    @classmethod
    def from_args(cls, args: argparse.Namespace) -> UpOptions:
        """The options of `swarm up`'s parser (swarm/cli/up.py): each field from the flag of
        its name, but the comma-separated lists, `--run`'s default and `--no-record`."""

        def listed(value: str | None) -> list[str] | None:
            return [v.strip() for v in value.split(",") if v.strip()] if value else None

        given = {name: getattr(args, name) for name in cls.__struct_fields__ if hasattr(args, name)}
        given.update(
            run=None if args.run == "demo" else args.run,  # "demo": --run's default
            roles=listed(args.roles),
            robot_keys=listed(args.robot_keys),
            record=not args.no_record,
        )
        return cls(**given)


def host_plan(options: UpOptions, sc: Scenario, host: dict[str, Any]) -> HostPlan:
    """Command-line options over the host file over the defaults (every role, loopback)."""

    def pick(name: str, default: Any) -> Any:
        value = getattr(options, name)
        return value if value not in (None, []) else host.get(name, default)

    roles = list(pick("roles", list(DEFAULT_ROLES)))
    bad = sorted(set(roles) - set(ROLES))
    if bad or not roles:
        raise ValueError(f"roles must be some of {list(ROLES)}, got {roles}")
    if "world" in roles and "tracker" in roles:
        raise ValueError("roles world and tracker both publish the truth: choose one")
    if options.no_dashboard and "dashboard" in roles:
        roles = [r for r in roles if r != "dashboard"]
    run = options.run or host.get("run")
    if run is None:  # `swarm up` namespaces its run itself unless told one
        run = f"{time.strftime('%Y%m%d-%H%M%S')}-{os.getpid()}"
    listen = pick("listen", [])
    if "router" in roles and not listen:
        listen = [f"tcp/127.0.0.1:{options.port or free_port()}"]
    connect = pick("connect", listen[0] if "router" in roles else zenoh_config.DEFAULT_ENDPOINT)
    hal = pick("hal", "simulated")
    if hal not in ("simulated", "scarab"):
        raise ValueError(f"hal must be simulated or scarab, got {hal!r}")
    return HostPlan(
        run=run,
        roles=roles,
        listen=list(listen),
        peers=list(pick("peers", [])),
        connect=connect,
        robot_keys=list(pick("robot_keys", [bus.robot_key(i) for i in range(sc.robots)])),
        hal=hal,
        hal_config=pick("hal_config", None),
        ros2_config=pick("ros2_config", None),
        tracker_smoothing=float(pick("tracker_smoothing", 0.0)),
        security=dict(host.get("security", {})),
    )
