"""The HAL interface: what a SCARAB offers its software, whatever carries it.

Motors take (v, ω), saturated to the robot's limits and stopped by a watchdog when commands stop;
sensors come as one `SensorFrame` per control period (tracker pose, object, odometry, power, laser).
The HAL owns the clock: `wait_frame` returns when the next control period starts, so agent code
never sleeps by itself and runs unchanged in real time or in lockstep.
"""

from __future__ import annotations

import abc

from swarm.protocol.messages import MotorLimits, SensorFrame


class RobotHAL(abc.ABC):
    """One robot's hardware. `key` is its bus address (never an input to the algorithm)."""

    key: str
    limits: MotorLimits
    _frame: SensorFrame | None = None
    # When (time.monotonic) the current frame's measurement reached this HAL; None: unknown.
    received_at: float | None = None

    @abc.abstractmethod
    def wait_frame(self, timeout: float) -> SensorFrame | None:
        """Block until the next control period's sensor frame; None if none came in `timeout`."""

    @abc.abstractmethod
    def set_velocity(self, v: float, w: float) -> tuple[float, float]:
        """Command (v, ω) for the current frame; returns what was sent after saturation."""

    @property
    def frame(self) -> SensorFrame | None:
        """The latest frame returned by `wait_frame`."""
        return self._frame

    def stop(self) -> None:
        """Zero velocity now."""
        self.set_velocity(0.0, 0.0)

    def rejected(self) -> dict[str, int]:
        """Messages this HAL dropped so far, by "<type> <reason>" (none by default)."""
        return {}

    @abc.abstractmethod
    def close(self) -> None:
        """Stop the motors and release the hardware."""
