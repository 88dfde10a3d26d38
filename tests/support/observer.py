"""Watch one run from inside a test host and write what it sees as JSON lines.

For tests whose own process cannot reach the run's router (a router inside a network namespace):
`python -m tests.support.observer --connect EP --run RUN --out FILE`, started in that namespace,
writes every status, and four times a second each robot's true (x, y, v, w) and newest state seq.
"""

from __future__ import annotations

import argparse
import json
import threading
import time

import msgspec

from swarm.protocol import bus
from swarm.protocol.messages import RobotState, TaskStatus, WorldTruth


def main() -> None:
    parser = argparse.ArgumentParser()
    parser.add_argument("--connect", required=True)
    parser.add_argument("--run", required=True)
    parser.add_argument("--out", required=True)
    args = parser.parse_args()
    keys = bus.Keys(args.run)
    lock = threading.Lock()
    truth: list[WorldTruth] = []
    seqs: dict[str, int] = {}
    out = open(args.out, "a", buffering=1)
    dec_status = msgspec.msgpack.Decoder(TaskStatus)
    dec_truth = msgspec.msgpack.Decoder(WorldTruth)
    dec_state = msgspec.msgpack.Decoder(RobotState)

    def write(record: dict) -> None:
        with lock:
            out.write(json.dumps(record) + "\n")

    def on_status(sample) -> None:
        s = dec_status.decode(sample.payload.to_bytes())
        write({"kind": "status", "t": s.stamp, "phase": s.phase, "modes": s.modes})

    def on_truth(sample) -> None:
        with lock:
            truth[:] = [dec_truth.decode(sample.payload.to_bytes())]

    def on_state(sample) -> None:
        state = dec_state.decode(sample.payload.to_bytes())
        with lock:
            seqs[bus.Keys.robot_of(str(sample.key_expr))] = state.seq

    with bus.role_session(args.connect, "observer") as (session, stop):
        subs = [
            session.declare_subscriber(keys.status, on_status),
            session.declare_subscriber(keys.truth, on_truth),
            session.declare_subscriber(keys.all_states, on_state),
        ]
        while not stop.wait(0.25):
            with lock:
                t = truth[0] if truth else None
                seq = dict(seqs)
            if t is not None:
                robots = {r.key: [r.x, r.y, r.v, r.w] for r in t.robots}
                write(
                    {
                        "kind": "truth",
                        "t": t.stamp,
                        "wall": time.time(),
                        "robots": robots,
                        "seqs": seq,
                    }
                )
        for sub in subs:
            sub.undeclare()
    out.close()


if __name__ == "__main__":
    main()
