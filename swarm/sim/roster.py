"""Who is on the floor: joins, departures after a grace period, placements and spawn poses.

A pure core of the world server (swarm/world_server.py). The bus delivers membership events from
its own threads (liveliness tokens coming and going, the launcher's and dashboard's
`WorldCommand`s); the server's loop asks the roster what they mean for the floor and applies the
answer, so the rules are tested without Zenoh (tests/unit/test_roster.py).
"""

from __future__ import annotations

import logging
import math
import queue
from collections.abc import Collection
from dataclasses import dataclass

import numpy as np

from swarm.protocol.messages import Pose2D
from swarm.sim.physics import World

log = logging.getLogger("swarm.world")

# A robot whose liveliness token goes is removed only if it stays gone this long: a router
# restart takes every token away at once, and they come back as the sessions reconnect.
DEPARTED_GRACE_S = 3.0
# Nearest a robot that joins mid-run is placed to another one (m, centre to centre).
JOIN_CLEARANCE = 0.5


@dataclass(frozen=True)
class Join:
    """A robot to put on the floor (at `pose`, or at the next spawn pose)."""

    robot: str
    pose: Pose2D | None


@dataclass(frozen=True)
class Remove:
    """A robot to take off the floor, and why (for the log)."""

    robot: str
    why: str


@dataclass(frozen=True)
class Place:
    """A robot on the floor to move to `pose`."""

    robot: str
    pose: Pose2D


@dataclass(frozen=True)
class Restarted:
    """A robot whose token came back within the grace period: its body stays, its agent is new
    (its commands count from 1 again)."""

    robot: str


Change = Join | Remove | Place | Restarted


class Roster:
    """Membership events in, changes to the floor out.

    `spawn`: the poses of the robots the scenario expects, in order; `spawn_region` (cx, cy,
    r_in, r_out): the ring a robot beyond them joins in; `remove_departed`: whether a robot whose
    token goes leaves the floor (a real robot whose agent is gone still stands there).
    """

    def __init__(
        self,
        spawn: list[Pose2D] | None = None,
        spawn_region: tuple[float, float, float, float] = (0.0, 0.0, 1.6, 3.6),
        remove_departed: bool = True,
    ) -> None:
        self.spawn = list(spawn or [])
        self.spawn_region = spawn_region
        self.remove_departed = remove_departed
        self._events: queue.Queue[tuple[str, str, Pose2D | None]] = queue.Queue()
        self._departing: dict[str, float] = {}  # robot → monotonic time its removal is due

    def post(self, kind: str, robot: str, pose: Pose2D | None = None) -> None:
        """An event from any thread: join / leave (tokens), add / remove / place (commands)."""
        self._events.put((kind, robot, pose))

    def announced(self) -> int:
        """Events not yet read (lockstep counts announced robots by them)."""
        return self._events.qsize()

    def has_events(self) -> bool:
        return not self._events.empty()

    def departure_due(self, now: float) -> bool:
        """Whether a robot that left is past its grace period."""
        return any(now >= due for due in self._departing.values())

    def changes(self, on_floor: Collection[str], now: float, batch_join: bool) -> list[Change]:
        """What the events so far mean for a floor with `on_floor`, in the order to apply them:
        placements, restarts and removals as they came, then departures past their grace, then
        joins (sorted by name with `batch_join`, so that lockstep slots, and with them spawn poses
        and noise streams, do not depend on arrival order)."""
        floor = set(on_floor)
        out: list[Change] = []
        joins: list[Join] = []
        while True:
            try:
                kind, robot, pose = self._events.get_nowait()
            except queue.Empty:
                break
            if kind == "place":
                if robot in floor and pose is not None:
                    out.append(Place(robot, pose))
                else:
                    log.warning("place request for unknown robot %r (or no pose) ignored", robot)
            elif kind in ("join", "add"):
                if self._departing.pop(robot, None) is not None:
                    log.info("robot %s is back within the grace period; its body stays", robot)
                    out.append(Restarted(robot))
                if robot not in floor and robot not in [j.robot for j in joins]:
                    joins.append(Join(robot, pose))
            elif kind == "leave" and not self.remove_departed:
                continue
            elif kind == "leave" and robot in floor:
                self._departing.setdefault(robot, now + DEPARTED_GRACE_S)
            elif robot in floor:
                out.append(Remove(robot, "removed"))
                floor.discard(robot)
            elif kind == "remove":
                log.warning("remove request for unknown robot %r ignored", robot)
        for robot, due in list(self._departing.items()):
            if now >= due:
                del self._departing[robot]
                if robot in floor:
                    out.append(Remove(robot, f"left (gone for {DEPARTED_GRACE_S:.0f} s)"))
                    floor.discard(robot)
        out.extend(sorted(joins, key=lambda j: j.robot) if batch_join else joins)
        return out

    def next_pose(self, world: World) -> Pose2D:
        """Where the next robot joins: the scenario's next spawn pose, else a free spot in the
        spawn region drawn from the world's own stream (the same for the same joins)."""
        if self.spawn:
            return self.spawn.pop(0)
        cx, cy, r_in, r_out = self.spawn_region
        taken = world.robot_positions()
        rng = world.streams.rng("join_spawn", len(world.robots))
        for _ in range(10_000):
            rad = math.sqrt(rng.uniform(r_in**2, r_out**2))
            a = rng.uniform(0, 2 * math.pi)
            x, y = cx + rad * math.cos(a), cy + rad * math.sin(a)
            if len(taken) == 0 or np.min(np.hypot(*(taken - (x, y)).T)) > JOIN_CLEARANCE:
                return Pose2D(x, y, float(rng.uniform(-math.pi, math.pi)))
        raise RuntimeError("no free spawn position left")
