"""The world server's pure cores: who is on the floor (swarm/sim/roster.py), when a lockstep tick
may step (swarm/sim/lockstep.py) and the latency meter (swarm/sim/latency.py)."""

import math

import numpy as np
import pytest

from swarm.protocol.messages import Pose2D
from swarm.scenario.config import Scenario
from swarm.sim.floor import build_world
from swarm.sim.latency import LatencyMeter
from swarm.sim.lockstep import TickBarrier
from swarm.sim.roster import (
    DEPARTED_GRACE_S,
    JOIN_CLEARANCE,
    Join,
    Place,
    Remove,
    Restarted,
    Roster,
)

HERE = Pose2D(1.0, 2.0, 0.0)


def test_joins_come_last_and_sorted_in_a_batch_in_arrival_order_otherwise():
    for batch, order in ((True, ["r000", "r001", "r002"]), (False, ["r002", "r000", "r001"])):
        roster = Roster()
        for robot in ("r002", "r000", "r001", "r000"):  # r000 twice: one join
            roster.post("join", robot)
        roster.post("place", "r009", HERE)  # on the floor: placed before the joins
        changes = roster.changes(["r009"], now=0.0, batch_join=batch)
        assert changes[0] == Place("r009", HERE)
        assert [c.robot for c in changes[1:]] == order
        assert all(isinstance(c, Join) for c in changes[1:])


def test_a_departure_waits_out_its_grace_and_a_return_within_it_keeps_the_body():
    roster = Roster()
    roster.post("leave", "r001")
    assert roster.changes(["r001"], now=10.0, batch_join=True) == []
    assert not roster.departure_due(10.0 + DEPARTED_GRACE_S - 0.1)
    assert roster.departure_due(10.0 + DEPARTED_GRACE_S)
    gone = roster.changes(["r001"], now=10.0 + DEPARTED_GRACE_S, batch_join=True)
    assert gone == [Remove("r001", f"left (gone for {DEPARTED_GRACE_S:.0f} s)")]
    roster.post("leave", "r002")
    roster.changes(["r002"], now=20.0, batch_join=True)
    roster.post("join", "r002")  # back within the grace: a new agent, the same body
    assert roster.changes(["r002"], now=21.0, batch_join=True) == [Restarted("r002")]
    assert not roster.departure_due(100.0)


def test_kept_robots_stay_and_unknown_requests_are_ignored(caplog):
    roster = Roster(remove_departed=False)
    roster.post("leave", "r001")
    roster.post("remove", "r404")
    roster.post("place", "r404", HERE)
    roster.post("remove", "r001")  # an explicit removal still removes
    roster.post("place", "r001", HERE)  # ... and a robot removed is not placed
    assert roster.changes(["r001"], now=0.0, batch_join=True) == [Remove("r001", "removed")]
    assert not roster.departure_due(1e9)
    assert "remove request for unknown robot 'r404'" in caplog.text
    assert caplog.text.count("place request for unknown robot") == 2


def test_joins_beyond_the_spawn_list_land_clear_of_every_robot_and_repeat():
    sc = Scenario(object="torus", robots=3, seed=7, laser=False)
    poses = []
    for _ in range(2):
        world, spawn = build_world(sc)
        roster = Roster(spawn[:1], spawn_region=(0.0, 0.0, 1.0, 2.0))
        drawn = []
        for k in range(6):
            pose = roster.next_pose(world)
            if k == 0:
                assert pose == spawn[0]
            world.add_robot(f"r{k:03d}", pose)
            drawn.append((pose.x, pose.y))
        poses.append(drawn)
    assert poses[0] == poses[1]  # drawn from the world's own stream
    xy = np.array(poses[0])
    for k, (x, y) in enumerate(xy[1:], start=1):
        assert 1.0 <= math.hypot(x, y) <= 2.0
        assert np.min(np.hypot(*(xy[:k] - (x, y)).T)) > JOIN_CLEARANCE


def test_a_lockstep_tick_waits_for_every_awaited_robot_and_a_present_supervisor():
    barrier = TickBarrier(supervised=True)
    barrier.open()
    assert barrier.ready(set(), tick=0)  # no supervisor up: nobody waits for it
    barrier.supervisor_present = True
    assert barrier.awaits_supervisor(0) and not barrier.ready(set(), 0)
    barrier.ack(judged=0, task_seq=3)
    barrier.answer("a")
    assert barrier.missing({"a", "b"}) == {"b"} and not barrier.ready({"a", "b"}, 0)
    barrier.answer("b")
    assert barrier.ready({"a", "b"}, 0) and barrier.task_seq == 3
    assert not barrier.ready({"a"}, 1)  # tick 1 is not judged yet
    barrier.open()
    assert barrier.missing({"a"}) == {"a"}
    assert TickBarrier(supervised=False).ready(set(), 99)


def test_the_meter_counts_after_its_warmup_and_with_enough_robots():
    meter = LatencyMeter(warmup=1.0, min_robots=2)
    meter.sent(0, frames=2, robots=2, now=100.0)  # warming up
    meter.heard(0, 100.01)
    meter.sent(1, frames=1, robots=1, now=101.5)  # too few robots
    meter.heard(1, 101.51)
    meter.sent(2, frames=2, robots=2, now=102.0)
    meter.heard(2, 102.004)
    meter.heard(2, 102.006)
    meter.heard(7, 102.5)  # never sent
    report = meter.report()
    assert report["frames"] == 2 and report["commands"] == 2 and report["delivery"] == 1.0
    assert report["p50_ms"] == pytest.approx(5.0)
    assert LatencyMeter().report()["p50_ms"] is None


@pytest.mark.parametrize("watchdog, moving_ticks", [(0.5, 10), (0.15, 3)])
def test_motors_no_command_reaches_stop_after_the_scenarios_watchdog(watchdog, moving_ticks):
    """Lockstep through a link: one command, then none; the motors keep it for the scenario's
    `motor_watchdog_s` and then stop, as the world server's do in real time."""
    from swarm.protocol.link import Links, SimLink
    from swarm.scenario.streams import Streams
    from swarm.sim.tick import LockstepFloor

    sc = Scenario(object="torus", robots=1, seed=1, motor_watchdog_s=watchdog)
    world, spawn = build_world(sc)
    world.add_robot("r000", spawn[0])
    floor = LockstepFloor(world, SimLink(Links(sc.link_config(), Streams(1).rng, 0.15)))
    floor.step({"r000": (0.2, 0.0)})
    commanded = []
    for _ in range(20):
        floor.step({})
        commanded.append(world.robots["r000"].v_cmd)
    assert commanded[: moving_ticks - 1] == [0.2] * (moving_ticks - 1)
    assert commanded[moving_ticks:] == [0.0] * (20 - moving_ticks)


@pytest.mark.parametrize("watchdog", [0.05, 0.0, math.nan, 11.0])
def test_a_watchdog_within_a_period_or_beyond_ten_seconds_is_refused(watchdog):
    with pytest.raises(ValueError, match="motor_watchdog_s must be more than one control period"):
        Scenario(motor_watchdog_s=watchdog)
