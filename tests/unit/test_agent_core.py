"""The agent core's view of its neighbours (swarm/agent_core.py): stale states dropped after
their age limit, and with `neighbour_extrapolate` each advanced by its velocity over its age."""

import numpy as np
import pytest

from swarm.agent_core import STALE_PERIODS, AgentCore
from swarm.control.params import ControllerParams
from swarm.protocol.messages import Odometry, Pose2D, Power, RobotState, SensorFrame

DT = 0.05


def frame(stamp: float) -> SensorFrame:
    return SensorFrame(
        tick=round(stamp / DT),
        stamp=stamp,
        dt=DT,
        pose=Pose2D(0.0, 0.0, 0.0),
        odom=Odometry(0.0, 0.0, 0.0, 0.0, 0.0),
        power=Power(12.0, 1.0),
    )


def state(stamp: float, x: float, vx: float) -> RobotState:
    return RobotState(
        seq=round(stamp / DT) + 1,
        tick=round(stamp / DT),
        stamp=stamp,
        x=x,
        y=0.0,
        theta=0.0,
        vx=vx,
        vy=0.0,
        mode=1,
        quorum=0,
        closure=False,
    )


def view(params: ControllerParams, age: float) -> list[float]:
    core = AgentCore("r000", params)
    core.hear("r001", state(10.0 - age, 1.0, 0.2), 10.0 - age)
    return core.neighbours(frame(10.0), np.zeros(2)).positions[:, 0].tolist()


def test_a_neighbour_is_used_as_published_until_its_age_limit():
    limit = STALE_PERIODS * DT
    assert view(ControllerParams(), limit - 0.01) == [1.0]
    assert view(ControllerParams(), limit + 0.01) == []
    assert view(ControllerParams(neighbour_max_age=0.5), 0.45) == [1.0]
    assert view(ControllerParams(neighbour_max_age=0.5), 0.55) == []


def test_extrapolation_advances_a_neighbour_by_its_velocity_over_its_age():
    params = ControllerParams(neighbour_extrapolate=True, neighbour_max_age=0.5)
    assert view(params, 0.25) == pytest.approx([1.0 + 0.2 * 0.25])
    assert view(params, 0.0) == [1.0]
    with pytest.raises(ValueError, match=r"neighbour_max_age must be None or in \(0, 10\] s"):
        ControllerParams(neighbour_max_age=0.0)
