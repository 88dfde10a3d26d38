"""The HAL interface: what a SCARAB offers its software, whatever carries it.

Motors take (v, ω), saturated to the robot's limits and stopped by a watchdog when commands stop;
sensors come as one `SensorFrame` per control period (tracker pose, object, odometry, power, laser).
The HAL owns the clock: `wait_frame` returns when the next control period starts, so agent code
never sleeps by itself and runs unchanged in real time or in lockstep.
"""

from __future__ import annotations

import abc
import math
from dataclasses import dataclass

from swarm.protocol.messages import SensorFrame


@dataclass(frozen=True)
class MotorLimits:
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


class RobotHAL(abc.ABC):
    """One robot's hardware. `key` is its bus address (never an input to the algorithm)."""

    key: str
    limits: MotorLimits
    _frame: SensorFrame | None = None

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

    @abc.abstractmethod
    def close(self) -> None:
        """Stop the motors and release the hardware."""
