"""The world server and the simulated HAL: real processes through a real router."""

import math
import time

import msgspec
import pytest

from swarm import bus
from swarm.hal.simulated import SimulatedHAL
from swarm.messages import WorldTruth

pytestmark = [pytest.mark.multiprocess, pytest.mark.timeout(90)]


def latest_truth(session, keys, timeout=5.0) -> WorldTruth:
    dec = msgspec.msgpack.Decoder(WorldTruth)
    got: list[WorldTruth] = []
    sub = session.declare_subscriber(
        keys.truth, lambda s: got.append(dec.decode(s.payload.to_bytes()))
    )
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
        assert procs.procs[-1].poll() is None  # the world is still running
    finally:
        hal.close()


def lockstep_trace(procs, router, run_id, seed: int, ticks: int = 40) -> list[tuple]:
    start_world(procs, router, run_id, "--clock", "lockstep", "--seed", str(seed), robots=1)
    import zenoh

    s = zenoh.open(bus.client_config(router))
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
