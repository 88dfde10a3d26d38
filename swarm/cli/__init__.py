"""The `swarm` command: one subcommand per role or tool, each module a group of them with its
handlers beside their options: `roles` (params, router, world, tracker, agent, supervisor,
dashboard), `recording` (record, replay), `run` (one lockstep run in this process), `experiment`
(batches and reports), `up` (every role of a host); `options` holds what they share."""

from __future__ import annotations

import argparse
import sys
from collections.abc import Sequence

from swarm import __version__
from swarm.cli.experiment import add_experiment_command
from swarm.cli.options import Handler
from swarm.cli.recording import add_recording_commands
from swarm.cli.roles import add_role_commands
from swarm.cli.run import add_run_command
from swarm.cli.up import add_up_command

__all__ = ["build_parser", "main"]


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(
        prog="swarm",
        description="Multi-robot caging and transport: one subcommand per role or tool.",
    )
    parser.add_argument("--version", action="version", version=f"swarm {__version__}")
    sub = parser.add_subparsers(dest="command", required=True)
    commands = (
        add_role_commands,
        add_recording_commands,
        add_run_command,
        add_experiment_command,
        add_up_command,
    )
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
