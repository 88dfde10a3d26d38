"""Lockstep's barrier: the world steps tick k only after every robot that was sent tick k's frame
has answered it (its command for tick k) and, with a supervisor, the supervisor has acked judging
tick k (`SupervisorAck` in swarm/protocol/messages.py).

A pure core of the world server (swarm/world_server.py), which feeds it from the bus's threads
under its own lock and waits on it with a timeout.
"""

from __future__ import annotations

from collections.abc import Collection


class TickBarrier:
    """Who answered the current tick, and what the supervisor last judged."""

    def __init__(self, supervised: bool = False) -> None:
        self.supervised = supervised
        self.answered: set[str] = set()
        self.judged = -2  # the last tick the supervisor acked (-1: it is up, nothing judged)
        self.task_seq = 0  # the task in force after that tick, which the next frames name
        self.supervisor_present = False

    def open(self) -> None:
        """A new tick: nobody has answered it yet."""
        self.answered = set()

    def answer(self, robot: str) -> None:
        self.answered.add(robot)

    def ack(self, judged: int, task_seq: int) -> None:
        self.judged, self.task_seq = judged, task_seq

    def missing(self, awaited: Collection[str]) -> set[str]:
        """The awaited robots that have not answered."""
        return set(awaited) - self.answered

    def awaits_supervisor(self, tick: int) -> bool:
        """Whether tick `tick` still waits for the supervisor's ack (a supervisor that is gone
        is not waited for)."""
        return self.supervised and self.supervisor_present and self.judged < tick

    def ready(self, awaited: Collection[str], tick: int) -> bool:
        return not self.missing(awaited) and not self.awaits_supervisor(tick)
