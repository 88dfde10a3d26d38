"""Recording a live run and playing a bag back (docs/RECORDING.md)."""

from __future__ import annotations

import argparse
import os
from pathlib import Path

from swarm.cli.options import common_options, option_flags, role_spec, spec_option
from swarm.log import configure
from swarm.protocol import bus, zenoh_config


def _record(args: argparse.Namespace) -> int:
    from swarm.record.recorder import Recorder
    from swarm.run.role_spec import RecordOptions

    spec, opts = role_spec(args, RecordOptions, scenario=False)
    configure("record", level=spec.log_level)
    os.nice(opts.nice)  # before the session: Zenoh's threads inherit it
    with bus.role_session(spec.connect, "record") as (session, stop):
        Recorder(session, bus.Keys(spec.run), Path(opts.out)).run(stop)
    return 0


def _replay(args: argparse.Namespace) -> int:
    from swarm.record.replay import replay

    configure("replay", level=args.log_level)
    with bus.role_session(args.connect, "replay") as (session, stop):
        return replay(
            session, Path(args.bag), args.run, args.speed, args.start, stop, not args.stay
        )


def add_recording_commands(sub: argparse._SubParsersAction) -> None:
    """Recording a live run and playing a bag back (docs/RECORDING.md)."""
    from swarm.run.role_spec import RecordOptions

    p = sub.add_parser("record", help="record a run into a rosbag2 bag (MCAP) as it goes")
    common_options(p, scenario=False)
    option_flags(p, RecordOptions, ["out", "nice"])
    spec_option(p)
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
