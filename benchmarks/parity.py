"""Realtime parity: one team in lockstep and as separate processes in real time, in one run.

    python -m benchmarks.parity                         # 20 robots carry the L, seed 3
    python -m benchmarks.parity --link lab-50           # the same over 50 ± 20 ms, 5 % loss
    python -m benchmarks.parity --robots 8 --object torus --seed 41

Runs the scenario lockstep in process (the reference: the in-process runner gives the lockstep
processes' run tick for tick), then `swarm up --clock realtime` with recording on and with
`--no-record`, and prints their outcomes side by side; for each realtime run, the CPU each kind
of process took (from /proc, sampled every half second, so a process's last half second is
missed) and the recorder's longest queue. Last, what the recorder's bag writer costs per sample
kind, offline. Issue 27's targets for the realtime rows: 0 overlap ticks, regressions no more
than lockstep's + 3, t_success within 15 % of lockstep's. Nothing is asserted; the machine is
noisy, so compare rows of one run.
"""

from __future__ import annotations

import argparse
import collections
import json
import os
import re
import tempfile
import time
from pathlib import Path
from typing import Any

import msgspec

from swarm.record.bag import BagWriter
from swarm.run.inprocess import run_inprocess
from swarm.run.processes import ProcessGroup, free_port
from swarm.scenario.config import Scenario

ROOT = Path(__file__).resolve().parents[1]
# A link model beyond the presets: issue 27's second realtime target.
LINKS: dict[str, Any] = {
    "lab-50": {
        "preset": "wifi-lab",
        **{k: {"delay_ms": 50.0, "jitter_ms": 20.0, "loss": 0.05} for k in ("state", "sensors")},
        "task": {"delay_ms": 50.0, "jitter_ms": 20.0, "loss": 0.05},
    }
}
ROLES = ("record", "agent", "world", "supervisor", "router", "dashboard", "up")
BACKLOG = re.compile(r"at most (\d+) samples waited")
COLUMNS = ("success", "t_success", "overlaps", "mode_regressions", "escapes", "wall_time")


def scenario(args: argparse.Namespace) -> Scenario:
    fields: dict[str, Any] = {"controller": {}}
    for item in args.set:  # NAME=VALUE: a scenario key, or else a controller parameter
        name, _, text = item.partition("=")
        try:
            value = json.loads(text)
        except json.JSONDecodeError:
            value = text
        if name in Scenario.__struct_fields__:
            fields[name] = value
        else:
            fields["controller"][name] = value
    return Scenario(
        object=args.object,
        robots=args.robots,
        seed=args.seed,
        trajectory=args.trajectory,
        duration=args.duration,
        laser=args.laser,
        link=LINKS.get(args.link, args.link),
        **fields,
    )


def lockstep(sc: Scenario) -> dict[str, Any]:
    start = time.perf_counter()
    results, _ = run_inprocess(sc, scans=sc.laser)
    return {**results, "wall_time": time.perf_counter() - start}


def _descendants(root: int) -> dict[int, str]:
    """The processes below `root`, by PID, with the `swarm` role each runs."""
    parents: dict[int, int] = {}
    roles: dict[int, str] = {}
    for entry in os.listdir("/proc"):
        if not entry.isdigit():
            continue
        try:
            stat = Path(f"/proc/{entry}/stat").read_text().rsplit(")", 1)[1].split()
            argv = Path(f"/proc/{entry}/cmdline").read_bytes().split(b"\0")
        except OSError:
            continue
        parents[int(entry)] = int(stat[1])
        words = [w.decode(errors="replace") for w in argv]
        roles[int(entry)] = next((w for w in words if w in ROLES), "?")
    found: dict[int, str] = {root: roles.get(root, "up")}
    frontier = [root]
    while frontier:
        pid = frontier.pop()
        for child, parent in parents.items():
            if parent == pid and child not in found:
                found[child] = roles[child]
                frontier.append(child)
    return found


def _cpu_seconds(pid: int) -> float | None:
    try:
        fields = Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()
    except OSError:
        return None
    return (int(fields[11]) + int(fields[12])) / os.sysconf("SC_CLK_TCK")


def realtime(sc: Scenario, record: bool) -> dict[str, Any]:
    """`swarm up --clock realtime` on `sc`, to its verdict: the report, and the CPU by role."""
    with tempfile.TemporaryDirectory() as folder:
        spec = Path(folder) / "scenario.json"
        spec.write_text(json.dumps(msgspec.to_builtins(sc.replace(clock="realtime"))))
        report = Path(folder) / "report.json"
        argv = ["up", "--scenario", str(spec), "--no-dashboard", "--runs-dir", folder]
        argv += ["--port", str(free_port()), "--report", str(report), "--log-level", "WARNING"]
        group = ProcessGroup(Path(folder))
        start = time.monotonic()
        up = group.start("up", [*argv, *([] if record else ["--no-record"])])
        cpu: dict[int, tuple[str, float]] = {}
        try:
            while up.poll() is None:
                for pid, role in _descendants(up.pid).items():
                    seconds = _cpu_seconds(pid)
                    if seconds is not None:  # an exited process's cmdline is empty: keep its role
                        cpu[pid] = (cpu[pid][0] if role == "?" and pid in cpu else role, seconds)
                time.sleep(0.5)
        finally:
            group.stop()
        wall = time.monotonic() - start
        by_role: dict[str, list[float]] = collections.defaultdict(list)
        for role, seconds in cpu.values():
            by_role[role].append(seconds)
        logs = "".join(p.read_text(errors="replace") for p in Path(folder).glob("*/record.log"))
        backlog = BACKLOG.search(logs)
        results = json.loads(report.read_text()) if report.exists() else {"success": None}
    return {
        **results,
        "wall_time": wall,
        "cpu": {r: {"processes": len(v), "cores": sum(v) / wall} for r, v in by_role.items()},
        "recorder_backlog": int(backlog.group(1)) if backlog else None,
    }


def writer_cost(sc: Scenario, seconds: float = 6.0) -> dict[str, dict[str, float]]:
    """The bag writer's CPU per sample kind on `seconds` of the lockstep run's own samples."""
    samples: list[tuple[str, int, bytes]] = []
    run_inprocess(
        sc.replace(duration=seconds, link="off"),
        scans=sc.laser,
        tap=lambda key, t, payload: samples.append((key, round(t * 1e9) + 1, payload)),
    )
    cost: dict[str, float] = collections.defaultdict(float)
    count: collections.Counter[str] = collections.Counter()
    with tempfile.TemporaryDirectory() as folder:
        writer = BagWriter(Path(folder) / "bag", "run")
        for key, ns, payload in samples[:100]:  # the first of each type builds its serializer
            writer.record(key, ns, payload)
        for key, ns, payload in samples[100:]:
            kind = key.rsplit("/", 1)[-1]
            t0 = time.process_time()
            writer.record(key, ns, payload)
            cost[kind] += time.process_time() - t0
            count[kind] += 1
        writer.close()
    return {
        kind: {"per_s": count[kind] / seconds, "us": cost[kind] / count[kind] * 1e6}
        for kind in count
    }


def _cell(value: Any) -> str:
    if value is None:
        return "-"
    if isinstance(value, float):
        return f"{value:.1f}"
    return str(value)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--object", default="L")
    parser.add_argument("--robots", type=int, default=20)
    parser.add_argument("--seed", type=int, default=3)
    parser.add_argument("--trajectory", default="waypoint")
    parser.add_argument("--duration", type=float, default=300.0)
    parser.add_argument("--link", default="off", help=f"a preset or one of {', '.join(LINKS)}")
    parser.add_argument("--laser", action="store_true", help="simulate the laser (off: faster)")
    parser.add_argument(
        "--set", action="append", default=[], help="NAME=VALUE: a scenario key or parameter"
    )
    parser.add_argument("--no-lockstep", action="store_true", help="the realtime runs only")
    parser.add_argument("--json", default=str(ROOT / "benchmarks/parity-last.json"))
    args = parser.parse_args()
    sc = scenario(args)
    out: dict[str, Any] = {
        "date": time.strftime("%Y-%m-%d %H:%M UTC", time.gmtime()),
        "cpus": len(os.sched_getaffinity(0)),
        "scenario": msgspec.to_builtins(sc),
        "runs": {},
    }
    runs = out["runs"]
    if not args.no_lockstep:
        runs["lockstep (in process)"] = lockstep(sc)
    runs["realtime, recording on"] = realtime(sc, record=True)
    runs["realtime, --no-record"] = realtime(sc, record=False)
    sets = "".join(f", {item}" for item in args.set)
    print(f"## {args.robots} robots, {args.object}, seed {args.seed}, link {args.link}{sets}\n")
    print("| run | " + " | ".join(COLUMNS) + " |")
    print("|---|" + "---:|" * len(COLUMNS))
    for name, r in runs.items():
        print(f"| {name} | " + " | ".join(_cell(r.get(c)) for c in COLUMNS) + " |")
    print("\n## CPU by process kind (cores, over the run's wall time)\n")
    print("| run | " + " | ".join(ROLES) + " | recorder's longest queue |")
    print("|---|" + "---:|" * (len(ROLES) + 1))
    for name, r in runs.items():
        if "cpu" in r:
            cells = [r["cpu"].get(role, {}).get("cores") for role in ROLES]
            print(
                f"| {name} | "
                + " | ".join("-" if c is None else f"{c:.2f}" for c in cells)
                + f" | {_cell(r.get('recorder_backlog'))} |"
            )
    costs = writer_cost(sc)
    out["writer"] = costs
    print("\n## The bag writer per sample (offline)\n\n| kind | per s | µs each |\n|---|---:|---:|")
    for kind, c in sorted(costs.items()):
        print(f"| {kind} | {c['per_s']:.0f} | {c['us']:.0f} |")
    Path(args.json).write_text(json.dumps(out, indent=2, default=str))
    print(f"\nwritten: {args.json}")


if __name__ == "__main__":
    main()
