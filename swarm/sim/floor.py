"""The floor a scenario makes and what each robot senses of it, without I/O: the world with its
object placed, the robots' start poses, the displays' description and every robot's sensor frame
of a tick. The world server (`swarm/world_server.py`) and the in-process runner both use them."""

from __future__ import annotations

import math

from swarm.protocol.messages import Pose2D, SensorFrame, WorldInfo
from swarm.scenario.config import EXPECT_RADIUS, START_GAP, Scenario
from swarm.scenario.shapes import ObjectShape
from swarm.scenario.streams import Streams
from swarm.sim.physics import RobotSpec, World, WorldConfig
from swarm.sim.sensors import SensorSpec


def world_info(shape: ObjectShape, robot_radius: float, clock: str, seed: int) -> WorldInfo:
    """The floor's static description for displays: the object's outline about its reference
    point, the robots' radius, the clock and the seed."""
    ref = shape.centre
    return WorldInfo(
        object_name=shape.name,
        outline=[(float(x), float(y)) for x, y in shape.outline - ref],
        hole=[] if shape.hole is None else [(float(x), float(y)) for x, y in shape.hole - ref],
        robot_radius=robot_radius,
        clock=clock,  # type: ignore[arg-type]
        seed=seed,
    )


def sensor_frames(
    world: World,
    *,
    with_scan: bool,
    lockstep: bool,
    expect_from: set[str],
    task_seq: int = 0,
) -> dict[str, SensorFrame]:
    """Every robot's frame for the current tick, as its HAL delivers it.

    Lockstep frames name the robots (within `EXPECT_RADIUS`, truth) whose states of the previous
    tick the agent must wait for, and the task (by seq) in force for this tick.
    """
    positions = {t.key: (t.x, t.y) for t in world.robot_truth()} if expect_from else {}
    frames = {}
    for robot in list(world.robots):
        expect: list[str] = []
        if lockstep and expect_from:
            x, y = positions[robot]
            expect = sorted(
                k
                for k in expect_from
                if k != robot
                and k in positions
                and math.hypot(positions[k][0] - x, positions[k][1] - y) <= EXPECT_RADIUS
            )
        frames[robot] = SensorFrame(
            tick=world.tick,
            stamp=world.time,
            dt=world.config.dt,
            pose=world.tracker_pose(robot),
            odom=world.odometry(robot),
            power=world.power(robot),
            object=world.object_observation(robot),
            scan=world.scan(robot) if with_scan else None,
            lockstep=lockstep,
            expect=expect,
            task_seq=task_seq,
        )
    return frames


def build_world(sc: Scenario, arena: float | None = None) -> tuple[World, list[Pose2D]]:
    """The scenario's world (object placed, no robots yet) and the robots' E1 start poses."""
    config = WorldConfig(
        dt=sc.dt,
        seed=sc.seed,
        arena=arena,
        robot=RobotSpec(watchdog_s=sc.motor_watchdog_s),
        sensors=SensorSpec(
            tracker_sigma_xy=sc.tracker_sigma_xy,
            tracker_sigma_theta=math.radians(sc.tracker_sigma_theta_deg),
            laser_beams=sc.laser_beams,
            laser=sc.laser,
        ),
    )
    world = World(config, sc.shape(), Pose2D(sc.object_x, sc.object_y, 0.0))
    spawn = initial_spawn(
        sc.robots,
        (sc.object_x, sc.object_y),
        sc.cage().radius,
        sc.spawn_inner,
        sc.spawn_outer,
        sc.seed,
        sc.params().robot_radius + sc.params().offset,
    )
    return world, spawn


def initial_spawn(
    count: int,
    centre: tuple[float, float],
    cage_radius: float,
    inner: float,
    outer: float,
    seed: int,
    element_radius: float,
) -> list[Pose2D]:
    """E1 starts: an annulus `inner`-`outer` m outside the cage, 2(r + l) + START_GAP m apart."""
    return spawn_poses(
        count,
        centre,
        cage_radius + inner,
        cage_radius + outer,
        2 * element_radius + START_GAP,
        seed,
    )


def spawn_poses(
    count: int,
    centre: tuple[float, float],
    r_inner: float,
    r_outer: float,
    min_separation: float,
    seed: int,
) -> list[Pose2D]:
    """Uniform starts in an annulus with a minimum separation and random headings (E1 setup),
    from the seed's `spawn` stream."""
    if count < 0:
        raise ValueError(f"count must be >= 0, got {count}")
    if not 0 <= r_inner < r_outer:
        raise ValueError(f"need 0 <= r_inner < r_outer, got {r_inner}, {r_outer}")
    rng = Streams(seed).rng("spawn")
    poses: list[Pose2D] = []
    for _ in range(200_000):
        if len(poses) == count:
            return poses
        rad = math.sqrt(rng.uniform(r_inner**2, r_outer**2))
        ang = rng.uniform(0, 2 * math.pi)
        x, y = centre[0] + rad * math.cos(ang), centre[1] + rad * math.sin(ang)
        if all(math.hypot(x - p.x, y - p.y) >= min_separation for p in poses):
            poses.append(Pose2D(x, y, rng.uniform(-math.pi, math.pi)))
    raise ValueError(
        f"cannot place {count} robots {min_separation} m apart in the annulus "
        f"[{r_inner}, {r_outer}] m"
    )
