"""The world server and the simulated HAL: real processes through a real router."""

import json
import math
import time

import msgspec
import numpy as np
import pytest

from swarm.hal.simulated import SimulatedHAL
from swarm.protocol import bus, zenoh_config
from swarm.protocol.messages import Pose2D, WorldCommand, WorldTruth, encode
from swarm.sim.roster import DEPARTED_GRACE_S

pytestmark = pytest.mark.timeout(90)


def latest_truth(session, keys, timeout=5.0, hal=None) -> WorldTruth:
    """The newest ground truth. In lockstep pass the `hal`: it answers one more tick (at rest) so
    the world publishes again after this subscription."""
    dec = msgspec.msgpack.Decoder(WorldTruth)
    got: list[WorldTruth] = []
    sub = session.declare_subscriber(
        keys.truth, lambda s: got.append(dec.decode(s.payload.to_bytes()))
    )
    if hal is not None:
        time.sleep(0.1)
        frame = hal.wait_frame(timeout)
        assert frame is not None
        hal.set_velocity(0.0, 0.0)
    deadline = time.monotonic() + timeout
    while not got and time.monotonic() < deadline:
        time.sleep(0.02)
    sub.undeclare()
    assert got, "no ground truth from the world"
    return got[-1]


def start_world(procs, router, run_id, *extra, robots=0):
    procs.start(
        "world", "world", "--connect", router, "--run", run_id, "--robots", str(robots), *extra
    )


def test_unicycle_tracking_and_motor_watchdog(procs, router, session, run_id):
    start_world(procs, router, run_id, "--clock", "realtime")
    keys = bus.Keys(run_id)
    hal = SimulatedHAL(session, keys, "probe")
    try:
        first = hal.wait_frame(5.0)
        assert first is not None
        start = next(r for r in latest_truth(session, keys).robots if r.key == "probe")
        t_end = time.monotonic() + 2.0
        while time.monotonic() < t_end:
            hal.wait_frame(1.0)
            hal.set_velocity(0.2, 0.0)
        moving = next(r for r in latest_truth(session, keys).robots if r.key == "probe")
        travelled = math.hypot(moving.x - start.x, moving.y - start.y)
        assert 0.3 < travelled < 0.45  # 2 s at 0.2 m/s, less the acceleration ramp
        heading = math.atan2(moving.y - start.y, moving.x - start.x)
        assert abs(math.remainder(heading - start.theta, 2 * math.pi)) < 0.05
        # Commands stop: within the 0.5 s watchdog (plus deceleration) the robot stands still.
        time.sleep(1.2)
        stopped = next(r for r in latest_truth(session, keys).robots if r.key == "probe")
        assert stopped.v == 0.0
    finally:
        hal.close()


def test_garbage_on_every_key_is_dropped_and_counted(procs, router, session, run_id):
    start_world(procs, router, run_id, "--clock", "realtime")
    keys = bus.Keys(run_id)
    hal = SimulatedHAL(session, keys, "probe")
    try:
        assert hal.wait_frame(5.0) is not None
        nan_cmd = msgspec.msgpack.encode({"seq": 10**6, "tick": 0, "v": float("nan"), "w": 0.0})
        for payload in (b"\x00garbage", nan_cmd, b"\xff" * 100, msgspec.msgpack.encode([1, 2])):
            session.put(keys.cmd("probe"), payload)
            session.put(keys.cmd("ghost"), payload)
            session.put(keys.world_admin, payload)
        time.sleep(0.5)
        truth = latest_truth(session, keys)
        assert sum(truth.rejected.values()) >= 8
        assert any("invalid" in k for k in truth.rejected)
        assert all(math.isfinite(r.v) for r in truth.robots)
        assert procs.last.poll() is None  # the world is still running
    finally:
        hal.close()


def lockstep_trace(procs, router, run_id, seed: int, ticks: int = 40) -> list[tuple]:
    start_world(procs, router, run_id, "--clock", "lockstep", "--seed", str(seed), robots=1)
    import zenoh

    s = zenoh.open(zenoh_config.client_config(router))
    keys = bus.Keys(run_id)
    hal = SimulatedHAL(s, keys, "solo")
    trace = []
    try:
        for k in range(ticks):
            frame = hal.wait_frame(5.0)
            assert frame is not None and frame.tick == k
            trace.append((frame.pose.x, frame.pose.y, frame.pose.theta, frame.odom.x))
            hal.set_velocity(0.2, 0.5)
    finally:
        hal.close()
        bus.close_quietly(s)
    procs.stop_all()
    return trace


def test_lockstep_is_bit_for_bit_reproducible(procs, router, run_id):
    a = lockstep_trace(procs, router, run_id + "a", seed=3)
    procs.start("router", "router", "--listen", router)
    time.sleep(0.3)
    b = lockstep_trace(procs, router, run_id + "b", seed=3)
    procs.start("router", "router", "--listen", router)
    time.sleep(0.3)
    c = lockstep_trace(procs, router, run_id + "c", seed=4)
    assert a == b
    assert a != c


def scenario_world(
    procs, router, run_id, tmp_path, clock="lockstep", robots=1, arena=None, **scenario
):
    lines = [f"{k} = {json.dumps(v)}" for k, v in scenario.items()]
    path = tmp_path / f"{run_id}.toml"
    path.write_text("\n".join(lines) + "\n")
    extra = ["--arena", str(arena)] if arena else []
    procs.start(
        "world",
        "world",
        "--connect",
        router,
        "--run",
        run_id,
        "--scenario",
        str(path),
        "--clock",
        clock,
        "--robots",
        str(robots),
        *extra,
    )


def place(session, keys, key, x, y, theta, seq=1):
    session.put(
        keys.world_admin,
        encode(WorldCommand(seq=seq, action="place", key=key, pose=Pose2D(x, y, theta))),
    )


def place_and_settle(session, keys, hal, x, y, theta):
    """Teleport the robot, then idle until its frames report it there (admin is asynchronous)."""
    place(session, keys, hal.key, x, y, theta)
    for _ in range(400):
        frame = hal.wait_frame(5.0)
        assert frame is not None
        hal.set_velocity(0.0, 0.0)
        if math.hypot(frame.odom.x - x, frame.odom.y - y) < 1e-6:
            return
    raise AssertionError("the world never placed the robot")


def drive(hal, v, w, ticks):
    frames = []
    for _ in range(ticks):
        frame = hal.wait_frame(5.0)
        assert frame is not None
        frames.append(frame)
        hal.set_velocity(v, w)
    return frames


@pytest.mark.parametrize(("mass", "friction", "moves"), [(2.0, 0.5, True), (300.0, 1.0, False)])
def test_pushes_a_light_object_and_stalls_against_a_heavy_one(
    procs, router, session, run_id, tmp_path, mass, friction, moves
):
    scenario_world(procs, router, run_id, tmp_path, object_mass=mass, object_friction=friction)
    keys = bus.Keys(run_id)
    hal = SimulatedHAL(session, keys, "pusher")
    try:
        drive(hal, 0.0, 0.0, 2)
        place_and_settle(session, keys, hal, -0.5, 0.0, 0.0)  # 5 cm from the ring, facing it
        frames = drive(hal, 0.25, 0.0, 60)  # 3 s
        truth = latest_truth(session, keys, hal=hal)
        robot = truth.robots[0]
        if moves:
            assert truth.object.x > 0.25
            assert robot.x > -0.3
        else:
            assert abs(truth.object.x) < 0.01
            assert robot.x < -0.44  # stalled against the ring
            assert frames[-1].odom.x > 0.0  # stepper odometry drifts: it counted the steps
    finally:
        hal.close()


def test_laser_sees_the_wall_and_the_object(procs, router, session, run_id, tmp_path):
    scenario_world(procs, router, run_id, tmp_path, arena=6.0, laser_beams=61)
    keys = bus.Keys(run_id)
    hal = SimulatedHAL(session, keys, "looker")
    try:
        drive(hal, 0.0, 0.0, 2)
        place_and_settle(session, keys, hal, -1.5, 0.0, 0.0)
        frames = drive(hal, 0.0, 0.0, 6)
        scan = next(f.scan for f in reversed(frames) if f.scan is not None)
        assert len(scan.ranges) == 61
        assert scan.angle_min == pytest.approx(-(384 - 44) * 2 * math.pi / 1024)
        assert scan.angle_max == pytest.approx((725 - 384) * 2 * math.pi / 1024)
        front = scan.ranges[round(-scan.angle_min / scan.angle_increment)]  # beam closest to 0
        assert front == pytest.approx(1.5 - 0.30, abs=0.01)  # the ring's outer surface
        # +119.9°: the first of the walls y = 3 and x = -3 (2 cm thick) along the last beam.
        a = scan.angle_max
        expected = min((3.0 - 0.02) / math.sin(a), (3.0 - 0.02 - 1.5) / -math.cos(a))
        assert scan.ranges[-1] == pytest.approx(expected, abs=0.01)
    finally:
        hal.close()


def test_tracker_noise_has_the_configured_statistics(procs, router, session, run_id, tmp_path):
    scenario_world(
        procs,
        router,
        run_id,
        tmp_path,
        tracker_sigma_xy=0.025,
        tracker_sigma_theta_deg=5.0,
        seed=11,
    )
    keys = bus.Keys(run_id)
    hal = SimulatedHAL(session, keys, "still")
    try:
        frames = drive(hal, 0.0, 0.0, 400)
    finally:
        hal.close()
    xs = np.array([f.pose.x for f in frames])
    ys = np.array([f.pose.y for f in frames])
    th = np.unwrap(np.array([f.pose.theta for f in frames]))
    assert np.std(xs) == pytest.approx(0.025, rel=0.15)
    assert np.std(ys) == pytest.approx(0.025, rel=0.15)
    assert np.std(th) == pytest.approx(math.radians(5.0), rel=0.15)
    ox = np.array([f.object.x for f in frames])
    assert abs(np.mean(ox)) < 4 * 0.025 / math.sqrt(len(ox))  # unbiased around the truth (0)


def test_robots_are_added_and_removed_while_running(procs, router, session, run_id):
    start_world(procs, router, run_id, "--clock", "realtime")
    keys = bus.Keys(run_id)
    hal = SimulatedHAL(session, keys, "first")
    try:
        assert hal.wait_frame(5.0) is not None
        session.put(
            keys.world_admin,
            encode(WorldCommand(seq=1, action="add", key="extra", pose=Pose2D(2.0, 2.0, 0.0))),
        )
        time.sleep(0.4)
        assert {r.key for r in latest_truth(session, keys).robots} == {"first", "extra"}
        session.put(keys.world_admin, encode(WorldCommand(seq=2, action="remove", key="extra")))
        time.sleep(0.4)
        assert {r.key for r in latest_truth(session, keys).robots} == {"first"}
    finally:
        hal.close()
    time.sleep(0.4)
    assert [r.key for r in latest_truth(session, keys).robots] == ["first"]  # the grace period
    time.sleep(DEPARTED_GRACE_S)
    assert latest_truth(session, keys).robots == []  # the token stayed gone, so did the body


def test_world_waits_for_a_router_that_is_not_there_yet(procs, run_id):
    from swarm.run.processes import free_port

    endpoint = f"tcp/127.0.0.1:{free_port()}"
    start_world(procs, endpoint, run_id, "--clock", "realtime")
    time.sleep(3.0)
    assert procs.last.poll() is None
    assert "waiting for one" in procs.log("world")
    procs.start("router", "router", "--listen", endpoint)
    import zenoh

    s = zenoh.open(zenoh_config.client_config(endpoint))
    hal = SimulatedHAL(s, bus.Keys(run_id), "late")
    try:
        assert hal.wait_frame(10.0) is not None
    finally:
        hal.close()
        bus.close_quietly(s)


def test_lockstep_drops_a_robot_that_stops_answering(procs, router, session, run_id):
    start_world(procs, router, run_id, "--clock", "lockstep", "--lockstep-timeout", "1.0", robots=2)
    keys = bus.Keys(run_id)
    quiet, talker = SimulatedHAL(session, keys, "quiet"), SimulatedHAL(session, keys, "talker")
    dec = msgspec.msgpack.Decoder(WorldTruth)
    truths: list[WorldTruth] = []
    sub = session.declare_subscriber(
        keys.truth, lambda s: truths.append(dec.decode(s.payload.to_bytes()))
    )
    try:
        for _ in range(5):
            for hal in (quiet, talker):
                assert hal.wait_frame(5.0) is not None
                hal.set_velocity(0.1, 0.0)
        # "quiet" hangs (its token stays): the world waits a timeout, drops it, and goes on.
        ticks = [f.tick for f in drive(talker, 0.1, 0.0, 10)]
        assert ticks == list(range(5, 15))
        time.sleep(0.2)
        truth = truths[-1]
        assert truth.dropped_robots == ["quiet"]
        assert [r.key for r in truth.robots] == ["talker"]
    finally:
        sub.undeclare()
        quiet.close()
        talker.close()


def test_hal_drops_malformed_sensor_frames(procs, router, session, run_id):
    start_world(procs, router, run_id, "--clock", "realtime")
    keys = bus.Keys(run_id)
    hal = SimulatedHAL(session, keys, "probe")
    try:
        assert hal.wait_frame(5.0) is not None
        bad = msgspec.msgpack.encode({"tick": 10**6, "stamp": float("nan")})
        for payload in (b"\x93garbage", bad):
            session.put(keys.sensors("probe"), payload)
        frame = hal.wait_frame(2.0)
        assert frame is not None and frame.tick < 10**6
        assert sum(hal.inbox.rejected.values()) == 2
    finally:
        hal.close()


def test_two_runs_on_one_router_never_cross(procs, router, session, run_id):
    a, b = run_id + "a", run_id + "b"
    start_world(procs, router, a, "--clock", "realtime")
    start_world(procs, router, b, "--clock", "realtime")
    hal_a = SimulatedHAL(session, bus.Keys(a), "same")  # the same robot key in both runs
    hal_b = SimulatedHAL(session, bus.Keys(b), "same")
    try:
        assert hal_a.wait_frame(5.0) is not None and hal_b.wait_frame(5.0) is not None
        place(session, bus.Keys(a), "same", 1.0, 1.0, 0.0)
        place(session, bus.Keys(b), "same", -1.0, -1.0, 0.0)
        time.sleep(0.5)
        ra = latest_truth(session, bus.Keys(a)).robots
        rb = latest_truth(session, bus.Keys(b)).robots
        assert len(ra) == len(rb) == 1
        assert (round(ra[0].x), round(rb[0].x)) == (1, -1)
        fa, fb = hal_a.wait_frame(2.0), hal_b.wait_frame(2.0)
        assert abs(fa.odom.x - 1.0) < 1e-6 and abs(fb.odom.x + 1.0) < 1e-6
    finally:
        hal_a.close()
        hal_b.close()
