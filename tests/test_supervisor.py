"""The supervisor's judging, without a bus: SupervisorCore fed synthetic overhead views."""

import numpy as np
import pytest

from swarm.behaviors import Cage, ControllerParams, Mode
from swarm.messages import ObjectSpec, Pose2D, RobotState, RobotTruth, Task, Trajectory, WorldTruth
from swarm.supervisor import GoalCorrection, SupervisorCore
from swarm.trajectory import reference

DT = 0.05


class Recorder(SupervisorCore):
    def __init__(self, **kwargs):
        super().__init__(**kwargs)
        self.sent: list[Task] = []

    def _announce(self, task: Task) -> None:
        self.sent.append(task)


CORRECTION = GoalCorrection()


def make(goal=(0.5, 0.0), correction: GoalCorrection | None = CORRECTION) -> Recorder:
    cage = Cage.for_object(0.6, 0.6, 0.08, ControllerParams())
    sup = Recorder(
        obj=ObjectSpec(d_min=0.6, d_max=0.6, eps=0.08),
        trajectory=Trajectory(kind="waypoint", speed=0.1, goal=goal),
        cage=cage,
        governor=None,
        goal_correction=correction,
    )
    sup.start()
    return sup


def view(tick: int, obj: tuple[float, float]) -> tuple[WorldTruth, dict[str, RobotState]]:
    truth = WorldTruth(
        tick=tick,
        stamp=round(tick * DT, 9),
        clock="lockstep",
        robots=[RobotTruth("r000", 1.0, 0.0, 0.0, 0.0, 0.0)],
        object=Pose2D(obj[0], obj[1], 0.0),
        object_contacts=0,
        overlaps=0,
        min_robot_gap=1e6,
    )
    state = RobotState(
        seq=tick + 1,
        tick=tick,
        stamp=truth.stamp,
        x=1.0,
        y=0.0,
        theta=0.0,
        vx=0.0,
        vy=0.0,
        mode=int(Mode.TRANSPORT),
        quorum=5,
        closure=True,
    )
    return truth, {"r000": state}


def run(sup: Recorder, ticks: range, obj) -> None:
    for k in ticks:
        if sup.done.is_set():
            return
        sup.judge(*view(k, obj(k) if callable(obj) else obj))


def test_object_resting_off_the_goal_gets_the_reference_nudged_and_is_judged_at_the_goal():
    sup = make()
    stuck = (0.30, 0.0)  # 0.2 m short of the goal (success radius 0.13)
    run(sup, range(0, 400), stuck)  # reference reaches the goal after 5 s; object never moves
    assert sup.corrections >= 1 and not sup.done.is_set()
    corrected = sup.task.trajectory
    assert corrected.kind == "waypoint" and corrected.goal[0] > 0.5  # pushed past the goal
    assert corrected.goal[0] - 0.5 <= 0.35 * sup.cage.radius + 1e-9
    # Errors are still against the nominal reference (which holds at the goal).
    assert sup.metrics.errors[-1] == pytest.approx(0.2)
    # The object then comes home: success is judged at the nominal goal, not the nudged one.
    run(sup, range(400, 600), (0.46, 0.0))
    assert sup.phase == "success"


def test_no_correction_while_the_reference_still_moves_or_the_object_moves():
    sup = make(goal=(2.0, 0.0))
    run(sup, range(0, 300), lambda k: (0.004 * k, 0.0))  # 15 s: reference still running
    assert sup.corrections == 0
    sup = make()
    run(sup, range(0, 400), lambda k: (0.3 + 0.05 * np.sin(k / 5), 0.0))  # keeps moving
    assert sup.corrections == 0


def test_correction_off_leaves_the_reference_alone():
    sup = make(correction=None)
    run(sup, range(0, 400), (0.30, 0.0))
    assert sup.corrections == 0 and sup.task.trajectory.goal == (0.5, 0.0)
    c, _ = reference(sup.task.trajectory, 20.0)
    assert c is not None and c[0] == pytest.approx(0.5)
