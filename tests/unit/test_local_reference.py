"""A robot's own reference (swarm/control/reference.py): its clock on the path and its end-game
offset, each from its own view of the object."""

import math

import numpy as np
import pytest

from swarm.control.cage import Cage
from swarm.control.params import ControllerParams
from swarm.control.reference import LocalReference, governor_rate
from swarm.protocol.messages import Trajectory

NO_RECAPTURE = {"endgame_recapture": None, "transport_recapture": None}
# the paper: c(t) as broadcast
OFF = ControllerParams(endgame="off", local_governor=False, **NO_RECAPTURE)
ON = ControllerParams(endgame="integral", local_governor=False, **NO_RECAPTURE)
CAGE = Cage(d_min=0.6, d_max=1.2, eps=0.08, radius=0.88, n_min=7, n_max=18)
# 2 m east at 0.05 m/s from t0 = 0: the path ends at t = 40 s.
PATH = Trajectory(kind="waypoint", speed=0.05, goal=(2.0, 0.0), origin=(0.0, 0.0), t0=0.0)
GOAL = np.array([2.0, 0.0])
DT = 0.05


def _run(game: LocalReference, objects, t0: float, seconds: float, path: Trajectory = PATH):
    """Step `game` every DT for `seconds` from t0, the object at objects(t); the last reference."""
    c = None
    for k in range(round(seconds / DT)):
        t = t0 + k * DT
        c, c_dot = game.reference(path, t, objects(t), CAGE)
    return c, c_dot


def test_off_and_before_the_end_the_reference_is_the_shared_one():
    off = LocalReference(OFF)
    c, _ = _run(off, lambda t: GOAL + np.array([0.4, 0.0]), 40.0, 30.0)
    assert np.array_equal(c, GOAL)
    on = LocalReference(ON)
    c, c_dot = on.reference(PATH, 20.0, np.array([0.3, 0.0]), CAGE)
    assert np.allclose(c, [1.0, 0.0]) and np.allclose(c_dot, [0.05, 0.0])
    assert not on.offset.any()


def test_an_object_resting_off_the_goal_moves_the_centre_the_other_way():
    """An object stuck 0.3 m north of the goal: the centre moves south by k ∫ e dt, up to the
    limit λ r_cage."""
    game = LocalReference(ON)
    stuck = GOAL + np.array([0.0, 0.3])
    c, c_dot = _run(game, lambda t: stuck, 40.0, 2.0)
    assert c[1] < 0 and abs(c[0] - 2.0) < 1e-9 and not c_dot.any()
    # After the filter settles the offset grows at k e per second (0.1 × 0.3 = 0.03 m/s).
    before = game.offset.copy()
    _run(game, lambda t: stuck, 50.0, 1.0)
    assert game.offset[1] - before[1] == pytest.approx(-0.03, rel=0.05)
    _run(game, lambda t: stuck, 60.0, 120.0)
    assert math.hypot(*game.offset) == pytest.approx(ON.endgame_limit * CAGE.radius)


def test_the_object_cap_bounds_the_centre_from_the_object_not_the_offset():
    """`endgame_cap` = "object": an object that follows the centre but rests 0.6 m behind it (a
    concave object leaning on the ring's far side) is pushed past |off| = λ r_cage all the way
    home; a stuck one stops the centre λ r_cage from it."""
    cap = ControllerParams(
        endgame="integral", local_governor=False, endgame_cap="object", endgame_limit=0.9
    )
    game = LocalReference(cap)
    start = GOAL + np.array([0.0, 0.7])
    lag = np.array([0.0, 0.6])  # the object rests this far north of the centre, once it leans

    def follows(t: float) -> np.ndarray:
        c = GOAL + game.offset
        return c + lag if c[1] + lag[1] < start[1] else start

    _run(game, follows, 40.0, 400.0)
    assert math.hypot(*game.offset) > ON.endgame_limit * CAGE.radius  # past the default cap
    home = math.hypot(*(game.offset + lag))  # the object's distance from the goal
    assert home <= cap.endgame_deadband * (CAGE.eps + cap.offset) + 0.01
    stuck = LocalReference(cap)
    _run(stuck, lambda t: start, 40.0, 400.0)
    away = math.hypot(*(GOAL + stuck.offset - start))
    assert away == pytest.approx(cap.endgame_limit * CAGE.radius)
    plain = LocalReference(ON)  # the default cap: the offset stops at λ r_cage, short of home
    _run(plain, lambda t: start, 40.0, 400.0)
    assert math.hypot(*plain.offset) == pytest.approx(ON.endgame_limit * CAGE.radius)


def test_it_rests_within_the_deadband_and_restarts_for_a_new_goal():
    game = LocalReference(ON)
    near = GOAL + np.array([0.5 * ON.endgame_deadband * (CAGE.eps + ON.offset), 0.0])
    _run(game, lambda t: near, 40.0, 30.0)
    assert not game.offset.any()
    _run(game, lambda t: GOAL + np.array([0.3, 0.0]), 70.0, 10.0)
    assert game.offset[0] < -0.1
    moved = Trajectory(kind="waypoint", speed=0.05, goal=(0.0, 2.0), origin=(0.0, 0.0), t0=0.0)
    c, _ = game.reference(moved, 80.0, np.array([0.0, 2.0]), CAGE)
    assert np.allclose(c, [0.0, 2.0]) and not game.offset.any()


def test_robots_with_independent_noise_agree_on_the_offset():
    """Two robots, each with its own 2.5 cm tracker noise on the same object: their centres
    differ by far less than the noise, because the filter and the integral average it."""
    games = [LocalReference(ON), LocalReference(ON)]
    rngs = [np.random.default_rng(k) for k in (1, 2)]
    stuck = GOAL + np.array([0.25, -0.2])
    centres = []
    for game, rng in zip(games, rngs, strict=True):
        c, _ = _run(game, lambda t, rng=rng: stuck + rng.normal(0, 0.025, 2), 40.0, 5.0)
        centres.append(c)
    assert math.hypot(*(centres[0] - centres[1])) < 0.005
    assert math.hypot(*(centres[0] - GOAL)) > 0.05


def test_bad_parameters_are_refused_by_name():
    with pytest.raises(ValueError, match="endgame_deadband"):
        ControllerParams(endgame="integral", endgame_deadband=1.5)
    with pytest.raises(ValueError, match="endgame_gain"):
        ControllerParams(endgame_gain=-0.1)
    with pytest.raises(ValueError, match="local_governor_hold"):
        ControllerParams(local_governor_hold=0.3)
    with pytest.raises(ValueError, match="endgame must be one of"):
        ControllerParams(endgame="pid")  # type: ignore[arg-type]


RECAPTURE = ControllerParams(endgame="integral", local_governor=False, endgame_recapture=1.0)


def test_an_object_outside_the_ring_is_recaptured_and_carried_back():
    """The object escaped 1.2 r_cage east of the goal: with recapture the centre goes onto it
    (without, it stays at the goal, the offset at most λ r_cage); as the object then follows
    the cage, the end-game carries both back to within the deadband of the goal."""
    out = GOAL + np.array([1.2 * CAGE.radius, 0.0])
    plain = LocalReference(ON)
    c, _ = _run(plain, lambda t: out, 40.0, 5.0)
    assert math.hypot(*(c - GOAL)) <= ON.endgame_limit * CAGE.radius + 1e-9
    game = LocalReference(RECAPTURE)
    c, _ = _run(game, lambda t: out, 40.0, 0.2)
    assert math.hypot(*(c - out)) < 0.05  # onto the object (its filtered view)
    held = {"c": c}

    def follows(t):  # the caged object stays where the centre was a period ago
        return held["c"]

    for k in range(round(120.0 / DT)):
        held["c"], _ = game.reference(PATH, 45.0 + k * DT, follows(0), CAGE)
    assert math.hypot(*(held["c"] - GOAL)) < RECAPTURE.endgame_deadband * (CAGE.eps + 0.05) + 0.05
    with pytest.raises(ValueError, match="endgame_recapture"):
        ControllerParams(endgame_recapture=0.0)


GOVERNED = ControllerParams(local_governor=True, endgame="off", **NO_RECAPTURE)


def test_the_governor_rate_falls_from_one_to_zero_between_resume_and_hold():
    r = CAGE.radius
    assert governor_rate(0.3 * r, r, GOVERNED) == 1.0
    assert governor_rate(0.5 * r, r, GOVERNED) == pytest.approx(0.5)
    assert governor_rate(0.7 * r, r, GOVERNED) == 0.0


def test_a_governed_clock_keeps_pace_with_an_object_that_follows():
    """An object on the reference: the robot's clock is the broadcast's, c(t) unchanged."""
    game = LocalReference(GOVERNED)
    c, c_dot = _run(game, lambda t: np.array([0.05 * t, 0.0]), 0.0, 20.0)
    assert game.tau == pytest.approx(20.0 - DT, abs=1e-6)
    assert c == pytest.approx([0.05 * (20.0 - DT), 0.0]) and c_dot == pytest.approx([0.05, 0])


def test_a_governed_clock_waits_for_an_object_left_behind():
    """The object never moves: c runs ahead until the error reaches the hold radius and waits
    there, instead of leaving the cage behind; when the object catches up it runs on."""
    game = LocalReference(GOVERNED)
    c, c_dot = _run(game, lambda t: np.zeros(2), 0.0, 60.0)
    assert 0.4 * CAGE.radius < c[0] <= 0.6 * CAGE.radius + 1e-9
    assert c_dot[0] < 0.05
    c, _ = _run(game, lambda t: np.array([0.6, 0.0]), 60.0, 20.0)
    assert c[0] > 0.9


def test_governed_robots_with_independent_noise_keep_one_clock():
    rngs = [np.random.default_rng(k) for k in (3, 4)]
    taus = []
    for rng in rngs:
        game = LocalReference(GOVERNED)
        _run(game, lambda t, rng=rng: np.array([0.3, 0.0]) + rng.normal(0, 0.025, 2), 0.0, 60.0)
        taus.append(game.tau)
    assert abs(taus[0] - taus[1]) < 0.5  # seconds of path: 2.5 cm at 0.05 m/s
    assert taus[0] < 30.0  # held: the object sits 0.3 m along a 2 m path


def test_a_robot_that_meets_a_path_under_way_starts_at_the_object():
    game = LocalReference(GOVERNED)
    c, _ = game.reference(PATH, 30.0, np.array([0.5, 0.05]), CAGE)
    assert game.tau == pytest.approx(10.0, abs=0.1)
    assert c == pytest.approx([0.5, 0.0], abs=0.01)


def test_the_end_game_brings_the_l_home_without_the_supervisors_corrections():
    """Seven robots (the L's n_min), the supervisor's governor and goal correction off: with the
    paper's robots (end-game off) the L rests in the pocket its shape leaves, ≈ 0.19 m from the
    goal; with each robot's own end-game it is pushed home. Same seed, same start."""
    from swarm.run.inprocess import run_inprocess
    from swarm.scenario.config import Scenario

    def run(endgame: str) -> dict:
        sc = Scenario(
            object="L",
            robots=7,
            seed=6,
            duration=100.0,
            reference_governor=False,
            goal_correction=False,
            laser=False,
            controller={"endgame": endgame},
        )
        return run_inprocess(sc, scans=False)[0]

    home = CAGE.eps + ON.offset
    on = run("integral")
    assert on["success"] and on["goal_distance"] <= home
    assert on["goal_corrections"] == 0 and on["supervisor_pose_source"] == "tracker"
    off = run("off")
    assert not off["success"] and off["min_goal_distance"] > home


def test_a_neighbour_beyond_the_workspace_never_stops_a_robot():
    """A robot 4.5 m from the centre senses one 5.6 m out, beyond R0 = 5 m, where β0 of eq 4 is
    negative: its field is taken at the disc's edge, the robot still moves, and the neighbour
    still counts."""
    from swarm.control.fields import control_velocity

    p = ControllerParams()
    q_i = np.array([4.5, 0.0])
    outside = np.array([[5.6, 0.3]])
    u = control_velocity(q_i, outside, np.zeros(2), 0.88, p.gain_approach, p)
    assert np.all(np.isfinite(u)) and np.hypot(*u) > 0
    alone = control_velocity(q_i, np.zeros((0, 2)), np.zeros(2), 0.88, p.gain_approach, p)
    assert not np.allclose(u, alone)  # the neighbour counts
    with pytest.raises(ValueError, match="workspace"):
        from swarm.control.fields import fields_at

        fields_at(outside, np.zeros(2), 0.88, p)  # the field itself is undefined out there


TRANSPORT = ControllerParams(local_governor=True, endgame="off", transport_recapture=1.0)
LONG = Trajectory(kind="waypoint", speed=0.05, goal=(4.0, 0.0), origin=(0.0, 0.0), t0=0.0)


def test_under_way_an_object_outside_the_ring_is_recaptured_and_the_path_taken_up_again():
    """Mid-path the object lies 1.3 r_cage north of the held centre. Without the switch the
    governor waits for it for good; with it the centre goes onto the object, the clock runs
    again, and as the object follows the cage the offset returns to the path."""
    start = 20.0
    out = np.array([1.0, 1.3 * CAGE.radius])
    plain = LocalReference(GOVERNED)
    plain.reference(LONG, start, np.array([1.0, 0.0]), CAGE)  # the clock starts at 1 m
    tau = plain.tau
    c, _ = _run(plain, lambda t: out, start + DT, 20.0, LONG)
    assert plain.tau == pytest.approx(tau, abs=1.0) and math.hypot(*(c - out)) > CAGE.radius
    game = LocalReference(TRANSPORT)
    game.reference(LONG, start, np.array([1.0, 0.0]), CAGE)
    c, _ = _run(game, lambda t: out, start + DT, 3.0, LONG)
    # onto the object's filtered view (which lagged it): the object is inside the ring again
    assert math.hypot(*(c - out)) < 0.5 * CAGE.radius
    held = {"c": c}
    for k in range(round(40.0 / DT)):
        held["c"], _ = game.reference(LONG, start + 3.05 + k * DT, held["c"], CAGE)
    assert game.tau > tau + 25.0  # the clock ran on
    assert math.hypot(*game.offset) < 0.1 * CAGE.radius  # back towards the path at k
    with pytest.raises(ValueError, match="transport_recapture"):
        ControllerParams(transport_recapture=-1.0)


def test_governor_hold_orbit_reports_a_stopped_clock_as_holding():
    """With `governor_hold_orbit` a robot whose clock stands still orbits at the hold gain."""
    far = np.array([0.0, 0.9 * CAGE.radius])
    for switch in (False, True):
        game = LocalReference(ControllerParams(endgame="off", governor_hold_orbit=switch))
        _run(game, lambda t: far, 20.0, 2.0)
        assert game.holding is switch
