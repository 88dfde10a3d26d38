"""What receiving one state costs a subscriber, by Zenoh handler kind.

    python -m benchmarks.handlers [--rounds 200]

A publisher process sends 19 robots' states (the agent's all-to-all load at N = 20) every
10 ms through a router; this process receives them with each handler in turn and decodes them
as an agent does. Printed: the subscriber's CPU (user + system, every thread) per message.
- `thread`: a Python callback, zenoh-python's default (run on a Python thread of its own);
- `direct`: the same callback on Zenoh's network thread (`Callback(indirect=False)`);
- `fifo` / `ring`: a channel, drained by the main thread after the burst.
Each kind runs twice, interleaved, to show the noise. Nothing is asserted.
"""

from __future__ import annotations

import argparse
import resource
import subprocess
import sys
import threading
import time
from collections.abc import Callable
from pathlib import Path
from typing import Any

import zenoh

from swarm.protocol import bus
from swarm.protocol.messages import RobotState
from swarm.run.processes import free_port

ROOT = Path(__file__).resolve().parents[1]
_PUBLISHER = """
import sys, time
from swarm.protocol import bus
from benchmarks.handlers import sample_state
from swarm.protocol.messages import encode
session = bus.open_client(sys.argv[1], "benchmark")
pubs = [session.declare_publisher(f"swarm/h/robot/r{k:03d}/state") for k in range(19)]
time.sleep(0.5)
for _ in range(int(sys.argv[2])):
    for pub in pubs:
        pub.put(encode(sample_state()))
    time.sleep(0.01)
time.sleep(0.3)
session.close()
"""


def sample_state() -> RobotState:
    return RobotState(
        seq=1, tick=1, stamp=1.0, x=1.0, y=2.0, theta=0.1, vx=0.0, vy=0.0, mode=1, quorum=2,
        closure=False, battery=0.9,
    )  # fmt: skip


def _cpu() -> float:
    ru = resource.getrusage(resource.RUSAGE_SELF)
    return ru.ru_utime + ru.ru_stime


def measure(rounds: int = 200) -> list[dict[str, Any]]:
    """CPU µs per received message for each handler kind (each twice)."""
    endpoint = f"tcp/127.0.0.1:{free_port()}"
    router = subprocess.Popen(
        [sys.executable, "-m", "swarm", "router", "--listen", endpoint, "--log-level", "WARNING"],
        stdout=subprocess.DEVNULL,
        stderr=subprocess.DEVNULL,
    )
    rows = []
    try:
        time.sleep(0.5)
        session = bus.open_client(endpoint, "benchmark")
        inbox = bus.Inbox(RobotState, "benchmark")
        cond = threading.Condition()
        received = [0]

        def on_state(sample: zenoh.Sample) -> None:
            key_expr = str(sample.key_expr)
            bus.Keys.robot_of(key_expr)
            inbox.decode(key_expr, bus.payload_of(sample))
            with cond:
                received[0] += 1
                cond.notify_all()

        kinds: dict[str, Callable[[], Any]] = {
            "thread": lambda: on_state,
            "direct": lambda: zenoh.handlers.Callback(on_state, indirect=False),
            "fifo": lambda: zenoh.handlers.FifoChannel(100_000),
            "ring": lambda: zenoh.handlers.RingChannel(100_000),
        }
        for name in [*kinds, *kinds]:
            received[0] = 0
            sub = session.declare_subscriber("swarm/h/robot/*/state", kinds[name]())
            time.sleep(0.2)
            cpu0 = _cpu()
            subprocess.run(
                [sys.executable, "-c", _PUBLISHER, endpoint, str(rounds)], check=True, cwd=ROOT
            )
            if name in ("fifo", "ring"):
                while (sample := sub.try_recv()) is not None:
                    on_state(sample)
            cpu = _cpu() - cpu0
            rows.append(
                {"handler": name, "messages": received[0], "cpu_us": cpu / received[0] * 1e6}
            )
            sub.undeclare()
        session.close()
    finally:
        router.terminate()
        router.wait()
    return rows


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--rounds", type=int, default=200)
    args = parser.parse_args()
    print("| handler | messages | subscriber CPU per message (µs) |\n|---|---:|---:|")
    for row in measure(args.rounds):
        print(f"| {row['handler']} | {row['messages']} | {row['cpu_us']:.1f} |")


if __name__ == "__main__":
    main()
