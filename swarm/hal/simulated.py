"""The HAL over Zenoh to the world server, in both time modes.

Joining is declaring the robot's liveliness token; the world then puts a body on the floor and
sends this robot, and only this robot, its sensor frames. In realtime the newest frame wins (older
ones are stale); in lockstep every frame is delivered in order and each answered once.
"""

from __future__ import annotations

import logging
import queue
import time

import zenoh

from swarm.hal.base import RobotHAL
from swarm.protocol import bus
from swarm.protocol.messages import MotorCommand, MotorLimits, SensorFrame, encode

log = logging.getLogger("swarm.hal.simulated")


class SimulatedHAL(RobotHAL):
    def __init__(
        self, session: zenoh.Session, keys: bus.Keys, key: str, limits: MotorLimits | None = None
    ) -> None:
        self.session, self.keys, self.key = session, keys, key
        self.limits = limits or MotorLimits()
        self.inbox = bus.Inbox(SensorFrame, f"hal {key}")
        self._frames: queue.Queue[tuple[float, SensorFrame]] = queue.Queue(maxsize=1000)
        self._frame: SensorFrame | None = None
        self._seq = 0
        self._cmd = session.declare_publisher(keys.cmd(key), **bus.qos("cmd"))
        self._sub = session.declare_subscriber(keys.sensors(key), self._on_frame)
        self._token = session.liveliness().declare_token(keys.alive(key))

    def rejected(self) -> dict[str, int]:
        return dict(self.inbox.rejected)

    def _on_frame(self, sample: zenoh.Sample) -> None:
        frame = self.inbox.decode(str(sample.key_expr), bus.payload_of(sample))
        if frame is None:
            return
        try:
            self._frames.put_nowait((time.monotonic(), frame))
        except queue.Full:
            self.inbox.reject(str(sample.key_expr), "backlog", "frame queue full")

    def wait_frame(self, timeout: float) -> SensorFrame | None:
        try:
            received, frame = self._frames.get(timeout=timeout)
        except queue.Empty:
            return None
        if not frame.lockstep:
            while True:  # realtime: only the newest frame matters
                try:
                    received, frame = self._frames.get_nowait()
                except queue.Empty:
                    break
        if self._frame is not None and frame.tick <= self._frame.tick:
            self.inbox.reject(
                self.keys.sensors(self.key), "stale", f"tick {frame.tick} <= {self._frame.tick}"
            )
            return self.wait_frame(timeout)
        self._frame, self.received_at = frame, received
        return frame

    def set_velocity(self, v: float, w: float) -> tuple[float, float]:
        v, w = self.limits.saturate(v, w)
        self._seq += 1
        tick = self._frame.answers_tick if self._frame is not None else 0
        self._cmd.put(
            encode(MotorCommand(seq=self._seq, tick=tick, v=v, w=w)),
            source_info=bus.named(self._cmd, self._seq),
        )
        return v, w

    def close(self) -> None:
        try:
            self.stop()
        except Exception as exc:
            log.warning("could not send the final stop: %s", exc)
        bus.undeclare_all(self._sub, self._token, self._cmd)
