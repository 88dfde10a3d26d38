"""CPU of the dashboard process with 20 robots at 20 Hz, without and with a browser client.

    python -m benchmarks.dashboard [--robots 20] [--seconds 10]

A synthetic world (this process) publishes ground truth and 20 robots' states at 20 Hz on a real
router; the dashboard runs as its own process. Its CPU is read from /proc. Prints a table.
"""

from __future__ import annotations

import argparse
import math
import os
import tempfile
import time
from pathlib import Path

import zenoh

from swarm.protocol import bus, zenoh_config
from swarm.protocol.messages import Pose2D, RobotState, RobotTruth, WorldTruth, encode
from swarm.run.launcher import dashboard_args
from swarm.run.processes import ProcessGroup, free_port


def cpu_seconds(pid: int) -> float:
    fields = Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()
    return (int(fields[11]) + int(fields[12])) / os.sysconf("SC_CLK_TCK")


def publish(session: zenoh.Session, keys: bus.Keys, n: int, seconds: float, t0: float) -> None:
    tick = 0
    end = time.monotonic() + seconds
    while time.monotonic() < end:
        t = time.monotonic() - t0
        robots = []
        for i in range(n):
            a = 2 * math.pi * i / n + 0.2 * t
            x, y = 1.2 * math.cos(a), 1.2 * math.sin(a)
            robots.append(RobotTruth(f"r{i:02d}", x, y, a + math.pi / 2, 0.2, 0.1))
            session.put(
                keys.state(f"r{i:02d}"),
                encode(
                    RobotState(
                        seq=tick + 1,
                        tick=tick,
                        stamp=t,
                        x=x,
                        y=y,
                        theta=a,
                        vx=0.1,
                        vy=0.0,
                        mode=i % 3,
                        quorum=i % 5,
                        closure=False,
                        i_plus=f"r{(i + 1) % n:02d}",
                    )
                ),
            )
        session.put(
            keys.truth,
            encode(
                WorldTruth(
                    tick=tick,
                    stamp=t,
                    clock="realtime",
                    robots=robots,
                    object=Pose2D(0.0, 0.0, 0.0),
                    object_contacts=0,
                    overlaps=0,
                    min_robot_gap=0.1,
                )
            ),
        )
        tick += 1
        time.sleep(0.05)


def main() -> None:
    parser = argparse.ArgumentParser()
    parser.add_argument("--robots", type=int, default=20)
    parser.add_argument("--seconds", type=float, default=10.0)
    args = parser.parse_args()
    endpoint = f"tcp/127.0.0.1:{free_port()}"
    port = free_port() + 7
    run = "benchdash"
    folder = tempfile.TemporaryDirectory()
    group = ProcessGroup(Path(folder.name))
    group.start("router", ["router", "--listen", endpoint])
    time.sleep(0.3)
    dash = group.start(
        "dashboard", [*dashboard_args(endpoint, run, port), "--log-level", "WARNING"]
    )
    session = zenoh.open(zenoh_config.client_config(endpoint))
    keys = bus.Keys(run)
    t0 = time.monotonic()
    rows = []
    try:
        publish(session, keys, args.robots, 2.0, t0)  # warm up
        c0, w0 = cpu_seconds(dash.pid), time.monotonic()
        publish(session, keys, args.robots, args.seconds, t0)
        rows.append(("no browser", (cpu_seconds(dash.pid) - c0) / (time.monotonic() - w0)))
        try:
            from playwright.sync_api import sync_playwright
        except ImportError:
            sync_playwright = None
        if sync_playwright is not None and Path("/usr/bin/chromium").exists():
            with sync_playwright() as p:
                b = p.chromium.launch(
                    executable_path="/usr/bin/chromium",
                    args=[
                        "--headless=new",
                        "--no-sandbox",
                        "--disable-gpu",
                        "--disable-background-networking",
                        "--use-angle=swiftshader",
                        "--enable-unsafe-swiftshader",
                    ],
                )
                page = b.new_page()
                page.goto(f"http://127.0.0.1:{port}")
                publish(session, keys, args.robots, 2.0, t0)
                c0, w0 = cpu_seconds(dash.pid), time.monotonic()
                publish(session, keys, args.robots, args.seconds, t0)
                rows.append(
                    ("one browser client", (cpu_seconds(dash.pid) - c0) / (time.monotonic() - w0))
                )
                b.close()
    finally:
        bus.close_quietly(session)
        group.stop()
        folder.cleanup()
    print(f"| dashboard, {args.robots} robots at 20 Hz | CPU (fraction of one core) |")
    print("|---|---:|")
    for name, cpu in rows:
        print(f"| {name} | {cpu:.2f} |")


if __name__ == "__main__":
    main()
