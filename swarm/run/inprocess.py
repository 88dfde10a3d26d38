"""The in-process runner: one scenario in lockstep, without separate processes or Zenoh.

It drives the same `World`, `AgentCore` and `SupervisorCore` as a multi-process lockstep run, in
the same order, so one seed gives the same trajectory either way
(tests/integration/test_inprocess.py), at a fraction of the cost. Experiment batches use it; live
runs stay multi-process.

The order of one tick k, as in the world server's lockstep loop (swarm/world_server.py):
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

import time
from collections.abc import Callable
from typing import Any

import msgspec

from swarm.agent_core import STALE_PERIODS, AgentCore
from swarm.control.modes import Mode
from swarm.protocol import bus
from swarm.protocol.link import Links, SimLink
from swarm.protocol.messages import (
    MotorCommand,
    MotorLimits,
    RobotState,
    Task,
    encode,
)
from swarm.scenario.config import CELL_MARGIN, Scenario
from swarm.scenario.faults import FaultSchedule
from swarm.scenario.streams import Streams
from swarm.sim.floor import build_world
from swarm.sim.tick import LockstepFloor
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
    """Run `sc` to its verdict in this process, lockstep, tick for tick as the processes would.

    Args:
        sc: the run (its clock is taken as lockstep).
        trace: also return the per-tick trace (object, reference, robots).
        scans: cast the laser; off, the trajectory is the same (the caging controller does not
            read it) and the run is faster.
        max_ticks: stop after this many ticks, verdict or not.
        keys: the robots' names (default: `swarm up`'s r000, r001, ...): a robot's tracker
            noise is drawn from a stream keyed by its name, so a multi-process run is matched
            only with the names it used.
        tap: hears (key, run time, payload) of every message a multi-process run would send
            of run "run" (truth, tasks, states, commands, frames with a scan): what
            `swarm run --record` writes into a bag.

    Returns:
        The run report's results, and the trace when asked for (else None).
    """
    wall0 = time.monotonic()
    sc = sc.replace(clock="lockstep")
    params = sc.params()
    world, spawn = build_world(sc)
    names = robot_keys(sc.robots) if keys is None else list(keys)
    if len(names) != sc.robots or len(set(names)) != len(names):
        raise ValueError(f"need {sc.robots} distinct robot keys, got {names}")
    robots = {key: AgentCore(key, params) for key in names}

    wire = bus.Keys("run")
    # Any `link` but "off" runs the model, even one that impairs nothing (the tests' zero model).
    links = None
    if sc.link != "off":
        links = Links(sc.link_config(), Streams(sc.seed).rng, STALE_PERIODS * sc.dt)
    # Frames and commands through the floor's holding of the model, states and tasks through the
    # robots' (in processes, the world server's and each robot's own).
    floor = LockstepFloor(world, SimLink(links) if links is not None else None, scans=scans)
    link = SimLink(links) if links is not None else None
    announced: list[Task] = []  # tasks broadcast while judging this tick (through the link after)

    def announce(task: Task) -> None:  # the broadcast reaches every robot by a direct call
        if link is None:
            for core in robots.values():
                core.accept_task(task)
        else:
            announced.append(task)
        if tap is not None:
            tap(wire.task, world.time, encode(task))

    sup = SupervisorCore(supervisor_setup(sc), trace=trace, announce=announce)
    sup.start()
    for key, pose in zip(sorted(robots), spawn, strict=True):
        world.add_robot(key, pose)
    limits = MotorLimits(v_max=world.config.robot.v_max, w_max=world.config.robot.w_max)
    task_seq = sup.task.seq
    states: dict[str, RobotState] = {}  # the running robots' last states (the judge's view)
    faults = FaultSchedule(sc.faults)
    stopped: set[str] = set()  # robots whose agent was killed or frozen
    transport_began: float | None = None  # when every running robot was first in TRANSPORT
    # A robot uses no state from beyond its sensing radius, so on a clean link its neighbours'
    # states are handed only to robots that can use them (each cell's 3 x 3 block); a link model
    # draws per channel and `departed_obstacle_s` keeps silent robots, so both hear everyone.
    near = None
    if link is None and not params.departed_obstacle_s:
        near = NearbyStates(params.sensing_radius + CELL_MARGIN)
    while not sup.done.is_set() and (max_ticks is None or world.tick < max_ticks):
        if link is not None:  # what was broadcast before this tick's frames went out
            _deliver(link, robots, announced)
        # No barrier here (states are handed over below), so the frames name no robots to wait for.
        frames = floor.frames(expect_from=(), task_seq=task_seq)
        truth = world.truth("lockstep")
        if tap is not None:
            tap(wire.truth, truth.stamp, encode(truth))
            for key, frame in frames.items():
                if frame.scan is not None:
                    tap(wire.sensors(key), frame.stamp, encode(frame))
        sup.tick(truth, {r.key: states[r.key] for r in truth.robots if r.key in states})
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
        if link is not None:
            for kind, sender, receiver, message in link.due(world.time):
                if kind == "state":
                    robots[receiver].hear(sender, message, world.time)
                elif kind == "task":
                    robots[receiver].accept_task(message)
        else:
            states = {}  # every running robot steps every tick
        commands: dict[str, tuple[float, float]] = {}
        for key, frame in frames.items():
            if key in stopped:
                continue
            core = robots[key]
            if link is not None:  # the newest frame, maybe delayed: the realtime rules apply
                frame = msgspec.structs.replace(frame, lockstep=False)
            state, command = core.step(frame, *core.task_for(frame.task_seq))
            commands[key] = limits.saturate(*command) if command else (0.0, 0.0)
            states[key] = state
            if tap is not None:
                v, w = commands[key]
                tap(wire.state(key), frame.stamp, encode(state))
                tap(wire.cmd(key), frame.stamp, encode(MotorCommand(0, frame.tick, v, w)))
        floor.step(commands, stopped)
        if near is not None:  # each state to the robots that can use it
            for key, others in near.pairs({k: states[k] for k in commands}):
                for other in others:
                    robots[other].hear(key, states[key], truth.stamp)
        else:  # each state to every other robot, at the time it was sent
            for key in commands:
                for other, core in robots.items():
                    if other != key and (
                        link is None or link.send("state", key, other, truth.stamp, states[key])
                    ):
                        core.hear(key, states[key], truth.stamp)
    results = {**sup.results(), "runner": "inprocess", "wall_time": time.monotonic() - wall0}
    results["ticks"] = world.tick
    results["faults"] = faults.applied
    results["laser"] = scans and sc.laser
    if links is not None:  # the link model and its counts (absent: the link was off)
        results["link"] = links.report()
    return results, sup.trace


def _deliver(link: SimLink, robots: dict[str, AgentCore], tasks: list[Task]) -> None:
    """The supervisor's broadcasts to every robot through `link`, each at the time it was made
    (its stamp); those it holds come out of `link.due` later. `tasks` is emptied."""
    for task in tasks:
        for key, core in robots.items():
            if link.send("task", "supervisor", key, task.stamp, task):
                core.accept_task(task)
    tasks.clear()


class NearbyStates:
    """Which robots a state can matter to: those in the 3 x 3 block of `cell` m cells about the
    sender, cells wider than the sensing radius by a margin (`CELL_MARGIN`), so every robot
    within sensing range of the sender, now or after a period's motion, is among them."""

    def __init__(self, cell: float) -> None:
        self.cell = cell

    def pairs(self, states: dict[str, RobotState]) -> list[tuple[str, list[str]]]:
        """For each sender (in `states`' order), the others that hear it, in `states`' order."""
        at = {key: bus.Keys.cell_of(s.x, s.y, self.cell) for key, s in states.items()}
        cells: dict[tuple[int, int], list[str]] = {}
        for key, c in at.items():
            cells.setdefault(c, []).append(key)
        order = {key: i for i, key in enumerate(states)}
        out = []
        for key, (cx, cy) in at.items():
            others = [
                other
                for i in (-1, 0, 1)
                for j in (-1, 0, 1)
                for other in cells.get((cx + i, cy + j), ())
                if other != key
            ]
            out.append((key, sorted(others, key=order.__getitem__)))
        return out
