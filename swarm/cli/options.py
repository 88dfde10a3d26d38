"""What every `swarm` command shares: the bus and scenario options, and the scenario they make."""

from __future__ import annotations

import argparse
from collections.abc import Callable
from pathlib import Path
from typing import TYPE_CHECKING, Any

from swarm.protocol import zenoh_config

if TYPE_CHECKING:
    from swarm.protocol.scarab_ros2 import ScarabConfig
    from swarm.scenario.config import Scenario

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


def scarab_config(path: str | None) -> ScarabConfig:
    """The robot-side ROS 2 configuration: a TOML file, or the defaults with an empty path."""
    from swarm.protocol.scarab_ros2 import ScarabConfig

    return ScarabConfig.load(path) if path else ScarabConfig()
