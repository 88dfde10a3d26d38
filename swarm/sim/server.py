"""The world server: the physics `World` served over Zenoh behind the HAL's messages.

Each robot hears only its own `SensorFrame` (tracker pose, object seen by the tracker, odometry,
power, laser). Ground truth goes out on its own key for the supervisor, dashboard and recorder,
never to agents. Two clocks: `realtime` (wall-clock paced, commands applied as they come, a motor
watchdog) and `lockstep` (tick k+1 only after every robot answered tick k; deterministic).
"""

from __future__ import annotations

import logging
import math
import queue
import threading
import time
import uuid
from dataclasses import dataclass
from typing import TYPE_CHECKING, Literal

import msgspec
import numpy as np
import zenoh

from swarm.protocol import bus
from swarm.protocol.messages import (
    MotorCommand,
    Pose2D,
    SupervisorAck,
    WorldCommand,
    encode,
)
from swarm.protocol.scarab_ros2 import ScarabConfig
from swarm.sim.floor import sensor_frames, world_info
from swarm.sim.physics import World

if TYPE_CHECKING:
    from swarm.sim.ros2_face import Ros2Face

log = logging.getLogger("swarm.world")

WATCHDOG_S = 0.5
# A robot whose liveliness token goes is removed only if it stays gone this long: a router
# restart takes every token away at once, and they come back as the sessions reconnect.
DEPARTED_GRACE_S = 3.0


@dataclass
class _Latest:
    cmd: MotorCommand
    received: float


class WorldServer:
    """Serves one `World` on the bus until `stop` is set."""

    def __init__(
        self,
        session: zenoh.Session,
        keys: bus.Keys,
        world: World,
        clock: Literal["realtime", "lockstep"] = "realtime",
        spawn: list[Pose2D] | None = None,
        expected_robots: int = 0,
        lockstep_timeout: float = 5.0,
        remove_departed: bool = True,
        spawn_region: tuple[float, float, float, float] = (0.0, 0.0, 1.6, 3.6),
        supervised: bool = False,
        ros2: ScarabConfig | None = None,
        publish_truth: bool = True,
    ) -> None:
        if clock not in ("realtime", "lockstep"):
            raise ValueError(f"clock must be realtime or lockstep, got {clock!r}")
        if not publish_truth and ros2 is None:
            raise ValueError("a world without truth needs the ROS 2 face (and a tracker bridge)")
        if ros2 is not None and clock != "realtime":
            raise ValueError(
                "the ROS 2 face runs on the realtime clock only (ROS topics carry no tick)"
            )
        self.session, self.keys, self.world, self.clock = session, keys, world, clock
        self.spawn = list(spawn or [])
        self.spawn_region = spawn_region
        self.expected = expected_robots
        self.lockstep_timeout = lockstep_timeout
        self.remove_departed = remove_departed
        self.cmd_inbox = bus.Inbox(MotorCommand, "world")
        self.admin_inbox = bus.Inbox(WorldCommand, "world")
        self.ack_inbox = bus.Inbox(SupervisorAck, "world")
        # Lockstep with a supervisor: each tick also waits for its ack (see SupervisorAck).
        self.supervised = supervised
        self.judged = -2
        self.task_seq = 0
        self.supervisor_present = False
        self.events: queue.Queue[tuple[str, str, Pose2D | None]] = queue.Queue()
        self.latest: dict[str, _Latest] = {}
        self._cmd_fresh = bus.FreshnessBook("MotorCommand")  # per robot, by its command's seq
        self._ack_fresh = bus.freshness("SupervisorAck")  # by the tick judged
        self.answered: set[str] = set()  # robots that answered the current lockstep tick
        self.dropped: list[str] = []
        self.epoch = uuid.uuid4().hex[:12]  # tells a restarted world server from this one
        self._departing: dict[str, float] = {}  # robot → monotonic time its removal is due
        self.unknown_robot = 0
        self._cond = threading.Condition()
        self._publishers: dict[str, zenoh.Publisher] = {}
        self._last_scan_time = -1e9
        self._frames: dict[str, bytes] = {}  # this tick's encoded frames, by robot
        # Realtime control latency: a frame's send time by tick, and sample → command times.
        self._sent_at: dict[int, float] = {}
        self.latencies: list[float] = []
        self.frames_sent = 0
        self.latency_warmup = 3.0  # s after the first frame before latencies count
        self.latency_min_robots = 0  # ... and only while this many robots are on the floor
        self._first_frame: float | None = None
        # With a ROS 2 config the robots' sensors and motors are ROS 2 topics
        # (swarm/sim/ros2_face.py).
        self.ros2 = ros2
        # Off: the world plays the lab only (robots and motion capture, over ROS 2), and the
        # tracker bridge (swarm/sim/tracker.py) makes the truth from the tracker topics, as with
        # real robots.
        self.publish_truth = publish_truth
        self.face: Ros2Face | None = None
        self._ros_seq = 0
        self._congestion = bus.congestion(clock == "lockstep")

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
            sent = self._sent_at.get(cmd.tick)
            if sent is not None and len(self.latencies) < 1_000_000:
                self.latencies.append(now - sent)
            if self.clock == "lockstep" and cmd.tick == self.world.tick:
                self.answered.add(robot)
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
            self.judged, self.task_seq = ack.judged, ack.task_seq
            self._cond.notify_all()

    def _on_supervisor_alive(self, sample: zenoh.Sample) -> None:
        with self._cond:
            self.supervisor_present = sample.kind == zenoh.SampleKind.PUT
            if not self.supervisor_present:
                self._ack_fresh.forget()  # a restarted supervisor starts fresh
            if not self.supervisor_present and self.clock == "lockstep" and self.supervised:
                log.warning("supervisor gone: lockstep goes on without its acks")
            self._cond.notify_all()

    def _on_alive(self, sample: zenoh.Sample) -> None:
        robot = bus.Keys.robot_of(str(sample.key_expr))
        kind = "join" if sample.kind == zenoh.SampleKind.PUT else "leave"
        self.events.put((kind, robot, None))
        with self._cond:
            self._cond.notify_all()

    def _on_admin(self, sample: zenoh.Sample) -> None:
        msg = self.admin_inbox.decode(str(sample.key_expr), bus.payload_of(sample))
        if msg is not None:
            self.events.put((msg.action, msg.key, msg.pose))

    def _on_info_query(self, query: zenoh.Query) -> None:
        info = world_info(
            self.world.shape, self.world.config.robot.radius, self.clock, self.world.config.seed
        )
        query.reply(self.keys.world_info, encode(info))

    # --- membership ---------------------------------------------------------------------------

    def _next_pose(self) -> Pose2D:
        if self.spawn:
            return self.spawn.pop(0)
        cx, cy, r_in, r_out = self.spawn_region
        taken = self.world.robot_positions()
        rng = self.world.streams.rng("join_spawn", len(self.world.robots))
        for _ in range(10_000):
            rad = math.sqrt(rng.uniform(r_in**2, r_out**2))
            a = rng.uniform(0, 2 * math.pi)
            x, y = cx + rad * math.cos(a), cy + rad * math.sin(a)
            if len(taken) == 0 or np.min(np.hypot(*(taken - (x, y)).T)) > 0.5:
                return Pose2D(x, y, float(rng.uniform(-math.pi, math.pi)))
        raise RuntimeError("no free spawn position left")

    def _process_events(self, batch_join: bool = False) -> None:
        joins: list[tuple[str, Pose2D | None]] = []
        while True:
            try:
                kind, robot, pose = self.events.get_nowait()
            except queue.Empty:
                break
            if kind == "place":
                if robot in self.world.robots and pose is not None:
                    with self._cond:
                        self.world.place_robot(robot, pose)
                else:
                    log.warning("place request for unknown robot %r (or no pose) ignored", robot)
            elif kind in ("join", "add"):
                if self._departing.pop(robot, None) is not None:
                    log.info("robot %s is back within the grace period; its body stays", robot)
                    with self._cond:
                        self.latest.pop(robot, None)  # a restarted agent counts from 1 again
                        self._cmd_fresh.forget(robot)
                if robot not in self.world.robots and robot not in [j[0] for j in joins]:
                    joins.append((robot, pose))
            elif kind == "leave" and not self.remove_departed:
                continue
            elif kind == "leave" and robot in self.world.robots:
                self._departing.setdefault(robot, time.monotonic() + DEPARTED_GRACE_S)
            elif robot in self.world.robots:
                self._remove(robot, "removed")
            elif kind == "remove":
                log.warning("remove request for unknown robot %r ignored", robot)
        now = time.monotonic()
        for robot, due in list(self._departing.items()):
            if now >= due:
                del self._departing[robot]
                if robot in self.world.robots:
                    self._remove(robot, f"left (gone for {DEPARTED_GRACE_S:.0f} s)")
        # Sorted so that lockstep slots (spawn pose, noise stream) do not depend on arrival order.
        for robot, pose in sorted(joins, key=lambda j: j[0]) if batch_join else joins:
            with self._cond:
                self.world.add_robot(robot, pose or self._next_pose())
            if self.face is not None:
                self.face.add(robot)
            log.info("robot %s joined (%d on the floor)", robot, len(self.world.robots))

    def _departure_due(self) -> bool:
        now = time.monotonic()
        return any(now >= due for due in self._departing.values())

    def _remove(self, robot: str, why: str) -> None:
        with self._cond:
            self.world.remove_robot(robot)
            self.latest.pop(robot, None)
            self._cmd_fresh.forget(robot)
            self.answered.discard(robot)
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
                self.keys.sensors(robot),
                congestion_control=self._congestion,
                priority=zenoh.Priority.INTERACTIVE_HIGH,
                express=True,
            )
            self._publishers[robot] = pub
        return pub

    def _publish_frames(self, expect_from: set[str]) -> None:
        w = self.world
        with_scan = w.config.sensors.scan_due(w.time, self._last_scan_time)
        if with_scan:
            self._last_scan_time = w.time
        if self.face is not None:
            self.face.publish(w, with_scan)
            return
        lockstep = self.clock == "lockstep"
        frames = sensor_frames(
            w,
            with_scan=with_scan,
            lockstep=lockstep,
            expect_from=expect_from,
            task_seq=self.task_seq if lockstep and self.supervised else 0,
        )
        self._frames = {robot: encode(frame) for robot, frame in frames.items()}
        with self._cond:
            now = time.monotonic()
            self._first_frame = self._first_frame or now
            self._sent_at.pop(w.tick - 200, None)
            counting = len(w.robots) >= self.latency_min_robots
            if counting and now - self._first_frame >= self.latency_warmup:
                self._sent_at[w.tick] = now
                self.frames_sent += len(self._frames)
        for robot, payload in self._frames.items():
            self._publisher(robot).put(payload)

    def _awaited(self) -> set[str]:
        """Lockstep: the robots this tick waits for, those on the floor that were sent its frame
        (one that joins during the tick gets its first frame next tick)."""
        return set(self.world.robots) & set(self._frames)

    def _publish_truth(self) -> None:
        if not self.publish_truth:
            return
        rejected = dict(
            self.cmd_inbox.rejected + self.admin_inbox.rejected + self.ack_inbox.rejected
        )
        if self.face is not None:
            rejected.update(self.face.rejected())
        truth = msgspec.structs.replace(
            self.world.truth(self.clock, rejected, self.dropped), epoch=self.epoch
        )
        self.session.put(
            self.keys.truth,
            encode(truth),
            congestion_control=self._congestion,  # lockstep: the supervisor must see every tick
        )

    # --- loops --------------------------------------------------------------------------------

    def run(self, stop: threading.Event) -> None:
        if self.ros2 is not None:
            from swarm.sim.ros2_face import Ros2Face

            self.face = Ros2Face(self.session, self.ros2, self._on_ros_cmd)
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
        dt = self.world.config.dt
        next_tick = time.monotonic()
        while not stop.is_set():
            self._process_events()
            now = time.monotonic()
            with self._cond:
                for robot in self.world.robots:
                    latest = self.latest.get(robot)
                    if latest is None or now - latest.received > WATCHDOG_S:
                        self.world.set_command(robot, 0.0, 0.0)  # motor watchdog
                    else:
                        self.world.set_command(robot, latest.cmd.v, latest.cmd.w)
                self.world.step()
            self._publish_frames(set())
            self._publish_truth()
            next_tick += dt
            delay = next_tick - time.monotonic()
            if delay < -1.0:
                log.warning("world is %.2f s behind real time; resynchronising", -delay)
                next_tick = time.monotonic()
            elif delay > 0:
                stop.wait(delay)

    def _run_lockstep(self, stop: threading.Event) -> None:
        if self.supervised:
            log.info("lockstep: waiting for the supervisor")
        while self.supervised and not stop.is_set() and self.judged < -1:
            with self._cond:
                self._cond.wait(0.5)
        log.info("lockstep: waiting for %d robots", self.expected)
        while not stop.is_set() and len(self.world.robots) < self.expected:
            if self.events.qsize() + len(self.world.robots) >= self.expected:
                self._process_events(batch_join=True)
                break
            log.info(
                "lockstep: waiting for robots (%d of %d announced)",
                self.events.qsize(),
                self.expected,
            )
            stop.wait(0.2)
        answered_last: set[str] = set()
        while not stop.is_set():
            self._process_events(batch_join=True)
            if not self.world.robots:
                stop.wait(0.05)  # simulated time stands still with nobody on the floor
                continue
            with self._cond:
                self.answered = set()
            self._publish_frames(answered_last)
            self._publish_truth()
            deadline = time.monotonic() + self.lockstep_timeout
            with self._cond:
                while not stop.is_set():
                    missing = self._awaited() - self.answered
                    waiting_supervisor = (
                        self.supervised
                        and self.supervisor_present
                        and self.judged < self.world.tick
                    )
                    if not missing and not waiting_supervisor:
                        break
                    if not self.events.empty() or self._departure_due():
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
                missing = self._awaited() - self.answered
            if stop.is_set():
                break
            if self.supervised and self.supervisor_present and self.judged < self.world.tick:
                log.warning(
                    "lockstep: no supervisor ack for tick %d within %.1f s; going on",
                    self.world.tick,
                    self.lockstep_timeout,
                )
            for robot in sorted(missing):
                log.warning(
                    "lockstep: robot %s did not answer tick %d within %.1f s; dropped",
                    robot,
                    self.world.tick,
                    self.lockstep_timeout,
                )
                self.dropped.append(robot)
                self._remove(robot, "dropped")
            with self._cond:
                for robot in self.world.robots:
                    latest = self.latest.get(robot)  # None: joined during this tick, stands
                    v, w = (latest.cmd.v, latest.cmd.w) if latest is not None else (0.0, 0.0)
                    self.world.set_command(robot, v, w)
                answered_last = set(self.answered)
                self.world.step()


def latency_report(server: WorldServer) -> dict[str, float | int | None]:
    """Tracker sample (frame sent) → the robot's command for it at the world: p50/p99 (ms),
    and delivery (commands matched to a frame / frames sent). Applied at the next step."""
    lat = np.array(server.latencies) * 1e3
    return {
        "frames": server.frames_sent,
        "commands": len(lat),
        "delivery": len(lat) / server.frames_sent if server.frames_sent else None,
        "p50_ms": float(np.percentile(lat, 50)) if len(lat) else None,
        "p99_ms": float(np.percentile(lat, 99)) if len(lat) else None,
    }
