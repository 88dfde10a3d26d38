"""What every `swarm` command shares: the bus and scenario options, and the scenario they make."""

from __future__ import annotations

import argparse
from collections.abc import Callable
from pathlib import Path
from typing import TYPE_CHECKING, Any, TypeVar

import msgspec
import msgspec.inspect

from swarm.protocol import zenoh_config

if TYPE_CHECKING:
    from swarm.protocol.scarab_ros2 import ScarabConfig
    from swarm.run.role_spec import OptionsBase, RoleSpec
    from swarm.scenario.config import Scenario

    Opts = TypeVar("Opts", bound=OptionsBase)

Handler = Callable[[argparse.Namespace], int]


def scenario_from(args: argparse.Namespace) -> Scenario:
    from swarm.scenario.config import Scenario, load_scenario

    overrides: dict[str, Any] = {
        "object": getattr(args, "object", None),
        "robots": getattr(args, "robots", None),
        "seed": getattr(args, "seed", None),
        "clock": getattr(args, "clock", None),
        "trajectory": getattr(args, "trajectory", None),
        "goal": tuple(float(v) for v in args.goal.split(","))
        if getattr(args, "goal", None)
        else None,
        "duration": getattr(args, "duration", None),
        "link": getattr(args, "link", None),
    }
    if getattr(args, "scenario", None):
        return load_scenario(Path(args.scenario), **overrides)
    return Scenario(**{k: v for k, v in overrides.items() if v is not None})


def common_options(
    p: argparse.ArgumentParser, scenario: bool = True, on_the_bus: bool = True
) -> None:
    """The options every role shares; `on_the_bus=False` for commands that open no session
    (no router, run id or clock: `swarm run` is lockstep in one process)."""
    if on_the_bus:
        p.add_argument("--connect", default=zenoh_config.DEFAULT_ENDPOINT, help="router endpoint")
        p.add_argument("--run", default="demo", help="run id (namespace of every key)")
    p.add_argument("--log-level", default="INFO")
    if scenario:
        p.add_argument("--scenario", help="TOML scenario file")
        p.add_argument("--object", help="torus | L | PATH.toml")
        p.add_argument("--robots", type=int)
        p.add_argument("--seed", type=int)
        if on_the_bus:
            p.add_argument("--clock", choices=["realtime", "lockstep"])
        p.add_argument("--trajectory", choices=["waypoint", "linear", "sinusoidal", "polyline"])
        p.add_argument("--goal", help="X,Y of the waypoint")
        p.add_argument("--duration", type=float, help="simulated seconds before failure")
        p.add_argument(
            "--link",
            help="the link model's preset: off, wifi-lab, wifi-busy, wifi-bad (a scenario "
            "file's [link] table sets each field; swarm/protocol/link.py)",
        )


def spec_option(p: argparse.ArgumentParser) -> None:
    """`--spec FILE`, a role's whole start as `swarm up` wrote it (swarm/run/role_spec.py); it
    goes last, after every other option of the role, whose defaults it keeps to refuse a mix."""
    p.add_argument(
        "--spec",
        metavar="FILE",
        help="start from this role spec (JSON, written by swarm up) instead of the flags",
    )
    p.set_defaults(flag_defaults={a.dest: a.default for a in p._actions if a.dest != "help"})


def role_spec(
    args: argparse.Namespace, kind: type[Opts], scenario: bool = True
) -> tuple[RoleSpec, Opts]:
    """The role's spec: from `--spec FILE`, or else from its flags (and the scenario's)."""
    from swarm.run.role_spec import from_flags, load_spec

    if args.spec:
        given = [
            dest
            for dest, default in args.flag_defaults.items()
            if dest != "spec" and getattr(args, dest, default) != default
        ]
        if given:
            flags = ", ".join("--" + d.replace("_", "-") for d in sorted(given))
            raise ValueError(f"--spec holds the whole start: drop {flags}")
        return load_spec(Path(args.spec), kind)
    return from_flags(args, kind, scenario_from(args) if scenario else None)


def scarab_config(path: str | None) -> ScarabConfig:
    """The robot-side ROS 2 configuration: a TOML file, or the defaults with an empty path."""
    from swarm.protocol.scarab_ros2 import ScarabConfig

    return ScarabConfig.load(path) if path else ScarabConfig()


def option_flags(
    p: argparse.ArgumentParser,
    kind: type[msgspec.Struct],
    names: list[str],
    *,
    over: bool = False,
    renamed: dict[str, tuple[str, str]] | None = None,
) -> None:
    """Flags for the fields `names` of a role's options, from the Struct itself (each field's
    type, default and `Meta(description=...)`): the role's own command takes its defaults;
    `over` (`swarm up`) leaves every flag unset unless given, so a host file's table keeps its
    value. `renamed`: field → (flag, dest) where the field's own name would be ambiguous."""
    fields = {f.name: f for f in msgspec.inspect.type_info(kind).fields}  # type: ignore[attr-defined]
    for name in names:
        field = fields[name]
        kind_info, help_text = field.type, None
        if isinstance(kind_info, msgspec.inspect.Metadata):
            help_text = (kind_info.extra_json_schema or {}).get("description")
            kind_info = kind_info.type
        if isinstance(kind_info, msgspec.inspect.UnionType):  # X | None
            kind_info = next(
                t for t in kind_info.types if not isinstance(t, msgspec.inspect.NoneType)
            )
        flag, dest = (renamed or {}).get(name, ("--" + name.replace("_", "-"), name))
        default = None if over or field.default is msgspec.NODEFAULT else field.default
        if isinstance(kind_info, msgspec.inspect.BoolType):
            p.add_argument(flag, dest=dest, action="store_true", help=help_text)
            continue
        extra: dict[str, Any] = {}
        if isinstance(kind_info, msgspec.inspect.LiteralType):
            extra["choices"] = list(kind_info.values)
        elif isinstance(kind_info, msgspec.inspect.FloatType):
            extra["type"] = float
        elif isinstance(kind_info, msgspec.inspect.IntType):
            extra["type"] = int
        p.add_argument(flag, dest=dest, default=default, help=help_text, **extra)
