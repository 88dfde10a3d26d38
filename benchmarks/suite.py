"""The benchmark suite: the project's figures beside the raw-Zenoh floor, measured in one run.

    python -m benchmarks.suite            # the full table (several minutes)
    python -m benchmarks.suite --quick    # small sizes, short windows (the test suite's smoke run)

Prints Markdown tables and writes them as JSON (`--json`, default benchmarks/last.json). Ratios
to the floor are the headline: absolute times vary with what else this machine is doing.
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import re
import statistics
import tempfile
import time
from pathlib import Path
from typing import Any

from benchmarks.controller import time_step
from benchmarks.floor import cpu_cores, rss_mb
from benchmarks.floor import measure as floor
from benchmarks.world import lockstep_rate, per_step_costs, start_responders, tick_rate
from swarm.run.inprocess import run_inprocess
from swarm.run.processes import ProcessGroup, free_port
from swarm.scenario.config import Scenario

ROOT = Path(__file__).resolve().parents[1]
DT = 0.05
DECIDE = re.compile(r"CPU per step .*?decide (\d+) /")


def realtime(n: int, seconds: float, responders: bool = False) -> dict[str, Any]:
    """N agent processes, the world (realtime) and the supervisor: the world's tracker-sample →
    command latency and delivery, and CPU and memory per agent. `responders`: the same pipeline's
    floor, N processes that publish a state, hear everyone's and answer each frame at once."""
    endpoint = f"tcp/127.0.0.1:{free_port()}"
    run = f"rt{n}"
    with tempfile.TemporaryDirectory() as folder:
        group = ProcessGroup(Path(folder))
        report = Path(folder) / "latency.json"
        quiet = ["--log-level", "WARNING"]
        common = ["--connect", endpoint, "--run", run, "--robots", str(n), *quiet]
        group.start("router", ["router", "--listen", endpoint, *quiet])
        time.sleep(0.3)
        world = group.start(
            "world", ["world", *common, "--clock", "realtime", "--latency-report", str(report)]
        )
        if responders:
            agents = start_responders(group, endpoint, run, n, broadcast=True)
        else:
            group.start("supervisor", ["supervisor", *common, "--clock", "realtime"])
            agents = [
                group.start(f"agent{i}", ["agent", *common, "--key", f"r{i:03d}"]) for i in range(n)
            ]
        cpu = cpu_cores([p.pid for p in agents], seconds=seconds + 3.0, delay=3.0)
        rss = rss_mb([p.pid for p in agents])
        world_cpu = cpu_cores([world.pid], seconds=1.0)
        group.stop(["world"])
        group.stop()
        data = json.loads(report.read_text()) if report.exists() else {}
    return {"n": n, **data, "cpu_per_agent": cpu, "rss_mb_per_agent": rss, "world_cpu": world_cpu}


def lockstep_project(n: int, seconds: float) -> tuple[float, float | None]:
    """Lockstep ticks per second of a `swarm up` with n agents (and the supervisor's acks), in
    a window after start-up, as `lockstep_rate` measures the floor; and the agents' median CPU
    per decision (µs, from the summary each agent logs when it stops)."""
    port = free_port()
    run = f"ls{n}"
    with tempfile.TemporaryDirectory() as folder:
        group = ProcessGroup(Path(folder))
        group.start(
            "up",
            [
                "up",
                "--robots",
                str(n),
                "--clock",
                "lockstep",
                "--duration",
                "3600",
                "--no-dashboard",
                "--port",
                str(port),
                "--run",
                run,
                "--runs-dir",
                folder,
                "--log-level",
                "WARNING",
            ],
        )
        try:
            rate = tick_rate(f"tcp/127.0.0.1:{port}", run, seconds)
        finally:
            group.stop()
        return rate, agent_decide_us(Path(folder) / run)


def agent_decide_us(folder: Path) -> float | None:
    """The median over agents of their logged p50 CPU per decision (µs)."""
    found = []
    for log in folder.glob("agent-*.log"):
        match = DECIDE.search(log.read_text(errors="replace"))
        if match:
            found.append(float(match.group(1)))
    return statistics.median(found) if found else None


def inprocess(n: int, duration: float) -> float:
    start = time.perf_counter()
    results, _ = run_inprocess(Scenario(robots=n, duration=duration), scans=False)
    return results["sim_time"] / (time.perf_counter() - start)


def table2_wall() -> dict[str, Any] | None:
    """The evaluation Table II's wall time, as `swarm experiment table2` recorded its batches
    (the supervisor rows may have run as several)."""
    path = ROOT / "docs/results/table2-evaluation/batches.jsonl"
    if not path.exists():
        return None
    batches = [json.loads(line) for line in path.read_text().splitlines() if line]
    return {
        "trials": sum(b["ran"] for b in batches),
        "wall_min": sum(b["wall_time"] for b in batches) / 60,
        "machine": batches[-1]["machine"],
    }


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--quick", action="store_true")
    parser.add_argument("--json", default=str(ROOT / "benchmarks/last.json"))
    args = parser.parse_args()
    q = args.quick
    out: dict[str, Any] = {
        "machine": {
            "host": platform.node(),
            "python": platform.python_version(),
            "cpus": len(os.sched_getaffinity(0)),
        },
        "date": time.strftime("%Y-%m-%d %H:%M UTC", time.gmtime()),
    }

    print("## Controller step per robot (µs)\n\n| neighbours | step |\n|---:|---:|")
    out["controller"] = []
    for m in (0, 20) if q else (0, 5, 10, 20, 50):
        t = time_step(m, repeats=3 if q else 7, inner=50 if q else 400) * 1e6
        out["controller"].append({"neighbours": m, "us": t})
        print(f"| {m} | {t:.1f} |")

    print(
        "\n## World step (ms)\n\n| robots | physics | tracker, all | laser, all |"
        "\n|---:|---:|---:|---:|"
    )
    out["world"] = []
    for n in (4, 20) if q else (4, 20, 50, 100):
        physics, tracker, laser = per_step_costs(n, 20 if q else 100)
        out["world"].append(
            {
                "n": n,
                "physics_ms": physics * 1e3,
                "tracker_ms": tracker * 1e3,
                "laser_ms": laser * 1e3,
            }
        )
        print(f"| {n} | {physics * 1e3:.2f} | {tracker * 1e3:.2f} | {laser * 1e3:.2f} |")

    print("\n## Realtime control at 20 Hz: the project vs the raw-Zenoh floors\n")
    print(
        "Floors: one-way state latency among N publishers (`benchmarks/floor.py`), and the "
        "project's own pipeline (world → N processes that publish a state, hear everyone's and "
        "answer each frame at once → world).\n"
    )
    print(
        "| robots | one-way floor p50 / p99 (ms) | pipeline floor p50 / p99 (ms) | "
        "project p50 / p99 (ms) | project delivery | p50 / p99 to the pipeline floor | "
        "CPU per agent | RSS per agent (MB) |"
    )
    print("|---:|---:|---:|---:|---:|---:|---:|---:|")
    out["realtime"] = []
    for n in (2,) if q else (4, 20, 40):
        seconds = 3.0 if q else 8.0
        f = floor(n, 20.0, seconds)
        pipe = realtime(n, seconds, responders=True)
        p = realtime(n, seconds)
        ratio = _ratio(p.get("p99_ms"), f.get("p99_ms"))
        pipe50 = _ratio(p.get("p50_ms"), pipe.get("p50_ms"))
        pipe99 = _ratio(p.get("p99_ms"), pipe.get("p99_ms"))
        out["realtime"].append(
            {
                "n": n,
                "floor": f,
                "pipeline_floor": pipe,
                "project": p,
                "p99_ratio": ratio,
                "pipeline_p50_ratio": pipe50,
                "pipeline_p99_ratio": pipe99,
            }
        )
        print(
            f"| {n} | {f['p50_ms']:.1f} / {f['p99_ms']:.1f} | "
            f"{_ms(pipe.get('p50_ms'))} / {_ms(pipe.get('p99_ms'))} | "
            f"{_ms(p.get('p50_ms'))} / {_ms(p.get('p99_ms'))} | {_f(p.get('delivery'))} | "
            f"{_f(pipe50, '×')} / {_f(pipe99, '×')} | {_f(p.get('cpu_per_agent'))} | "
            f"{_f(p.get('rss_mb_per_agent'))} |"
        )

    print("\n## Lockstep and in-process (× real time, dt = 0.05 s)\n")
    print(
        "| robots | floor: HAL responders | floor: responders with states | "
        "project: lockstep agents | ratio to the floor with states | in-process runner | "
        "agent CPU per decision (µs) |"
    )
    print("|---:|---:|---:|---:|---:|---:|---:|")
    out["lockstep"] = []
    # `swarm up` refuses a team that cannot close the cage: 4 on the torus is the fewest.
    for n in (4,) if q else (4, 20):
        floor_x = lockstep_rate(n, 2.0 if q else 5.0) * DT
        states_x = lockstep_rate(n, 2.0 if q else 5.0, broadcast=True) * DT
        rate, decide_us = lockstep_project(n, 2.0 if q else 10.0)
        project_x = rate * DT
        inproc_x = inprocess(n, 5.0 if q else 60.0)
        out["lockstep"].append(
            {
                "n": n,
                "floor_x": floor_x,
                "floor_states_x": states_x,
                "project_x": project_x,
                "agent_decide_us": decide_us,
                "inprocess_x": inproc_x,
            }
        )
        print(
            f"| {n} | {floor_x:.1f}× | {states_x:.1f}× | {project_x:.1f}× | "
            f"{project_x / states_x:.2f} | {inproc_x:.1f}× | "
            f"{'-' if decide_us is None else f'{decide_us:.0f}'} |"
        )

    t2 = table2_wall()
    out["table2"] = t2
    if t2:
        print(
            f"\n## Table II batch\n\n{t2['trials']} trials in {t2['wall_min']:.1f} min "
            f"(recorded by `swarm experiment table2` on {t2['machine']['date']}, "
            f"commit {t2['machine']['commit']})"
        )
    Path(args.json).write_text(json.dumps(out, indent=2))
    print(f"\nwritten: {args.json}")


def _ratio(a: float | None, b: float | None) -> float | None:
    return a / b if a and b else None


def _f(x: float | None, unit: str = "") -> str:
    return "-" if x is None else f"{x:.2f}{unit}"


def _ms(x: float | None) -> str:
    return "-" if x is None else f"{x:.1f}"


if __name__ == "__main__":
    main()
