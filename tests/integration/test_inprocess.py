"""The in-process runner drives the same agent, world and supervisor code as a multi-process
lockstep run: one seed gives the same trajectory, tick for tick, either way, with or without a
link model."""

import json
import sys

import pytest

from swarm.run.inprocess import run_inprocess
from swarm.run.processes import free_port
from swarm.scenario.config import Scenario

COMPARED = (
    "success",
    "phase",
    "t_first_closure",
    "t_all_transport",
    "t_success",
    "mse",
    "rmse",
    "mean_error",
    "crosstrack_rms",
    "overlaps",
    "min_robot_gap",
    "mode_regressions",
    "sim_time",
)


@pytest.mark.timeout(240)
@pytest.mark.parametrize("link", ["off", "wifi-lab"])
def test_inprocess_and_multiprocess_lockstep_give_the_same_trajectory(procs, tmp_path, link):
    """Also through a link model: the world server runs it for frames and commands, each robot
    for the states and tasks sent to it, all in simulated time, and the in-process runner for
    everything; the same fates give the very trajectory, tick for tick."""
    sc = Scenario(
        robots=4,
        object="torus",
        trajectory="sinusoidal",
        seed=3,
        duration=50.0,
        clock="lockstep",
        link=link,
    )
    report, trace = tmp_path / "mp-report.json", tmp_path / "mp-trace.json"
    up = procs.start(
        "up",
        "up",
        *("--robots", "4", "--object", "torus", "--trajectory", "sinusoidal", "--seed", "3"),
        *("--duration", "50", "--clock", "lockstep", "--link", link, "--no-dashboard"),
        *("--port", str(free_port()), "--runs-dir", str(tmp_path / "runs")),
        *("--report", str(report), "--trace", str(trace)),
    )
    up.wait(timeout=200)
    assert report.exists(), procs.log("up")
    multi = json.loads(report.read_text())
    multi_trace = json.loads(trace.read_text())

    single, single_trace = run_inprocess(sc, trace=True)

    assert multi["t_all_transport"] is not None, "the run must reach TRANSPORT to compare it"
    assert {k: single[k] for k in COMPARED} == {k: multi[k] for k in COMPARED}
    assert single_trace is not None and len(single_trace) == len(multi_trace) > 900
    for i, (a, b) in enumerate(zip(single_trace, multi_trace, strict=True)):
        assert a == b, f"tick {i} differs:\n in-process    {a}\n multi-process {b}"
    if link == "off":
        return
    # The same fates: the frames' counts exactly. A robot counts a state when it comes in (the
    # tick after it was sent) and reports its counts in its own state, which lags further when a
    # frame did not reach it: at the verdict theirs lag the in-process runner's by a few ticks.
    counts, multi_counts = single["link"]["counts"], multi["link"]["counts"]
    assert multi_counts["sensors"] == counts["sensors"] and counts["sensors"]["lost"] > 0
    for kind, slack in (("state", 3 * 4 * 3), ("command", 3 * 4)):  # three ticks' worth
        for name in ("sent", "delivered"):
            assert 0 <= counts[kind][name] - multi_counts[kind][name] <= slack, kind


def test_inprocess_runs_are_reproducible_and_seeded():
    sc = Scenario(robots=3, object="torus", trajectory="waypoint", seed=5, duration=8.0)
    first, t1 = run_inprocess(sc, trace=True, scans=False)
    again, t2 = run_inprocess(sc, trace=True, scans=False)
    _, t3 = run_inprocess(Scenario(**{**sc.as_dict(), "seed": 6}), trace=True, scans=False)
    assert t1 == t2
    assert {k: first[k] for k in COMPARED} == {k: again[k] for k in COMPARED}
    assert t1 != t3
    assert first["runner"] == "inprocess" and first["sim_time"] == pytest.approx(8.05)


def test_the_laser_does_not_change_the_trajectory():
    sc = Scenario(robots=3, object="torus", seed=2, duration=5.0)
    assert run_inprocess(sc, trace=True)[1] == run_inprocess(sc, trace=True, scans=False)[1]


def test_swarm_run_writes_report_and_trace(tmp_path):
    import subprocess

    report, trace = tmp_path / "r.json", tmp_path / "t.json"
    done = subprocess.run(
        [
            *(sys.executable, "-m", "swarm", "run", "--robots", "4", "--duration", "3"),
            *("--report", str(report), "--trace", str(trace), "--seed", "4", "--no-laser"),
        ],
        capture_output=True,
        text=True,
        timeout=60,
    )
    assert done.returncode == 1, done.stderr  # 3 s is a timeout: failure, exit status 1
    data = json.loads(report.read_text())
    assert data["seed"] == 4 and data["scenario"]["clock"] == "lockstep"
    assert data["runner"] == "inprocess" and data["phase"] == "failure"
    assert len(json.loads(trace.read_text())) == 62  # ticks 0 .. 61: the first past 3 s


def test_laser_off_sends_no_scans():
    from swarm.sim.floor import build_world, sensor_frames

    world, spawn = build_world(Scenario(robots=2, laser=False))
    assert world.config.sensors.laser is False
    results, _ = run_inprocess(Scenario(robots=2, laser=False), max_ticks=5)
    assert results["laser"] is False
    world, spawn = build_world(Scenario(robots=2))
    for key, pose in zip(("a", "b"), spawn, strict=True):
        world.add_robot(key, pose)
    frames = sensor_frames(world, with_scan=True, lockstep=True, expect_from=set(), task_seq=0)
    assert all(f.scan is not None for f in frames.values())
