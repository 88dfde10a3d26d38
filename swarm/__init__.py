"""Decentralized multi-robot caging and transport (Fink, Michael & Kumar, RSS 2007) over Zenoh.

The design card's modules: `agent` (one robot's process, around its pure core `agent_core`),
`behaviors` (one robot's step: Fig. 3's modes and the fields they compose), `world_server` (the
simulated floor's process); the packages `supervisor` and `hal`. Then one package per concern:
`control` (the equations), `protocol` (the wire), `scenario`, `sim` (the floor), `record`, `run`
(one run, in a process or as processes), `experiment` (batches), `cli`; `log` sets up logging.
README.md's layout table has every module."""

from __future__ import annotations

import importlib
from collections.abc import Callable

__version__ = "0.1.0"


def lazy_face(package: str, face: dict[str, str]) -> Callable[[str], object]:
    """A package's `__getattr__` (PEP 562) for its public face: each name of `face` imported
    from its module when first asked for, so importing one light module of the package does
    not load the heavy ones beside it."""

    def getattr_(name: str) -> object:
        if name not in face:
            raise AttributeError(f"module {package!r} has no attribute {name!r}")
        return getattr(importlib.import_module(face[name]), name)

    return getattr_
