"""One party of a lab-topology test, run inside a network namespace with its credential in
$SWARM_SECURITY (or none):

    python -m tests.support.lab_party watch ENDPOINT OUT KEY...        # every sample, to OUT
    python -m tests.support.lab_party put ENDPOINT SECONDS KEY=TEXT...  # publish, 10 Hz
    python -m tests.support.lab_party try ENDPOINT                     # can it connect at all?
"""

from __future__ import annotations

import json
import sys
import threading
import time

import zenoh

from swarm.protocol import bus, zenoh_config


def main(argv: list[str]) -> int:
    what, endpoint, *rest = argv
    if what == "try":
        try:
            session = zenoh.open(zenoh_config.client_config(endpoint, wait_for_router=False))
        except zenoh.ZError as exc:
            print(f"refused: {exc}", flush=True)
            return 0
        print("connected", flush=True)
        session.close()
        return 0
    session = zenoh.open(zenoh_config.client_config(endpoint))
    try:
        if what == "watch":
            out, keys = rest[0], rest[1:]
            lock = threading.Lock()

            def on_sample(sample: zenoh.Sample) -> None:
                line = json.dumps([str(sample.key_expr), sample.payload.to_bytes().decode()])
                with lock, open(out, "a") as f:
                    f.write(line + "\n")

            subs = [session.declare_subscriber(k, on_sample) for k in keys]
            print("watching", flush=True)
            threading.Event().wait(float(60))
            bus.undeclare_all(*subs)
        elif what == "put":
            seconds, pairs = float(rest[0]), [p.split("=", 1) for p in rest[1:]]
            end = time.monotonic() + seconds
            while time.monotonic() < end:
                for key, text in pairs:
                    session.put(key, text.encode())
                time.sleep(0.1)
    finally:
        session.close()
    return 0


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
