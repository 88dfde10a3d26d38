"""Named random streams: every random draw of a run comes from its seed through a stream named
for its purpose, so no two purposes can ever draw correlated numbers.

A stream is numpy's `SeedSequence(seed, spawn_key=(purpose id, *key))`. The purpose ids are the
positions in `PURPOSES`, so two purposes never share a spawn key; a robot's stream is keyed by its
bus key (its characters), never by its arrival order, so every robot's noise is the same whoever
joins first. Add a purpose at the end of `PURPOSES`: an id must never change meaning.
"""

from __future__ import annotations

import numpy as np

PURPOSES: tuple[str, ...] = (
    "spawn",  # the E1 start poses of a scenario's robots
    "join_spawn",  # the start pose of a robot that joins a running world (keyed by its index)
    "waypoint",  # the direction of a waypoint task's goal when the scenario gives none
    "robot_tracker",  # the tracker's noise on what one robot is told (its pose, the object's)
    "object_tracker",  # the tracker's single object pose per frame (the ROS 2 face)
    "supervisor_tracker",  # the tracker's view of the floor that the supervisor acts on
    "fault_choice",  # which robots a fault study fails, and how (swarm/experiment/trials.py)
    "link",  # the link model's draws per channel and radio (swarm/protocol/link.py)
    "relay",  # an impairment relay's delays per direction and connection (swarm/protocol/relay.py)
)

StreamKey = int | str


def spawn_key(purpose: str, *key: StreamKey) -> tuple[int, ...]:
    """The SeedSequence spawn key of a purpose and a key within it (a robot's bus key, an
    index). A string is spelled out as its length and its characters' code points."""
    if purpose not in PURPOSES:
        raise KeyError(f"unknown random stream purpose {purpose!r}; known: {', '.join(PURPOSES)}")
    out = [PURPOSES.index(purpose)]
    for part in key:
        if isinstance(part, str):
            out += [len(part), *map(ord, part)]
        elif isinstance(part, int) and part >= 0:
            out.append(part)
        else:
            raise ValueError(f"stream key parts are str or int >= 0, got {part!r}")
    return tuple(out)


class Streams:
    """The random streams of one run, all from its seed."""

    def __init__(self, seed: int) -> None:
        if not isinstance(seed, int) or isinstance(seed, bool) or seed < 0:
            raise ValueError(f"seed must be an integer >= 0, got {seed!r}")
        self.seed = seed

    def sequence(self, purpose: str, *key: StreamKey) -> np.random.SeedSequence:
        return np.random.SeedSequence(self.seed, spawn_key=spawn_key(purpose, *key))

    def rng(self, purpose: str, *key: StreamKey) -> np.random.Generator:
        """A fresh generator for `purpose` (and `key` within it); the same call, the same draws."""
        return np.random.Generator(np.random.PCG64(self.sequence(purpose, *key)))
