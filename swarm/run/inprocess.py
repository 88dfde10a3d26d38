"""The in-process runner: one scenario in lockstep, without separate processes or Zenoh.

It drives the same `World`, `AgentCore` and `SupervisorCore` as a multi-process lockstep run, in
the same order, so one seed gives the same trajectory either way
(tests/integration/test_inprocess.py), at a fraction of the cost. Experiment batches use it; live
runs stay multi-process.

The order of one tick k, as in the world server's lockstep loop (swarm/sim/server.py):
  1. the world's frames for tick k (each names the task in force: the one after judging k − 1);
  2. the supervisor judges the truth of tick k by the robots' states of tick k − 1;
  3. every robot steps on its frame, with neighbours' states of tick k − 1;
  4. the robots' states are delivered to every other robot; the world applies the commands and
     steps.
Between 2 and 3 the scenario's faults that are due are applied (swarm/scenario/faults.py): a
killed or frozen robot steps no more, publishes nothing and its motors stop (the watchdog); a
kill also takes its liveliness token away, so every other robot forgets it at once.

With a link model (the scenario's `link`, swarm/protocol/link.py) every task, frame, state and
command goes through it: what it loses never arrives, and what it delays arrives at the first
tick at or after its arrival time, before the robots step (a command: before the world steps). A
robot steps on the newest frame that has reached it, and on none in a tick where none did (its
motors keep the last command that reached them, for at most the motors' watchdog). With
`link = "off"`, nothing of this runs.
"""

from __future__ import annotations

import heapq
import time
from collections.abc import Callable
from dataclasses import replace
from typing import Any

import msgspec

from swarm.control.modes import Mode
from swarm.protocol import bus
from swarm.protocol.link import Links
from swarm.protocol.messages import (
    MotorCommand,
    MotorLimits,
    RobotState,
    SensorFrame,
    Task,
    encode,
)
from swarm.robot.core import STALE_PERIODS, AgentCore
from swarm.scenario.config import Scenario
from swarm.scenario.faults import FaultSchedule
from swarm.scenario.streams import Streams
from swarm.sim.floor import build_world, sensor_frames
from swarm.sim.physics import WATCHDOG_S
from swarm.supervisor.core import SupervisorCore
from swarm.supervisor.setup import supervisor_setup


def robot_keys(count: int) -> list[str]:
    """The bus keys `swarm up` gives its robots (r000, r001, ...)."""
    return [bus.robot_key(i) for i in range(count)]


def run_inprocess(
    sc: Scenario,
    *,
    trace: bool = False,
    scans: bool = True,
    max_ticks: int | None = None,
    keys: list[str] | None = None,
    tap: Callable[[str, float, bytes], None] | None = None,
) -> tuple[dict[str, Any], list[dict[str, Any]] | None]:
    """Run `sc` to its verdict; returns (the run report's results, the trace if asked for).

    `scans=False` skips the laser (the caging controller does not read it; the trajectory is
    the same). `keys` names the robots (default: `swarm up`'s r000, r001, ...): a robot's
    tracker noise is drawn from a stream keyed by its name, so a multi-process run is matched
    only with the names it used. `tap` hears (key, run time, payload) of every message a
    multi-process run would send of run "run" (truth, tasks, states, commands, frames with a
    scan): what `swarm run --record` writes into a bag.
    """
    wall0 = time.monotonic()
    sc = replace(sc, clock="lockstep")
    params = sc.params()
    world, spawn = build_world(sc)
    names = robot_keys(sc.robots) if keys is None else list(keys)
    if len(names) != sc.robots or len(set(names)) != len(names):
        raise ValueError(f"need {sc.robots} distinct robot keys, got {names}")
    robots = {key: AgentCore(key, params) for key in names}

    wire = bus.Keys("run")
    link = sc.link_config()
    # Any `link` but "off" runs the model, even one that impairs nothing (the tests' zero model).
    links = None if sc.link == "off" else Links(link, Streams(sc.seed).rng, STALE_PERIODS * sc.dt)
    # Messages in flight: (arrival, order sent, kind, receiver, sender, message).
    pending: list[tuple[float, int, str, str, str, Any]] = []

    def send(kind: str, sender: str, receiver: str, message: Any) -> bool:
        """Through the link model: True if `message` arrives now; False if it is lost or on
        its way (then in `pending`)."""
        assert links is not None
        size = len(encode(message)) if link.spec(kind).bandwidth_kbps else 0
        at = links.send(kind, sender, receiver, world.time, size)
        if at is None:
            return False
        if at <= world.time:
            return True
        heapq.heappush(pending, (at, links.counts[kind].sent, kind, receiver, sender, message))
        return False

    def announce(task: Task) -> None:  # the broadcast reaches every robot by a direct call
        for key, core in robots.items():
            if links is None or send("task", "supervisor", key, task):
                core.accept_task(task)
        if tap is not None:
            tap(wire.task, world.time, encode(task))

    sup = SupervisorCore(**supervisor_setup(sc), trace=trace, announce=announce)
    sup.start()
    for key, pose in zip(sorted(robots), spawn, strict=True):
        world.add_robot(key, pose)
    limits = MotorLimits(v_max=world.config.robot.v_max, w_max=world.config.robot.w_max)
    task_seq = sup.task.seq
    last_scan = -1e9
    states: dict[str, RobotState] = {}  # the running robots' last states (the judge's view)
    faults = FaultSchedule(sc.faults)
    stopped: set[str] = set()  # robots whose agent was killed or frozen
    commanded: dict[str, float] = {}  # when a robot's last command reached its motors
    transport_began: float | None = None  # when every running robot was first in TRANSPORT
    while not sup.done.is_set() and (max_ticks is None or world.tick < max_ticks):
        with_scan = scans and world.config.sensors.scan_due(world.time, last_scan)
        if with_scan:
            last_scan = world.time
        # No barrier here (states are handed over below), so the frames name no robots to wait for.
        frames = sensor_frames(
            world, with_scan=with_scan, lockstep=True, expect_from=set(), task_seq=task_seq
        )
        truth = world.truth("lockstep")
        if tap is not None:
            tap(wire.truth, truth.stamp, encode(truth))
            for key, frame in frames.items():
                if frame.scan is not None:
                    tap(wire.sensors(key), frame.stamp, encode(frame))
        sup.judge(truth, {r.key: states[r.key] for r in truth.robots if r.key in states})
        task_seq = sup.task.seq  # in force from the next tick on
        if transport_began is None and states:
            if all(st.mode == Mode.TRANSPORT for st in states.values()):
                transport_began = world.time
        for fault in faults.due(world.time, transport_began):
            key = names[fault.robot]
            stopped.add(key)
            if fault.kind == "kill":
                for core in robots.values():
                    core.forget(key)
            if fault.body == "removed":
                world.remove_robot(key)
                frames.pop(key, None)
            faults.record(fault, key, world.time)
            states.pop(key, None)
        commands: list[tuple[str, float, float]] = []  # reached the world this tick
        stepped: list[str] = []  # robots that stepped this tick (a frame reached them)
        if links is not None:
            frames = _through_links(frames, send)
            while pending and pending[0][0] <= world.time:
                _, _, kind, receiver, sender, message = heapq.heappop(pending)
                if kind == "state":
                    robots[receiver].hear(sender, message, world.time)
                elif kind == "task":
                    robots[receiver].accept_task(message)
                elif kind == "sensors":
                    if receiver not in frames or frames[receiver].tick < message.tick:
                        frames[receiver] = message
                elif kind == "command":
                    commands.append((sender, message[0], message[1]))
        if links is None:
            states = {}  # every running robot steps every tick
        for key, frame in frames.items():
            if key in stopped:
                world.set_command(key, 0.0, 0.0)
                continue
            if key not in world.robots:
                continue  # a frame in flight to a robot since taken off the floor
            core = robots[key]
            state, command = core.step(frame, *core.task_for(frame.task_seq))
            stepped.append(key)
            v, w = limits.saturate(*command) if command else (0.0, 0.0)
            if links is None or send("command", key, "world", (v, w)):
                commands.append((key, v, w))
            states[key] = state
            if tap is not None:
                tap(wire.state(key), frame.stamp, encode(state))
                tap(wire.cmd(key), frame.stamp, encode(MotorCommand(0, frame.tick, v, w)))
        for key, v, w in commands:
            if key in world.robots and key not in stopped:
                world.set_command(key, v, w)
                commanded[key] = world.time
        if links is not None:  # the motors' watchdog, as the world server's in real time
            for key in world.robots:
                if world.time - commanded.get(key, world.time) > WATCHDOG_S:
                    world.set_command(key, 0.0, 0.0)
        for key in stepped:
            state = states[key]
            for other, core in robots.items():
                if other != key and (links is None or send("state", key, other, state)):
                    core.hear(key, state, world.time)
        world.step()
    results = {**sup.results(), "runner": "inprocess", "wall_time": time.monotonic() - wall0}
    results["ticks"] = world.tick
    results["faults"] = faults.applied
    results["laser"] = scans and sc.laser
    if links is not None:  # the link model and its counts (absent: the link was off)
        results["link"] = links.report()
    return results, sup.trace


def _through_links(
    frames: dict[str, SensorFrame], send: Callable[[str, str, str, Any], bool]
) -> dict[str, SensorFrame]:
    """This tick's frames that reach their robots at once; the others are lost or in flight.
    Each is marked realtime: a delayed frame is older than the neighbours' states that are in,
    which the lockstep rule of `AgentCore.neighbours` would set aside."""
    out = {}
    for key, frame in frames.items():
        frame = msgspec.structs.replace(frame, lockstep=False)
        if send("sensors", "world", key, frame):
            out[key] = frame
    return out
