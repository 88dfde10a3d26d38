"""The reference trajectory c(t): its path geometry is cached per shape, never shared wrongly."""

import math

import numpy as np

from swarm.control.trajectory import reference
from swarm.protocol.messages import Trajectory

ANCHOR = {"origin": (1.0, -2.0), "t0": 0.0, "speed": 0.1}
SHAPES = [
    Trajectory(kind="sinusoidal", amplitude=0.5, **ANCHOR),
    Trajectory(kind="sinusoidal", amplitude=0.25, **ANCHOR),
    Trajectory(kind="linear", heading=0.3, **ANCHOR),
    Trajectory(kind="waypoint", goal=(3.0, 1.0), **ANCHOR),
    Trajectory(kind="waypoint", goal=(3.0, 1.0), **{**ANCHOR, "origin": (0.0, 0.0)}),
    Trajectory(kind="polyline", points=[(0.0, 0.0), (1.0, 0.0), (1.0, 1.0)], **ANCHOR),
    Trajectory(kind="polyline", points=[(0.0, 0.0), (1.0, 0.0), (1.0, -1.0)], **ANCHOR),
]


def test_every_shape_gets_its_own_path_in_any_order():
    times = [0.0, 3.3, 12.5, 27.1, 100.0]
    forward = [[reference(t, now)[0].tolist() for now in times] for t in SHAPES]
    backward = [[reference(t, now)[0].tolist() for now in times] for t in reversed(SHAPES)]
    assert forward == backward[::-1]
    assert len({str(f) for f in forward}) == len(SHAPES)


def test_the_reference_follows_the_path_it_names():
    c, c_dot = reference(SHAPES[2], 10.0)  # 1 m along heading 0.3 from the origin
    assert np.allclose(c, [1.0 + math.cos(0.3), -2.0 + math.sin(0.3)])
    assert np.allclose(c_dot, [0.1 * math.cos(0.3), 0.1 * math.sin(0.3)])
    c, _ = reference(SHAPES[6], 15.0)  # 1.5 m: half way down the second leg
    assert np.allclose(c, [2.0, -2.5])


def test_a_caller_changing_its_result_changes_nothing_shared():
    c, _ = reference(SHAPES[0], 5.0)
    expected = c.copy()
    c += 100.0
    assert reference(SHAPES[0], 5.0)[0].tolist() == expected.tolist()
