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
from swarm.run.role_spec import AgentOptions, SupervisorOptions, TrackerOptions, WorldOptions
from swarm.scenario.config import Scenario

ROLES = ("router", "world", "tracker", "supervisor", "agents", "dashboard")
# A host's role tables and the role options each holds.
TABLES: dict[str, type[msgspec.Struct]] = {
    "agent": AgentOptions,
    "world": WorldOptions,
    "tracker": TrackerOptions,
    "supervisor": SupervisorOptions,
}
DEFAULT_ROLES = ["router", "world", "supervisor", "agents", "dashboard"]


class HostSettings(msgspec.Struct, frozen=True, forbid_unknown_fields=True, kw_only=True):
    """What places one host in a run, from its deployment file (deploy/*.toml, these keys) or
    from `swarm up`'s flags of the same names; None leaves a key to the next source (the
    command line over the file over the defaults: every role, on loopback). A role's own
    options are its table, the role spec's Struct (swarm/run/role_spec.py): `[agent]`,
    `[world]`, `[tracker]`, `[supervisor]`; `swarm up`'s flags of a table's fields' names go
    into it, over the file's."""

    run: str | None = None
    roles: list[str] | None = None
    listen: list[str] | None = None  # this host's router endpoints (with the router role)
    peers: list[str] | None = None  # other hosts' routers that ours connects to
    connect: str | None = None  # where this host's processes connect
    robot_keys: list[str] | None = None
    scenario: str | None = None
    dashboard_port: int | None = None
    agent: AgentOptions | None = None  # the robots' HAL (each robot's key: `robot_keys`)
    world: WorldOptions | None = None  # with a SCARAB HAL its ROS 2 face defaults to the HAL's
    tracker: TrackerOptions | None = None
    supervisor: SupervisorOptions | None = None
    # Role (router, world, tracker, supervisor, dashboard, launcher, agents) → security file;
    # the agents' may contain {key}, e.g. "robot-{key}.toml" (swarm/protocol/security.py).
    security: dict[str, str] | None = None

    def over(self, other: HostSettings) -> HostSettings:
        """Each key from here, or from `other` where this one leaves it (None or empty)."""
        return HostSettings(
            **{
                name: mine if mine not in (None, []) else getattr(other, name)
                for name in self.__struct_fields__
                for mine in [getattr(self, name)]
            }
        )


class HostPlan(msgspec.Struct, kw_only=True):
    """What `swarm up` runs on this host: `HostSettings` resolved (each key as
    `HostSettings` describes it, with its default filled in)."""

    run: str
    roles: list[str]
    listen: list[str]
    peers: list[str]
    connect: str
    robot_keys: list[str]
    dashboard_port: int = 8080
    agent: AgentOptions = AgentOptions()
    world: WorldOptions = WorldOptions()
    tracker: TrackerOptions = TrackerOptions()
    supervisor: SupervisorOptions = SupervisorOptions()
    security: dict[str, str] = {}

    def env(self, role: str, key: str = "") -> dict[str, str] | None:
        """The environment that gives one process its own credential, if any."""
        path = self.security.get(role)
        return {security.ENV: path.format(key=key)} if path else None


def load_host_config(path: str | Path) -> HostSettings:
    """A host's deployment file (TOML, the keys of `HostSettings`), relative paths against the
    file's folder. An unknown key or a wrong type is an error naming the file, the key and the
    type expected."""
    path = Path(path)
    try:
        host = msgspec.toml.decode(path.read_bytes(), type=HostSettings)
    except (OSError, msgspec.DecodeError) as exc:
        raise ValueError(f"{path}: {exc}") from exc
    security = {}
    for role, file in (host.security or {}).items():
        if role not in (*ROLES, "launcher"):
            raise ValueError(f"{path}: [security] {role!r} is not a role ({list(ROLES)})")
        security[role] = file if Path(file).is_absolute() else str(path.parent / file)
    if host.agent is not None and host.agent.key is not None:
        raise ValueError(f"{path}: [agent] key: a host names its robots in robot_keys")
    replace = msgspec.structs.replace
    return replace(
        host,
        agent=host.agent and replace(host.agent, hal_config=_absolute(path, host.agent.hal_config)),
        world=host.world and replace(host.world, ros2=_absolute(path, host.world.ros2)),
        tracker=host.tracker and replace(host.tracker, ros2=_absolute(path, host.tracker.ros2)),
        scenario=_absolute(path, host.scenario),
        security=security or host.security,
    )


def _absolute(path: Path, file: str | None) -> str | None:
    """A path the file at `path` names, made absolute against its folder."""
    return file if file is None or Path(file).is_absolute() else str((path.parent / file).resolve())


class UpOptions(msgspec.Struct, frozen=True, kw_only=True):
    """What `swarm up` was asked on its command line: the host's settings (over its file's)
    and what only the launcher does."""

    host: HostSettings = HostSettings()
    port: int | None = None  # the router's, with the router role and no endpoint given
    no_dashboard: bool = False
    runs_dir: str = "runs"
    record: bool = True

    @classmethod
    def from_args(cls, args: argparse.Namespace, file: HostSettings | None = None) -> UpOptions:
        """The options of `swarm up`'s parser (swarm/cli/up.py): each field from the flag of
        its name, but the comma-separated lists, `--run`'s default and `--no-record`; a role
        table's fields from the flags of their names given, over the host `file`'s table."""

        def listed(value: str | None) -> list[str] | None:
            return [v.strip() for v in value.split(",") if v.strip()] if value else None

        def named(kind: type[msgspec.Struct]) -> dict[str, Any]:
            return {
                name: getattr(args, name) for name in kind.__struct_fields__ if hasattr(args, name)
            }

        def table(name: str, kind: type[msgspec.Struct]) -> Any:
            """The file's table with the flags given for its fields: each flag's destination
            is the field's name, or TABLE_FIELD where another table has the same field."""
            given = {}
            for field in kind.__struct_fields__:
                value = getattr(args, f"{name}_{field}", getattr(args, field, None))
                if value not in (None, False):
                    given[field] = value
            mine = getattr(file, name) if file is not None else None
            return msgspec.structs.replace(mine or kind(), **given) if given else mine

        host = {k: v for k, v in named(HostSettings).items() if k not in TABLES} | {
            "run": None if args.run == "demo" else args.run,  # "demo": --run's default
            "roles": listed(args.roles),
            "robot_keys": listed(args.robot_keys),
        }
        tables = {name: table(name, kind) for name, kind in TABLES.items()}
        settings = msgspec.structs.replace(msgspec.convert(host, HostSettings), **tables)
        up = msgspec.convert(named(cls) | {"record": not args.no_record}, cls)
        return msgspec.structs.replace(up, host=settings)


def host_plan(options: UpOptions, sc: Scenario, file: HostSettings | None = None) -> HostPlan:
    """Command-line options over the host file over the defaults (every role, loopback)."""
    host = options.host.over(file or HostSettings())
    roles = list(host.roles or DEFAULT_ROLES)
    bad = sorted(set(roles) - set(ROLES))
    if bad or not roles:
        raise ValueError(f"roles must be some of {list(ROLES)}, got {roles}")
    if "world" in roles and "tracker" in roles:
        raise ValueError("roles world and tracker both publish the truth: choose one")
    if options.no_dashboard and "dashboard" in roles:
        roles = [r for r in roles if r != "dashboard"]
    # `swarm up` namespaces its run itself unless told one.
    run = host.run or f"{time.strftime('%Y%m%d-%H%M%S')}-{os.getpid()}"
    listen = list(host.listen or [])
    if "router" in roles and not listen:
        listen = [f"tcp/127.0.0.1:{options.port or free_port()}"]
    return HostPlan(
        run=run,
        roles=roles,
        listen=listen,
        peers=list(host.peers or []),
        connect=host.connect or (listen[0] if "router" in roles else zenoh_config.DEFAULT_ENDPOINT),
        robot_keys=list(host.robot_keys or [bus.robot_key(i) for i in range(sc.robots)]),
        dashboard_port=host.dashboard_port or 8080,
        agent=host.agent or AgentOptions(),
        world=host.world or WorldOptions(),
        tracker=host.tracker or TrackerOptions(),
        supervisor=host.supervisor or SupervisorOptions(),
        security=dict(host.security or {}),
    )
