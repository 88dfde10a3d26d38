"""World server cost per step, and the lockstep tick rate with N HAL processes.

    python -m benchmarks.world [--quick]

Part 1 times the physics step, the tracker and the laser separately, in process, for 4, 20 and 50
robots. Part 2 starts a real router, a lockstep world and N processes that answer every frame at
once (`python -m benchmarks.world responder`), and counts ticks per second: once with nothing
else on the bus, once with each process also publishing a state per tick, hearing everyone's and
waiting for them as an agent does (the floor of the project's lockstep). Prints tables only.
"""

from __future__ import annotations

import argparse
import subprocess
import sys
import tempfile
import threading
import time
from functools import partial
from pathlib import Path

import msgspec
import zenoh

from swarm.protocol import bus, zenoh_config
from swarm.protocol.messages import Pose2D, RobotState, WorldTruth, encode
from swarm.run.processes import ProcessGroup, free_port
from swarm.scenario.shapes import torus
from swarm.sim.floor import spawn_poses
from swarm.sim.physics import World, WorldConfig


def per_step_costs(n: int, steps: int = 100) -> tuple[float, float, float]:
    world = World(WorldConfig(seed=1), torus(), Pose2D(0.0, 0.0, 0.0))
    for i, pose in enumerate(spawn_poses(n, (0.0, 0.0), 1.6, 4.5, 0.5, 1)):
        world.add_robot(f"r{i}", pose)
        world.set_command(f"r{i}", 0.2, 0.4)
    keys = list(world.robots)
    t0 = time.perf_counter()
    for _ in range(steps):
        world.step()
    physics = (time.perf_counter() - t0) / steps
    t0 = time.perf_counter()
    for _ in range(steps):
        for k in keys:
            world.tracker_pose(k)
            world.object_observation(k)
    tracker = (time.perf_counter() - t0) / steps
    t0 = time.perf_counter()
    for _ in range(max(1, steps // 10)):
        for k in keys:
            world.scan(k)
    laser = (time.perf_counter() - t0) / max(1, steps // 10)
    return physics, tracker, laser


def responder(endpoint: str, run: str, key: str, broadcast: str = "") -> int:
    """A HAL process that answers every frame at once. With `broadcast` it also does what an
    agent does on the bus each tick: it waits for the states of the previous tick from every
    robot the frame names, publishes a state of its own and only then answers."""
    from swarm.hal.simulated import SimulatedHAL

    stop = threading.Event()
    bus.install_stop_handlers(stop)
    zenoh_config.use_client_runtime()
    session = zenoh.open(zenoh_config.client_config(endpoint))
    keys = bus.Keys(run)
    hal = SimulatedHAL(session, keys, key)
    heard: dict[str, int] = {}
    cond = threading.Condition()
    decoder = msgspec.msgpack.Decoder(RobotState)

    def on_state(sample: zenoh.Sample) -> None:
        state = decoder.decode(sample.payload.to_bytes())
        with cond:
            heard[bus.Keys.robot_of(str(sample.key_expr))] = state.tick
            cond.notify_all()

    states = session.declare_subscriber(keys.all_states, on_state) if broadcast else None
    state_pub = (
        session.declare_publisher(
            keys.state(key), congestion_control=zenoh.CongestionControl.BLOCK, express=True
        )
        if broadcast
        else None
    )
    try:
        while not stop.is_set():
            frame = hal.wait_frame(0.5)
            if frame is None:
                continue
            if state_pub is not None:
                with cond:
                    cond.wait_for(partial(_all_heard, heard, frame.expect, frame.tick - 1), 2.0)
                pose = frame.pose
                state = RobotState(
                    seq=frame.tick + 1,
                    tick=frame.tick,
                    stamp=frame.stamp,
                    x=pose.x,
                    y=pose.y,
                    theta=pose.theta,
                    vx=0.0,
                    vy=0.0,
                    mode=0,
                    quorum=0,
                    closure=False,
                )
                state_pub.put(encode(state))
            hal.set_velocity(0.0, 0.0)
    finally:
        for entity in (states, state_pub):
            if entity is not None:
                entity.undeclare()
        hal.close()
        bus.close_quietly(session)
    return 0


def _all_heard(heard: dict[str, int], expect: list[str], tick: int) -> bool:
    return all(heard.get(k, -1) >= tick for k in expect)


def start_responders(
    group: ProcessGroup, endpoint: str, run: str, n: int, broadcast: bool
) -> list[subprocess.Popen[bytes]]:
    """N `responder` processes, keyed as `swarm up` keys its robots (r000, r001, ...)."""
    return [
        group.start(
            f"hal-{i}",
            ["responder", endpoint, run, f"r{i:03d}", "broadcast" if broadcast else ""],
            module="benchmarks.world",
        )
        for i in range(n)
    ]


def lockstep_rate(n: int, seconds: float, broadcast: bool = False) -> float:
    """Ticks per second of a lockstep world with n responders (`broadcast`: with the agents'
    all-to-all states and their barrier)."""
    endpoint = f"tcp/127.0.0.1:{free_port()}"
    run = f"bench{n}"
    with tempfile.TemporaryDirectory() as folder:
        group = ProcessGroup(Path(folder))
        group.start("router", ["router", "--listen", endpoint])
        time.sleep(0.3)
        group.start(
            "world",
            [
                "world",
                "--connect",
                endpoint,
                "--run",
                run,
                "--clock",
                "lockstep",
                "--robots",
                str(n),
                "--log-level",
                "WARNING",
            ],
        )
        start_responders(group, endpoint, run, n, broadcast)
        try:
            return tick_rate(endpoint, run, seconds)
        finally:
            group.stop()


def tick_rate(endpoint: str, run: str, seconds: float) -> float:
    """The world's ticks per second over `seconds`, once it has passed tick 20."""
    zenoh_config.use_client_runtime()
    session = zenoh.open(zenoh_config.client_config(endpoint))
    dec = msgspec.msgpack.Decoder(WorldTruth)
    ticks: list[tuple[float, int]] = []
    sub = session.declare_subscriber(
        bus.Keys(run).truth,
        lambda s: ticks.append((time.monotonic(), dec.decode(s.payload.to_bytes()).tick)),
    )
    try:
        deadline = time.monotonic() + 60
        while (not ticks or ticks[-1][1] < 20) and time.monotonic() < deadline:
            time.sleep(0.05)
        start = len(ticks)
        time.sleep(seconds)
        window = ticks[start:]
        if len(window) < 2:
            return 0.0
        return (window[-1][1] - window[0][1]) / (window[-1][0] - window[0][0])
    finally:
        sub.undeclare()
        bus.close_quietly(session)


def main() -> None:
    if len(sys.argv) > 1 and sys.argv[1] == "responder":
        sys.exit(responder(*sys.argv[2:6]))
    parser = argparse.ArgumentParser()
    parser.add_argument("--quick", action="store_true", help="fewer sizes, shorter windows")
    args = parser.parse_args()
    sizes = (4, 20) if args.quick else (4, 20, 50)
    print("| robots | physics step (ms) | tracker, all robots (ms) | laser scans, all (ms) |")
    print("|---:|---:|---:|---:|")
    for n in sizes:
        physics, tracker, laser = per_step_costs(n, 50 if args.quick else 200)
        print(f"| {n} | {physics * 1e3:.2f} | {tracker * 1e3:.2f} | {laser * 1e3:.2f} |")
    print()
    print("| robots (HAL processes) | states | lockstep ticks/s | × real time (dt = 0.05 s) |")
    print("|---:|---|---:|---:|")
    for n in (4,) if args.quick else (4, 20):
        for broadcast in (False, True):
            rate = lockstep_rate(n, 2.0 if args.quick else 5.0, broadcast)
            label = "all-to-all, barrier" if broadcast else "none"
            print(f"| {n} | {label} | {rate:.0f} | {rate * 0.05:.1f}× |")


if __name__ == "__main__":
    main()
