"""Append-only JSON Lines files: a batch's results and batches, the seed ledger. A line is
appended whole and synced, so a killed writer loses at most the line it was writing, which a
reader skips."""

from __future__ import annotations

import json
import os
from pathlib import Path
from typing import Any


def read_records(path: Path) -> list[dict[str, Any]]:
    """The objects of a JSON Lines file ([] if there is none); a torn last line is skipped."""
    if not path.exists():
        return []
    rows = []
    for line in path.read_text().splitlines():
        try:
            rows.append(json.loads(line))
        except json.JSONDecodeError:
            continue
    return rows


def append_record(path: Path, row: dict[str, Any]) -> None:
    """Append one object as a line, synced to disk before returning."""
    path.parent.mkdir(parents=True, exist_ok=True)
    with path.open("a") as f:
        f.write(json.dumps(row, default=str) + "\n")
        f.flush()
        os.fsync(f.fileno())
