"""Where a result came from: the commit, the code's own tree, whether the tree was clean, and the
versions of the interpreter and of the packages a trajectory depends on.

Every batch records it in `batches.jsonl` and on every row of its `results.jsonl`; the seed ledger
(`swarm/experiment/ledger.py`) seals an evaluation block to the code tree that first ran it.
"""

from __future__ import annotations

import platform
import subprocess
from importlib import metadata
from pathlib import Path
from typing import Any

import swarm

# What makes a trajectory: the package's own code and the project file that pins what it installs.
CODE_PATHS = ("swarm", "pyproject.toml")
# The distributions whose versions a trajectory can depend on.
PACKAGES = ("numpy", "pymunk", "eclipse-zenoh", "msgspec")


def checkout() -> Path:
    """The folder the running `swarm` package was imported from lives in (the repository)."""
    return Path(swarm.__file__).resolve().parents[1]


def _git(root: Path, *args: str) -> str | None:
    try:
        done = subprocess.run(
            ["git", "-C", str(root), *args], capture_output=True, text=True, timeout=10
        )
    except (OSError, subprocess.SubprocessError):
        return None
    return done.stdout.strip() if done.returncode == 0 else None


def versions() -> dict[str, str]:
    """Python's version and each of PACKAGES' (`missing` where one is not installed)."""
    out = {"python": platform.python_version()}
    for name in PACKAGES:
        try:
            out[name] = metadata.version(name)
        except metadata.PackageNotFoundError:
            out[name] = "missing"
    return out


def provenance(root: Path | None = None) -> dict[str, Any]:
    """The running code's provenance: `commit` (full hash; '' outside a git checkout), `code`
    (the git tree of swarm/ at that commit: a commit that changes only docs keeps it), `dirty`
    (uncommitted changes or untracked files under CODE_PATHS; None when unknown), `changed`
    (those paths), and `versions`."""
    root = root or checkout()
    commit = _git(root, "rev-parse", "HEAD") or ""
    code = (_git(root, "rev-parse", "HEAD:swarm") or "") if commit else ""
    status = _git(root, "status", "--porcelain", "--", *CODE_PATHS) if commit else None
    changed = [] if status is None else [line[3:] for line in status.splitlines() if line]
    return {
        "commit": commit,
        "code": code,
        "dirty": None if status is None else bool(changed),
        "changed": changed,
        "versions": versions(),
    }
