"""What the supervisor is given by a scenario: the broadcast object and trajectory, the cage,
and the measures the scenario switches on."""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import TYPE_CHECKING

from swarm.control.cage import Cage
from swarm.protocol.messages import ObjectSpec, Trajectory
from swarm.scenario.streams import Streams
from swarm.supervisor.corrections import DEFAULT_GOVERNOR, GoalCorrection

if TYPE_CHECKING:
    from swarm.scenario.config import Scenario


@dataclass(frozen=True)
class SupervisorSetup:
    """What `SupervisorCore` is given by a scenario: the task it broadcasts (object, trajectory,
    cage), the geometry it measures with, and the measures the scenario switches on."""

    obj: ObjectSpec
    trajectory: Trajectory
    cage: Cage
    offset: float = 0.05
    robot_radius: float = 0.15
    duration: float = 600.0
    global_closure: bool = False
    global_closure_rule: str = "gaps"
    global_closure_hysteresis: float = 0.0
    governor: tuple[float, float, float] | None = DEFAULT_GOVERNOR
    goal_correction: GoalCorrection | None = None
    escape_verdict: str = "failure"
    escape_test: str = "moved"


def governor_for(sc: Scenario) -> tuple[float, float, float] | None:
    """The reference governor a scenario asks for (its `reference_governor` switch)."""
    return DEFAULT_GOVERNOR if sc.reference_governor else None


def goal_correction_for(sc: Scenario) -> GoalCorrection | None:
    """The end-of-transport correction a scenario asks for (its `goal_correction` switch)."""
    return GoalCorrection() if sc.goal_correction else None


def build_task_parts(sc: Scenario) -> tuple[ObjectSpec, Trajectory, Cage]:
    """The broadcast object parameters and trajectory for a scenario."""
    shape = sc.shape()
    obj = ObjectSpec(
        d_min=shape.d_min, d_max=shape.d_max, eps=sc.eps, enclosing_radius=shape.enclosing_radius
    )
    goal = sc.goal
    if sc.trajectory == "waypoint" and goal is None:
        rng = Streams(sc.seed).rng("waypoint")
        a = rng.uniform(0, 2 * math.pi)
        goal = (sc.object_x + 2.0 * math.cos(a), sc.object_y + 2.0 * math.sin(a))
    traj = Trajectory(
        kind=sc.trajectory,
        speed=sc.speed,
        goal=goal,
        heading=sc.heading,
        length=sc.length,
        amplitude=sc.amplitude,
        wavelength=sc.wavelength,
        points=list(sc.points),
    )
    return obj, traj, sc.cage()


def supervisor_setup(sc: Scenario) -> SupervisorSetup:
    """What a scenario gives the supervisor: its task, cage and switched-on measures."""
    obj, traj, cage = build_task_parts(sc)
    params = sc.params()
    return SupervisorSetup(
        obj=obj,
        trajectory=traj,
        cage=cage,
        offset=params.offset,
        robot_radius=params.robot_radius,
        duration=sc.duration,
        global_closure=sc.global_closure,
        global_closure_rule=sc.global_closure_rule,
        global_closure_hysteresis=sc.global_closure_hysteresis,
        governor=governor_for(sc),
        goal_correction=goal_correction_for(sc),
        escape_verdict=sc.escape_verdict,
        escape_test=sc.escape_test,
    )
