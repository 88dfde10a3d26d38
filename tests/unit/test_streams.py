"""Named random streams: no two purposes, and no two robots, ever draw from one stream."""

import itertools

import numpy as np
import pytest

from swarm.protocol.messages import Pose2D
from swarm.scenario import streams
from swarm.scenario.shapes import torus
from swarm.scenario.streams import PURPOSES, Streams, spawn_key
from swarm.sim.physics import World, WorldConfig

KEYS = ["r000", "r001", "r005", "r007", "r010", "a", "ab", "r0"]


def _every_stream() -> dict[tuple, tuple[int, ...]]:
    keyed = {
        "robot_tracker": [(k,) for k in KEYS],
        "join_spawn": [(i,) for i in range(12)],
    }
    return {
        (purpose, *key): spawn_key(purpose, *key)
        for purpose in PURPOSES
        for key in keyed.get(purpose, [()])
    }


def test_no_two_purposes_or_keys_share_a_stream():
    spawn_keys = _every_stream()
    assert len(set(spawn_keys.values())) == len(spawn_keys)
    # Not only distinct keys: distinct draws (the streams are independent, not shifted copies).
    s = Streams(5)
    draws = {name: s.rng(*name).standard_normal(64) for name in spawn_keys}
    for (a, da), (b, db) in itertools.combinations(draws.items(), 2):
        assert abs(np.corrcoef(da, db)[0, 1]) < 0.6, (a, b)
        assert not np.array_equal(da[:8], db[:8]), (a, b)


def test_the_collisions_of_the_old_integer_streams_are_gone():
    """Before: a robot in slot 5 drew from [seed, 5], the waypoint's stream, and slot 7 from
    [seed, 7], the spawn's."""
    s = Streams(1)
    assert spawn_key("robot_tracker", "r005") != spawn_key("waypoint")
    robot = s.rng("robot_tracker", "r005").standard_normal(4)
    assert not np.array_equal(robot, s.rng("waypoint").standard_normal(4))
    assert not np.array_equal(robot, s.rng("spawn").standard_normal(4))


def test_same_seed_same_draws_other_seed_other_draws():
    a = Streams(3).rng("spawn").uniform(size=5)
    assert np.array_equal(a, Streams(3).rng("spawn").uniform(size=5))
    assert not np.array_equal(a, Streams(4).rng("spawn").uniform(size=5))


def test_bad_purposes_keys_and_seeds_are_refused():
    with pytest.raises(KeyError, match="unknown random stream purpose 'noise'"):
        Streams(1).rng("noise")
    with pytest.raises(ValueError, match="str or int >= 0"):
        spawn_key("join_spawn", -1)
    for seed in (-1, 1.5, True):
        with pytest.raises(ValueError, match="seed must be an integer >= 0"):
            Streams(seed)  # type: ignore[arg-type]


def test_a_robots_noise_depends_on_its_key_not_on_who_joined_first():
    def noise(order: list[str]) -> dict[str, Pose2D]:
        world = World(WorldConfig(seed=9), torus(), Pose2D(0.0, 0.0, 0.0))
        for i, key in enumerate(order):
            world.add_robot(key, Pose2D(2.0 + i, 0.0, 0.0))
        return {key: world.tracker_pose(key) for key in order}

    a = noise(["r000", "r001", "r002"])
    b = noise(["r002", "r000", "r001"])
    for key in a:  # positions differ by placement; the noise (pose − truth) must not
        assert a[key].theta == b[key].theta


def test_purposes_are_only_ever_appended():
    """An id must keep its meaning: results files name streams by seed alone."""
    assert streams.PURPOSES[:6] == (
        "spawn",
        "join_spawn",
        "waypoint",
        "robot_tracker",
        "object_tracker",
        "supervisor_tracker",
    )
