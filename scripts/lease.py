"""How long a hung process stays alive to the others, by lease: a router and a process holding a
liveliness token, both from Zenoh config files with the given lease; the process is SIGSTOPped and
a watcher times the token's disappearance.

    python scripts/lease.py --lease 10000 --lease 1500 --rounds 3 --json docs/results/lease.json

No assertion: the medians go to docs/DEPLOYMENT.md, with the file they came from.
"""

from __future__ import annotations

import argparse
import json
import os
import signal
import statistics
import subprocess
import sys
import tempfile
import threading
import time
from pathlib import Path

import zenoh

from swarm.protocol import zenoh_config
from swarm.run.processes import free_port

HOLDER = """
import sys, threading, zenoh
from swarm.protocol import zenoh_config
session = zenoh.open(zenoh_config.client_config(sys.argv[1]))
token = session.liveliness().declare_token(sys.argv[2])
print("ready", flush=True)
threading.Event().wait()
"""


def measure(lease_ms: int) -> float | None:
    """Seconds from SIGSTOP of the token's holder to the watcher seeing the token go (None: it
    never went)."""
    port = free_port()
    endpoint = f"tcp/127.0.0.1:{port}"
    folder = Path(tempfile.mkdtemp())
    router_file = folder / "router.json5"
    router_file.write_text(
        json.dumps(
            {
                "mode": "router",
                "listen": {"endpoints": [endpoint]},
                "transport": {"link": {"tx": {"lease": lease_ms, "keep_alive": 4}}},
            }
        )
    )
    session_file = folder / "session.json5"
    session_file.write_text(
        json.dumps({"transport": {"link": {"tx": {"lease": lease_ms, "keep_alive": 4}}}})
    )
    env = {**os.environ, zenoh_config.SESSION_CONFIG_ENV: str(session_file)}
    router = subprocess.Popen(
        [sys.executable, "-m", "swarm", "router", "--config", str(router_file)],
        stdout=subprocess.DEVNULL,
        stderr=subprocess.DEVNULL,
    )
    holder = None
    try:
        time.sleep(0.5)
        key = "lease/holder"
        holder = subprocess.Popen(
            [sys.executable, "-c", HOLDER, endpoint, key],
            stdout=subprocess.PIPE,
            env=env,
        )
        assert holder.stdout is not None and holder.stdout.readline().strip() == b"ready"
        gone = threading.Event()
        with zenoh.open(zenoh_config.client_config(endpoint)) as session:

            def on_token(sample: zenoh.Sample) -> None:
                if sample.kind == zenoh.SampleKind.DELETE:
                    gone.set()

            sub = session.liveliness().declare_subscriber(key, on_token, history=True)
            time.sleep(0.5)
            t0 = time.monotonic()
            holder.send_signal(signal.SIGSTOP)
            seen = gone.wait(3 * lease_ms / 1000 + 5)
            took = time.monotonic() - t0
            sub.undeclare()
        return took if seen else None
    finally:
        for proc in (holder, router):
            if proc is not None:
                proc.send_signal(signal.SIGCONT)
                proc.kill()
                proc.wait()


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--lease", type=int, action="append", help="lease (ms), repeatable")
    parser.add_argument("--rounds", type=int, default=3)
    parser.add_argument("--json", type=Path)
    args = parser.parse_args()
    out = {}
    for lease in args.lease or [10_000, zenoh_config.LEASE_MS]:
        times = [measure(lease) for _ in range(args.rounds)]
        seen = [t for t in times if t is not None]
        median = statistics.median(seen) if seen else None
        out[str(lease)] = {"median_s": median, "all_s": times}
        print(f"lease {lease} ms: gone after {median} s (median of {len(seen)} of {args.rounds})")
    if args.json:
        args.json.write_text(json.dumps(out, indent=2))


if __name__ == "__main__":
    main()
