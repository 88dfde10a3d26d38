"""What a robot process pays before its first tick: the import of its modules, in time and memory.

    python -m benchmarks.startup                       # this checkout
    python -m benchmarks.startup --against REV         # beside commit REV (a temporary worktree)

Each round starts a fresh interpreter per checkout, in turns, and imports what `swarm agent`
imports (the CLI, the agent, the simulated HAL); it prints the median wall time of the imports,
the peak resident memory and whether scipy was loaded. No assertions: the numbers go to
docs/PERFORMANCE.md.
"""

from __future__ import annotations

import argparse
import json
import os
import statistics
import subprocess
import sys
import tempfile
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
PROBE = """
import importlib, json, resource, sys, time
t0 = time.perf_counter()
for name in sys.argv[1:]:
    importlib.import_module(name)
print(json.dumps({"ms": 1e3 * (time.perf_counter() - t0),
                  "mb": resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024,
                  "scipy": "scipy" in sys.modules}))
"""
AGENT_MODULES = {
    "new": ["swarm.cli", "swarm.agent", "swarm.hal.simulated"],
    "old": ["swarm.cli", "swarm.agent", "swarm.hal.simulated"],  # before the layout by concern
}


def probe(tree: Path) -> dict[str, float]:
    """One fresh interpreter importing an agent's modules from `tree`."""
    layout = "new" if (tree / "swarm" / "robot").is_dir() else "old"
    done = subprocess.run(
        [sys.executable, "-c", PROBE, *AGENT_MODULES[layout]],
        env={**os.environ, "PYTHONPATH": str(tree)},
        cwd=tree,  # `-c` puts the working directory first on sys.path
        capture_output=True,
        text=True,
        check=True,
    )
    return json.loads(done.stdout)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--against", metavar="REV", help="also measure commit REV")
    parser.add_argument("--rounds", type=int, default=9)
    parser.add_argument("--json", type=Path, help="also write the medians here")
    args = parser.parse_args()
    trees = {"this checkout": ROOT}
    tmp = None
    if args.against:
        tmp = Path(tempfile.mkdtemp()) / "then"
        subprocess.run(
            ["git", "-C", str(ROOT), "worktree", "add", "--detach", str(tmp), args.against],
            check=True,
            capture_output=True,
        )
        trees[args.against] = tmp
    try:
        samples: dict[str, list[dict[str, float]]] = {name: [] for name in trees}
        for _ in range(args.rounds):
            for name, tree in trees.items():
                samples[name].append(probe(tree))
    finally:
        if tmp is not None:
            subprocess.run(["git", "-C", str(ROOT), "worktree", "remove", "--force", str(tmp)])
    medians = {
        name: {
            "imports_ms": statistics.median(r["ms"] for r in rows),
            "peak_rss_mb": statistics.median(r["mb"] for r in rows),
            "scipy": bool(rows[0]["scipy"]),
        }
        for name, rows in samples.items()
    }
    print("| checkout | imports (ms, median) | peak RSS (MB) | scipy loaded |")
    print("|---|---:|---:|---|")
    for name, m in medians.items():
        scipy = "yes" if m["scipy"] else "no"
        print(f"| {name} | {m['imports_ms']:.0f} | {m['peak_rss_mb']:.1f} | {scipy} |")
    if args.json:
        args.json.write_text(json.dumps({"rounds": args.rounds, "medians": medians}, indent=2))


if __name__ == "__main__":
    main()
