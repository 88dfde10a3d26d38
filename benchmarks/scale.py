"""Many robot processes in real time on one machine: they cage and carry a large object.

    python -m benchmarks.scale                                  # 100 robots at 10 Hz
    python -m benchmarks.scale --scenario benchmarks/scale/fifty.toml   # 50 at 20 Hz
    python -m benchmarks.scale --robots 20 --timeout 300         # a smaller team, same object
    python -m benchmarks.scale --inprocess                      # the same task, in-process only

One agent process per robot, the world server (realtime, at the scenario's dt) and the
supervisor, behind one router; the scenario turns on neighbour discovery by spatial cells
(`state_cells`), so an agent hears the robots around it rather than all of them. The run goes on
until the supervisor's verdict or the timeout.

Measured: start-up (every robot on the floor), the world's tracker-sample → command latency and
delivery while the whole team is on the floor (`swarm world --latency-min-robots`), CPU and memory
per agent, the machine's load from these processes, and the task's outcome. Prints a table and
writes JSON (`--json`). Nothing is asserted. `--inprocess` runs the same scenario in the
in-process runner instead (lockstep, no bus): whether the algorithm cages that team at all,
apart from what this machine's cores can carry in real time.
"""

from __future__ import annotations

import argparse
import json
import os
import tempfile
import threading
import time
from pathlib import Path
from typing import Any

import msgspec

from benchmarks.floor import cpu_cores, rss_mb
from swarm.protocol import bus
from swarm.protocol.messages import WorldTruth
from swarm.run.inprocess import run_inprocess
from swarm.run.processes import ProcessGroup, free_port
from swarm.scenario.config import load_scenario

ROOT = Path(__file__).resolve().parents[1]
HUNDRED = ROOT / "benchmarks/scale/hundred.toml"


def _robots_on_floor(connect: str, run: str, count: int, timeout: float) -> float | None:
    """Seconds until the world's truth shows `count` robots, or None at the timeout."""
    seen = threading.Event()
    decoder = msgspec.msgpack.Decoder(WorldTruth)

    def on_truth(sample: Any) -> None:
        try:
            truth = decoder.decode(bus.payload_of(sample))
        except msgspec.DecodeError:
            return
        if len(truth.robots) >= count:
            seen.set()

    start = time.monotonic()
    session = bus.open_client(connect, "benchmark")
    sub = session.declare_subscriber(bus.Keys(run).truth, on_truth)
    try:
        return time.monotonic() - start if seen.wait(timeout) else None
    finally:
        bus.close_quietly(session, sub)


def run_scale(
    scenario: Path, robots: int | None = None, timeout: float = 600.0, cpu_window: float = 20.0
) -> dict[str, Any]:
    """One run of `scenario` (optionally with another team size); see the module docstring."""
    sc = load_scenario(scenario, robots=robots)
    n = sc.robots
    endpoint = f"tcp/127.0.0.1:{free_port()}"
    run = f"scale{n}"
    t0 = time.monotonic()
    with tempfile.TemporaryDirectory() as folder:
        group = ProcessGroup(Path(folder))
        latency = Path(folder) / "latency.json"
        report = Path(folder) / "report.json"
        quiet = ["--log-level", "WARNING"]
        common = ["--connect", endpoint, "--run", run, "--scenario", str(scenario), *quiet]
        common += ["--robots", str(n), "--clock", "realtime"]
        group.start("router", ["router", "--listen", endpoint, *quiet])
        time.sleep(0.3)
        world = group.start(
            "world",
            [
                "world",
                *common,
                "--latency-report",
                str(latency),
                "--latency-min-robots",
                str(n),
            ],
        )
        sup = group.start(
            "supervisor", ["supervisor", *common, "--report", str(report), "--exit-when-done"]
        )
        agents = [
            group.start(f"agent{i}", ["agent", *common, "--key", f"r{i:03d}"]) for i in range(n)
        ]
        try:
            startup = _robots_on_floor(endpoint, run, n, timeout)
            cpu = rss = load = None
            if startup is not None:
                pids = [p.pid for p in agents]
                everyone = [*pids, world.pid, sup.pid, group.procs["router"].pid]
                load = cpu_cores(everyone, seconds=cpu_window) * len(everyone)
                cpu = cpu_cores(pids, seconds=5.0)
                rss = rss_mb(pids)
            while sup.poll() is None and time.monotonic() - t0 < timeout:
                time.sleep(0.5)
        finally:
            group.stop(["world"])
            group.stop()
        lat = json.loads(latency.read_text()) if latency.exists() else {}
        verdict = json.loads(report.read_text()) if report.exists() else {}
    results = verdict.get("results", verdict)
    return {
        "robots": n,
        "rate_hz": 1.0 / sc.dt,
        "state_cells": sc.state_cells,
        "startup_s": startup,
        **lat,
        "cpu_per_agent": cpu,
        "rss_mb_per_agent": rss,
        "load_cores": load,
        "cores": len(os.sched_getaffinity(0)),
        "success": results.get("success"),
        "reason": results.get("reason"),
        "t_success": results.get("t_success"),
        "overlaps": results.get("overlaps"),
        "wall_s": time.monotonic() - t0,
    }


def run_scale_inprocess(scenario: Path, robots: int | None = None) -> dict[str, Any]:
    """The scenario's task in the in-process runner (lockstep, no laser): the outcome only."""
    sc = load_scenario(scenario, robots=robots)
    results, _ = run_inprocess(sc, scans=False)
    return {
        "robots": sc.robots,
        "rate_hz": 1.0 / sc.dt,
        "runner": "inprocess",
        **{k: results.get(k) for k in ("success", "reason", "t_success", "overlaps")},
        "wall_s": results["wall_time"],
        "x_real_time": results["sim_time"] / results["wall_time"],
    }


def table(rows: list[dict[str, Any]]) -> str:
    """The runs as a Markdown table."""
    lines = [
        "| robots | Hz | start-up (s) | p50 / p99 (ms) | delivery | CPU per agent | load (cores)"
        " | RSS per agent (MB) | outcome |",
        "|---:|---:|---:|---:|---:|---:|---:|---:|---|",
    ]
    for r in rows:
        if r.get("runner") == "inprocess":
            continue
        outcome = (
            f"success at {r['t_success']:.1f} s, {r['overlaps']} overlaps"
            if r.get("success")
            else f"no success ({r.get('reason') or 'timeout'})"
        )
        lines.append(
            f"| {r['robots']} | {r['rate_hz']:.0f} | {_f(r['startup_s'], 0)} "
            f"| {_f(r.get('p50_ms'), 1)} / {_f(r.get('p99_ms'), 1)} | {_f(r.get('delivery'), 3)} "
            f"| {_f(r['cpu_per_agent'], 3)} | {_f(r['load_cores'], 2)} "
            f"| {_f(r['rss_mb_per_agent'], 0)} | {outcome} |"
        )
    return "\n".join(lines)


def _f(x: float | None, digits: int) -> str:
    return "–" if x is None else f"{x:.{digits}f}"


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--scenario", action="append", help="scenario file (repeatable)")
    parser.add_argument("--robots", type=int, help="team size instead of the scenario's")
    parser.add_argument("--timeout", type=float, default=600.0, help="wall seconds per run")
    parser.add_argument("--inprocess", action="store_true", help="the in-process runner only")
    parser.add_argument("--json", default=str(ROOT / "benchmarks/scale-last.json"))
    args = parser.parse_args()
    rows = []
    for path in args.scenario or [str(HUNDRED)]:
        if args.inprocess:
            rows.append(run_scale_inprocess(Path(path), args.robots))
        else:
            rows.append(run_scale(Path(path), args.robots, args.timeout))
        print(json.dumps(rows[-1]), flush=True)
    if not args.inprocess:
        print(table(rows))
    Path(args.json).write_text(
        json.dumps({"date": time.strftime("%Y-%m-%d %H:%M UTC"), "runs": rows}, indent=2)
    )


if __name__ == "__main__":
    main()
