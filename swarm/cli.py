"""The `swarm` command: one subcommand per role or tool."""

from __future__ import annotations

import argparse
import json
import sys
from collections.abc import Callable, Sequence

from swarm import __version__

Handler = Callable[[argparse.Namespace], int]


def _params(args: argparse.Namespace) -> int:
    from swarm.behaviors import ControllerParams

    print(json.dumps(ControllerParams().as_dict(), indent=2))
    return 0


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(prog="swarm", description=__doc__)
    parser.add_argument("--version", action="version", version=f"swarm {__version__}")
    sub = parser.add_subparsers(dest="command", required=True)
    p = sub.add_parser("params", help="print the controller's default parameters as JSON")
    p.set_defaults(handler=_params)
    return parser


def main(argv: Sequence[str] | None = None) -> int:
    parser = build_parser()
    args = parser.parse_args(argv)
    handler: Handler = args.handler
    return handler(args)


if __name__ == "__main__":
    sys.exit(main())
