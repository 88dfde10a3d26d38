"""Every message on the bus, as msgspec Structs (msgpack on the wire), in one place.

Constraints are enforced on decode: a NaN, an infinity, an out-of-range value or a missing field is
a `msgspec.ValidationError` that names the field. Messages carry a sequence number or tick and a
time stamp so stale and reordered ones can be ignored.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Annotated, Literal, TypeVar

import msgspec
import numpy as np
from msgspec import Meta, Struct


class Message(Struct, frozen=True, forbid_unknown_fields=True):
    """Base of every bus message: a field this version does not know is an error, not ignored
    (the sender speaks another version of the protocol, or is not one of ours)."""


# Bounded floats: the bounds also reject NaN and ±inf (every comparison with NaN fails).
Finite = Annotated[float, Meta(ge=-1e6, le=1e6)]
Coordinate = Annotated[float, Meta(ge=-1e4, le=1e4)]  # metres
Angle = Annotated[float, Meta(ge=-1e3, le=1e3)]  # radians, not necessarily wrapped
Speed = Annotated[float, Meta(ge=-100.0, le=100.0)]
Time = Annotated[float, Meta(ge=0.0, le=1e12)]
Unit = Annotated[float, Meta(ge=0.0, le=1.0)]
Count = Annotated[int, Meta(ge=0, le=2**62)]
RobotKey = Annotated[str, Meta(pattern=r"^[A-Za-z0-9_\-]{1,64}$")]


class Pose2D(Message, frozen=True):
    x: Coordinate
    y: Coordinate
    theta: Angle


# --- HAL: robot <-> world ----------------------------------------------------------------------


MOTOR_WATCHDOG_S = 0.5  # the SCARAB's motors stop when no command has reached them for this long


@dataclass(frozen=True)
class MotorLimits:
    """A robot's motor limits: what a HAL saturates every command into."""

    v_max: float = 0.3
    w_max: float = 2.9

    def saturate(self, v: float, w: float) -> tuple[float, float]:
        """Scale (v, ω) together into the limits; non-finite input becomes a stop."""
        if not (math.isfinite(v) and math.isfinite(w)):
            return 0.0, 0.0
        scale = min(
            1.0,
            self.v_max / abs(v) if abs(v) > self.v_max else 1.0,
            self.w_max / abs(w) if abs(w) > self.w_max else 1.0,
        )
        return v * scale, w * scale


class MotorCommand(Message, frozen=True):
    """Differential-drive command (v, ω) for the tick it answers."""

    seq: Count
    tick: Count
    v: Speed
    w: Speed


class Odometry(Message, frozen=True):
    """Stepper odometry: the pose integrated from commanded wheel steps, and its rates."""

    x: Coordinate
    y: Coordinate
    theta: Angle
    v: Speed
    w: Speed


class LaserScan(Message, frozen=True):
    """A Hokuyo URG-04LX-shaped scan (angles counter-clockwise seen from above, 0 = ahead)."""

    stamp: Time
    angle_min: Angle
    angle_max: Angle
    angle_increment: Angle
    range_min: Finite
    range_max: Finite
    ranges: list[Finite]


class Power(Message, frozen=True):
    voltage: Annotated[float, Meta(ge=0.0, le=100.0)]
    charge: Unit  # state of charge, 0..1


class SensorFrame(Message, frozen=True):
    """What one robot's HAL receives each control period: only its own sensor data.

    `pose` is the overhead tracker's (noisy) pose of the robot's axle centre, `object` the
    tracker's view of the object's reference point. `expect` (lockstep only) lists the robots near
    this one that answered the previous tick: the agent waits for their states before acting, so
    a lockstep run is deterministic. It is a barrier for the simulator, not input to the algorithm.
    """

    tick: Count
    stamp: Time
    dt: Annotated[float, Meta(gt=0.0, le=10.0)]
    pose: Pose2D
    odom: Odometry
    power: Power
    object: Pose2D | None = None
    scan: LaserScan | None = None
    lockstep: bool = False
    expect: list[RobotKey] = []
    task_seq: Count = 0  # lockstep: the task (by seq) in force for this tick
    # Lockstep through a link model: the tick this frame reaches its robot at, and its time (a
    # frame the link delayed was measured at `tick`, `stamp`); None: at its own tick.
    arrives_tick: Count | None = None
    arrives_stamp: Time | None = None

    @property
    def answers_tick(self) -> int:
        """The lockstep tick this frame is answered at (its command's tick)."""
        return self.tick if self.arrives_tick is None else self.arrives_tick

    @property
    def answers_stamp(self) -> float:
        """The time of `answers_tick`."""
        return self.stamp if self.arrives_stamp is None else self.arrives_stamp


# --- Agents ------------------------------------------------------------------------------------


class RobotState(Message, frozen=True):
    """What an agent publishes about itself every period (its neighbours' only source)."""

    seq: Count
    tick: Count
    stamp: Time
    x: Coordinate  # the regulated point P
    y: Coordinate
    theta: Angle
    vx: Speed
    vy: Speed
    mode: Annotated[int, Meta(ge=0, le=2)]
    quorum: Annotated[int, Meta(ge=0, le=10_000)]
    closure: bool
    battery: Unit = 1.0
    i_plus: RobotKey | None = None
    i_minus: RobotKey | None = None
    # How often this robot has left TRANSPORT since its task began, by cause (REGRESSION_CAUSES
    # in swarm/control/): counters, so a lost message loses nothing.
    regressions: dict[Literal["global_closure", "no_adjacent", "quorum"], Count] = {}
    # The robot's process: the messages it dropped so far, by "<type> <reason>" (totals).
    rejected: dict[str, Count] = {}
    # The link model at this robot's end (swarm/protocol/link.py), by "<kind> <count>" (totals).
    link: dict[str, Count] = {}
    # Lockstep through a link model: the tick it was sent at and its time (a robot may step on a
    # frame the link delayed; `tick` and `stamp` are that frame's); None: at its own tick.
    sent_tick: Count | None = None
    sent_stamp: Time | None = None

    @property
    def answered_tick(self) -> int:
        """The lockstep tick this state answers (the barriers' and the judge's tick)."""
        return self.tick if self.sent_tick is None else self.sent_tick


# --- Supervisor --------------------------------------------------------------------------------

TrajectoryKind = Literal["waypoint", "linear", "sinusoidal", "polyline"]
Flag = Literal["idle", "start", "hold", "resume", "abort"]


class ObjectSpec(Message, frozen=True):
    """The task's three object parameters of §II-C (plus the enclosing radius, see eq 3)."""

    d_min: Annotated[float, Meta(gt=0.0, le=100.0)]
    d_max: Annotated[float, Meta(gt=0.0, le=100.0)]
    eps: Annotated[float, Meta(ge=0.0, le=10.0)]
    enclosing_radius: Annotated[float, Meta(gt=0.0, le=100.0)] | None = None


class Trajectory(Message, frozen=True):
    """The object's reference trajectory c(t), anchored at `origin` at world time `t0`.

    Until anchored (origin/t0 None) the cage stays on the object. waypoint: straight to `goal`
    then hold; linear: `length` along `heading`; sinusoidal: x = v t along `heading`,
    y = amplitude sin(2π x / wavelength), for `length`; polyline: through `points` (relative to
    origin) at `speed`, then hold.
    """

    kind: TrajectoryKind = "waypoint"
    speed: Annotated[float, Meta(gt=0.0, le=5.0)] = 0.05
    goal: tuple[Coordinate, Coordinate] | None = None
    heading: Angle = 0.0
    length: Annotated[float, Meta(ge=0.0, le=1e4)] = 3.0
    amplitude: Annotated[float, Meta(ge=0.0, le=1e3)] = 0.5
    wavelength: Annotated[float, Meta(gt=0.0, le=1e4)] = 3.0
    points: list[tuple[Coordinate, Coordinate]] = []
    origin: tuple[Coordinate, Coordinate] | None = None
    t0: Time | None = None
    paused: Annotated[float, Meta(ge=0.0, le=1e12)] = 0.0  # reference time spent on hold
    held_since: Time | None = None  # world time the current hold began, if holding


class Task(Message, frozen=True):
    """The supervisor's broadcast: object parameters, trajectory and flag. No robot is named."""

    seq: Count
    stamp: Time
    object: ObjectSpec
    trajectory: Trajectory
    flag: Flag = "idle"
    global_closure: bool | None = None  # the paper's hardware runs: closure decided globally
    # The caging radius the supervisor judges by, for display (robots compute their own).
    cage_radius: Annotated[float, Meta(gt=0.0, le=100.0)] | None = None


ControlFlag = Literal["start", "hold", "resume", "abort", "rearm"]
Operator = Annotated[str, Meta(max_length=80)]


class SupervisorControl(Message, frozen=True):
    """Operator requests to the supervisor (dashboard, scripts): a flag and/or a new trajectory.
    `abort` is the E-STOP, which latches; nothing but `rearm` is obeyed until it is re-armed.
    `operator` says who asked (a dashboard's client, a script's name)."""

    seq: Count
    flag: ControlFlag | None = None
    trajectory: Trajectory | None = None
    operator: Operator = ""


class EStop(Message, frozen=True):
    """The E-STOP latch: pressed at run time `stamp` (`wall`: the UTC date and time), by whom."""

    stamp: Time
    wall: Annotated[str, Meta(max_length=40)]
    operator: Operator = ""


AlertKind = Literal[
    "battery_low", "robot_silent", "robot_back", "robot_gone", "regressed", "tracker_lost",
    "tracker_back", "link_bad",
]  # fmt: skip


class Alert(Message, frozen=True):
    """Something an operator should know, from what the supervisor hears (never the truth):
    at run time `stamp`, about `robot` (None: the floor), in words."""

    stamp: Time
    kind: AlertKind
    robot: RobotKey | None = None
    text: Annotated[str, Meta(max_length=200)] = ""


class SupervisorAck(Message, frozen=True):
    """Lockstep only: the supervisor has judged ground truth up to `judged` (-1: none yet) and the
    task in force is `task_seq`. The world waits for it, so task changes land on a fixed tick."""

    judged: Annotated[int, Meta(ge=-1, le=2**62)]
    task_seq: Count


class TaskStatus(Message, frozen=True):
    seq: Count
    stamp: Time
    phase: Literal[
        "idle", "approach", "surround", "transport", "holding", "success", "failure", "aborted"
    ]
    robots_alive: Count
    modes: dict[str, Count]  # robots per mode name
    t_first_closure: Time | None = None
    t_all_transport: Time | None = None
    t_success: Time | None = None
    tracking_error: Finite | None = None
    rmse: Finite | None = None
    reason: str = ""
    estop: EStop | None = None  # latched: every robot stopped until an operator re-arms
    alerts: list[Alert] = []  # the latest, newest last (swarm/supervisor/alerts.py)


# --- World ground truth (never read by agents) -------------------------------------------------


class RobotTruth(Message, frozen=True):
    key: RobotKey
    x: Coordinate  # axle centre
    y: Coordinate
    theta: Angle
    v: Speed
    w: Speed


class TrackedPose(Message, frozen=True):
    """One robot as the overhead tracker sees it (axle centre, heading), with its noise."""

    key: RobotKey
    x: Coordinate
    y: Coordinate
    theta: Angle


class TrackerView(Message, frozen=True):
    """What the overhead tracker shows of the floor at one instant: the only view the
    supervisor acts on (the exact poses beside it in `WorldTruth` are the judge's)."""

    object: Pose2D  # the object's reference point, as tracked
    robots: list[TrackedPose] = []


class WorldTruth(Message, frozen=True):
    """The floor's exact state, for the judge and displays, and the tracker's view of it for the
    supervisor. With real robots (swarm/sim/tracker.py) both come from motion capture."""

    tick: Count
    stamp: Time
    clock: Literal["realtime", "lockstep"]
    robots: list[RobotTruth]
    object: Pose2D  # the object's reference point (its enclosing-circle centre) and heading
    object_contacts: Count
    overlaps: Count  # robot pairs interpenetrating by more than 1 mm, now
    min_robot_gap: Finite  # smallest fender-to-fender distance, now (inf → 1e6 with < 2 robots)
    rejected: dict[str, Count] = {}  # malformed messages dropped, per reason
    dropped_robots: list[RobotKey] = []  # lockstep robots dropped for not answering
    epoch: str = ""  # one per world process: a change means the world server restarted
    tracker: TrackerView | None = None  # None: no tracker view, the supervisor cannot act
    # Lockstep through a link model: the robots that answered the previous tick (the only states
    # of it to wait for; None: every robot's), and the model's counts at the world's end (frames
    # and motor commands, by "<kind> <count>", totals).
    answered: list[RobotKey] | None = None
    link: dict[str, Count] = {}


class WorldInfo(Message, frozen=True):
    """The world's static description (served on request): what the floor holds, for display."""

    object_name: str
    outline: list[tuple[Coordinate, Coordinate]]  # object frame, about its reference point
    hole: list[tuple[Coordinate, Coordinate]] = []
    robot_radius: Finite = 0.15
    clock: Literal["realtime", "lockstep"] = "realtime"
    seed: int = 0


class LauncherCommand(Message, frozen=True):
    """Operator requests to the launcher: start one more robot process, stop one, (before the
    start) put another object on the floor, or a fault on purpose on one robot's agent process:
    pause it (SIGSTOP: a hung computer), resume it, kill it (SIGKILL: a dead battery)."""

    seq: Count
    action: Literal["add", "remove", "object", "pause", "resume", "kill"]
    object: str | None = None  # with action "object": a name of shapes.NAMED or an object file
    robot: RobotKey | None = None  # with pause, resume, kill: the robot whose agent it is


class WorldCommand(Message, frozen=True):
    """Admin requests to the world: add, remove or place (teleport) a robot body."""

    seq: Count
    action: Literal["add", "remove", "place"]
    key: RobotKey
    pose: Pose2D | None = None


def _enc_hook(obj: object) -> object:
    if isinstance(obj, np.generic):
        return obj.item()  # numpy scalars
    raise NotImplementedError(f"cannot encode {type(obj).__name__}")


_encoder = msgspec.msgpack.Encoder(enc_hook=_enc_hook)
S = TypeVar("S")


def encode(message: Struct) -> bytes:
    return _encoder.encode(message)


def decoder(kind: type[S]) -> msgspec.msgpack.Decoder[S]:
    """A reusable validating decoder for one message type."""
    return msgspec.msgpack.Decoder(kind)


class ReplayControl(Message, frozen=True):
    """A viewer's order to `swarm replay`: pause, play, one tick forward, or go to `t` seconds
    into the recording."""

    seq: Count
    action: Literal["pause", "play", "step", "seek"]
    t: Annotated[float, Meta(ge=0.0, le=1e6)] | None = None


class ReplayPosition(Message, frozen=True):
    """Where `swarm replay` is in its recording (seconds from its start) and whether it plays."""

    t: Annotated[float, Meta(ge=0.0, le=1e6)]
    duration: Annotated[float, Meta(ge=0.0, le=1e6)]
    playing: bool
    speed: Annotated[float, Meta(ge=0.0, le=1000.0)] = 1.0
