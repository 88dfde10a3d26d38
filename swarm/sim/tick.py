"""The world's half of one lockstep tick, written once: the world server's lockstep loop
(swarm/world_server.py) and the in-process runner (swarm/run/inprocess.py) both drive it.

A tick k is `frames` (every robot's sensor frame of tick k, those that reach their robots now),
then the robots' answers, then `step` (their commands to the motors, the world steps to k + 1).
With a link model (swarm/protocol/link.py) frames and commands go through it in simulated time:
a frame the model delays reaches its robot at the first tick at or after its arrival (the robot
steps on the newest that has reached it, and not at all in a tick where none did), a command
reaches the motors likewise, and motors that no command has reached for their watchdog's time
(`RobotSpec.watchdog_s`) stop, as a
real robot's watchdog stops them. The robots' own states and the tasks go through the model at
the receiving robot's end (`AgentCore`'s shell, or the in-process runner for all of them).
"""

from __future__ import annotations

from collections.abc import Collection, Mapping

import msgspec

from swarm.protocol.link import SimLink
from swarm.protocol.messages import SensorFrame, encode
from swarm.sim.floor import sensor_frames
from swarm.sim.physics import World


class LockstepFloor:
    """The frames out and the commands in of one lockstep world, through `link` if it is not
    None (`SimLink`, in simulated time)."""

    def __init__(self, world: World, link: SimLink | None = None, scans: bool = True) -> None:
        self.world, self.link, self.scans = world, link, scans
        self._last_scan = -1e9
        self._commanded: dict[str, float] = {}  # when a robot's last command reached its motors

    def frames(self, expect_from: Collection[str], task_seq: int) -> dict[str, SensorFrame]:
        """Tick k's frames that reach their robots this tick, by robot. `expect_from`: the
        robots that answered tick k − 1 (each frame names those near its robot); `task_seq`: the
        task in force."""
        w = self.world
        with_scan = self.scans and w.config.sensors.scan_due(w.time, self._last_scan)
        if with_scan:
            self._last_scan = w.time
        frames = sensor_frames(
            w, with_scan=with_scan, lockstep=True, expect_from=set(expect_from), task_seq=task_seq
        )
        if self.link is None:
            return frames
        link, bandwidth = self.link, self.link.links.config.sensors.bandwidth_kbps
        out = {}
        for key, frame in frames.items():
            size = len(encode(frame)) if bandwidth else 0
            if link.send("sensors", "world", key, w.time, frame, size):
                out[key] = frame
        for kind, _, key, message in link.due(w.time):
            if kind == "sensors" and key in w.robots:
                if key not in out or out[key].tick < message.tick:
                    out[key] = message
            elif kind == "command":
                self._to_motors(key, *message)
        # Each reaches its robot now, whenever it was measured: the barrier's fields are now's.
        return {
            key: msgspec.structs.replace(
                frame,
                expect=frames[key].expect,
                task_seq=task_seq,
                arrives_tick=w.tick,
                arrives_stamp=w.time,
            )
            for key, frame in out.items()
        }

    def step(
        self, commands: Mapping[str, tuple[float, float]], stopped: Collection[str] = ()
    ) -> None:
        """The robots' commands of this tick to their motors (through the link), then one step.
        `stopped`: robots whose agents are gone (killed or frozen): their motors stop."""
        w = self.world
        for key in stopped:
            if key in w.robots:
                w.set_command(key, 0.0, 0.0)
        for key, (v, wz) in commands.items():
            if key in stopped:
                continue
            if self.link is None:
                w.set_command(key, v, wz)
            elif self.link.send("command", key, "world", w.time, (v, wz)):
                self._to_motors(key, v, wz)
        if self.link is not None:  # the motors' watchdog, as the world server's in real time
            for key in w.robots:
                if w.time - self._commanded.get(key, w.time) > w.config.robot.watchdog_s:
                    w.set_command(key, 0.0, 0.0)
        w.step()

    def _to_motors(self, key: str, v: float, w: float) -> None:
        if key in self.world.robots:
            self.world.set_command(key, v, w)
            self._commanded[key] = self.world.time
