"""Logging set-up: every line names the process role and, for robots, the robot's bus key."""

from __future__ import annotations

import logging
import sys


def configure(role: str, key: str | None = None, level: str = "INFO") -> None:
    tag = f"{role}:{key}" if key else role
    logging.basicConfig(
        level=getattr(logging, level.upper(), logging.INFO),
        format=f"%(asctime)s %(levelname)s [{tag}] %(name)s: %(message)s",
        stream=sys.stderr,
        force=True,
    )
