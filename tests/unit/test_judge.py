"""The judge's measurements: escapes from the TRANSPORT robots' cage, errors against the nominal
and the held reference, time to the goal."""

import math

import msgspec
import pytest

from swarm.control.cage import Cage
from swarm.control.modes import Mode
from swarm.protocol.messages import Pose2D, RobotState, RobotTruth, Trajectory, WorldTruth
from swarm.supervisor.judge import Judge, nominal_reference

CAGE = Cage(d_min=0.6, d_max=0.6, eps=0.08, radius=0.58, n_min=5, n_max=12)


def floor(t: float, obj: tuple[float, float], robots: list[tuple[float, float]], modes: list[int]):
    truth = WorldTruth(
        tick=round(t / 0.05),
        stamp=t,
        clock="lockstep",
        robots=[RobotTruth(f"r{i:03d}", x, y, 0.0, 0.0, 0.0) for i, (x, y) in enumerate(robots)],
        object=Pose2D(*obj, 0.0),
        object_contacts=0,
        overlaps=0,
        min_robot_gap=1.0,
    )
    used = {
        f"r{i:03d}": RobotState(
            seq=1,
            tick=0,
            stamp=t,
            x=x,
            y=y,
            theta=0.0,
            vx=0.0,
            vy=0.0,
            mode=m,
            quorum=5,
            closure=True,
        )
        for i, ((x, y), m) in enumerate(zip(robots, modes, strict=True))
    }
    return truth, used


def ring(n: int, centre: tuple[float, float] = (0.0, 0.0), radius: float = 0.6):
    return [
        (
            centre[0] + radius * math.cos(2 * math.pi * k / n),
            centre[1] + radius * math.sin(2 * math.pi * k / n),
        )
        for k in range(n)
    ]


IDLE = Trajectory(kind="waypoint", speed=0.05, goal=(5.0, 0.0))  # not anchored: no errors


def test_an_object_outside_the_transport_ring_is_one_escape_with_its_depth_and_time():
    judge = Judge(CAGE, 0.05, 600.0)
    T = int(Mode.TRANSPORT)
    path = [(0.0, 0.0)] * 4 + [(0.9, 0.0)] * 10 + [(0.0, 0.0)] * 3 + [(1.0, 0.0)] * 2
    for k, obj in enumerate(path):
        judge.judge(*floor(k * 0.05, obj, ring(6), [T] * 6), IDLE, k * 0.05)
    m = judge.metrics
    assert m.escapes == 2
    assert m.max_escape == pytest.approx(1.0 - 0.58)
    assert m.escape_time == pytest.approx(9 * 0.05 + 1 * 0.05)


def test_no_cage_no_escape_fewer_than_n_min_in_transport_are_not_a_cage():
    judge = Judge(CAGE, 0.05, 600.0)
    T, S = int(Mode.TRANSPORT), int(Mode.SURROUND)
    # Four of six in TRANSPORT, all on one side: their centroid is far from the object in the
    # middle of the ring, but four are fewer than n_min = 5 and measure nothing.
    for k in range(10):
        judge.judge(*floor(k * 0.05, (0.0, 0.0), ring(6), [T, T, T, T, S, S]), IDLE, k * 0.05)
    assert judge.metrics.escapes == 0 and judge.metrics.max_escape == 0.0


def test_errors_against_the_nominal_reference_ignore_the_governors_holds():
    judge = Judge(CAGE, 0.05, 600.0)
    T = int(Mode.TRANSPORT)
    line = Trajectory(kind="linear", speed=0.1, length=3.0, origin=(0.0, 0.0), t0=0.0)
    held = msgspec.structs.replace(line, paused=5.0, held_since=None)  # held for 5 s earlier
    truth, used = floor(10.0, (0.5, 0.0), ring(6, (0.5, 0.0)), [T] * 6)
    judge.judge(truth, used, held, 10.0)
    m = judge.metrics
    assert m.errors[-1] == pytest.approx(0.0)  # c(10 s) as held: 0.1 × (10 − 5) = 0.5 m
    assert m.errors_nominal[-1] == pytest.approx(0.5)  # c(10 s) nominal: 1.0 m
    assert nominal_reference(held).paused == 0.0


def test_time_to_goal_against_the_nominal_time():
    judge = Judge(CAGE, 0.05, 600.0)
    T = int(Mode.TRANSPORT)
    line = Trajectory(kind="linear", speed=0.1, length=1.0, origin=(0.0, 0.0), t0=4.0)
    verdict = None
    t = 4.0
    while verdict is None and t < 40.0:
        x = min(1.0, 0.1 * (t - 4.0))
        verdict = judge.judge(*floor(t, (x, 0.0), ring(6, (x, 0.0)), [T] * 6), line, t)
        t = round(t + 0.05, 9)
    assert verdict is not None and verdict.phase == "success"
    # Within eps + l = 0.13 m of the goal from 12.7 s, held 2 s: 10.7 s after the anchor.
    assert judge.metrics.t_goal == pytest.approx(10.7, abs=0.051)
    assert judge.metrics.t_goal_nominal == pytest.approx(10.0)
    assert judge.metrics.goal_distance == judge.metrics.min_goal_distance == pytest.approx(0.0)


def test_every_regression_the_judge_counts_is_one_a_robot_gave_a_cause_for():
    from swarm.run.inprocess import run_inprocess
    from swarm.scenario.config import Scenario

    # The cage of the paper's spacing and a slow orbit in TRANSPORT churns (docs/RESULTS.md).
    churning = {"spacing_gain": 0.0, "gain_orbit_transport": 0.05, "feedforward": False}
    sc = Scenario(robots=5, seed=700_001, duration=60.0, controller=churning)
    results, _ = run_inprocess(sc, scans=False)
    causes = results["regressions_by_cause"]
    assert set(causes) == {"global_closure", "no_adjacent", "quorum"}
    assert results["mode_regressions"] > 0
    assert sum(causes.values()) == results["mode_regressions"]
    assert causes["global_closure"] == 0  # local closure: the supervisor never decided it
