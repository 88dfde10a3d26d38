"""What travels on the bus: the key layout of a run, each key's message, publisher and QoS in one
table (`WIRE`), and the congestion rule.

Every key lives under `swarm/<run>/`, so concurrent runs never cross. A publisher takes its QoS
from here (`qos`), never writes its own: `tests/unit/test_wire.py` fails on a priority or a
congestion rule set anywhere else.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any, Literal

import zenoh

from swarm.protocol import messages as m


def robot_key(index: int) -> str:
    """The key segment of the `index`-th robot a launcher starts (r000, r001, ...): launchers and
    the in-process runner name robots this way so that one seed gives one run either way (a
    robot's tracker noise is drawn from a stream keyed by its name)."""
    return f"r{index:03d}"


def congestion(lockstep: bool) -> zenoh.CongestionControl:
    """The congestion rule of every stream that a tick depends on (states, tasks, frames,
    commands): lockstep needs every message (BLOCK); in realtime the newest wins, and BLOCK
    would let one unreachable host stall its router for everyone (DROP)."""
    return zenoh.CongestionControl.BLOCK if lockstep else zenoh.CongestionControl.DROP


@dataclass(frozen=True)
class Wire:
    """One key's traffic: its message type, who publishes it, and how.

    `congestion` "clock": the congestion rule (BLOCK in lockstep, DROP in realtime); "block":
    always BLOCK (messages that exist for lockstep only, and commands, which a robot must never
    lose to its own router). `express`: sent at once, not batched.
    """

    message: type
    publisher: str
    priority: Literal["real_time", "interactive_high", "data"] = "data"
    express: bool = False
    congestion: Literal["clock", "block", "drop"] = "drop"


# Every key of a run (the name of its `Keys` member): what travels on it and how.
WIRE: dict[str, Wire] = {
    "cmd": Wire(m.MotorCommand, "agent (its HAL)", "interactive_high", True, "block"),
    "sensors": Wire(m.SensorFrame, "world", "interactive_high", True, "clock"),
    "state": Wire(m.RobotState, "agent", express=True, congestion="clock"),
    "state_in_cell": Wire(m.RobotState, "agent", express=True, congestion="clock"),
    "alive": Wire(type(None), "agent (liveliness token)"),
    "task": Wire(m.Task, "supervisor", "real_time", True, "clock"),
    "status": Wire(m.TaskStatus, "supervisor"),
    "supervisor_ack": Wire(m.SupervisorAck, "supervisor", express=True, congestion="block"),
    "supervisor_control": Wire(m.SupervisorControl, "dashboard", "real_time", True),
    "supervisor_alive": Wire(type(None), "supervisor (liveliness token)"),
    "truth": Wire(m.WorldTruth, "world or tracker", congestion="clock"),
    "world_admin": Wire(m.WorldCommand, "an operator's tools (tests, scripts)"),
    "world_info": Wire(m.WorldInfo, "world (queryable)"),
    "world_alive": Wire(type(None), "world (liveliness token)"),
    "launcher_control": Wire(m.LauncherCommand, "dashboard"),
    "launcher_alive": Wire(type(None), "launcher (liveliness token)"),
    "replay_control": Wire(m.ReplayControl, "dashboard"),
    "replay_position": Wire(m.ReplayPosition, "replay"),
}

_CONGESTION = {
    "block": zenoh.CongestionControl.BLOCK,
    "drop": zenoh.CongestionControl.DROP,
}
_PRIORITY = {
    "real_time": zenoh.Priority.REAL_TIME,
    "interactive_high": zenoh.Priority.INTERACTIVE_HIGH,
    "data": zenoh.Priority.DATA,
}


def qos(name: str, lockstep: bool = False) -> dict[str, Any]:
    """The keyword arguments of `declare_publisher` / `put` for key `name` (a `WIRE` entry)."""
    wire = WIRE[name]
    rule = wire.congestion
    return {
        "priority": _PRIORITY[wire.priority],
        "express": wire.express,
        "congestion_control": congestion(lockstep) if rule == "clock" else _CONGESTION[rule],
    }


@dataclass(frozen=True)
class Keys:
    """The key-expression layout of one run, all under `swarm/<run>/`."""

    run: str

    def __post_init__(self) -> None:
        if not self.run or any(ch in self.run for ch in "/*$?#@ "):
            raise ValueError(f"run id must be one non-empty key chunk, got {self.run!r}")

    @property
    def root(self) -> str:
        return f"swarm/{self.run}"

    # Robot-scoped keys; `key` is the robot's bus address, never used by the algorithm.
    def cmd(self, key: str) -> str:
        return f"{self.root}/robot/{key}/cmd"

    def sensors(self, key: str) -> str:
        return f"{self.root}/robot/{key}/sensors"

    def state(self, key: str) -> str:
        return f"{self.root}/robot/{key}/state"

    def alive(self, key: str) -> str:
        return f"{self.root}/robot/{key}/alive"

    # Wildcards.
    @property
    def all_cmds(self) -> str:
        return self.cmd("*")

    @property
    def all_states(self) -> str:
        """Every robot's state, whether published by cell or not."""
        return f"{self.state('*')}/**"

    @staticmethod
    def cell_of(x: float, y: float, size: float) -> tuple[int, int]:
        return math.floor(x / size), math.floor(y / size)

    def state_in_cell(self, key: str, cell: tuple[int, int]) -> str:
        """A robot's state key with its spatial cell, for neighbour discovery by cells."""
        return f"{self.state(key)}/{cell[0]}/{cell[1]}"

    def states_in_cell(self, cell: tuple[int, int]) -> str:
        return f"{self.state('*')}/{cell[0]}/{cell[1]}"

    @property
    def all_alive(self) -> str:
        return self.alive("*")

    # Run-wide keys.
    @property
    def task(self) -> str:
        return f"{self.root}/task"

    @property
    def status(self) -> str:
        return f"{self.root}/status"

    @property
    def replay_control(self) -> str:
        """A viewer's orders to `swarm replay` (never recorded: a replay of a replay stays one)."""
        return f"{self.root}/replay/control"

    @property
    def replay_position(self) -> str:
        return f"{self.root}/replay/position"

    @property
    def supervisor_control(self) -> str:
        return f"{self.root}/supervisor/control"

    @property
    def supervisor_ack(self) -> str:
        return f"{self.root}/supervisor/ack"

    @property
    def supervisor_alive(self) -> str:
        return f"{self.root}/supervisor/alive"

    @property
    def truth(self) -> str:
        return f"{self.root}/world/truth"

    @property
    def world_admin(self) -> str:
        return f"{self.root}/world/admin"

    @property
    def world_info(self) -> str:
        return f"{self.root}/world/info"

    @property
    def launcher_control(self) -> str:
        return f"{self.root}/launcher/control"

    @property
    def launcher_alive(self) -> str:
        return f"{self.root}/launcher/alive"

    @property
    def world_alive(self) -> str:
        return f"{self.root}/world/alive"

    @staticmethod
    def robot_of(key_expr: str) -> str:
        """The robot chunk of a robot-scoped key: swarm/<run>/robot/<key>/..."""
        parts = str(key_expr).split("/")
        return parts[3] if len(parts) > 4 and parts[2] == "robot" else ""
