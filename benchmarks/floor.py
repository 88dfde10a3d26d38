"""The raw-Zenoh floor: what the bus alone gives N processes on this machine.

N client processes behind one router each publish an ~80-byte state at `rate` Hz and subscribe
to everyone's (all-to-all, as agents do), or with `--neighbours k` to the k nearest on a ring
(the local traffic of neighbour cells). Each sample carries its send time (CLOCK_MONOTONIC,
shared by the machine's processes); every process reports the latencies and counts it saw.
Everyone starts publishing at one instant, after all have started.

    python -m benchmarks.floor 20 --rate 20 --seconds 5
    python -m benchmarks.floor 100 --rate 10 --seconds 20 --neighbours 20
"""

from __future__ import annotations

import argparse
import json
import struct
import sys
import tempfile
import threading
import time
from pathlib import Path
from typing import Any

import numpy as np
import zenoh

from swarm.protocol import bus, zenoh_config
from swarm.run.processes import ProcessGroup, free_port

PAYLOAD = 80


def ring_neighbours(index: int, n: int, k: int) -> list[int]:
    """The k peers nearest `index` on a ring of n (k/2 on each side)."""
    return sorted({(index + d) % n for d in range(-(k // 2), k - k // 2 + 1) if d} - {index})


def peer(
    endpoint: str,
    run: str,
    index: int,
    rate: float,
    seconds: float,
    out: str,
    start_at: float,
    neighbours: list[int] | None,
) -> int:
    """One publisher/subscriber; writes {"latencies": [...], "sent": n} to out."""
    zenoh_config.use_client_runtime()  # the same threads as the project's clients
    session = zenoh.open(zenoh_config.client_config(endpoint))
    latencies: list[float] = []
    lock = threading.Lock()

    def on_sample(sample: zenoh.Sample) -> None:
        now = time.monotonic_ns()
        sender, sent = struct.unpack_from("<iq", sample.payload.to_bytes())
        if sender != index:
            with lock:
                latencies.append((now - sent) / 1e6)

    keys = ["*"] if neighbours is None else [str(j) for j in neighbours]
    subs = [session.declare_subscriber(f"floor/{run}/state/{k}", on_sample) for k in keys]
    pub = session.declare_publisher(f"floor/{run}/state/{index}", express=True)
    time.sleep(max(1.0, start_at - time.monotonic()))  # everyone up and subscribed
    period, sent = 1.0 / rate, 0
    start = time.monotonic()
    with lock:
        latencies.clear()
    while time.monotonic() - start < seconds:
        pub.put(struct.pack("<iq", index, time.monotonic_ns()).ljust(PAYLOAD, b"\0"))
        sent += 1
        time.sleep(max(0.0, start + sent * period - time.monotonic()))
    time.sleep(0.5)  # the last samples in flight
    with lock:
        result = {"latencies": latencies, "sent": sent}
    Path(out).write_text(json.dumps(result))
    for sub in subs:
        sub.undeclare()
    pub.undeclare()
    bus.close_quietly(session)
    return 0


def measure(
    n: int, rate: float = 20.0, seconds: float = 5.0, neighbours: int | None = None
) -> dict[str, Any]:
    """Latency p50/p99 (ms), delivery (received / expected) and CPU per process (cores);
    all-to-all, or each peer hearing its `neighbours` nearest on a ring."""
    endpoint = f"tcp/127.0.0.1:{free_port()}"
    start_at = time.monotonic() + 2.0 + 0.3 * n  # every peer up (≈ 0.3 s of CPU each)
    run = f"floor{n}"
    with tempfile.TemporaryDirectory() as folder:
        group = ProcessGroup(Path(folder))
        group.start("router", ["router", "--listen", endpoint, "--log-level", "WARNING"])
        time.sleep(0.3)
        outs = [str(Path(folder) / f"peer{i}.json") for i in range(n)]
        procs = [
            group.start(
                f"peer{i}",
                [
                    "peer",
                    endpoint,
                    run,
                    str(i),
                    str(rate),
                    str(seconds),
                    outs[i],
                    repr(start_at),
                    ""
                    if neighbours is None
                    else ",".join(map(str, ring_neighbours(i, n, neighbours))),
                ],
                module="benchmarks.floor",
            )
            for i in range(n)
        ]
        delay = max(0.0, start_at - time.monotonic()) + 0.5
        cpu = cpu_cores([p.pid for p in procs], seconds=seconds - 1.0, delay=delay)
        for p in procs:
            p.wait(max(0.0, start_at - time.monotonic()) + seconds + 30)
        group.stop()
        results = [json.loads(Path(o).read_text()) for o in outs if Path(o).exists()]
    latencies = np.array([x for r in results for x in r["latencies"]])
    sent = sum(r["sent"] for r in results)
    heard_by = n - 1 if neighbours is None else len(ring_neighbours(0, n, neighbours))
    expected = sent * heard_by
    return {
        "n": n,
        "rate": rate,
        "neighbours": heard_by,
        "p50_ms": float(np.percentile(latencies, 50)) if len(latencies) else None,
        "p99_ms": float(np.percentile(latencies, 99)) if len(latencies) else None,
        "delivery": len(latencies) / expected if expected else None,
        "cpu_per_process": cpu,
    }


def cpu_cores(pids: list[int], seconds: float, delay: float = 0.0) -> float | None:
    """Mean CPU (in cores) per process of `pids` over `seconds`, from /proc (Linux)."""

    def ticks() -> int:
        total = 0
        for pid in pids:
            try:
                fields = Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()
            except OSError:
                continue
            total += int(fields[11]) + int(fields[12])  # utime + stime
        return total

    time.sleep(delay)
    t0, c0 = time.monotonic(), ticks()
    time.sleep(max(0.5, seconds - delay - 0.5))
    t1, c1 = time.monotonic(), ticks()
    hz = 100  # USER_HZ
    return (c1 - c0) / hz / (t1 - t0) / max(1, len(pids))


def rss_mb(pids: list[int]) -> float | None:
    """Mean resident memory per process (MB)."""
    sizes = []
    for pid in pids:
        try:
            for line in Path(f"/proc/{pid}/status").read_text().splitlines():
                if line.startswith("VmRSS:"):
                    sizes.append(int(line.split()[1]) / 1024)
        except OSError:
            continue
    return sum(sizes) / len(sizes) if sizes else None


def main() -> None:
    if len(sys.argv) > 1 and sys.argv[1] == "peer":
        a = sys.argv[2:]
        nbrs = [int(j) for j in a[7].split(",")] if a[7] else None
        sys.exit(peer(a[0], a[1], int(a[2]), float(a[3]), float(a[4]), a[5], float(a[6]), nbrs))
    parser = argparse.ArgumentParser()
    parser.add_argument("n", type=int)
    parser.add_argument("--rate", type=float, default=20.0)
    parser.add_argument("--seconds", type=float, default=5.0)
    parser.add_argument("--neighbours", type=int, help="hear the k nearest on a ring, not all")
    args = parser.parse_args()
    print(json.dumps(measure(args.n, args.rate, args.seconds, args.neighbours), indent=2))


if __name__ == "__main__":
    main()
