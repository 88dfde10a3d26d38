"""The seed blocks and their ledger: which block a batch may draw from, and the record of every
batch that did.

A block is a range of trial seeds (`SeedBlock.base` + 1000 n + i). A *tuning* block takes any batch.
An *evaluation* block is sealed: its first batch opens it for the code tree that ran it
(`swarm/experiment/provenance.py`), and from then on only that code, from a clean tree, may run on
it (the other tables of the same headline, or a resumed batch). Once its results have been seen, a
block's purpose is changed to tuning here, and the next headline draws from a fresh block.

The ledger is a JSON Lines file, `seed-ledger.jsonl`, in the results tree (the nearest one above a
batch's folder; `docs/results/seed-ledger.jsonl` for the repository's results): one line per batch,
appended before it runs. `violations` reads it beside the batches' own records; a test runs it over
`docs/results`.
"""

from __future__ import annotations

import json
import time
from collections.abc import Iterable
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Literal

from swarm.experiment.records import append_record, read_records

LEDGER_NAME = "seed-ledger.jsonl"
BLOCK_SPAN = 200_000  # every trial seed of a block lies in [base, base + BLOCK_SPAN)


@dataclass(frozen=True)
class SeedBlock:
    name: str
    base: int
    purpose: Literal["tuning", "evaluation"]
    note: str


SEED_BLOCKS: dict[str, SeedBlock] = {
    b.name: b
    for b in (
        SeedBlock("tuning", 1, "tuning", "every tuning decision since the first batch"),
        SeedBlock(
            "evaluation",
            700_001,
            "tuning",
            "the first evaluation block: its tables ran at several code states up to "
            "2026-12-15 with design changes between them, so it is a tuning block now",
        ),
        SeedBlock(
            "evaluation-2",
            2_000_001,
            "tuning",
            "opened at 571ede8 for a headline and abandoned before any of its results was read "
            "(the judge changed: an escape needs the object to move, lost is measured from the "
            "robots); its rows are not in the tree, a tuning block now",
        ),
        SeedBlock(
            "evaluation-3",
            2_200_001,
            "evaluation",
            "sealed: the headline of 2026-12-19 (docs/RESULTS.md)",
        ),
    )
}
DEFAULT_BLOCK = {"table2": "evaluation-3", "table3": "evaluation-3", "sweep": "tuning"}


def block(name: str) -> SeedBlock:
    """The seed block of that name."""
    try:
        return SEED_BLOCKS[name]
    except KeyError:
        raise ValueError(f"unknown seed block {name!r}; known: {', '.join(SEED_BLOCKS)}") from None


def seed_base(name: str) -> int:
    """The first seed of a named block."""
    return block(name).base


def block_of_seed(seed: int) -> SeedBlock | None:
    """The block a trial seed belongs to (Table II: base + 1000 n + i; Table III: base + i)."""
    for b in SEED_BLOCKS.values():
        if b.base <= seed < b.base + BLOCK_SPAN:
            return b
    return None


def ledger_path(folder: Path) -> Path:
    """The ledger a batch in FOLDER writes to: the nearest `seed-ledger.jsonl` in FOLDER or above
    it, else a new one beside FOLDER."""
    folder = folder.resolve()
    for parent in (folder, *folder.parents):
        if (parent / LEDGER_NAME).is_file():
            return parent / LEDGER_NAME
    return folder.parent / LEDGER_NAME


def known_entries(book: Path, repository: Path | None = None) -> list[dict[str, Any]]:
    """Every entry a batch writing to the ledger BOOK must respect: BOOK's, then those of the
    checkout's own ledger (REPOSITORY/docs/results; default: the running package's checkout), so
    a block the repository sealed stays sealed for a batch whose results go elsewhere."""
    from swarm.experiment.provenance import checkout

    own = (repository or checkout()) / "docs" / "results" / LEDGER_NAME
    entries = read_ledger(book)
    if own.is_file() and own.resolve() != book.resolve():
        entries += read_ledger(own)
    return entries


def read_ledger(path: Path) -> list[dict[str, Any]]:
    """The ledger's entries."""
    return read_records(path)


class SealedBlockError(ValueError):
    """A batch the headline protocol refuses (the message says why and what to do)."""


def check_batch(name: str, prov: dict[str, Any], entries: Iterable[dict[str, Any]]) -> None:
    """Refuse a batch on `name` that the protocol forbids: on an evaluation block, from a dirty
    or unknown tree, or from other code than the one that opened the block."""
    b = block(name)
    if b.purpose != "evaluation":
        return
    if not prov.get("code"):
        raise SealedBlockError(
            f"seed block {name!r} is an evaluation block: a batch on it needs a git checkout "
            "(its commit is the result's provenance)"
        )
    if prov.get("dirty") is not False:
        changed = ", ".join(prov.get("changed") or []) or "unknown state"
        raise SealedBlockError(
            f"seed block {name!r} is an evaluation block: refused from a dirty tree ({changed}); "
            "commit first"
        )
    opened = next((e for e in entries if e.get("block") == name), None)
    if opened is not None and opened.get("code") != prov["code"]:
        raise SealedBlockError(
            f"seed block {name!r} was opened at commit {opened.get('commit', '')[:9]} "
            f"({opened.get('date', '')}) by other code: its results have been seen. Make it a "
            "tuning block and declare a fresh evaluation block in swarm/experiment/ledger.py"
        )


def record_batch(
    path: Path, name: str, experiment: str, folder: Path, trials: int, prov: dict[str, Any]
) -> dict[str, Any]:
    """Append a batch's entry to the ledger at PATH; returns it."""
    try:
        where = str(folder.resolve().relative_to(path.parent.resolve()))
    except ValueError:
        where = str(folder.resolve())
    entry = {
        "block": name,
        "base": seed_base(name),
        "experiment": experiment,
        "folder": where,
        "trials": trials,
        "commit": prov.get("commit", ""),
        "code": prov.get("code", ""),
        "dirty": prov.get("dirty"),
        "date": time.strftime("%Y-%m-%d %H:%M:%S %Z"),
    }
    append_record(path, entry)
    return entry


def violations(root: Path) -> list[str]:
    """What in the results tree ROOT breaks the protocol: a batch on an evaluation block from a
    dirty tree, from code other than the block's first, or missing from the ledger; a result row
    on an evaluation block whose provenance is not its block's code."""
    entries = read_ledger(root / LEDGER_NAME)
    first: dict[str, dict[str, Any]] = {}
    for e in entries:
        first.setdefault(e["block"], e)
    problems = []
    for e in entries:
        b = SEED_BLOCKS.get(e["block"])
        if b is None:
            problems.append(f"{LEDGER_NAME}: unknown block {e['block']!r} ({e.get('folder')})")
        elif b.purpose == "evaluation" and e.get("dirty") is not False:
            problems.append(f"{e.get('folder')}: on evaluation block {b.name} from a dirty tree")
        elif b.purpose == "evaluation" and e.get("code") != first[b.name].get("code"):
            problems.append(
                f"{e.get('folder')}: evaluation block {b.name} reused by other code "
                f"(commit {e.get('commit', '')[:9]}; opened at "
                f"{first[b.name].get('commit', '')[:9]})"
            )
    for batches in sorted(root.rglob("batches.jsonl")):
        folder = str(batches.parent.relative_to(root))
        for line in batches.read_text().splitlines():
            batch = json.loads(line)
            b = SEED_BLOCKS.get(batch.get("seeds") or "")
            if b is None or b.purpose != "evaluation":
                continue
            code = (batch.get("provenance") or {}).get("code")
            if b.name not in first or code != first[b.name].get("code"):
                problems.append(f"{folder}: a batch on evaluation block {b.name} not its code's")
            if not any(e.get("folder") == folder and e["block"] == b.name for e in entries):
                problems.append(f"{folder}: a batch on evaluation block {b.name} not in the ledger")
        results = batches.with_name("results.jsonl")
        for row in read_records(results):
            b = block_of_seed(int(row.get("seed", -1)))
            if b is None or b.purpose != "evaluation":
                continue
            code = (row.get("provenance") or {}).get("code")
            if b.name not in first or code != first[b.name].get("code"):
                problems.append(f"{folder}: trial {row.get('id')} on {b.name} not its code's")
    return problems
