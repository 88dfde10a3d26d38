"""The `swarm` command: one subcommand per role or tool."""

from __future__ import annotations

import argparse
import json
import logging
import signal
import sys
import time
import uuid
from collections.abc import Callable, Sequence
from dataclasses import replace
from pathlib import Path
from typing import TYPE_CHECKING, Any

from swarm import __version__
from swarm.log import configure
from swarm.protocol import bus, zenoh_config

if TYPE_CHECKING:
    from swarm.hal.base import RobotHAL
    from swarm.protocol.scarab_ros2 import ScarabConfig
    from swarm.scenario.config import Scenario

Handler = Callable[[argparse.Namespace], int]
log = logging.getLogger("swarm.cli")


def _scenario(args: argparse.Namespace) -> Scenario:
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
    }
    if getattr(args, "scenario", None):
        return load_scenario(Path(args.scenario), **overrides)
    return Scenario(**{k: v for k, v in overrides.items() if v is not None})


def _common(p: argparse.ArgumentParser, scenario: bool = True, on_the_bus: bool = True) -> None:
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


def _params(args: argparse.Namespace) -> int:
    from swarm.control.params import ControllerParams

    print(json.dumps(ControllerParams().as_dict(), indent=2))
    return 0


def _router(args: argparse.Namespace) -> int:
    configure("router", level=args.log_level)
    return bus.run_router(args.listen or None, args.peer or None, args.config)


def _world(args: argparse.Namespace) -> int:
    from swarm.sim.floor import build_world
    from swarm.sim.roster import Roster
    from swarm.sim.server import ServeOptions, WorldServer

    configure("world", level=args.log_level)
    sc = _scenario(args)
    shape = sc.shape()
    cage = sc.cage()
    world, spawn = build_world(sc, arena=args.arena)
    centre = (sc.object_x, sc.object_y)
    with bus.role_session(args.connect, "world") as (session, stop):
        server = WorldServer(
            session,
            bus.Keys(args.run),
            world,
            Roster(
                spawn,
                (*centre, cage.radius + sc.spawn_inner, cage.radius + sc.spawn_outer),
                # A real robot whose agent is gone still stands on the floor, motors stopped.
                remove_departed=(args.departed or ("keep" if args.ros2 is not None else "remove"))
                == "remove",
            ),
            ServeOptions(
                clock=sc.clock,
                expected_robots=sc.robots if sc.clock == "lockstep" else 0,
                lockstep_timeout=args.lockstep_timeout,
                supervised=args.supervised,
                ros2=_scarab_config(args.ros2) if args.ros2 is not None else None,
                publish_truth=not args.no_truth,
                latency_min_robots=args.latency_min_robots,
            ),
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
            if args.latency_report:
                Path(args.latency_report).write_text(json.dumps(server.meter.report()))
    return 0


def _tracker(args: argparse.Namespace) -> int:
    from swarm.sim.floor import world_info
    from swarm.sim.tracker import TrackerBridge

    configure("tracker", level=args.log_level)
    sc = _scenario(args)
    info = world_info(sc.shape(), sc.params().robot_radius, "realtime", sc.seed)
    with bus.role_session(args.connect, "tracker") as (session, stop):
        bridge = TrackerBridge(
            session,
            bus.Keys(args.run),
            _scarab_config(args.ros2),
            info,
            rate=args.rate,
            smoothing=args.smoothing,
        )
        bridge.run(stop)
    return 0


def _scarab_config(path: str | None) -> ScarabConfig:
    """The robot-side ROS 2 configuration: a TOML file, or the defaults with an empty path."""
    from swarm.protocol.scarab_ros2 import ScarabConfig

    return ScarabConfig.load(path) if path else ScarabConfig()


def _agent(args: argparse.Namespace) -> int:
    from swarm.robot.agent import Agent
    from swarm.scenario.config import Scenario

    key = args.key or uuid.uuid4().hex[:10]
    configure("agent", key, args.log_level)
    sc = Scenario(**{}) if not args.scenario else _scenario(args)
    params = sc.params()
    with bus.role_session(args.connect, f"agent {key}") as (session, stop):
        if args.hal == "simulated":
            from swarm.hal.simulated import SimulatedHAL

            hal: RobotHAL = SimulatedHAL(session, bus.Keys(args.run), key)
        else:
            from swarm.hal.scarab import ScarabHAL

            hal = ScarabHAL(session, bus.Keys(args.run), key, _scarab_config(args.hal_config))
        agent = Agent(session, bus.Keys(args.run), hal, params, state_cells=sc.state_cells)
        try:
            agent.run(stop)
        finally:
            agent.close()
    return 0


def _supervisor(args: argparse.Namespace) -> int:
    from swarm.supervisor.node import Supervisor
    from swarm.supervisor.report import write_report, write_trace
    from swarm.supervisor.setup import supervisor_setup

    configure("supervisor", level=args.log_level)
    sc = _scenario(args)
    with bus.role_session(args.connect, "supervisor") as (session, stop):
        sup = Supervisor(
            session,
            bus.Keys(args.run),
            **supervisor_setup(sc),
            autostart=not args.wait_start,
            trace=bool(args.trace),
        )

        def report() -> None:
            if args.report:
                write_report(Path(args.report), sc, sup.results())
            if args.trace and sup.core.trace is not None:
                write_trace(Path(args.trace), sup.core.trace)

        sup.run(stop, linger=1.0 if args.exit_when_done else float("inf"), on_done=report)
        report()
    return 0


def _record(args: argparse.Namespace) -> int:
    from swarm.record.recorder import Recorder

    configure("record", level=args.log_level)
    with bus.role_session(args.connect, "record") as (session, stop):
        Recorder(session, bus.Keys(args.run), Path(args.out)).run(stop)
    return 0


def _replay(args: argparse.Namespace) -> int:
    from swarm.record.replay import replay

    configure("replay", level=args.log_level)
    with bus.role_session(args.connect, "replay") as (session, stop):
        return replay(
            session, Path(args.bag), args.run, args.speed, args.start, stop, not args.stay
        )


def _dashboard(args: argparse.Namespace) -> int:
    from dashboard.app import Dashboard

    configure("dashboard", level=args.log_level)
    with bus.role_session(args.connect, "dashboard") as (session, stop):
        Dashboard(session, bus.Keys(args.run), host=args.host, port=args.port).run(stop)
    return 0


def _run(args: argparse.Namespace) -> int:
    from swarm.run.inprocess import run_inprocess
    from swarm.supervisor.report import write_report, write_trace

    configure("run", level=args.log_level)
    sc = replace(_scenario(args), clock="lockstep")
    sc.check_team()
    writer = None
    if args.record:
        from swarm.protocol.messages import encode
        from swarm.record.bag import BagWriter
        from swarm.sim.floor import world_info

        writer = BagWriter(Path(args.record), "run", sc.params().robot_radius)
        start_ns = time.time_ns()
        record = writer.record
        info = world_info(sc.shape(), sc.params().robot_radius, "lockstep", sc.seed)
        record(bus.Keys("run").world_info, start_ns, encode(info))

        def tap(key: str, stamp: float, payload: bytes) -> None:  # log time: start + run time
            record(key, start_ns + round(stamp * 1e9), payload)

    try:
        results, trace = run_inprocess(
            sc, trace=bool(args.trace), scans=not args.no_laser, tap=tap if writer else None
        )
    finally:
        if writer is not None:
            writer.close()
    if args.report:
        write_report(Path(args.report), sc, results)
    if args.trace and trace is not None:
        write_trace(Path(args.trace), trace)
    keys = ("success", "phase", "t_first_closure", "t_all_transport", "t_success", "rmse")
    print(json.dumps({k: results.get(k) for k in (*keys, "sim_time", "wall_time")}, indent=2))
    return 0 if results["success"] else 1


def _value(text: str) -> object:
    """A sweep value: JSON (numbers, true/false) or else a plain string (a rule's name)."""
    try:
        return json.loads(text)
    except json.JSONDecodeError:
        return text


def _experiment(args: argparse.Namespace) -> int:
    from swarm.run import experiments as ex
    from swarm.run.results import write_outputs

    configure("experiment", level=args.log_level)
    out = Path(args.out or Path("results") / args.which)
    objects = [o for o in args.objects.split(",") if o]
    from dataclasses import fields

    from swarm.scenario.config import Scenario

    scenario_fields = {f.name for f in fields(Scenario)}
    overrides: dict[str, object] = {}  # controller parameters
    scenario: dict[str, object] = {}  # scenario keys (e.g. goal_correction=false)
    for item in args.set or []:
        name, sep, text = item.partition("=")
        if not sep:
            raise ValueError(f"--set wants NAME=VALUE, got {item!r}")
        (scenario if name in scenario_fields else overrides)[name] = _value(text)
    parameter = None
    kind = "sweep" if args.which == "ablation" else args.which
    block = args.seeds or ex.DEFAULT_BLOCK.get(kind, "tuning")
    seed = ex.seed_base(block)
    supervisor_rows = [r for r in (args.rows or "").split(",") if r]
    if args.which == "table2":
        sizes = [int(n) for n in args.sizes.split(",")] if args.sizes else None
        per_band = None
        if args.per_band is not None:
            per_band = {(o, b): args.per_band for o in objects for b in ("small", "large")}
        trials = ex.table2_trials(
            objects,
            sizes,
            per_band,
            seed,
            args.duration or 600.0,
            overrides,
            scenario,
            rows=supervisor_rows or tuple(ex.SUPERVISOR_ROWS),
        )
    elif args.which == "table3":
        ff = (False, True) if args.ablation else (False,)
        trials = ex.table3_trials(
            args.trials or 10,
            seed,
            ff,
            args.duration or 400.0,
            overrides,
            scenario,
            rows=supervisor_rows or ("alone", "both"),
        )
    elif args.which == "ablation":
        if overrides or scenario:
            raise ValueError("ablation runs each deviation against the defaults: no --set")
        deviations = [d for d in (args.deviations or "").split(",") if d]
        trials = ex.ablation_trials(
            objects,
            args.per_band or 36,
            seed,
            args.duration or 600.0,
            deviations or tuple(ex.DEVIATIONS),
            *(supervisor_rows[:1] or ["both"]),
        )
        if len(supervisor_rows) > 1:
            raise ValueError("ablation runs one supervisor row (--rows ROW)")
    elif args.which == "sweep":
        if not args.param or not args.values:
            raise ValueError("sweep needs --param NAME and --values V1,V2,...")
        parameter = args.param
        named = (args.sizes or "n_min,n_max,20").split(",")
        sweep_sizes: list[str | int] = [s if s.startswith("n_") else int(s) for s in named]
        values = [_value(v) for v in args.values.split(",")]
        trials = ex.sweep_trials(
            parameter,
            values,
            objects,
            sweep_sizes,
            args.trials or 5,
            seed,
            args.duration or 600.0,
            overrides,
            scenario,
        )
        out = Path(args.out or Path("results") / f"sweep-{parameter}")
    elif args.which == "sweeps":  # every sweep under --out at a glance
        from swarm.control.params import ControllerParams
        from swarm.run.tables import sweeps_summary

        table = sweeps_summary(out, ControllerParams().as_dict())
        (out / "sweeps.md").write_text(table)
        print(table)
        return 0
    elif args.doc:  # report --doc FILE: FILE's results tables made again from their files
        from swarm.run.tables import doc_table_blocks, refresh_doc_tables

        doc = Path(args.doc)
        doc.write_text(refresh_doc_tables(doc.read_text(), Path.cwd()))
        for kind, source in doc_table_blocks(doc.read_text()):
            print(f"{doc}: {kind} from {source}")
        return 0
    elif args.format:  # report --format csv|parquet: one row per trial
        from swarm.run.results import write_trials

        rows = ex.load_results(out / "results.jsonl")
        written = write_trials(rows, out / f"trials.{args.format}", args.format)
        print(f"{written}: {len(rows)} trials")
        return 0
    else:  # report: tables and figures again from what the results file holds
        rows = ex.load_results(out / "results.jsonl")
        experiment = rows[0]["experiment"] if rows else ""
        if experiment.startswith("sweep-"):
            parameter = experiment.removeprefix("sweep-")
        for path in write_outputs(experiment.split("-")[0], rows, out, parameter):
            print(path)
        return 0
    print(f"{len(trials)} trials -> {out / 'results.jsonl'}", flush=True)

    def interrupt(signum: int, frame: object) -> None:
        raise KeyboardInterrupt

    # SIGTERM too (and SIGINT even where a background shell ignored it): stop and keep results.
    signal.signal(signal.SIGTERM, interrupt)
    signal.signal(signal.SIGINT, interrupt)
    try:
        rows = ex.run_batch(
            trials,
            out,
            args.workers,
            progress=not args.no_progress,
            seeds=block,
            record=args.record,
        )
    except KeyboardInterrupt:
        print("interrupted: finished trials are kept; run the same command to resume")
        return 130
    for path in write_outputs(args.which, rows, out, parameter):
        print(path)
    print((out / "table.md").read_text())
    return 0


def _up(args: argparse.Namespace) -> int:
    from swarm.run.host_plan import UpOptions, load_host_config
    from swarm.run.launcher import launch

    configure("up", level=args.log_level)
    host = load_host_config(args.host_config) if args.host_config else {}
    if not args.scenario and "scenario" in host:
        args.scenario = host["scenario"]
    sc = _scenario(args)
    if sc.robots:  # 0: robots join later (swarm join)
        sc.check_team()
    return launch(UpOptions.from_args(args), sc, host)


def _role_commands(sub: argparse._SubParsersAction) -> None:
    """One process per role: params, router, world, tracker, agent, supervisor, dashboard."""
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
    p.set_defaults(handler=_router)

    p = sub.add_parser("world", help="run the physics world server")
    _common(p)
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
    p.set_defaults(handler=_world)

    p = sub.add_parser(
        "tracker", help="real robots: the run's truth from motion capture (ROS 2), for judging"
    )
    _common(p)
    p.add_argument("--ros2", metavar="CONFIG", help="ROS 2 config (TOML): layout and topics")
    p.add_argument("--rate", type=float, default=20.0, help="truth messages per second")
    p.add_argument(
        "--smoothing",
        type=float,
        default=0.0,
        help="report the object's position averaged over this many seconds (noisy trackers)",
    )
    p.set_defaults(handler=_tracker)

    p = sub.add_parser("agent", help="run one robot's agent")
    _common(p)
    p.add_argument("--hal", choices=["simulated", "scarab"], default="simulated")
    p.add_argument(
        "--hal-config",
        help="scarab: the robot's ROS 2 config (TOML: namespace, [ros2], [topics], [limits])",
    )
    p.add_argument("--key", help="bus key (default: random)")
    p.set_defaults(handler=_agent)

    p = sub.add_parser("supervisor", help="run the supervisor")
    _common(p)
    p.add_argument("--report", help="write the run report (JSON) here at the end")
    p.add_argument("--trace", help="write the per-tick trace (JSON) here at the end")
    p.add_argument("--wait-start", action="store_true", help="start idle; wait for a start flag")
    p.add_argument("--exit-when-done", action="store_true")
    p.set_defaults(handler=_supervisor)

    p = sub.add_parser("dashboard", help="run the web dashboard for a run")
    _common(p, scenario=False)
    p.add_argument("--host", default="127.0.0.1")
    p.add_argument("--port", type=int, default=8080)
    p.set_defaults(handler=_dashboard)


def _recording_commands(sub: argparse._SubParsersAction) -> None:
    """Recording a live run and playing a bag back (docs/RECORDING.md)."""
    p = sub.add_parser("record", help="record a run into a rosbag2 bag (MCAP) as it goes")
    _common(p, scenario=False)
    p.add_argument("--out", required=True, help="the bag's folder (must not exist)")
    p.set_defaults(handler=_record)

    p = sub.add_parser("replay", help="play a recorded bag onto the bus, for the dashboard")
    p.add_argument("--connect", default=zenoh_config.DEFAULT_ENDPOINT, help="router endpoint")
    p.add_argument("--run", help="publish under this run id (default: the recording's)")
    p.add_argument("--log-level", default="INFO")
    p.add_argument("bag", help="a bag folder written by swarm up, swarm run or swarm record")
    p.add_argument("--speed", type=float, default=1.0, help="times the recorded pace (0: at once)")
    p.add_argument("--from", dest="start", type=float, default=0.0, help="start at T s into it")
    p.add_argument(
        "--stay", action="store_true", help="at the end, wait for orders (scrub back) until Ctrl-C"
    )
    p.set_defaults(handler=_replay)


def _run_command(sub: argparse._SubParsersAction) -> None:
    """One scenario in this process, lockstep: the experiments' runner."""
    p = sub.add_parser(
        "run", help="run one scenario in this process (lockstep, no Zenoh): the experiments' runner"
    )
    _common(p, on_the_bus=False)
    p.add_argument("--report", help="write the run report (JSON) here")
    p.add_argument("--trace", help="write the per-tick trace (JSON) here")
    p.add_argument("--no-laser", action="store_true", help="skip the laser (unused by the caging)")
    p.add_argument("--record", metavar="DIR", help="write the run as a rosbag2 bag (MCAP) here")
    p.set_defaults(handler=_run)


def _experiment_command(sub: argparse._SubParsersAction) -> None:
    """The paper's experiments as batches, and their reports."""
    p = sub.add_parser("experiment", help="run the paper's experiments (E1-E3) as batches")
    p.add_argument("which", choices=["table2", "table3", "ablation", "sweep", "report", "sweeps"])
    p.add_argument("--out", help="results folder (default results/<experiment>)")
    p.add_argument("--workers", type=int, help="parallel trials (default: every core)")
    p.add_argument(
        "--seeds",
        choices=["tuning", "evaluation"],
        help="seed block (default: evaluation for table2 and table3, tuning for sweeps and the "
        "ablation; the block is recorded in batches.jsonl)",
    )
    p.add_argument(
        "--rows",
        help="table2/table3: supervisor rows, of alone,governor,both (default: table2 all "
        "three, table3 alone,both); ablation: the one row it runs (default both)",
    )
    p.add_argument("--deviations", help="ablation: which deviations (default: all)")
    p.add_argument(
        "--format",
        choices=["csv", "parquet"],
        help="report: one row per trial as trials.csv or trials.parquet (parquet needs pyarrow)",
    )
    p.add_argument(
        "--doc",
        help="report: refresh the results tables of this Markdown file (run from the repository)",
    )
    p.add_argument("--duration", type=float, help="simulated timeout per trial (s)")
    p.add_argument("--objects", default="torus,L")
    p.add_argument("--sizes", help="table2: team sizes (default n_min..20); sweep: n_min,n_max,20")
    p.add_argument(
        "--per-band", type=int, help="table2: trials per band instead of the paper's; ablation: 36"
    )
    p.add_argument("--trials", type=int, help="trials per cell (table3: 10, sweep: 5)")
    p.add_argument("--ablation", action="store_true", help="table3: also with ċ feed-forward")
    p.add_argument("--param", help="sweep: controller parameter")
    p.add_argument("--values", help="sweep: comma-separated values")
    p.add_argument(
        "--set",
        action="append",
        metavar="NAME=VALUE",
        help="override a controller parameter or a scenario key (repeatable)",
    )
    p.add_argument("--no-progress", action="store_true")
    p.add_argument(
        "--record", action="store_true", help="record each trial run as a bag in OUT/bags/"
    )
    p.add_argument("--log-level", default="WARNING")
    p.set_defaults(handler=_experiment)


def _up_command(sub: argparse._SubParsersAction) -> None:
    """`swarm up`: every role of a host, stopped by PID."""
    p = sub.add_parser("up", help="launch router, world, supervisor and N agents")
    _common(p)
    p.add_argument("--report", help="write the run report (JSON) here")
    p.add_argument("--trace", help="write the per-tick trace (JSON) here")
    p.add_argument("--runs-dir", default="runs")
    p.add_argument("--port", type=int, help="router port (default: a free one)")
    p.add_argument("--no-dashboard", action="store_true")
    p.add_argument(
        "--no-record", action="store_true", help="do not record the run (default: RUNS/RUN/bag)"
    )
    p.add_argument("--dashboard-port", type=int, default=8080)
    p.add_argument(
        "--wait-start",
        action="store_true",
        help="the supervisor waits for Start (from the dashboard)",
    )
    p.add_argument(
        "--exit-when-done",
        action="store_true",
        help="with the dashboard too, stop everything when the task ends",
    )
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
    p.add_argument("--hal", choices=["simulated", "scarab"], help="agents' HAL (scarab: ROS 2)")
    p.add_argument("--hal-config", help="scarab: the robots' ROS 2 configuration (TOML)")
    p.add_argument("--ros2-config", help="the world's ROS 2 face configuration (TOML)")
    p.add_argument("--tracker-smoothing", type=float, help="tracker role: its --smoothing (s)")
    p.set_defaults(handler=_up, connect=None)


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(prog="swarm", description=__doc__)
    parser.add_argument("--version", action="version", version=f"swarm {__version__}")
    sub = parser.add_subparsers(dest="command", required=True)
    commands = (_role_commands, _recording_commands, _run_command, _experiment_command, _up_command)
    for add in commands:
        add(sub)
    return parser


def main(argv: Sequence[str] | None = None) -> int:
    parser = build_parser()
    args = parser.parse_args(argv)
    handler: Handler = args.handler
    try:
        return handler(args)
    except ValueError as exc:
        print(f"swarm {args.command}: {exc}", file=sys.stderr)
        return 2


if __name__ == "__main__":
    sys.exit(main())
