"""Object geometry: D_min, D_max and the minimum enclosing circle are computed, not typed in."""

import math

import numpy as np
import pytest

from swarm.scenario.shapes import l_shape, polygon, torus


def test_torus_is_the_inner_tube():
    t = torus()
    assert t.d_min == pytest.approx(0.60, abs=1e-9)
    assert t.d_max == pytest.approx(0.60, abs=0.005)
    assert np.allclose(t.centre, 0.0, atol=1e-9)
    assert t.hole is not None and t.area > 0


def test_l_shape_matches_the_paper():
    s = l_shape()
    assert s.d_min == pytest.approx(0.60, abs=1e-9)
    assert s.d_max == pytest.approx(1.20, abs=0.001)
    # The minimum enclosing circle of the L is the hypotenuse's midpoint.
    assert np.allclose(s.centre, [0.52, 0.30], atol=1e-6)
    assert s.enclosing_radius == pytest.approx(s.d_max / 2, abs=1e-6)


def test_square():
    s = polygon([[0, 0], [1, 0], [1, 1], [0, 1]], mass=1.0, friction=0.3)
    assert s.d_min == pytest.approx(1.0)
    assert s.d_max == pytest.approx(math.sqrt(2))
    assert np.allclose(s.centre, [0.5, 0.5], atol=1e-6)
    assert s.enclosing_radius == pytest.approx(math.sqrt(2) / 2, abs=1e-6)


def test_triangle_enclosing_radius_exceeds_half_diameter():
    h = math.sqrt(3) / 2
    s = polygon([[0, 0], [1, 0], [0.5, h]], mass=1.0, friction=0.3)
    assert s.d_min == pytest.approx(h)
    assert s.d_max == pytest.approx(1.0)
    assert s.enclosing_radius == pytest.approx(1 / math.sqrt(3), abs=1e-6)
    assert s.enclosing_radius > s.d_max / 2


def test_concave_polygon_uses_its_hull_for_the_gap():
    # A U shape: the slot it passes through is its hull's width, not an arm's width.
    u = polygon(
        [[0, 0], [1, 0], [1, 1], [0.8, 1], [0.8, 0.2], [0.2, 0.2], [0.2, 1], [0, 1]],
        mass=1.0,
        friction=0.3,
    )
    assert u.d_min == pytest.approx(1.0)
    assert u.d_max == pytest.approx(math.sqrt(2))


def test_clockwise_input_is_reoriented():
    s = polygon([[0, 0], [0, 1], [1, 1], [1, 0]], mass=1.0, friction=0.3)
    x, y = s.outline.T
    assert 0.5 * np.sum(x * np.roll(y, -1) - np.roll(x, -1) * y) > 0


@pytest.mark.parametrize(
    ("vertices", "match"),
    [
        ([[0, 0], [1, 1], [1, 0], [0, 1]], "simple polygon"),  # bow tie
        ([[0, 0], [1, 0]], "outline"),
        ([[0, 0], [1, 0], [float("nan"), 1]], "non-finite"),
    ],
)
def test_bad_outlines_are_rejected(vertices, match):
    with pytest.raises(ValueError, match=match):
        polygon(vertices, mass=1.0, friction=0.3)


def test_bad_mass_and_friction_are_rejected():
    with pytest.raises(ValueError, match="mass"):
        polygon([[0, 0], [1, 0], [0, 1]], mass=-1.0, friction=0.3)
    with pytest.raises(ValueError, match="friction"):
        polygon([[0, 0], [1, 0], [0, 1]], mass=1.0, friction=float("nan"))
    with pytest.raises(ValueError, match="width"):
        torus(width=0.5)


def test_the_shapes_beyond_the_paper_span_convex_notched_and_large():
    """A convex box, a T with two notches and its mass off the reference point, and a beam whose
    cage takes 50 robots and more; Table II's harness runs them from n_min to n_max + 4 (at most
    100)."""
    import shapely

    from swarm.experiment.trials import team_top
    from swarm.scenario.config import Scenario
    from swarm.scenario.shapes import NAMED, beam, box, tee

    assert {"torus", "L", "box", "tee", "beam"} <= set(NAMED)
    b = box()
    assert shapely.Polygon(b.outline).convex_hull.area == pytest.approx(b.area)
    t = tee()
    assert shapely.Polygon(t.outline).convex_hull.area > 1.3 * t.area  # the notches
    centroid = shapely.Polygon(t.outline).centroid
    assert np.hypot(centroid.x - t.centre[0], centroid.y - t.centre[1]) > 0.05
    cage = Scenario(object="beam").cage()
    assert beam().d_min == pytest.approx(0.6) and 50 <= cage.n_min <= 100 < cage.n_max
    assert team_top("beam") == 100 and team_top("L") == 20
    assert team_top("box") == Scenario(object="box").cage().n_max + 4


def test_a_concave_a_long_thin_and_a_sharp_cornered_object():
    """The crescent's bay holds a robot (the L's notch, deeper); the rod's D_min is its width, so
    its cage needs gaps narrower than the bar; the wedge's apex is 20 degrees. Each has a team
    range, and a scenario file may name each."""
    import math

    import shapely

    from swarm.scenario.config import Scenario
    from swarm.scenario.shapes import NAMED, crescent, rod, wedge

    c = crescent()
    bay = 0.9 - 2 * 0.18
    assert bay > 2 * 0.15 + 0.1  # a SCARAB's fender fits in it with room to spare
    assert shapely.Polygon(c.outline).convex_hull.area > 1.5 * c.area
    r = rod()
    assert r.d_min == pytest.approx(0.15) and r.d_max > 8 * r.d_min
    w = wedge()
    a, apex, b = w.outline[np.argsort(w.outline[:, 0])][[0, 2, 1]]
    u, v = a - apex, b - apex
    angle = math.degrees(math.acos(u @ v / (np.linalg.norm(u) * np.linalg.norm(v))))
    assert angle == pytest.approx(20.0)
    for name in ("crescent", "rod", "wedge"):
        assert name in NAMED
        cage = Scenario(object=name).cage()
        fewest, most = Scenario(object=name).team_range()
        assert fewest <= cage.n_min < cage.n_max <= most
    with pytest.raises(ValueError, match="crescent"):
        crescent(width=0.3, arm=0.2)
    with pytest.raises(ValueError, match="wedge"):
        wedge(apex_deg=95.0)
