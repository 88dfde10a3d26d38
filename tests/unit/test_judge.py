"""The judge's measurements: escapes from the ring (form closure lost) and the excursion
diagnostic, errors against the nominal and the held reference, time to the goal."""

import math

import msgspec
import numpy as np
import pytest

from swarm.control.cage import Cage
from swarm.control.modes import Mode
from swarm.protocol.messages import Pose2D, RobotState, RobotTruth, Trajectory, WorldTruth
from swarm.supervisor.judge import ESCAPE_HOLD_S, Judge, nominal_reference, outside_ring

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


GAPPED = [p for p in ring(8) if p[1] > -0.59]  # seven of eight: the bottom one is gone
IDLE = Trajectory(kind="waypoint", speed=0.05, goal=(5.0, 0.0))  # not anchored: no errors


def _walk(judge, path, robots, modes, dt=0.05):
    """Judge the object along `path` (one point a tick) inside fixed robots; the verdicts."""
    verdicts = []
    for k, obj in enumerate(path):
        verdicts.append(judge.judge(*floor(k * dt, obj, robots, modes), IDLE, k * dt))
    return verdicts


def test_the_ring_polygon_test():
    hexagon = np.array(ring(6))
    assert not outside_ring(np.zeros(2), hexagon)
    assert outside_ring(np.array([0.0, 0.55]), hexagon)  # beyond the chord at the top (0.52)
    assert not outside_ring(np.array([0.58, 0.0]), hexagon)  # toward a vertex: still inside
    assert outside_ring(np.zeros(2), hexagon[:2])  # two robots surround nothing
    half = hexagon[hexagon[:, 1] > -0.1]  # the upper half-ring and its ends: a gap of π below
    assert outside_ring(np.zeros(2), half)


def test_an_object_through_a_gap_in_the_ring_is_an_escape_and_fails_the_run():
    """Eight robots, the bottom one gone: the object is carried out through the gap and stays
    out; the exit is one escape, the run's failure, 0.5 s after it crossed the chord."""
    judge = Judge(CAGE, 0.05, 600.0)
    T = int(Mode.TRANSPORT)
    robots = GAPPED
    path = [(0.0, 0.0)] * 4 + [(0.0, -0.1 * k) for k in range(1, 20)]
    verdicts = _walk(judge, path, robots, [T] * 7)
    m = judge.metrics
    assert m.escapes == 1
    failed = next(i for i, v in enumerate(verdicts) if v is not None)
    assert verdicts[failed].phase == "failure" and "escaped" in verdicts[failed].reason
    first_out = next(i for i, p in enumerate(path) if outside_ring(np.array(p), np.array(robots)))
    assert (failed - first_out) * 0.05 == pytest.approx(ESCAPE_HOLD_S)
    assert m.t_first_escape == pytest.approx(failed * 0.05)


def test_an_escape_counts_whatever_the_robots_modes_once_caged():
    """After the cage held the object, every robot back in SURROUND: an exit still counts."""
    judge = Judge(CAGE, 0.05, 600.0, escape_verdict="count")
    T, S = int(Mode.TRANSPORT), int(Mode.SURROUND)
    _walk(judge, [(0.0, 0.0)] * 2, GAPPED, [T] * 7)
    path = [(0.0, 0.0)] * 2 + [(0.0, -1.0)] * 20 + [(0.0, 0.0)] * 3 + [(0.0, -1.0)] * 20
    verdicts = _walk(judge, path, GAPPED, [S] * 7)
    assert judge.metrics.escapes == 2 and not any(verdicts)  # counted, not a verdict
    assert judge.metrics.escape_time == pytest.approx(19 * 0.05 * 2, abs=0.051)


def test_a_millimetre_excursion_is_no_escape():
    """1.6 mm beyond the disc of r_cage about the robots' centroid for 0.25 s, well inside the
    ring's polygon: an excursion (the diagnostic), not an escape."""
    judge = Judge(CAGE, 0.05, 600.0)
    T = int(Mode.TRANSPORT)
    path = [(0.0, 0.0)] * 4 + [(0.5816, 0.0)] * 6 + [(0.0, 0.0)] * 4
    verdicts = _walk(judge, path, ring(6), [T] * 6)
    m = judge.metrics
    assert m.excursions == 1 and m.max_excursion == pytest.approx(0.0016)
    assert m.escapes == 0 and m.escape_time == 0.0 and not any(verdicts)


def test_a_short_exit_is_no_escape_and_nothing_before_the_cage_held():
    judge = Judge(CAGE, 0.05, 600.0)
    T, S = int(Mode.TRANSPORT), int(Mode.SURROUND)
    # Outside from the start, robots only surrounding: no cage yet, nothing to escape from.
    _walk(judge, [(0.0, -1.0)] * 30, GAPPED, [S] * 7)
    assert judge.metrics.escapes == 0 and not judge.metrics._caged
    # Caged, then out for 0.4 s (< the hold) and back: no escape.
    path = [(0.0, 0.0)] * 3 + [(0.0, -1.0)] * 8 + [(0.0, 0.0)] * 3
    assert not any(_walk(judge, path, GAPPED, [T] * 7))
    assert judge.metrics.escapes == 0 and judge.metrics.escape_time > 0.0


def test_the_excursion_diagnostic_needs_n_min_in_transport():
    judge = Judge(CAGE, 0.05, 600.0)
    T, S = int(Mode.TRANSPORT), int(Mode.SURROUND)
    # Four of six in TRANSPORT, all on one side: their centroid is far from the object in the
    # middle of the ring, but four are fewer than n_min = 5 and measure nothing.
    _walk(judge, [(0.0, 0.0)] * 10, ring(6), [T, T, T, T, S, S])
    assert judge.metrics.excursions == 0 and judge.metrics.max_excursion == 0.0


def test_a_ring_that_breaks_around_an_object_at_rest_is_no_escape():
    """Three robots of eight stop publishing and their bodies are taken away; the five left sit
    on one side: the object is outside their polygon but has not moved, so it has not escaped.
    When it then moves out through the open side, it has."""
    judge = Judge(CAGE, 0.05, 600.0, escape_verdict="count")
    T, S = int(Mode.TRANSPORT), int(Mode.SURROUND)
    _walk(judge, [(0.0, 0.0)] * 3, ring(8), [T] * 8)
    left = [p for p in ring(8) if p[1] < 0.1]  # five robots, all at y < 0.1
    _walk(judge, [(0.0, 0.0)] * 40, left, [S] * 5)
    assert judge.metrics.escapes == 0
    _walk(judge, [(0.0, 0.0)] + [(0.0, 0.1 * k) for k in range(1, 20)], left, [S] * 5)
    assert judge.metrics.escapes == 1


def test_a_cage_behind_schedule_has_not_lost_the_object_and_one_left_behind_has():
    """c(t) has run 2 m ahead of the object (more than 2 r_cage + 0.5 m): with the robots around
    the object it is not lost (the robots pace their own clocks); with every running robot gone
    3 m ahead, it is."""
    line = Trajectory(kind="linear", speed=0.1, length=10.0, origin=(0.0, 0.0), t0=0.0)
    T = int(Mode.TRANSPORT)
    judge = Judge(CAGE, 0.05, 600.0)
    assert judge.judge(*floor(20.0, (0.0, 0.0), ring(6), [T] * 6), line, 20.0) is None
    assert not judge.metrics.lost and judge.metrics.errors[-1] == pytest.approx(2.0)
    judge = Judge(CAGE, 0.05, 600.0)
    verdict = judge.judge(*floor(20.0, (0.0, 0.0), ring(6, (3.0, 0.0)), [T] * 6), line, 20.0)
    assert verdict is not None and verdict.phase == "failure" and "lost" in verdict.reason
    assert judge.metrics.lost


def test_a_supervisor_that_hears_no_robot_does_not_call_the_object_lost():
    """A router restart drops every robot's token at once: for a tick or more the supervisor
    knows no running robot. That is no cage that has left its object."""
    line = Trajectory(kind="linear", speed=0.1, length=10.0, origin=(0.0, 0.0), t0=0.0)
    T = int(Mode.TRANSPORT)
    judge = Judge(CAGE, 0.05, 600.0)
    truth, _ = floor(20.0, (0.0, 0.0), ring(6, (3.0, 0.0)), [T] * 6)
    assert judge.judge(truth, {}, line, 20.0) is None and not judge.metrics.lost


def test_an_unknown_escape_verdict_is_refused():
    with pytest.raises(ValueError, match="escape_verdict must be one of failure, count"):
        Judge(CAGE, 0.05, 600.0, escape_verdict="ignore")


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


def test_the_left_test_counts_an_object_moving_out_of_a_ring_that_stands_only():
    """Under `escape_test = "left"` an object pushed out through a gap of a ring that stands is an
    escape; one the robots leave behind, all on one side, and nudge is not (under "moved" it is)."""
    T, S = int(Mode.TRANSPORT), int(Mode.SURROUND)
    through = [(0.0, 0.0)] * 4 + [(0.0, -0.1 * k) for k in range(1, 20)]
    for test, nudged_escapes in (("moved", 1), ("left", 0)):
        judge = Judge(CAGE, 0.05, 600.0, escape_verdict="count", escape_test=test)
        _walk(judge, through, GAPPED, [T] * 7)
        assert judge.metrics.escapes == 1, test
        judge = Judge(CAGE, 0.05, 600.0, escape_verdict="count", escape_test=test)
        _walk(judge, [(0.0, 0.0)] * 3, ring(8), [T] * 8)
        one_side = [p for p in ring(8) if p[0] > 0.1]  # three robots east of the object
        _walk(judge, [(0.0, 0.0)] + [(-0.01 * k, 0.0) for k in range(1, 20)], one_side, [S] * 3)
        assert judge.metrics.escapes == nudged_escapes, test
        assert judge.metrics.summary()["escape_rule"].count("that place inside") == (test == "left")
    with pytest.raises(ValueError, match="escape_test must be one of moved, left"):
        Judge(CAGE, 0.05, 600.0, escape_test="crossed")
