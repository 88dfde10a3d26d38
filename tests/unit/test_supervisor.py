"""The supervisor's judging, without a bus: SupervisorCore fed synthetic overhead views."""

import numpy as np
import pytest

from swarm.control.cage import Cage
from swarm.control.modes import Mode
from swarm.control.params import ControllerParams
from swarm.control.trajectory import reference
from swarm.protocol.messages import (
    ObjectSpec,
    Pose2D,
    RobotState,
    RobotTruth,
    Task,
    TrackedPose,
    TrackerView,
    Trajectory,
    WorldTruth,
)
from swarm.supervisor.core import SupervisorCore
from swarm.supervisor.corrections import GoalCorrection
from swarm.supervisor.setup import SupervisorSetup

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
        setup=SupervisorSetup(
            obj=ObjectSpec(d_min=0.6, d_max=0.6, eps=0.08),
            trajectory=Trajectory(kind="waypoint", speed=0.1, goal=goal),
            cage=cage,
            governor=None,
            goal_correction=correction,
        )
    )
    sup.start()
    return sup


def view(
    tick: int, obj: tuple[float, float], tracked: tuple[float, float] | None = None
) -> tuple[WorldTruth, dict[str, RobotState]]:
    """The truth at `obj`; the tracker sees `tracked`, or `obj` with the simulated tracker's
    2.5 cm noise."""
    if tracked is None:
        noise = np.random.default_rng(tick).normal(0.0, 0.025, 2)
        tracked = (obj[0] + noise[0], obj[1] + noise[1])
    truth = WorldTruth(
        tick=tick,
        stamp=round(tick * DT, 9),
        clock="lockstep",
        robots=[RobotTruth("r000", 1.0, 0.0, 0.0, 0.0, 0.0)],
        object=Pose2D(obj[0], obj[1], 0.0),
        object_contacts=0,
        overlaps=0,
        min_robot_gap=1e6,
        tracker=TrackerView(
            object=Pose2D(tracked[0], tracked[1], 0.0),
            robots=[TrackedPose("r000", 1.0, 0.0, 0.0)],
        ),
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


def run(sup: Recorder, ticks: range, obj, tracked=None) -> None:
    for k in ticks:
        if sup.done.is_set():
            return
        sup.tick(*view(k, obj(k) if callable(obj) else obj, tracked))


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
    run(sup, range(0, 400), lambda k: (0.3 + 0.08 * np.sin(k / 5), 0.0))  # keeps moving
    assert sup.corrections == 0


def test_correction_off_leaves_the_reference_alone():
    sup = make(correction=None)
    run(sup, range(0, 400), (0.30, 0.0))
    assert sup.corrections == 0 and sup.task.trajectory.goal == (0.5, 0.0)
    c, _ = reference(sup.task.trajectory, 20.0)
    assert c is not None and c[0] == pytest.approx(0.5)


def test_decisions_follow_the_tracker_not_the_truth():
    """The truth sits on the reference; the tracker sees the object 1 m behind: the governor
    holds c(t) (it acts on the tracker), while the judge's error is the truth's."""
    cage = Cage.for_object(0.6, 0.6, 0.08, ControllerParams())
    sup = Recorder(
        setup=SupervisorSetup(
            obj=ObjectSpec(d_min=0.6, d_max=0.6, eps=0.08),
            trajectory=Trajectory(kind="linear", speed=0.05, length=3.0),
            cage=cage,
        )
    )
    sup.start()
    run(sup, range(0, 2), (0.0, 0.0), tracked=(0.2, 0.1))
    assert sup.task.trajectory.origin == (0.2, 0.1)  # anchored where the tracker saw it
    run(sup, range(2, 40), lambda k: (0.2 + 0.05 * k * DT, 0.1), tracked=(-0.8, 0.1))
    assert sup.task.trajectory.held_since is not None  # held: the tracked object lags
    # Judged on the truth, which kept up with the time-based reference.
    assert max(sup.metrics.errors_nominal[2:]) < 1e-9
    assert sup.results()["supervisor_pose_source"] == "tracker"
    status = sup.tracked_error
    assert status is not None and status > 0.9


def test_no_tracker_view_no_decision():
    sup = make()
    truth, used = view(0, (0.0, 0.0))
    import msgspec

    sup.tick(msgspec.structs.replace(truth, tracker=None), used)
    assert sup.task.trajectory.origin is None and sup.no_view == 1


def test_the_task_carries_the_cage_the_scenario_makes_for_the_dashboard():
    from swarm.scenario.config import Scenario
    from swarm.supervisor.setup import supervisor_setup

    sc = Scenario(object="torus", robots=5, controller={"robot_radius": 0.2, "offset": 0.08})
    core = SupervisorCore(supervisor_setup(sc))
    assert core.task.cage_radius == pytest.approx(sc.cage().radius)
    assert core.task.cage_radius != pytest.approx(Scenario(object="torus").cage().radius)
    assert core.robot_radius == 0.2


def _ring(centre, radius, angles, obj):
    robots = [
        TrackedPose(f"r{k}", centre[0] + radius * np.cos(a), centre[1] + radius * np.sin(a), 0.0)
        for k, a in enumerate(angles)
    ]
    return TrackerView(object=Pose2D(*obj, 0.0), robots=robots)


def test_overhead_closure_gaps_are_the_robots_own_and_hysteresis_keeps_a_closed_ring_closed():
    """Four robots evenly on the torus's ring, surface gaps 0.52 m < d_min 0.6 m. With the object
    0.25 m off the ring's centre, chords about the object open a false gap; the robots' own gaps
    do not. A gap that grows to d_min + 2 cm keeps a closed ring closed with 5 cm of hysteresis,
    and opens it at d_min + 6 cm."""
    from swarm.supervisor.corrections import OverheadClosure, overhead_closure

    params = ControllerParams()
    cage = Cage.for_object(0.6, 0.6, 0.08, params)
    r, rr = cage.radius, params.robot_radius
    even = [np.pi / 4 + k * np.pi / 2 for k in range(4)]
    centred = _ring((0.0, 0.0), r, even, (0.0, 0.0))
    off = _ring((0.0, 0.0), r, even, (0.25, 0.0))
    assert overhead_closure(centred, cage, rr) and overhead_closure(centred, cage, rr, "gaps")
    assert not overhead_closure(off, cage, rr, "object")
    assert overhead_closure(off, cage, rr, "gaps")

    def widened(extra: float) -> TrackerView:  # one gap opened to d_min + extra
        half = np.arcsin((cage.d_min + extra + 2 * rr) / (2 * r))
        angles = [-half, half, np.pi - 0.6, np.pi + 0.6]
        return _ring((0.0, 0.0), r, angles, (0.0, 0.0))

    closure = OverheadClosure(cage, rr, "gaps", hysteresis=0.05)
    assert not closure.update(widened(0.02))  # open rings close only below d_min
    assert closure.update(centred)
    assert closure.update(widened(0.02))  # ... and once closed open only beyond d_min + 5 cm
    assert not closure.update(widened(0.06))
    assert not OverheadClosure(cage, rr, "gaps", 0.0).update(widened(0.02))
    with pytest.raises(ValueError, match="global_closure_rule"):
        OverheadClosure(cage, rr, "chords", 0.0)
    with pytest.raises(ValueError, match="global_closure_hysteresis"):
        OverheadClosure(cage, rr, "gaps", -0.1)


def test_the_e_stop_latches_until_an_operator_re_arms_and_the_next_start_is_a_new_run():
    from swarm.protocol.messages import SupervisorControl

    sup = make(goal=(2.0, 0.0))
    run(sup, range(0, 40), lambda k: (0.004 * k, 0.0))
    sup.apply_control(SupervisorControl(seq=1, flag="abort", operator="dashboard client 3"))
    assert sup.task.flag == "abort" and sup.phase == "aborted" and sup.done.is_set()
    latch = sup.estop
    assert latch is not None and latch.operator == "dashboard client 3"
    assert latch.stamp == pytest.approx(39 * DT) and latch.wall.endswith("UTC")
    aborted = sup.task.seq
    for refused in (
        SupervisorControl(seq=2, flag="start"),
        SupervisorControl(seq=3, flag="resume"),
        SupervisorControl(seq=4, trajectory=Trajectory(kind="linear", speed=0.05)),
    ):
        sup.apply_control(refused)
        assert sup.task.seq == aborted and sup.task.flag == "abort"  # nothing but a re-arm
    assert sup.refused == 3 and sup.results()["refused_while_latched"] == 3
    assert sup.results()["estop"]["operator"] == "dashboard client 3"

    sup.apply_control(SupervisorControl(seq=5, flag="rearm", operator="dashboard client 4"))
    assert sup.estop is None and sup.task.seq > aborted
    assert sup.task.flag == "idle" and sup.phase == "idle" and not sup.done.is_set()
    assert sup.task.trajectory.origin is None  # a start anchors it where the object then is
    sup.apply_control(SupervisorControl(seq=6, flag="start"))
    assert sup.task.flag == "start" and sup.phase == "approach"
    run(sup, range(40, 80), lambda k: (0.004 * k, 0.0))
    assert sup.t_start == pytest.approx(40 * DT)  # the new run's clock starts with it
    assert sup.task.trajectory.origin is not None


def test_a_re_arm_without_a_latch_changes_nothing():
    from swarm.protocol.messages import SupervisorControl

    sup = make()
    before = sup.task
    sup.apply_control(SupervisorControl(seq=1, flag="rearm"))
    assert sup.task == before and sup.estop is None and "estop" not in sup.results()
