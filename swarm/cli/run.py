"""`swarm run`: one scenario in this process, lockstep, without Zenoh (the experiments' runner)."""

from __future__ import annotations

import argparse
import json
import time
from pathlib import Path

from swarm.cli.options import common_options, scenario_from
from swarm.log import configure
from swarm.protocol import bus


def _run(args: argparse.Namespace) -> int:
    from swarm.run.inprocess import run_inprocess
    from swarm.supervisor.report import summary, write_report, write_trace

    configure("run", level=args.log_level)
    sc = scenario_from(args).replace(clock="lockstep")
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
    print(json.dumps(summary(results), indent=2))
    return 0 if results["success"] else 1


def add_run_command(sub: argparse._SubParsersAction) -> None:
    """One scenario in this process, lockstep: the experiments' runner."""
    p = sub.add_parser(
        "run", help="run one scenario in this process (lockstep, no Zenoh): the experiments' runner"
    )
    common_options(p, on_the_bus=False)
    p.add_argument("--report", help="write the run report (JSON) here")
    p.add_argument("--trace", help="write the per-tick trace (JSON) here")
    p.add_argument("--no-laser", action="store_true", help="skip the laser (unused by the caging)")
    p.add_argument("--record", metavar="DIR", help="write the run as a rosbag2 bag (MCAP) here")
    p.set_defaults(handler=_run)
