"""Pins of the science: eqs 10-14 computed by hand for a small configuration, and the readings
([A3], the TRANSPORT gains) that must not change unnoticed (swarm/control/ numbers the
equations).

The hand computation below is a separate transcription of the equations in plain floats, not a
call into swarm.control; the literal values beside it were computed with it once and pin it.
"""

import math

import numpy as np
import pytest

from swarm import control
from swarm.behaviors import CagingController, NeighbourStates, ring_gaps
from swarm.control.cage import Cage
from swarm.control.modes import Mode
from swarm.control.params import ControllerParams
from swarm.scenario.shapes import torus

P = ControllerParams()
R_CAGE = 0.58
Q_I = (0.75, 0.10)  # off the ring, so that −∇φ and the [A3] reading matter
NEIGHBOURS = [(0.58 * math.cos(0.9), 0.58 * math.sin(0.9)), (0.50, -0.45)]


def _sig_plus(w: float) -> float:
    return 1.0 / (1.0 + math.exp(1.0 - w))  # eq 8


def _sig_minus(w: float) -> float:
    return 1.0 / (1.0 + math.exp(w - 1.0))  # eq 9


def _fields(x: float, y: float, r_cage: float, r0: float) -> tuple[tuple[float, float], ...]:
    """−∇φ (eq 4, β0 centred on c = 0) and −∇×ψ at (x, y)."""
    rel2 = x * x + y * y
    g = rel2 - r_cage**2
    beta = r0**2 - rel2
    s = 2 * g * (2 * beta + g) / (g * g + beta) ** 2
    return (-s * x, -s * y), (2 * y * -1.0, 2 * x)  # −[2y, −2x]


def hand(field_at: str = "neighbour", k_n: float = 10.0, k_t: float = 0.35) -> dict[str, float]:
    """N_i, T_i (eqs 12-13), f, g (eqs 10-11) and u_i (eq 14) for Q_I among NEIGHBOURS."""
    unit, r0 = P.length_unit, P.workspace_radius
    contact = 2 * (P.robot_radius + P.offset) / unit  # [A4] r_i = r + l, in length units
    n_sum = t_sum = 0.0
    for qx, qy in NEIGHBOURS:
        at = (qx, qy) if field_at == "neighbour" else Q_I
        fn, ft = _fields(*at, R_CAGE, r0)
        dx, dy = (Q_I[0] - qx) / unit, (Q_I[1] - qy) / unit
        d = max(math.hypot(dx, dy), contact + P.contact_margin / unit)
        den2, den4 = d**2 - contact**2, d**4 - contact**4
        for field, acc in ((fn, "n"), (ft, "t")):
            proj = dx * field[0] + dy * field[1]
            term = _sig_plus(proj / den2) / den2 - _sig_minus(proj / den4) / den4
            if acc == "n":
                n_sum += term
            else:
                t_sum += term
    f = _sig_plus(n_sum)
    g = 1.0 - _sig_minus(t_sum)
    (nx, ny), (tx, ty) = _fields(*Q_I, R_CAGE, r0)
    u = (k_n * nx * f + k_t * tx * g, k_n * ny * f + k_t * ty * g)
    return {"N": n_sum, "T": t_sum, "f": f, "g": g, "ux": u[0], "uy": u[1]}


def test_hand_computed_sums_have_the_pinned_values():
    h = hand()
    assert h["N"] == pytest.approx(0.0387116106, abs=1e-9)
    assert h["T"] == pytest.approx(-0.0283419505, abs=1e-9)
    assert h["f"] == pytest.approx(0.2766203120, abs=1e-9)
    assert h["g"] == pytest.approx(0.2634056779, abs=1e-9)
    assert (h["ux"], h["uy"]) == pytest.approx((-0.0986682849, 0.1275906626), abs=1e-9)


def test_modulation_equals_the_hand_computation_at_the_default_reading():
    h = hand()
    f, g = control.modulation(np.array(Q_I), np.array(NEIGHBOURS), np.zeros(2), R_CAGE, P)
    assert f == pytest.approx(h["f"], rel=1e-12) and g == pytest.approx(h["g"], rel=1e-12)


def test_the_a3_default_is_the_literal_reading_fields_at_the_neighbour():
    """[A3]: eqs 6-7 take F_j at q_j. Evaluating at q_i instead changes N_i here (not T_i: the
    rotational field is linear, so (q_i − q_j)·(−∇×ψ) is the same at either point)."""
    assert P.pair_field_at == "neighbour"
    literal, other = hand("neighbour"), hand("self")
    assert abs(literal["N"] - other["N"]) > 0.01 and literal["T"] == pytest.approx(other["T"])
    u = control.control_velocity(
        np.array(Q_I), np.array(NEIGHBOURS), np.zeros(2), R_CAGE, 10.0, replace_guard(P)
    )
    assert u[0] == pytest.approx(literal["ux"], rel=1e-12)
    assert u[1] == pytest.approx(literal["uy"], rel=1e-12)
    assert abs(u[0] - other["ux"]) > 5e-4


def replace_guard(params: ControllerParams) -> ControllerParams:
    """The same parameters without the contact guard (it only ever removes a closing part)."""
    return ControllerParams.from_dict({**params.as_dict(), "contact_guard": False})


@pytest.mark.parametrize(
    ("mode", "k_n", "k_t"),
    [(Mode.SURROUND, 10.0, 0.35), (Mode.TRANSPORT, 30.0, 0.35)],
)
def test_each_mode_uses_its_own_gains(mode, k_n, k_t):
    """K_N and K_T per mode as the defaults say (SURROUND: K_S = 10, K_T = 0.35; TRANSPORT:
    K_N = 30 and the common K_T, `gain_orbit_transport` unset): a controller that used the
    SURROUND gains in TRANSPORT, or the reverse, fails here."""
    assert (P.gain(mode), P.orbit_gain(mode)) == (k_n, k_t)
    params = replace_guard(P.replace(spacing_gain=0.0))  # eq 14 alone
    shape = torus()
    cage = Cage(shape.d_min, shape.d_max, 0.08, R_CAGE, 5, 12)
    ctl = CagingController(params)
    ctl.mode_state = control.ModeState(mode=mode)
    ctl.quorum = 5
    neighbours = NeighbourStates(
        positions=np.array(NEIGHBOURS),
        modes=np.array([int(mode)] * 2),
        quorum=np.array([5, 5]),
        ids=("a", "b"),
    )
    # Reference at the object: TRANSPORT centres on c(t) = the same point, so both modes see
    # the same geometry and differ only by their gains.
    d = ctl.step(np.array(Q_I), 0.0, np.zeros(2), cage, neighbours, reference=np.zeros(2))
    assert d.mode == mode
    h = hand(k_n=k_n, k_t=k_t)
    assert d.u[0] == pytest.approx(h["ux"], rel=1e-12)
    assert d.u[1] == pytest.approx(h["uy"], rel=1e-12)
    swapped = hand(k_n=10.0 if k_n == 30.0 else 30.0, k_t=0.35 if k_t == 0.05 else 0.05)
    assert abs(d.u[0] - swapped["ux"]) > 0.1


def _ring_step(angles: dict[str, float], params: ControllerParams, holding: bool = False):
    """One TRANSPORT step of a robot at angle 0 on the L's circle with neighbours at `angles`."""
    r = 0.88
    cage = Cage(0.6, 1.2, 0.08, r, 7, 18)
    ctl = CagingController(params)
    ctl.mode_state = control.ModeState(mode=Mode.TRANSPORT)
    ctl.quorum = 7
    pts = np.array([[r * math.cos(a), r * math.sin(a)] for a in angles.values()])
    neighbours = NeighbourStates(
        positions=pts,
        modes=np.full(len(pts), int(Mode.TRANSPORT)),
        quorum=np.full(len(pts), 7),
        ids=tuple(angles),
    )
    q = np.array([r, 0.0])
    return ctl.step(q, math.pi / 2, np.zeros(2), cage, neighbours, np.zeros(2), holding=holding)


def test_even_spacing_moves_a_robot_to_the_middle_of_its_adjacent_agents():
    """i+ 0.9 rad ahead, i− 0.5 rad behind: the spacing velocity is k_s r_cage (0.9 − 0.5)/2
    along t_i = (0, 1); with k_s = 0 (the paper) it is absent, and it is all the difference."""
    angles = {"ahead": 0.9, "behind": -0.5}
    paper = replace_guard(ControllerParams(spacing_gain=0.0))
    spaced = replace_guard(ControllerParams(spacing_gain=0.5))
    d0, d1 = _ring_step(angles, paper), _ring_step(angles, spaced)
    assert (d0.i_plus, d0.i_minus) == ("ahead", "behind")
    assert d1.u - d0.u == pytest.approx([0.0, 0.5 * 0.88 * 0.4 / 2], abs=1e-12)
    even = {"ahead": 0.7, "behind": -0.7}
    assert _ring_step(even, spaced).u == pytest.approx(_ring_step(even, paper).u, abs=1e-12)


def test_ring_spacing_spreads_across_a_gap_the_quorum_cannot_span():
    """The neighbour ahead 2.5 rad off (a chord of 1.67 m on the L's circle, far beyond D_min):
    not a quorum member, so the quorum's spacing has no i+ and adds nothing; the ring's spacing
    measures Δ+ to it anyway and moves the robot towards the hole by k_s r_cage (2.5 − 0.5)/2.
    With the gap closed (both sides quorum members) the two rules agree."""
    angles = {"ahead": 2.5, "behind": -0.5}
    paper = replace_guard(ControllerParams(spacing_gain=0.0))
    quorum = replace_guard(ControllerParams())
    ring = replace_guard(ControllerParams(spacing_neighbours="ring"))
    d0, dq, dr = (_ring_step(angles, p) for p in (paper, quorum, ring))
    assert dq.i_plus is None
    assert dq.u == pytest.approx(d0.u, abs=1e-12)
    assert dr.u - d0.u == pytest.approx([0.0, 0.5 * 0.88 * 2.0 / 2], abs=1e-12)
    near = {"ahead": 0.9, "behind": -0.5}
    assert _ring_step(near, ring).u == pytest.approx(_ring_step(near, quorum).u, abs=1e-12)
    # "ends": the quorum's i± where it has both, the ring's where it has not.
    ends = replace_guard(ControllerParams(spacing_neighbours="ends"))
    assert _ring_step(angles, ends).u == pytest.approx(dr.u, abs=1e-12)
    assert _ring_step(near, ends).u == pytest.approx(_ring_step(near, quorum).u, abs=1e-12)
    # Three on the ring, the quorum's i+ nearer than the ring's nearest: the rules part.
    three = {"ahead": 0.9, "behind": -0.5, "beyond": 0.6}
    assert _ring_step(three, ends).u == pytest.approx(_ring_step(three, quorum).u, abs=1e-12)
    # A caging neighbour 1.5 m out from the circle, or one in APPROACH, is not on the ring.
    others = NeighbourStates(
        positions=np.array([[0.88 * math.cos(2.5), 0.88 * math.sin(2.5)], [2.38, 0.2], [0.8, 0.1]]),
        modes=np.array([int(Mode.TRANSPORT), int(Mode.TRANSPORT), int(Mode.APPROACH)]),
        quorum=np.zeros(3, dtype=np.int64),
    )
    q = np.array([0.88, 0.0])
    dist2 = ((others.positions - q) ** 2).sum(axis=1)
    plus, minus = ring_gaps(q, np.zeros(2), 0.88, others, dist2, ring)
    assert (plus, minus) == pytest.approx((2.5, 2 * math.pi - 2.5))
    with pytest.raises(ValueError, match="spacing_neighbours must be one of"):
        ControllerParams(spacing_neighbours="all")


def test_a_reference_at_rest_at_the_goal_orbits_with_the_hold_gain():
    p = ControllerParams()
    assert p.orbit_gain(Mode.TRANSPORT, holding=True) == p.gain_orbit_hold == 0.05
    assert p.orbit_gain(Mode.TRANSPORT) == p.gain_orbit == 0.35
    assert p.orbit_gain(Mode.SURROUND, holding=True) == 0.35
    angles = {"ahead": 0.7, "behind": -0.7}
    params = replace_guard(p)
    moving, holding = _ring_step(angles, params), _ring_step(angles, params, holding=True)
    assert not np.allclose(moving.u, holding.u)
