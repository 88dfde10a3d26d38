"""The world server: the physics `World` served over Zenoh behind the HAL's messages.

Each robot hears only its own `SensorFrame` (tracker pose, object seen by the tracker, odometry,
power, laser). Ground truth goes out on its own key for the supervisor, dashboard and recorder,
never to agents. Two clocks: `realtime` (wall-clock paced, commands applied as they come, a motor
watchdog) and `lockstep` (tick k+1 only after every robot answered tick k; deterministic).

This module is the I/O shell: bus callbacks, publishing and the two loops. Who is on the floor
is `Roster`'s to say (swarm/sim/roster.py), when a lockstep tick may step `TickBarrier`'s
(swarm/sim/lockstep.py), and the control latency is `LatencyMeter`'s (swarm/sim/latency.py).
"""

from __future__ import annotations

import logging
import threading
import time
import uuid
from dataclasses import dataclass
from typing import TYPE_CHECKING, Literal

import msgspec
import zenoh

from swarm.protocol import bus
from swarm.protocol.link import Links, SimLink
from swarm.protocol.messages import (
    MotorCommand,
    SensorFrame,
    SupervisorAck,
    WorldCommand,
    encode,
)
from swarm.protocol.scarab_ros2 import ScarabConfig
from swarm.sim.floor import sensor_frames, world_info
from swarm.sim.latency import LatencyMeter
from swarm.sim.lockstep import TickBarrier
from swarm.sim.physics import World
from swarm.sim.roster import Change, Join, Place, Remove, Restarted, Roster
from swarm.sim.tick import LockstepFloor

if TYPE_CHECKING:
    from swarm.sim.ros2_face import Ros2Face

log = logging.getLogger("swarm.world")


@dataclass
class _Latest:
    cmd: MotorCommand
    received: float


@dataclass(frozen=True)
class ServeOptions:
    """How a world is served.

    `expected_robots`: lockstep starts once this many robots are announced; `lockstep_timeout`:
    how long a tick waits for a robot (then it is dropped) or the supervisor's ack (then it goes
    on); `supervised`: lockstep ticks also wait for the supervisor's ack; `ros2`: the robots'
    sensors and motors are ROS 2 topics (swarm/sim/ros2_face.py); `publish_truth` off: the world
    plays the lab only (robots and motion capture over ROS 2) and the tracker bridge
    (swarm/sim/tracker.py) makes the truth from the tracker topics, as with real robots;
    `latency_min_robots`: the latency meter counts only with this many robots on the floor.
    """

    clock: Literal["realtime", "lockstep"] = "realtime"
    expected_robots: int = 0
    lockstep_timeout: float = 5.0
    supervised: bool = False
    ros2: ScarabConfig | None = None
    publish_truth: bool = True
    latency_min_robots: int = 0

    def __post_init__(self) -> None:
        if self.clock not in ("realtime", "lockstep"):
            raise ValueError(f"clock must be realtime or lockstep, got {self.clock!r}")
        if not self.publish_truth and self.ros2 is None:
            raise ValueError("a world without truth needs the ROS 2 face (and a tracker bridge)")
        if self.ros2 is not None and self.clock != "realtime":
            raise ValueError(
                "the ROS 2 face runs on the realtime clock only (ROS topics carry no tick)"
            )


class WorldServer:
    """Serves one `World` on the bus until `stop` is set."""

    def __init__(
        self,
        session: zenoh.Session,
        keys: bus.Keys,
        world: World,
        roster: Roster | None = None,
        options: ServeOptions | None = None,
        links: Links | None = None,
    ) -> None:
        """Args:
        session: this process's Zenoh session.
        keys: the run's key space.
        world: the floor it steps (physics, sensors, tracker).
        roster: who joins and leaves, and where they spawn (default: an empty one).
        options: the clock, the lockstep barrier, the ROS 2 face (default:
            `ServeOptions()`, realtime).
        links: the link model for frames and motor commands, lockstep only (in real time
            each agent runs it at its end).
        """
        self.session, self.keys, self.world = session, keys, world
        self.roster = roster or Roster()
        self.options = options or ServeOptions()
        self.clock = self.options.clock
        # The link model, lockstep: frames and motor commands through it here, in simulated time
        # (in real time each robot's agent runs it at its end).
        self.links = links if self.clock == "lockstep" else None
        self.barrier = TickBarrier(self.options.supervised)
        self.meter = LatencyMeter(min_robots=self.options.latency_min_robots)
        self.cmd_inbox = bus.Inbox(MotorCommand, "world")
        self.admin_inbox = bus.Inbox(WorldCommand, "world")
        self.ack_inbox = bus.Inbox(SupervisorAck, "world")
        self.latest: dict[str, _Latest] = {}
        self._cmd_fresh = bus.FreshnessBook("MotorCommand")  # per robot, by its command's seq
        self._ack_fresh = bus.freshness("SupervisorAck")  # by the tick judged
        self.dropped: list[str] = []
        self.epoch = uuid.uuid4().hex[:12]  # tells a restarted world server from this one
        self.unknown_robot = 0
        self._cond = threading.Condition()
        self._publishers: dict[str, zenoh.Publisher] = {}
        self._last_scan_time = -1e9
        self._frames: dict[str, bytes] = {}  # this tick's encoded frames, by robot
        self.face: Ros2Face | None = None
        self._ros_seq = 0

    # --- bus callbacks (zenoh threads: no zenoh calls, no blocking) --------------------------

    def _on_cmd(self, sample: zenoh.Sample) -> None:
        key_expr = str(sample.key_expr)
        robot = bus.Keys.robot_of(key_expr)
        cmd = self.cmd_inbox.decode(key_expr, bus.payload_of(sample))
        if cmd is None:
            return
        with self._cond:
            if robot not in self.world.robots:
                self.unknown_robot += 1
                self.cmd_inbox.reject(key_expr, "unknown robot", robot)
                return
            why = self._cmd_fresh.check(robot, cmd.seq, bus.source_of(sample))
            if why is not None:
                self.cmd_inbox.reject_stale(key_expr, why)
                return
            now = time.monotonic()
            self.latest[robot] = _Latest(cmd, now)
            self.meter.heard(cmd.tick, now)
            if self.clock == "lockstep" and cmd.tick == self.world.tick:
                self.barrier.answer(robot)
                self._cond.notify_all()

    def _on_ros_cmd(self, robot: str, v: float, w: float) -> None:
        with self._cond:
            if robot not in self.world.robots:
                self.unknown_robot += 1
                return
            self._ros_seq += 1
            cmd = MotorCommand(seq=self._ros_seq, tick=self.world.tick, v=v, w=w)
            self.latest[robot] = _Latest(cmd, time.monotonic())

    def _on_ack(self, sample: zenoh.Sample) -> None:
        ack = self.ack_inbox.decode(str(sample.key_expr), bus.payload_of(sample))
        if ack is None:
            return
        with self._cond:
            why = self._ack_fresh.check(ack.judged + 1, bus.source_of(sample))
            if why is not None:
                self.ack_inbox.reject_stale(str(sample.key_expr), why)
                return
            self.barrier.ack(ack.judged, ack.task_seq)
            self._cond.notify_all()

    def _on_supervisor_alive(self, sample: zenoh.Sample) -> None:
        with self._cond:
            present = self.barrier.supervisor_present = sample.kind == zenoh.SampleKind.PUT
            if not present:
                self._ack_fresh.forget()  # a restarted supervisor starts fresh
            if not present and self.clock == "lockstep" and self.barrier.supervised:
                log.warning("supervisor gone: lockstep goes on without its acks")
            self._cond.notify_all()

    def _on_alive(self, sample: zenoh.Sample) -> None:
        robot = bus.Keys.robot_of(str(sample.key_expr))
        kind = "join" if sample.kind == zenoh.SampleKind.PUT else "leave"
        self.roster.post(kind, robot)
        with self._cond:
            self._cond.notify_all()

    def _on_admin(self, sample: zenoh.Sample) -> None:
        msg = self.admin_inbox.decode(str(sample.key_expr), bus.payload_of(sample))
        if msg is not None:
            self.roster.post(msg.action, msg.key, msg.pose)

    def _on_info_query(self, query: zenoh.Query) -> None:
        info = world_info(
            self.world.shape, self.world.config.robot.radius, self.clock, self.world.config.seed
        )
        query.reply(self.keys.world_info, encode(info))

    # --- membership ---------------------------------------------------------------------------

    def _process_events(self, batch_join: bool = False) -> None:
        """Apply what the membership events so far mean for the floor (swarm/sim/roster.py)."""
        for change in self.roster.changes(list(self.world.robots), time.monotonic(), batch_join):
            self._apply(change)

    def _apply(self, change: Change) -> None:
        robot = change.robot
        if isinstance(change, Place):
            with self._cond:
                self.world.place_robot(robot, change.pose)
        elif isinstance(change, Restarted):
            with self._cond:
                self.latest.pop(robot, None)  # a restarted agent counts from 1 again
                self._cmd_fresh.forget(robot)
        elif isinstance(change, Remove):
            self._remove(robot, change.why)
        elif isinstance(change, Join):
            with self._cond:
                self.world.add_robot(robot, change.pose or self.roster.next_pose(self.world))
            if self.face is not None:
                self.face.add(robot)
            log.info("robot %s joined (%d on the floor)", robot, len(self.world.robots))

    def _remove(self, robot: str, why: str) -> None:
        with self._cond:
            self.world.remove_robot(robot)
            self.latest.pop(robot, None)
            self._cmd_fresh.forget(robot)
            self.barrier.answered.discard(robot)
        pub = self._publishers.pop(robot, None)
        if pub is not None:
            pub.undeclare()
        if self.face is not None:
            self.face.remove(robot)
        log.info("robot %s %s (%d on the floor)", robot, why, len(self.world.robots))

    # --- publishing ---------------------------------------------------------------------------

    def _publisher(self, robot: str) -> zenoh.Publisher:
        pub = self._publishers.get(robot)
        if pub is None:
            pub = self.session.declare_publisher(
                self.keys.sensors(robot), **bus.qos("sensors", self.clock == "lockstep")
            )
            self._publishers[robot] = pub
        return pub

    def _publish_frames(self) -> None:
        """Real time: every robot's frame of this tick (lockstep's are `LockstepFloor`'s)."""
        w = self.world
        with_scan = w.config.sensors.scan_due(w.time, self._last_scan_time)
        if with_scan:
            self._last_scan_time = w.time
        if self.face is not None:
            self.face.publish(w, with_scan)
            return
        self._send_frames(sensor_frames(w, with_scan=with_scan, lockstep=False, expect_from=set()))

    def _send_frames(self, frames: dict[str, SensorFrame]) -> None:
        self._frames = {robot: encode(frame) for robot, frame in frames.items()}
        with self._cond:
            self.meter.sent(
                self.world.tick, len(self._frames), len(self.world.robots), time.monotonic()
            )
        for robot, payload in self._frames.items():
            self._publisher(robot).put(payload)

    def _awaited(self) -> set[str]:
        """Lockstep: the robots this tick waits for, those on the floor that were sent its frame
        (one that joins during the tick gets its first frame next tick)."""
        return set(self.world.robots) & set(self._frames)

    def _publish_truth(self, answered: set[str] | None = None) -> None:
        """Ground truth of this tick; `answered` (lockstep through a link model): the robots
        whose states of the previous tick the supervisor is to wait for."""
        if not self.options.publish_truth:
            return
        rejected = dict(
            self.cmd_inbox.rejected + self.admin_inbox.rejected + self.ack_inbox.rejected
        )
        if self.face is not None:
            rejected.update(self.face.rejected())
        truth = msgspec.structs.replace(
            self.world.truth(self.clock, rejected, self.dropped), epoch=self.epoch
        )
        if self.links is not None and answered is not None:
            truth = msgspec.structs.replace(
                truth, answered=sorted(answered), link=self.links.totals()
            )
        # lockstep: the supervisor must see every tick
        self.session.put(
            self.keys.truth, encode(truth), **bus.qos("truth", self.clock == "lockstep")
        )

    # --- loops --------------------------------------------------------------------------------

    def run(self, stop: threading.Event) -> None:
        if self.options.ros2 is not None:
            from swarm.sim.ros2_face import Ros2Face

            self.face = Ros2Face(self.session, self.options.ros2, self._on_ros_cmd)
        subs = [
            self.session.declare_subscriber(self.keys.all_cmds, self._on_cmd),
            self.session.declare_subscriber(self.keys.world_admin, self._on_admin),
            self.session.declare_subscriber(self.keys.supervisor_ack, self._on_ack),
            self.session.liveliness().declare_subscriber(
                self.keys.supervisor_alive, self._on_supervisor_alive, history=True
            ),
            self.session.liveliness().declare_subscriber(
                self.keys.all_alive, self._on_alive, history=True
            ),
        ]
        info = self.session.declare_queryable(self.keys.world_info, self._on_info_query)
        token = self.session.liveliness().declare_token(self.keys.world_alive)
        try:
            if self.clock == "lockstep":
                self._run_lockstep(stop)
            else:
                self._run_realtime(stop)
        finally:
            bus.undeclare_all(*subs, info, token, *self._publishers.values())
            if self.face is not None:
                self.face.close()

    def _run_realtime(self, stop: threading.Event) -> None:
        dt, watchdog = self.world.config.dt, self.world.config.robot.watchdog_s
        next_tick = time.monotonic()
        while not stop.is_set():
            self._process_events()
            now = time.monotonic()
            with self._cond:
                for robot in self.world.robots:
                    latest = self.latest.get(robot)
                    if latest is None or now - latest.received > watchdog:
                        self.world.set_command(robot, 0.0, 0.0)  # motor watchdog
                    else:
                        self.world.set_command(robot, latest.cmd.v, latest.cmd.w)
                self.world.step()
            self._publish_frames()
            self._publish_truth()
            next_tick += dt
            delay = next_tick - time.monotonic()
            if delay < -1.0:
                log.warning("world is %.2f s behind real time; resynchronising", -delay)
                next_tick = time.monotonic()
            elif delay > 0:
                stop.wait(delay)

    def _run_lockstep(self, stop: threading.Event) -> None:
        barrier, expected = self.barrier, self.options.expected_robots
        timeout = self.options.lockstep_timeout
        if barrier.supervised:
            log.info("lockstep: waiting for the supervisor")
        while barrier.supervised and not stop.is_set() and barrier.judged < -1:
            with self._cond:
                self._cond.wait(0.5)
        log.info("lockstep: waiting for %d robots", expected)
        while not stop.is_set() and len(self.world.robots) < expected:
            if self.roster.announced() + len(self.world.robots) >= expected:
                self._process_events(batch_join=True)
                break
            log.info(
                "lockstep: waiting for robots (%d of %d announced)",
                self.roster.announced(),
                expected,
            )
            stop.wait(0.2)
        answered_last: set[str] = set()
        floor = LockstepFloor(self.world, SimLink(self.links) if self.links else None)
        while not stop.is_set():
            self._process_events(batch_join=True)
            if not self.world.robots:
                stop.wait(0.05)  # simulated time stands still with nobody on the floor
                continue
            with self._cond:
                barrier.open()
            task_seq = barrier.task_seq if barrier.supervised else 0
            self._send_frames(floor.frames(answered_last, task_seq))
            self._publish_truth(answered_last)
            deadline = time.monotonic() + timeout
            with self._cond:
                while not stop.is_set() and not barrier.ready(self._awaited(), self.world.tick):
                    if self.roster.has_events() or self.roster.departure_due(time.monotonic()):
                        # A robot joined, or one that left is past its grace: nobody waits for it.
                        self._cond.release()
                        try:
                            self._process_events(batch_join=True)
                        finally:
                            self._cond.acquire()
                        continue
                    remaining = deadline - time.monotonic()
                    if remaining <= 0:
                        break
                    self._cond.wait(min(remaining, 0.1))
                missing = barrier.missing(self._awaited())
            if stop.is_set():
                break
            if barrier.awaits_supervisor(self.world.tick):
                log.warning(
                    "lockstep: no supervisor ack for tick %d within %.1f s; going on",
                    self.world.tick,
                    timeout,
                )
            for robot in sorted(missing):
                log.warning(
                    "lockstep: robot %s did not answer tick %d within %.1f s; dropped",
                    robot,
                    self.world.tick,
                    timeout,
                )
                self.dropped.append(robot)
                self._remove(robot, "dropped")
            with self._cond:
                answered_last = set(barrier.answered)
                floor.step(self._commands(answered_last))

    def _commands(self, answered: set[str]) -> dict[str, tuple[float, float]]:
        """Lockstep (lock held): each robot's command for this tick. Through a link model only
        the answers of this tick go to the motors (the others keep theirs); without one every
        robot's latest (none yet: it joined during this tick and stands)."""
        out = {}
        for robot in self.world.robots:
            latest = self.latest.get(robot)
            if self.links is not None:
                if robot in answered and latest is not None:
                    out[robot] = (latest.cmd.v, latest.cmd.w)
            else:
                out[robot] = (latest.cmd.v, latest.cmd.w) if latest is not None else (0.0, 0.0)
        return out
