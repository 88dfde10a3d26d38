"""Faults as scenario events: a robot's agent killed or frozen at a time or a phase of the run.

A lab's robots fail in two ways that matter to a cage: a battery dies or the computer crashes
(*kill*: the agent is gone, its liveliness token with it), or the computer hangs (*freeze*: the
agent stops, its token stays until its lease runs out, its last state stops changing). Either
way the motors' watchdog stops the robot and its body stays on the floor, unless the fault says
it is carried away (`body = "removed"`).

`FaultSchedule` is the pure core every runner asks which faults are due: the in-process runner
applies them in the tick they fall due (so a seed replays them exactly), the launcher of a
realtime run by signals to the agents' processes. The run report lists what was applied.
"""

from __future__ import annotations

import math
from dataclasses import asdict, dataclass
from typing import Any

FAULT_KINDS = ("kill", "freeze")
FAULT_PHASES = ("start", "transport")  # from the run's start, or once every robot is in TRANSPORT
FAULT_BODIES = ("stays", "removed")


@dataclass(frozen=True)
class Fault:
    """One robot's agent killed or frozen `after` seconds into `phase`."""

    kind: str  # one of FAULT_KINDS
    robot: int  # the robot's index (its key is `swarm.protocol.bus.robot_key(robot)`)
    after: float = 0.0  # seconds after the phase began
    phase: str = "start"  # one of FAULT_PHASES
    body: str = "stays"  # one of FAULT_BODIES

    def __post_init__(self) -> None:
        where = f"fault {self.kind!r} of robot {self.robot!r}"
        if self.kind not in FAULT_KINDS:
            raise ValueError(f"{where}: kind must be one of {', '.join(FAULT_KINDS)}")
        if isinstance(self.robot, bool) or not isinstance(self.robot, int) or self.robot < 0:
            raise ValueError(f"{where}: robot must be an index >= 0")
        if isinstance(self.after, bool) or not (
            isinstance(self.after, int | float) and math.isfinite(self.after) and self.after >= 0
        ):
            raise ValueError(f"{where}: after must be a finite number of seconds >= 0")
        if self.phase not in FAULT_PHASES:
            raise ValueError(f"{where}: phase must be one of {', '.join(FAULT_PHASES)}")
        if self.body not in FAULT_BODIES:
            raise ValueError(f"{where}: body must be one of {', '.join(FAULT_BODIES)}")
        if self.kind == "freeze" and self.body == "removed":
            raise ValueError(f"{where}: a frozen robot's body stays (body = 'stays')")


def parse_faults(raw: Any, robots: int) -> tuple[Fault, ...]:
    """A scenario's `faults` (Fault objects or their dicts) as Faults, each robot at most once
    and within the team."""
    if not isinstance(raw, list | tuple):
        raise ValueError(f"scenario: faults must be a list of tables, got {raw!r}")
    out = []
    for item in raw:
        if isinstance(item, Fault):
            out.append(item)
        elif isinstance(item, dict):
            try:
                out.append(Fault(**item))
            except (TypeError, ValueError) as exc:
                raise ValueError(f"scenario: faults: {exc}") from None
        else:
            raise ValueError(f"scenario: faults: each is a table, got {item!r}")
    seen = [f.robot for f in out]
    for f in out:
        if f.robot >= robots:
            raise ValueError(f"scenario: faults: robot {f.robot} is not in a team of {robots}")
        if seen.count(f.robot) > 1:
            raise ValueError(f"scenario: faults: robot {f.robot} has more than one fault")
    return tuple(out)


class FaultSchedule:
    """Which faults are due, from the run's clock and the time every robot was in TRANSPORT."""

    def __init__(self, faults: tuple[Fault, ...]) -> None:
        self.pending = list(faults)
        self.applied: list[dict[str, Any]] = []

    def due(self, now: float, transport_began: float | None) -> list[Fault]:
        """The faults due at run time `now` (s); `transport_began`: when every robot still
        running was first in TRANSPORT (None: not yet). Each fault is returned once."""
        began = {"start": 0.0, "transport": transport_began}
        out = []
        for f in list(self.pending):
            start = began[f.phase]
            if start is not None and now >= start + f.after - 1e-9:
                self.pending.remove(f)
                out.append(f)
        return out

    def record(self, fault: Fault, key: str, now: float) -> None:
        """The run report's entry of an applied fault."""
        self.applied.append({**asdict(fault), "key": key, "t": now})
