"""`swarm up`: every role of a host, stopped by PID."""

from __future__ import annotations

import argparse

from swarm.cli.options import common_options, option_flags, scenario_from
from swarm.log import configure


def _up(args: argparse.Namespace) -> int:
    from swarm.run.host_plan import UpOptions, load_host_config
    from swarm.run.launcher import launch

    configure("up", level=args.log_level)
    host = load_host_config(args.host_config) if args.host_config else None
    if not args.scenario and host is not None and host.scenario:
        args.scenario = host.scenario
    sc = scenario_from(args)
    if sc.robots:  # 0: robots join later (swarm join)
        sc.check_team()
    return launch(UpOptions.from_args(args, host), sc, host)


def add_up_command(sub: argparse._SubParsersAction) -> None:
    """`swarm up`: every role of a host, stopped by PID."""
    from swarm.run.role_spec import AgentOptions, SupervisorOptions, WorldOptions

    p = sub.add_parser("up", help="launch router, world, supervisor and N agents")
    common_options(p)
    p.add_argument("--runs-dir", default="runs")
    p.add_argument("--port", type=int, help="router port (default: a free one)")
    p.add_argument("--no-dashboard", action="store_true")
    p.add_argument(
        "--no-record", action="store_true", help="do not record the run (default: RUNS/RUN/bag)"
    )
    p.add_argument("--dashboard-port", type=int, help="the dashboard's port (default 8080)")
    p.add_argument(
        "--host-config",
        help="this host's part of a multi-host deployment (TOML; see docs/DEPLOYMENT.md)",
    )
    p.add_argument(
        "--roles",
        help="comma-separated: router,world|tracker,supervisor,agents,dashboard "
        "(default: all but tracker)",
    )
    p.add_argument("--listen", action="append", help="this host's router endpoint (repeatable)")
    p.add_argument("--peer", dest="peers", action="append", help="another host's router")
    p.add_argument("--robot-keys", help="comma-separated keys of this host's robots")
    # The role tables' flags (swarm/run/host_plan.py, HostSettings), over a host file's.
    option_flags(p, AgentOptions, ["hal", "hal_config"], over=True)
    renamed = {"ros2": ("--ros2-config", "world_ros2")}  # "--ros2" would say nothing of whose
    option_flags(p, WorldOptions, ["ros2"], over=True, renamed=renamed)
    supervisor = ["report", "trace", "wait_start", "exit_when_done"]
    option_flags(p, SupervisorOptions, supervisor, over=True)
    p.set_defaults(handler=_up, connect=None)
