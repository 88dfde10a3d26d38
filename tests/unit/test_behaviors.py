"""E0: the controller's equations, quorum, closure and mode rules (docs/EXPERIMENTS.md)."""

import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from swarm import control
from swarm.behaviors import CagingController, NeighbourStates
from swarm.control.cage import Cage
from swarm.control.modes import Mode
from swarm.control.params import ControllerParams
from swarm.scenario.shapes import l_shape, torus
from tests.support.kinematic import simulate

P = ControllerParams()


def tube_cage(params: ControllerParams = P) -> Cage:
    t = torus()
    return Cage.for_object(t.d_min, t.d_max, 0.08, params, t.enclosing_radius)


# --- geometry (eqs 3, 15, 16) ----------------------------------------------------------------


def test_tube_geometry():
    t = torus()
    r_cage = control.cage_radius(t.d_max, 0.15, 0.05, 0.08)
    assert r_cage == pytest.approx(0.58, abs=0.005)
    assert 2 * math.pi * r_cage / (2 * 0.15 + t.d_min) == pytest.approx(4.05, abs=0.02)
    assert control.n_min_eq15(r_cage, 0.15, t.d_min) == 5
    assert control.n_min_chord(r_cage, 0.15, t.d_min) == 4  # [A7]: the hardware caged it with four
    assert math.pi * r_cage / 0.15 == pytest.approx(12.15, abs=0.05)
    assert control.n_max(r_cage, 0.15) == 12


def test_l_geometry():
    s = l_shape()
    cage = Cage.for_object(s.d_min, s.d_max, 0.08, P, s.enclosing_radius)
    assert cage.radius == pytest.approx(0.88, abs=0.005)
    assert cage.n_min == 7
    assert cage.n_max == 18
    chord = Cage.for_object(s.d_min, s.d_max, 0.08, ControllerParams(n_min_rule="chord"))
    assert chord.n_min == 6


def test_enclosing_radius_rule():
    # A shape whose enclosing circle exceeds D_max/2 gets the larger cage unless eq 3 is asked for.
    big = Cage.for_object(0.8, 1.0, 0.08, P, enclosing_radius=0.577)
    literal = Cage.for_object(0.8, 1.0, 0.08, ControllerParams(cage_radius_rule="eq3"), 0.577)
    assert big.radius == pytest.approx(0.577 + 0.2 + 0.08)
    assert literal.radius == pytest.approx(0.5 + 0.2 + 0.08)


# --- fields (eq 4, rotational field) -------------------------------------------------------


def test_isolated_modulation_is_one_over_one_plus_e():
    f, g = control.modulation(np.array([1.0, 0.0]), np.zeros((0, 2)), np.zeros(2), 0.58, P)
    assert f == pytest.approx(0.2689, abs=1e-4)
    assert g == pytest.approx(0.2689, abs=1e-4)


@pytest.mark.parametrize("rule", ["centred", "origin"])
def test_grad_phi_matches_finite_differences(rule):
    rng = np.random.default_rng(7)
    c = np.array([0.3, -0.2])
    h = 1e-6
    checked = 0
    for _ in range(200):
        q = c + rng.uniform(-3, 3, 2)
        if rule == "origin" and np.hypot(*q) > 4.5:
            continue
        grad = control.grad_navigation(q, c, 0.58, 5.0, rule)
        if np.hypot(*grad) < 1e-4:
            continue  # on the curve the gradient vanishes; relative error is meaningless there
        fd = np.array(
            [
                (
                    control.navigation_function(q + h * e, c, 0.58, 5.0, rule)
                    - control.navigation_function(q - h * e, c, 0.58, 5.0, rule)
                )
                / (2 * h)
                for e in np.eye(2)
            ]
        )
        assert np.hypot(*(fd - grad)) / np.hypot(*grad) <= 1e-6
        checked += 1
    assert checked > 100


def test_rotational_field_orbits_counter_clockwise():
    c = np.array([1.0, 2.0])
    for angle in np.linspace(0, 2 * math.pi, 8, endpoint=False):
        rel = np.array([math.cos(angle), math.sin(angle)])
        motion = -control.curl_stream(c + rel, c)
        assert rel[0] * motion[1] - rel[1] * motion[0] > 0  # z of rel × motion: CCW
        assert np.hypot(*motion) == pytest.approx(2.0)


@settings(max_examples=200, deadline=None)
@given(st.floats(-4, 4), st.floats(-4, 4), st.floats(-1, 1), st.floats(-1, 1), st.floats(0.2, 1.5))
def test_curl_is_tangent_to_level_sets_of_phi(x, y, cx, cy, r_cage):
    c = np.array([cx, cy])
    q = np.array([x, y])
    if np.hypot(*(q - c)) > 4.9:
        return
    grad = control.grad_navigation(q, c, r_cage, 5.0)
    curl = control.curl_stream(q, c)
    assert abs(grad @ curl) <= 1e-9 * (1 + np.hypot(*grad) * np.hypot(*curl))


@settings(max_examples=200, deadline=None)
@given(
    st.lists(st.tuples(st.floats(-3, 3), st.floats(-3, 3)), min_size=0, max_size=8),
    st.floats(-3, 3),
    st.floats(-3, 3),
)
def test_modulation_stays_in_unit_interval_and_u_is_finite(nbrs, x, y):
    q = np.array([x, y])
    nb = np.array(nbrs, dtype=float).reshape(-1, 2)
    f, g = control.modulation(q, nb, np.zeros(2), 0.58, P)
    assert 0.0 <= f <= 1.0 and 0.0 <= g <= 1.0
    u = control.control_velocity(q, nb, np.zeros(2), 0.58, 50.0, P)
    assert np.all(np.isfinite(u))
    v, w = control.unicycle_command(u, 0.3, P.offset, P.v_max, P.w_max)
    assert abs(v) <= P.v_max + 1e-12 and abs(w) <= P.w_max + 1e-12


@settings(max_examples=200, deadline=None)
@given(st.floats(-1, 1), st.floats(-1, 1), st.floats(-math.pi, math.pi))
def test_unicycle_map_inverts_eq2(ux, uy, theta):
    u = np.array([ux, uy]) * 0.05  # slow enough to stay below both limits
    v, w = control.unicycle_command(u, theta, 0.05, 0.3, 2.9)
    assert np.allclose(control.point_velocity(v, w, theta, 0.05), u, atol=1e-12)


def test_saturation_scales_the_whole_vector():
    u = np.array([3.0, 4.0])
    s = control.saturate(u, 0.5)
    assert np.hypot(*s) == pytest.approx(0.5)
    assert s[0] / s[1] == pytest.approx(0.75)
    v, w = control.unicycle_command(np.array([0.0, 10.0]), 0.0, 0.05, 0.3, 2.9)
    assert abs(w) == pytest.approx(2.9) and v == pytest.approx(0.0)


# --- pairwise terms (eqs 6-13) ---------------------------------------------------------------


def test_follower_yields_and_leader_keeps_going():
    c = np.zeros(2)
    cage = tube_cage()
    a = 0.0
    behind = cage.radius * np.array([math.cos(a), math.sin(a)])
    ahead = cage.radius * np.array([math.cos(a + 0.75), math.sin(a + 0.75)])  # CCW is ahead
    unit = P.length_unit
    contact = 2 * P.element_radius / unit
    neg_curl_ahead = -control.curl_stream(ahead[None], c)
    t_follower, *_ = control.pair_terms(
        behind / unit, ahead[None] / unit, neg_curl_ahead, contact, 1e-3
    )
    neg_curl_behind = -control.curl_stream(behind[None], c)
    t_leader, *_ = control.pair_terms(
        ahead / unit, behind[None] / unit, neg_curl_behind, contact, 1e-3
    )
    assert t_follower[0] < 0 < t_leader[0]
    # Eq 6 by hand for this pair, 0.75 rad apart on the ring (lengths in the length unit):
    # (q_i − q_j)·(−∇×ψ(q_j)) = ∓2R² sin 0.75, over d² − D² with d the chord.
    r = cage.radius
    expected = (
        2 * r * r * math.sin(0.75) / unit / ((2 * r * math.sin(0.375) / unit) ** 2 - contact**2)
    )
    assert t_leader[0] == pytest.approx(expected, rel=1e-12)
    assert t_follower[0] == pytest.approx(-expected, rel=1e-12)
    _, g_follower = control.modulation(behind, ahead[None], c, cage.radius, P)
    _, g_leader = control.modulation(ahead, behind[None], c, cage.radius, P)
    assert g_follower < 0.2689 < g_leader
    assert (g_follower, g_leader) == pytest.approx((0.0102755858, 0.9984892204), abs=1e-9)


@pytest.mark.parametrize("guard", [True, False])
@pytest.mark.parametrize("offset_angle", [0.0, 0.4, 1.3])
def test_overlapping_pair_is_never_driven_together(guard, offset_angle):
    params = ControllerParams(contact_guard=guard)
    c = np.zeros(2)
    cage = tube_cage(params)
    for spacing in (0.39, 0.3, 0.1):
        qa = np.array([cage.radius + 0.05, 0.0])
        qb = qa + spacing * np.array([math.cos(offset_angle), math.sin(offset_angle)])
        ua = control.control_velocity(qa, qb[None], c, cage.radius, 60.0, params)
        ub = control.control_velocity(qb, qa[None], c, cage.radius, 60.0, params)
        closing = (ua - ub) @ (qb - qa) / spacing
        assert closing <= 1e-9


def test_pair_denominators_are_clamped_positive():
    den2, den4 = control.pair_denominators(np.array([0.0, 0.5, 1.0, 1.2]), 1.0, 1e-3)
    assert np.all(den2 > 0) and np.all(den4 > 0)
    assert den2[0] == den2[1] == den2[2] == pytest.approx(1.001**2 - 1)


@pytest.mark.parametrize("field_at", ["neighbour", "self"])
@pytest.mark.parametrize(
    "start",
    [
        [[0.30, 0.0], [0.95, 0.0]],  # head-on across the curve [A3]
        [[0.58, -0.7], [0.58, 0.7]],  # head-on along the curve's tangent line
        [[1.8, 0.0], [0.58, 0.0]],  # fast approacher running down a robot on the ring
        [[0.0, -0.58], [0.5, -0.3]],  # overtaking: one behind the other on the orbit
    ],
)
def test_head_on_and_overtaking_pairs_never_overlap(field_at, start):
    params = ControllerParams(pair_field_at=field_at)
    _, gap = simulate(np.array(start), tube_cage(params), params, 3000, dt=0.01, gain=60.0)
    assert gap > 0.0


def test_isolated_robot_converges_and_orbits_counter_clockwise():
    cage = tube_cage()
    traj, _ = simulate(np.array([[2.0, 0.7]]), cage, P, 4000, dt=0.01)
    radii = np.hypot(*traj[-200:, 0].T)
    assert np.all(np.abs(radii - cage.radius) < 0.01)
    angles = np.unwrap(np.arctan2(traj[-200:, 0, 1], traj[-200:, 0, 0]))
    assert np.all(np.diff(angles) > 0)


@pytest.mark.parametrize(
    "n",
    [
        4,
        6,
        8,
        10,
        pytest.param(
            12,
            marks=pytest.mark.xfail(
                strict=True,
                reason="a known miss: at n_max one robot is squeezed inward through the ring "
                "and ends at radius 0.236 m, inside the tube (no object body stops it here)",
            ),
        ),
    ],
)
def test_team_reaches_the_ring_without_overlap(n):
    rng = np.random.default_rng(n)
    angles = np.linspace(0, 2 * math.pi, n, endpoint=False) + 0.1 * rng.standard_normal(n)
    start = 2.0 * np.c_[np.cos(angles), np.sin(angles)]
    cage = tube_cage()
    traj, gap = simulate(start, cage, P, 4000, dt=0.01)
    assert gap > 0.0
    radii = np.hypot(*traj[-1].T)
    # Every fender outside the tube's footprint: the axle lies l behind P.
    footprint = torus().enclosing_radius + P.robot_radius + P.offset
    assert np.all(radii >= footprint)
    # Nine r_i discs fit on the tube's cage; more queue on the ring where n of them fit side by
    # side (trap 3), no farther.
    ring = max(cage.radius, n * P.element_radius / math.pi)
    assert np.all(radii <= ring + 0.06)
    if n <= 8:
        assert np.all(np.abs(radii - cage.radius) < 0.06)


def test_moving_centre_is_followed():
    cage = tube_cage()
    velocity = np.array([0.05, 0.0])
    start = 0.9 * np.array([[1.0, 0.0], [-1.0, 0.0], [0.0, 1.0], [0.0, -1.0]])
    traj, gap = simulate(start, cage, P, 6000, 0.01, centre=lambda t: velocity * t, gain=30.0)
    centre = velocity * 60.0
    assert gap > 0
    assert np.all(np.abs(np.hypot(*(traj[-1] - centre).T) - cage.radius) < 0.1)


# --- quorum and closure (eqs 17-22) ----------------------------------------------------------


def rounds_until_closure(
    positions: np.ndarray, c: np.ndarray, cage: Cage, rounds: int
) -> int | None:
    """Run the controllers' quorum estimate in synchronous rounds; the round all report closure."""
    m = len(positions)
    ctrls = [CagingController(P, control.ModeState(Mode.SURROUND)) for _ in range(m)]
    ids = [f"k{i}" for i in range(m)]
    for k in range(1, rounds + 1):
        published = [(ids[i], *positions[i], int(ctrls[i].mode), ctrls[i].quorum) for i in range(m)]
        decisions = []
        for i in range(m):
            nb = NeighbourStates.from_rows([r for j, r in enumerate(published) if j != i])
            decisions.append(ctrls[i].step(positions[i], 0.0, c, cage, nb))
        if all(d.closure for d in decisions):
            return k
    return None


def ring_cage(radius: float, n_min: int = 5) -> Cage:
    return Cage(d_min=0.6, d_max=0.6, eps=0.08, radius=radius, n_min=n_min, n_max=12)


@pytest.mark.parametrize("m", range(3, 21))
def test_ring_closes_within_n_min_plus_two_rounds(m):
    chord = 0.6  # surface gap 0.2 m < D_min between neighbours on the ring
    radius = chord / (2 * math.sin(math.pi / m))
    a = np.linspace(0, 2 * math.pi, m, endpoint=False)
    positions = radius * np.c_[np.cos(a), np.sin(a)]
    cage = ring_cage(radius)
    k = rounds_until_closure(positions, np.zeros(2), cage, cage.n_min + 2)
    assert k is not None and k <= cage.n_min + 2


def chain(m: int, radius: float = 4.0, spacing: float = 0.6) -> np.ndarray:
    a = np.arange(m) * 2 * math.asin(spacing / 2 / radius)
    return radius * np.c_[np.cos(a), np.sin(a)]


@pytest.mark.parametrize("n_min", [4, 5])
def test_open_chain_never_closes_up_to_twice_n_min_plus_two(n_min):
    for m in range(2, 2 * n_min + 3):
        positions = chain(m)
        assert rounds_until_closure(positions, np.zeros(2), ring_cage(4.0, n_min), 40) is None


def test_open_chain_of_twice_n_min_plus_three_reports_false_closure_in_the_middle():
    # The paper's limit ("up to 2 n_min agents"): the middle of a long chain believes it is closed.
    n_min = 4
    positions = chain(2 * n_min + 3)
    m = len(positions)
    ctrls = [CagingController(P, control.ModeState(Mode.SURROUND)) for _ in range(m)]
    for _ in range(20):
        published = [(f"k{i}", *positions[i], int(c.mode), c.quorum) for i, c in enumerate(ctrls)]
        decisions = [
            ctrls[i].step(
                positions[i],
                0.0,
                np.zeros(2),
                ring_cage(4.0, n_min),
                NeighbourStates.from_rows([r for j, r in enumerate(published) if j != i]),
            )
            for i in range(m)
        ]
    assert decisions[m // 2].closure
    assert not decisions[0].closure and not decisions[-1].closure


def test_quorum_update_and_closure_rules():
    assert control.quorum_update(None, 3, 5) == 0
    assert control.quorum_update(2, 4, 5) == 3
    assert control.quorum_update(5, 5, 5) == 5
    assert control.closure(5, 5, 5, 5)
    assert not control.closure(5, 4, 5, 5)
    assert not control.closure(4, 4, 4, 5)


def test_surface_gap_neighbours_make_the_tube_closable():
    # Four robots on the tube's cage are 0.82 m apart: never neighbours by centre distance [A8].
    cage = tube_cage(ControllerParams(n_min_rule="chord"))
    a = np.linspace(0, 2 * math.pi, 4, endpoint=False)
    positions = cage.radius * np.c_[np.cos(a), np.sin(a)]
    surface = control.quorum_neighbour_mask(positions[0], positions[1:], cage.d_min, P)
    centre = control.quorum_neighbour_mask(
        positions[0], positions[1:], cage.d_min, ControllerParams(quorum_neighbour_test="centre")
    )
    assert surface.sum() == 2 and centre.sum() == 0


def test_quorum_hysteresis_keeps_a_member_slightly_beyond_the_threshold():
    q = np.zeros(2)
    nb = np.array([[0.4 + 0.6 + 0.02, 0.0]])  # surface gap 0.62 > D_min
    assert not control.quorum_neighbour_mask(q, nb, 0.6, P)[0]
    assert control.quorum_neighbour_mask(q, nb, 0.6, P, np.array([True]))[0]


def test_the_widest_gap_rule_refuses_a_pair_the_object_can_pass():
    """Two robots facing each other, their points P 0.95 m apart: the element discs leave
    0.55 m (a quorum pair for D_min 0.6), but their bodies, r = 0.15 about axles 1.05 m apart,
    leave 0.75 m, which a torus of 0.6 passes; the widest-gap rule refuses them."""
    q, nb = np.zeros(2), np.array([[0.95, 0.0]])
    assert control.quorum_neighbour_mask(q, nb, 0.6, P)[0]
    widest = ControllerParams(quorum_gap_rule="widest")
    assert widest.quorum_contact == pytest.approx(2 * 0.15 - 2 * 0.05)
    assert not control.quorum_neighbour_mask(q, nb, 0.6, widest)[0]
    with pytest.raises(ValueError, match="quorum_gap_rule must be one of"):
        ControllerParams(quorum_gap_rule="narrowest")


@pytest.mark.parametrize("rule", ["same_sign", "literal", "tangent"])
def test_adjacent_agents_agree_on_a_single_ring(rule):
    a = np.linspace(0, 2 * math.pi, 8, endpoint=False)
    ring = 0.8 * np.c_[np.cos(a), np.sin(a)]
    n_i, t_i = control.frame_vectors(ring[0], np.zeros(2))
    plus, minus = control.adjacent_agents(ring[0], n_i, t_i, ring[[7, 1]], rule)
    assert plus == 1  # ring[1], the next one counter-clockwise
    assert minus == 0  # ring[7], the one behind


def test_robots_in_approach_are_left_out_of_quorum():
    cage = ring_cage(0.8)
    ctrl = CagingController(P, control.ModeState(Mode.SURROUND))
    q = np.array([0.8, 0.0])
    nb = NeighbourStates.from_rows(
        [
            ("a", 0.8 * math.cos(0.7), 0.8 * math.sin(0.7), int(Mode.APPROACH), 3),
            ("b", 0.8 * math.cos(-0.7), 0.8 * math.sin(-0.7), int(Mode.SURROUND), 3),
        ]
    )
    d = ctrl.step(q, 0.0, np.zeros(2), cage, nb)
    assert d.quorum == 0 and d.i_plus is None and d.i_minus == "b"


# --- modes (Fig. 3) --------------------------------------------------------------------------


def test_mode_rules_with_debounce():
    s = control.ModeState()
    for _ in range(P.debounce_ticks - 1):
        s = control.mode_transition(s, Mode.SURROUND, P.debounce_ticks)
        assert s.mode == Mode.APPROACH
    s = control.mode_transition(s, Mode.SURROUND, P.debounce_ticks)
    assert s.mode == Mode.SURROUND
    # An interrupted streak starts over.
    s = control.mode_transition(s, Mode.TRANSPORT, 3)
    s = control.mode_transition(s, Mode.SURROUND, 3)
    s = control.mode_transition(s, Mode.TRANSPORT, 3)
    assert s.mode == Mode.SURROUND and s.count == 1
    assert control.desired_mode(Mode.APPROACH, True, False, False, False) == Mode.SURROUND
    assert control.desired_mode(Mode.SURROUND, True, False, True, True) == Mode.TRANSPORT
    assert control.desired_mode(Mode.SURROUND, False, True, False, False) == Mode.APPROACH
    assert control.desired_mode(Mode.TRANSPORT, True, False, True, False) == Mode.SURROUND
    assert control.desired_mode(Mode.TRANSPORT, False, True, True, True) == Mode.TRANSPORT


def test_controller_walks_through_approach_surround_transport_and_back():
    cage = ring_cage(0.8, n_min=3)
    a = np.linspace(0, 2 * math.pi, 6, endpoint=False)
    ring = 0.8 * np.c_[np.cos(a), np.sin(a)]
    ctrl = CagingController(ControllerParams(debounce_ticks=2, debounce_regress_ticks=4))
    far = ctrl.step(np.array([3.0, 0.0]), 0.0, np.zeros(2), cage, NeighbourStates.empty())
    assert far.mode == Mode.APPROACH and far.quorum == 0
    closed = NeighbourStates.from_rows([(f"k{i}", *ring[i], int(Mode.SURROUND), 3) for i in (1, 5)])
    modes = [ctrl.step(ring[0], 0.0, np.zeros(2), cage, closed).mode for _ in range(6)]
    assert modes[:2] == [Mode.APPROACH, Mode.SURROUND] and modes[-1] == Mode.TRANSPORT
    reference = np.array([0.1, 0.0])
    d = ctrl.step(ring[0], 0.0, np.zeros(2), cage, closed, reference=reference)
    assert np.allclose(d.centre, reference)  # transport re-centres on c(t)
    lost = NeighbourStates.from_rows([("k1", *ring[1], int(Mode.SURROUND), 3)])
    modes = [ctrl.step(ring[0], 0.0, np.zeros(2), cage, lost).mode for _ in range(4)]
    assert modes[2] == Mode.TRANSPORT  # leaving TRANSPORT is debounced longer
    assert modes[3] == Mode.SURROUND


def test_feedforward_is_on_by_default_and_adds_c_dot():
    cage = tube_cage()
    q = np.array([cage.radius, 0.0])
    c_dot = np.array([0.05, 0.0])
    assert ControllerParams().feedforward
    args = (q, np.zeros((0, 2)), np.zeros(2), cage.radius, 30.0)
    u0 = control.control_velocity(*args, ControllerParams(feedforward=False), c_dot)
    u1 = control.control_velocity(*args, ControllerParams(), c_dot)
    assert np.allclose(u1 - u0, c_dot)


def test_global_closure_switch_overrides_the_local_estimate():
    ctrl = CagingController(ControllerParams(debounce_ticks=1), control.ModeState(Mode.SURROUND))
    d = ctrl.step(
        np.array([0.8, 0.0]),
        0.0,
        np.zeros(2),
        ring_cage(0.8),
        NeighbourStates.empty(),
        global_closure=True,
    )
    assert d.mode == Mode.TRANSPORT


# --- bad input -------------------------------------------------------------------------------


@pytest.mark.parametrize(
    ("kwargs", "name"),
    [
        ({"robot_radius": -0.1}, "robot_radius"),
        ({"length_unit": 0.0}, "length_unit"),
        ({"v_max": float("nan")}, "v_max"),
        ({"d_near_exit": 0.1}, "d_near_exit"),
        ({"debounce_ticks": 0}, "debounce_ticks"),
        ({"adjacent_rule": "sideways"}, "adjacent_rule"),
    ],
)
def test_bad_parameters_name_themselves(kwargs, name):
    with pytest.raises(ValueError, match=name):
        ControllerParams(**kwargs)


def test_unknown_parameter_names_are_rejected():
    with pytest.raises(ValueError, match="unknown parameter"):
        ControllerParams.from_dict({"gain_aproach": 3.0})
    assert ControllerParams.from_dict(P.as_dict()) == P


def test_bad_geometry_and_positions_raise_clear_errors():
    with pytest.raises(ValueError, match="d_max"):
        control.cage_radius(-0.6, 0.15, 0.05, 0.08)
    with pytest.raises(ValueError, match="R0 too small"):
        control.grad_navigation(np.array([6.0, 0.0]), np.zeros(2), 0.58, 5.0)
    with pytest.raises(ValueError, match="q_i"):
        control.control_velocity(
            np.array([np.nan, 0.0]), np.zeros((0, 2)), np.zeros(2), 0.58, 1.0, P
        )
    with pytest.raises(ValueError, match="theta"):
        CagingController().step(
            np.ones(2), math.nan, np.zeros(2), tube_cage(), NeighbourStates.empty()
        )


def test_robot_beyond_the_workspace_heads_for_the_centre():
    d = CagingController().step(
        np.array([7.0, 0.0]), math.pi, np.zeros(2), tube_cage(), NeighbourStates.empty()
    )
    assert d.outside_workspace and d.v > 0 and abs(d.w) < 1e-9


def test_without_the_contact_guard_a_crowded_team_overlaps():
    # Why `contact_guard` exists: eqs 12-13 alone let a squeezed robot push into its follower.
    params = ControllerParams(contact_guard=False)
    n = 12
    angles = np.linspace(0, 2 * math.pi, n, endpoint=False)
    angles += 0.1 * np.random.default_rng(n).standard_normal(n)
    start = 2.0 * np.c_[np.cos(angles), np.sin(angles)]
    _, gap = simulate(start, tube_cage(params), params, 12000, dt=0.003)
    assert gap < -0.01


def test_projecting_guard_removes_only_the_closing_component():
    q = np.zeros(2)
    nbr = np.array([[0.41, 0.0]])  # within 2 r_i + 0.02 = 0.42
    u = np.array([0.2, 0.1])
    assert np.allclose(control.contact_guard(u, q, nbr, 0.42, "project"), [0.0, 0.1])
    assert np.allclose(control.contact_guard(u, q, nbr, 0.42, "stop"), 0.0)
    away = np.array([-0.2, 0.1])
    assert np.allclose(control.contact_guard(away, q, nbr, 0.42, "project"), away)


def test_projecting_guard_between_two_ring_neighbours_cannot_move_inward():
    # On a ring, moving inward closes on both neighbours: the nearest safe command is a stop.
    r, da = 0.58, 0.6
    q = np.array([r, 0.0])
    nbrs = r * np.array([[math.cos(da), math.sin(da)], [math.cos(-da), math.sin(-da)]])
    assert np.allclose(control.contact_guard(np.array([-0.1, 0.0]), q, nbrs, 0.42, "project"), 0.0)
    out = control.contact_guard(np.array([0.1, 0.05]), q, nbrs, 0.42, "project")
    assert out[0] > 0 and ((nbrs - q) @ out <= 1e-12).all()


@given(
    st.lists(st.tuples(st.floats(-0.4, 0.4), st.floats(-0.4, 0.4)), min_size=1, max_size=5),
    st.tuples(st.floats(-1, 1), st.floats(-1, 1)),
)
def test_projected_guard_never_closes_on_a_close_neighbour(nbrs, u):
    nbrs = np.array(nbrs)
    nbrs = nbrs[np.hypot(*nbrs.T) > 1e-3]
    u = np.array(u)
    out = control.contact_guard(u, np.zeros(2), nbrs, 0.42, "project")
    close = nbrs[np.hypot(*nbrs.T) < 0.42] if len(nbrs) else nbrs
    assert (close @ out <= 1e-9).all()
    assert np.hypot(*out) <= np.hypot(*u) + 1e-12  # a filter only ever slows a robot down


def test_element_radius_rule_selects_r_plus_l_or_r():
    assert ControllerParams().element_radius == pytest.approx(0.20)
    assert ControllerParams(element_radius_rule="r").element_radius == pytest.approx(0.15)
    with pytest.raises(ValueError, match="element_radius_rule"):
        ControllerParams(element_radius_rule="r-l")
    with pytest.raises(ValueError, match="contact_guard_rule"):
        ControllerParams(contact_guard_rule="slide")


# --- the fast paths give the same bits as the plain formulas (docs/PERFORMANCE.md) ------------


def test_expit_is_the_logistic_function_bit_for_bit_and_saturates():
    import math

    from swarm.control.fields import expit, expit_scalar

    x = np.concatenate([np.random.default_rng(3).normal(0, s, 20_000) for s in (0.1, 3, 50, 800)])
    plain = [1.0 / (1.0 + (math.exp(-v) if -v < 709.78 else math.inf)) for v in x.tolist()]
    assert [expit_scalar(v) for v in x.tolist()] == plain
    assert np.array_equal(expit(x), np.array(plain))
    assert expit(x.reshape(4, -1)).shape == (4, 20_000)
    assert expit_scalar(-1e4) == 0.0 and expit_scalar(1e4) == 1.0


@pytest.mark.parametrize("rule", ["centred", "origin"])
def test_fields_of_many_points_are_each_points_fields(rule):
    params = ControllerParams(beta0_rule=rule)
    pts = np.random.default_rng(4).uniform(-2.0, 2.0, (25, 2))
    c = np.array([0.3, -0.2])
    together = control.fields_at(pts, c, 0.58, params)
    for k, q in enumerate(pts):
        assert np.array_equal(together[:, k], control.fields_at(q, c, 0.58, params)[:, 0])


def test_hysteresis_by_index_equals_hysteresis_by_mask():
    rng = np.random.default_rng(5)
    dist = rng.uniform(0.2, 1.2, 40)
    was = rng.random(40) < 0.5
    by_mask = control.quorum_members(dist, 0.6, P, was)
    by_index = control.quorum_members(dist, 0.6, P, lambda k: bool(was[k]))
    gap = dist - 2 * P.element_radius
    assert np.array_equal(by_mask, by_index)
    assert np.array_equal(by_mask, gap < np.where(was, 0.6 + P.quorum_hysteresis, 0.6))


def test_guard_projection_is_the_written_out_formula_bit_for_bit():
    # Written out, never BLAS: OpenBLAS's fused multiply-adds differ in the last bit by CPU.
    rng = np.random.default_rng(6)
    for _ in range(500):
        nbr = rng.uniform(-0.3, 0.3, (1, 2))
        ux, uy = rng.uniform(-1, 1, 2).tolist()
        out = control.contact_guard(np.array([ux, uy]), np.zeros(2), nbr, 0.42, "project")
        d = math.sqrt(nbr[0, 0] * nbr[0, 0] + nbr[0, 1] * nbr[0, 1])
        ex, ey = nbr[0, 0] / d, nbr[0, 1] / d
        along = ex * ux + ey * uy
        want = [ux, uy] if along <= 0 else [ux - along * ex, uy - along * ey]
        assert out.tolist() == want


def _head_on(reach: bool, latency: float, dt: float = 0.01, brake: bool = False) -> float:
    """One robot drives at 0.3 m/s towards one standing still, deciding on what it knew
    `latency` s ago, its speed changing at most 1 m/s² (the SCARAB's); its closest approach."""
    base, lag = 0.42, round(latency / dt)  # 2 r_i + contact_guard_distance
    q, v, other = np.zeros(2), np.array([0.3, 0.0]), np.array([[1.2, 0.0]])
    past = [(q.copy(), v.copy())] * (lag + 1)
    closest = np.inf
    for _ in range(400):
        q_seen, v_seen = past[-lag - 1]
        distance = base
        if reach:
            distance = base + control.guard_reach(
                q_seen, v_seen, other, np.zeros((1, 2)), np.array([latency]), 1.0
            )
        bound = None
        if brake:
            late = np.array([latency])
            bound = control.guard_bound(q_seen, v_seen, other, np.zeros((1, 2)), late, 1.0, base)
        u = control.contact_guard(np.array([0.3, 0.0]), q_seen, other, distance, "project", bound)
        v = v + np.clip(u - v, -1.0 * dt, 1.0 * dt)
        q = q + v * dt
        past.append((q.copy(), v.copy()))
        closest = min(closest, float(np.hypot(*(other[0] - q))))
    return closest


def test_a_late_robot_at_full_speed_drives_into_its_neighbour_unless_the_guard_reaches_ahead():
    fenders = 0.30  # two 0.15 m fenders touch
    assert _head_on(reach=False, latency=0.3) < fenders  # 9 cm late + 4.5 cm braking > 12 cm
    assert _head_on(reach=True, latency=0.3) > fenders + 0.02
    assert _head_on(reach=False, latency=0.0) > fenders  # on time, the plain guard suffices


def test_guard_reach_is_travel_while_late_plus_braking_and_only_when_closing():
    q, v = np.zeros(2), np.array([0.3, 0.0])
    nbrs = np.array([[1.0, 0.0], [-1.0, 0.0], [0.0, 1.0]])  # ahead, behind, abeam
    reach = control.guard_reach(q, v, nbrs, np.zeros((3, 2)), np.array([0.2, 0.2, 0.2]), 1.0)
    assert reach == pytest.approx([0.3 * 0.2 + 0.3**2 / 2, 0.0, 0.0])
    both = control.guard_reach(q, v, nbrs[:1], np.array([[-0.1, 0.0]]), np.array([0.0]), 1.0)
    assert both == pytest.approx([0.4**2 / 2])  # the neighbour closing too


def test_loop_latency_is_the_command_age_beyond_the_best_transit():
    from swarm.agent_core import LoopLatency

    late = LoopLatency(window=5, recent=3)
    assert late.estimate() == 0.0
    for k, (transit, work) in enumerate([(0.01, 0.002), (0.03, 0.002), (0.01, 0.15)]):
        stamp = 100.0 + 0.05 * k
        late.frame(stamp, 7.0 + stamp + transit)  # the local clock runs 7 s ahead of the world
        late.command(stamp, 7.0 + stamp + transit + work)
    assert late.estimate() == pytest.approx(0.15)  # the slow step, beyond the 10 ms transit
    for k in range(3, 6):
        stamp = 100.0 + 0.05 * k
        late.frame(stamp, 7.01 + stamp)
        late.command(stamp, 7.012 + stamp)
    assert late.estimate() == pytest.approx(0.002)


@pytest.mark.parametrize("latency", [0.0, 0.3, 0.5])
def test_the_braking_barrier_stops_a_late_robot_short_of_the_guard_distance(latency):
    assert _head_on(reach=False, latency=latency, brake=True) > 0.42 - 0.01


def test_a_bounded_guard_caps_the_closing_speed_and_keeps_the_rest():
    q, nbr = np.zeros(2), np.array([[1.0, 0.0]])
    u = np.array([0.3, 0.1])
    out = control.contact_guard(u, q, nbr, 0.42, "project", np.array([0.1]))
    assert out == pytest.approx([0.1, 0.1])
    assert control.contact_guard(u, q, nbr, 0.42, "project", np.array([0.5])) is u
    near = np.array([[0.40, 0.0]])  # within the guard's distance: never closer, even if bound
    assert control.contact_guard(u, q, near, 0.42, "project", np.array([0.2])) == pytest.approx(
        [0.0, 0.1]
    )
    coming = control.contact_guard(u, q, near, 0.42, "project", np.array([-0.05]))
    assert coming == pytest.approx([-0.05, 0.1])  # a neighbour closing in: give way
