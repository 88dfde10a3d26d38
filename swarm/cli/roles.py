"""One process per role: params, router, world, tracker, agent, supervisor, dashboard."""

from __future__ import annotations

import argparse
import json
import logging
import uuid
from pathlib import Path
from typing import TYPE_CHECKING

from swarm.cli.options import common_options, option_flags, role_spec, scarab_config, spec_option
from swarm.log import configure
from swarm.protocol import bus, zenoh_config

if TYPE_CHECKING:
    from swarm.hal.base import RobotHAL
    from swarm.protocol.link import Links
    from swarm.run.role_spec import RoleSpec
    from swarm.scenario.config import Scenario

log = logging.getLogger("swarm.cli")


def _params(args: argparse.Namespace) -> int:
    from swarm.control.params import ControllerParams

    print(json.dumps(ControllerParams().as_dict(), indent=2))
    return 0


def _router(args: argparse.Namespace) -> int:
    from swarm.run.role_spec import RouterOptions

    spec, opts = role_spec(args, RouterOptions, scenario=False)
    configure("router", level=spec.log_level)
    return bus.run_router(opts.listen or None, opts.peer or None, opts.config)


def _world(args: argparse.Namespace) -> int:
    from swarm.run.role_spec import WorldOptions
    from swarm.sim.floor import build_world
    from swarm.sim.roster import Roster
    from swarm.world_server import ServeOptions, WorldServer

    spec, opts = role_spec(args, WorldOptions)
    configure("world", level=spec.log_level)
    sc = _scenario(spec)
    shape = sc.shape()
    cage = sc.cage()
    world, spawn = build_world(sc, arena=opts.arena)
    centre = (sc.object_x, sc.object_y)
    with bus.role_session(spec.connect, "world") as (session, stop):
        server = WorldServer(
            session,
            bus.Keys(spec.run),
            world,
            Roster(
                spawn,
                (*centre, cage.radius + sc.spawn_inner, cage.radius + sc.spawn_outer),
                # A real robot whose agent is gone still stands on the floor, motors stopped.
                remove_departed=(opts.departed or ("keep" if opts.ros2 is not None else "remove"))
                == "remove",
            ),
            ServeOptions(
                clock=sc.clock,
                expected_robots=sc.robots if sc.clock == "lockstep" else 0,
                lockstep_timeout=opts.lockstep_timeout,
                supervised=opts.supervised,
                ros2=scarab_config(opts.ros2) if opts.ros2 is not None else None,
                publish_truth=not opts.no_truth,
                latency_min_robots=opts.latency_min_robots,
            ),
            links=_links(sc) if sc.clock == "lockstep" else None,
        )
        log.info(
            "world up: %s, %d robots expected, clock %s, seed %d",
            shape.name,
            sc.robots,
            sc.clock,
            sc.seed,
        )
        try:
            server.run(stop)
        finally:
            if opts.latency_report:
                Path(opts.latency_report).write_text(json.dumps(server.meter.report()))
    return 0


def _tracker(args: argparse.Namespace) -> int:
    from swarm.run.role_spec import TrackerOptions
    from swarm.sim.floor import world_info
    from swarm.sim.tracker import TrackerBridge

    spec, opts = role_spec(args, TrackerOptions)
    configure("tracker", level=spec.log_level)
    sc = _scenario(spec)
    info = world_info(sc.shape(), sc.params().robot_radius, "realtime", sc.seed)
    with bus.role_session(spec.connect, "tracker") as (session, stop):
        bridge = TrackerBridge(
            session,
            bus.Keys(spec.run),
            scarab_config(opts.ros2),
            info,
            rate=opts.rate,
            smoothing=opts.smoothing,
        )
        bridge.run(stop)
    return 0


def _scenario(spec: RoleSpec) -> Scenario:
    """The spec's scenario, or the default one when it gives none."""
    from swarm.scenario.config import Scenario

    return spec.scenario if spec.scenario is not None else Scenario()


def _links(sc: Scenario) -> Links | None:
    """The scenario's link model for one process (None: off); every process draws each
    channel's fate from the same named stream of the run's seed."""
    from swarm.agent_core import STALE_PERIODS
    from swarm.protocol.link import Links
    from swarm.scenario.streams import Streams

    if sc.link == "off":
        return None
    return Links(sc.link_config(), Streams(sc.seed).rng, STALE_PERIODS * sc.dt)


def _agent(args: argparse.Namespace) -> int:
    from swarm.agent import Agent
    from swarm.run.role_spec import AgentOptions

    spec, opts = role_spec(args, AgentOptions)
    key = opts.key or uuid.uuid4().hex[:10]
    configure("agent", key, spec.log_level)
    sc = _scenario(spec)
    keys = bus.Keys(spec.run)
    with bus.role_session(spec.connect, f"agent {key}") as (session, stop):
        if opts.hal == "simulated":
            from swarm.hal.simulated import SimulatedHAL

            hal: RobotHAL = SimulatedHAL(session, keys, key)
        else:
            from swarm.hal.scarab import ScarabHAL

            hal = ScarabHAL(session, keys, key, scarab_config(opts.hal_config))
        agent = Agent(
            session,
            keys,
            hal,
            sc.params(),
            state_cells=sc.state_cells,
            links=_links(sc),
            clock=sc.clock,
        )
        try:
            agent.run(stop)
        finally:
            agent.close()
    return 0


def _supervisor(args: argparse.Namespace) -> int:
    from swarm.agent_core import STALE_PERIODS
    from swarm.protocol.link import link_report
    from swarm.run.role_spec import SupervisorOptions
    from swarm.supervisor.node import Supervisor
    from swarm.supervisor.report import write_report, write_trace
    from swarm.supervisor.setup import supervisor_setup

    spec, opts = role_spec(args, SupervisorOptions)
    configure("supervisor", level=spec.log_level)
    sc = _scenario(spec)
    with bus.role_session(spec.connect, "supervisor") as (session, stop):
        sup = Supervisor(
            session,
            bus.Keys(spec.run),
            supervisor_setup(sc),
            autostart=not opts.wait_start,
            trace=bool(opts.trace),
        )

        def report() -> None:
            if opts.report:
                results = sup.results()
                if sc.link != "off":  # what the robots' ends of the link model counted
                    results["link"] = link_report(
                        sc.link_config(), STALE_PERIODS * sc.dt, sup.robots_link()
                    )
                write_report(Path(opts.report), sc, results)
            if opts.trace and sup.core.trace is not None:
                write_trace(Path(opts.trace), sup.core.trace)

        sup.run(stop, linger=1.0 if opts.exit_when_done else float("inf"), on_done=report)
        report()
    return 0


def _dashboard(args: argparse.Namespace) -> int:
    from dashboard.app import Dashboard
    from swarm.run.role_spec import DashboardOptions

    spec, opts = role_spec(args, DashboardOptions, scenario=False)
    configure("dashboard", level=spec.log_level)
    with bus.role_session(spec.connect, "dashboard") as (session, stop):
        Dashboard(session, bus.Keys(spec.run), host=opts.host, port=opts.port).run(stop)
    return 0


def _relay(args: argparse.Namespace) -> int:
    import asyncio
    import threading

    from swarm.protocol.link import parse_link
    from swarm.protocol.relay import Relay, parse_endpoint
    from swarm.scenario.streams import Streams

    configure("relay", level=args.log_level)
    spec = {
        name: getattr(args, name)
        for name in ("delay_ms", "jitter_ms")
        if getattr(args, name) is not None
    }
    table: dict[str, object] = {"preset": args.link, **({"state": spec} if spec else {})}
    for name in ("outage_every_s", "outage_s"):
        if getattr(args, name) is not None:
            table[name] = getattr(args, name)
    config = parse_link(table, "relay")
    relay = Relay(
        parse_endpoint(args.listen), parse_endpoint(args.to), config, Streams(args.seed).rng
    )
    stop = threading.Event()
    bus.install_stop_handlers(stop)

    async def serve() -> None:
        done = asyncio.Event()
        loop = asyncio.get_running_loop()
        waiter = threading.Thread(
            target=lambda: (stop.wait(), loop.call_soon_threadsafe(done.set)), daemon=True
        )
        waiter.start()
        await relay.serve(done)

    try:
        asyncio.run(serve())
    finally:
        log.info("relay done: %s", relay.report())
        if args.report:
            Path(args.report).write_text(json.dumps(relay.report()))
    return 0


def add_role_commands(sub: argparse._SubParsersAction) -> None:
    """One process per role: params, router, world, tracker, agent, supervisor, dashboard."""
    from swarm.run.role_spec import (
        AgentOptions,
        DashboardOptions,
        SupervisorOptions,
        TrackerOptions,
    )

    p = sub.add_parser("params", help="print the controller's default parameters as JSON")
    p.set_defaults(handler=_params)

    p = sub.add_parser("router", help="run a Zenoh router")
    p.add_argument(
        "--listen", action="append", help=f"endpoint (repeatable; {zenoh_config.DEFAULT_ENDPOINT})"
    )
    p.add_argument("--peer", action="append", help="another host's router to connect to")
    p.add_argument(
        "--config",
        help="a Zenoh router config file (json5) to start from (default $ZENOH_ROUTER_CONFIG_URI);"
        " --listen and --peer go over it",
    )
    p.add_argument("--log-level", default="INFO")
    spec_option(p)
    p.set_defaults(handler=_router)

    p = sub.add_parser("world", help="run the physics world server")
    common_options(p)
    p.add_argument("--arena", type=float, help="side of a walled square arena (m)")
    p.add_argument("--lockstep-timeout", type=float, default=5.0)
    p.add_argument(
        "--supervised",
        action="store_true",
        help="lockstep: also wait for the supervisor's ack each tick (deterministic)",
    )
    p.add_argument(
        "--ros2",
        nargs="?",
        const="",
        metavar="CONFIG",
        help="serve the robots as the SCARAB's ROS 2 topics (realtime; optional TOML config)",
    )
    p.add_argument(
        "--latency-report", help="at exit, write control latency and delivery (JSON) here"
    )
    p.add_argument(
        "--latency-min-robots",
        type=int,
        default=0,
        metavar="N",
        help="count latencies only while at least N robots are on the floor",
    )
    p.add_argument(
        "--no-truth",
        action="store_true",
        help="with --ros2: publish no ground truth (a `swarm tracker` makes it, as in a lab)",
    )
    p.add_argument(
        "--departed",
        choices=["remove", "keep"],
        help="a robot whose liveliness token goes: its body is removed (default) or stays, "
        "stopped by the motor watchdog (default with --ros2, as a real robot would)",
    )
    spec_option(p)
    p.set_defaults(handler=_world)

    p = sub.add_parser(
        "tracker", help="real robots: the run's truth from motion capture (ROS 2), for judging"
    )
    common_options(p)
    option_flags(p, TrackerOptions, ["ros2", "rate", "smoothing"])
    spec_option(p)
    p.set_defaults(handler=_tracker)

    p = sub.add_parser("agent", help="run one robot's agent")
    common_options(p)
    option_flags(p, AgentOptions, ["hal", "hal_config", "key"])
    spec_option(p)
    p.set_defaults(handler=_agent)

    p = sub.add_parser("supervisor", help="run the supervisor")
    common_options(p)
    option_flags(p, SupervisorOptions, ["report", "trace", "wait_start", "exit_when_done"])
    spec_option(p)
    p.set_defaults(handler=_supervisor)

    p = sub.add_parser(
        "relay",
        help="a TCP relay that plays a lab's Wi-Fi between two hosts (delay, jitter, outages)",
    )
    p.add_argument("--listen", required=True, help="tcp/HOST:PORT to accept connections on")
    p.add_argument("--to", required=True, help="tcp/HOST:PORT to join each connection to")
    p.add_argument(
        "--link",
        default="off",
        help="a link preset (off, wifi-lab, wifi-busy, wifi-bad; swarm/protocol/link.py) whose "
        "state delay and outages the relay plays; the flags below override it",
    )
    p.add_argument("--delay-ms", type=float)
    p.add_argument("--jitter-ms", type=float)
    p.add_argument("--outage-every-s", type=float, help="mean time between outages (s)")
    p.add_argument("--outage-s", type=float, help="mean length of an outage (s)")
    p.add_argument("--seed", type=int, default=1, help="the relay's random streams")
    p.add_argument("--report", help="at exit, what passed (JSON) here")
    p.add_argument("--log-level", default="INFO")
    p.set_defaults(handler=_relay)

    p = sub.add_parser("dashboard", help="run the web dashboard for a run")
    common_options(p, scenario=False)
    option_flags(p, DashboardOptions, ["host", "port"])
    spec_option(p)
    p.set_defaults(handler=_dashboard)
