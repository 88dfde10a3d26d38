"""The dashboard's 3-D floor: robots by mode, the object, the cage, the reference and the path,
drawn from what the bus last said (swarm/protocol/messages.py), without reading the bus itself."""

from __future__ import annotations

import math

import msgspec
import numpy as np
import viser

from swarm.control.cage import Cage
from swarm.control.modes import Mode
from swarm.control.params import ControllerParams
from swarm.control.trajectory import path_points, reference
from swarm.protocol.messages import RobotState, Task, WorldInfo, WorldTruth

MODE_COLOURS = {
    Mode.APPROACH: (240, 160, 40),  # amber
    Mode.SURROUND: (40, 120, 240),  # blue
    Mode.TRANSPORT: (30, 180, 80),  # green
}
UNKNOWN_COLOUR = (150, 150, 150)
STOPPED_COLOUR = (60, 60, 60)  # every robot while the task is aborted (the E-STOP)
DEFAULT_ROBOT_RADIUS = 0.15  # m, until the world says (its WorldInfo)


def disc_mesh(radius: float, height: float, sides: int = 24) -> tuple[np.ndarray, np.ndarray]:
    """A flat cylinder (the robot's fender) as vertices and faces."""
    a = np.linspace(0, 2 * math.pi, sides, endpoint=False)
    ring = np.c_[radius * np.cos(a), radius * np.sin(a)]
    verts = np.vstack(
        [
            np.c_[ring, np.zeros(sides)],
            np.c_[ring, np.full(sides, height)],
            [[0, 0, 0], [0, 0, height]],
        ]
    )
    bottom, top = 2 * sides, 2 * sides + 1
    faces = []
    for i in range(sides):
        j = (i + 1) % sides
        faces += [
            [i, j, sides + j],
            [i, sides + j, sides + i],
            [bottom, j, i],
            [top, sides + i, sides + j],
        ]
    return verts.astype(np.float32), np.asarray(faces, dtype=np.uint32)


def polyline_segments(points: np.ndarray, closed: bool, z: float = 0.01) -> np.ndarray:
    """(k, 2) points → (k or k−1, 2, 3) line segments for `add_line_segments`."""
    pts = np.c_[points, np.full(len(points), z)]
    ends = np.roll(pts, -1, axis=0) if closed else pts[1:]
    starts = pts if closed else pts[:-1]
    return np.stack([starts, ends], axis=1).astype(np.float32)


def circle_points(centre: np.ndarray, radius: float, k: int = 64) -> np.ndarray:
    a = np.linspace(0, 2 * math.pi, k, endpoint=False)
    return centre + radius * np.c_[np.cos(a), np.sin(a)]


class FloorScene:
    """The viser scene of one dashboard: built once, then redrawn frame by frame."""

    def __init__(self, server: viser.ViserServer) -> None:
        self.server = server
        s = server
        s.scene.set_up_direction("+z")
        s.scene.configure_environment_map(None)  # the default map washes out the mode colours
        s.scene.configure_default_lights(enabled=False)
        s.initial_camera.position = (0.0, -0.01, 6.0)
        s.initial_camera.look_at = (0.0, 0.0, 0.0)
        s.initial_camera.up = (0.0, 1.0, 0.0)
        s.scene.add_grid(
            "/floor", width=12.0, height=12.0, cell_size=0.5, plane="xy", position=(0.0, 0.0, -0.01)
        )
        s.scene.add_light_ambient("/ambient", intensity=1.0)
        s.scene.add_light_directional("/sun", intensity=1.0, position=(0.0, 0.0, 10.0))
        self._disc_radius = 0.0  # the robots' disc as drawn (the world's robot radius)
        self._robots: viser.BatchedMeshHandle | None = None
        self._robot_count = -1
        self.frames = 0

    def draw(
        self,
        truth: WorldTruth,
        task: Task | None,
        info: WorldInfo | None,
        states: dict[str, RobotState],
        path: np.ndarray | None,
        show_links: bool,
    ) -> None:
        """One frame: robots coloured by the mode they publish (dark grey: stopped by an abort),
        the object, the cage and the
        reference the task carries, the object's path so far, the i± links."""
        s = self.server.scene
        n = len(truth.robots)
        pos = np.array([[r.x, r.y, 0.0] for r in truth.robots], dtype=np.float32).reshape(-1, 3)
        stopped = task is not None and task.flag == "abort"
        colours = np.array(
            [
                STOPPED_COLOUR
                if stopped
                else MODE_COLOURS.get(Mode(states[r.key].mode), UNKNOWN_COLOUR)
                if r.key in states
                else UNKNOWN_COLOUR
                for r in truth.robots
            ],
            dtype=np.uint8,
        ).reshape(-1, 3)
        quats = np.array(
            [[math.cos(r.theta / 2), 0, 0, math.sin(r.theta / 2)] for r in truth.robots],
            dtype=np.float32,
        ).reshape(-1, 4)
        radius = info.robot_radius if info is not None else DEFAULT_ROBOT_RADIUS
        if n != self._robot_count or radius != self._disc_radius:
            self._disc_radius = radius
            if self._robots is not None:
                self._robots.remove()
                self._robots = None
            if n:
                self._robots = s.add_batched_meshes_simple(
                    "/robots",
                    *disc_mesh(radius, 0.05),
                    batched_wxyzs=quats,
                    batched_positions=pos,
                    batched_colors=colours,
                    lod="off",
                    flat_shading=True,
                )
            self._robot_count = n
        elif self._robots is not None:
            self._robots.batched_positions = pos
            self._robots.batched_wxyzs = quats
            self._robots.batched_colors = colours
        if n:
            heads = np.stack(
                [
                    pos + np.array([0.0, 0.0, 0.06]),
                    pos
                    + np.c_[
                        radius * np.cos([r.theta for r in truth.robots]),
                        radius * np.sin([r.theta for r in truth.robots]),
                        np.full(n, 0.06),
                    ],
                ],
                axis=1,
            )
            s.add_line_segments("/headings", heads.astype(np.float32), (20, 20, 20), thickness=0.02)
        obj = np.array([truth.object.x, truth.object.y])
        if info is not None:
            c, sn = math.cos(truth.object.theta), math.sin(truth.object.theta)
            rot = np.array([[c, -sn], [sn, c]])
            outline = np.asarray(info.outline) @ rot.T + obj
            s.add_line_segments(
                "/object", polyline_segments(outline, True), (200, 40, 40), thickness=0.03
            )
            if info.hole:
                hole = np.asarray(info.hole) @ rot.T + obj
                s.add_line_segments(
                    "/object_hole", polyline_segments(hole, True), (200, 40, 40), thickness=0.03
                )
        if task is not None:
            # The supervisor's cage, as the task carries it (an older supervisor's task does not:
            # then the cage of the default parameters).
            r_cage = task.cage_radius
            if r_cage is None:
                r_cage = Cage.for_object(
                    task.object.d_min,
                    task.object.d_max,
                    task.object.eps,
                    ControllerParams(),
                    task.object.enclosing_radius,
                ).radius
            c_ref, _ = reference(task.trajectory, truth.stamp)
            centre = c_ref if c_ref is not None else obj
            s.add_line_segments(
                "/cage",
                polyline_segments(circle_points(centre, r_cage), True),
                (120, 120, 255),
                thickness=0.01,
            )
            origin = (
                np.asarray(task.trajectory.origin) if task.trajectory.origin is not None else obj
            )
            ref = (
                path_points(msgspec.structs.replace(task.trajectory, origin=tuple(origin))) + origin
            )
            if len(ref) >= 2:
                s.add_line_segments(
                    "/reference", polyline_segments(ref, False), (250, 120, 200), thickness=0.015
                )
            s.add_icosphere(
                "/goal",
                radius=0.06,
                color=(250, 120, 200),
                position=(float(ref[-1][0]), float(ref[-1][1]), 0.0),
            )
        if path is not None:
            s.add_line_segments(
                "/travelled", polyline_segments(path, False), (60, 60, 60), thickness=0.01
            )
        if show_links and states:
            links = []
            for st in states.values():
                for other in (st.i_plus, st.i_minus):
                    if other in states:
                        o = states[other]
                        links.append([[st.x, st.y, 0.08], [o.x, o.y, 0.08]])
            if links:
                s.add_line_segments(
                    "/links", np.asarray(links, dtype=np.float32), (250, 200, 0), thickness=0.01
                )
        self.frames += 1
