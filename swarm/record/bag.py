"""A run as a rosbag2 bag (MCAP storage): every bus message as it was sent, on raw channels a replay
is exact from, and beside them the standard ROS 2 messages robotics tools read.

`BagWriter.record(key, wall_ns, payload)` takes one bus sample; it writes the raw sample at once
and, for the kinds of message tools understand, their ROS 2 form:

- `/tf` (tf2_msgs/TFMessage): map → each robot (its true axle pose) and map → object, per truth;
- `/object/pose`, `/robots/<key>/pose` (geometry_msgs/PoseStamped) from the truth;
- `/robots/<key>/cmd_vel` (geometry_msgs/Twist): each robot's commanded (v, ω);
- `/robots/<key>/scan` (sensor_msgs/LaserScan) when the world simulates the laser;
- `/swarm/markers` (visualization_msgs/MarkerArray): robots coloured by mode, the caging circle
  about the reference, the reference path and its goal, the i± links;
- `/swarm/task`, `/swarm/status` (std_msgs/String, JSON), and `/swarm/tracking` (a
  geometry_msgs/PointStamped: x the tracking error, y the number of robots in TRANSPORT) to plot;
- `/swarm/bus` (swarm_msgs/BusSample: key, payload): every sample, bytes as sent.

Header stamps are the run's clock (the truth's `stamp`); the bag's log time is when the sample
was heard, so `ros2 bag play` paces a realtime run as it ran and a lockstep run as fast as the
recorder heard it. Messages are written as they come, never held whole.
"""

from __future__ import annotations

import functools
import json
import math
from collections.abc import Callable
from pathlib import Path
from typing import Any

import msgspec
import numpy as np
from rosbags.interfaces import Nodetype
from rosbags.rosbag2 import StoragePlugin, Writer
from rosbags.typesys import Stores, get_types_from_msg, get_typestore

from swarm.control.trajectory import path_points, reference
from swarm.protocol.messages import (
    MotorCommand,
    RobotState,
    SensorFrame,
    Task,
    TaskStatus,
    WorldTruth,
)

BUS_SAMPLE = "swarm_msgs/msg/BusSample"
BUS_SAMPLE_DEF = "string key\nuint8[] payload\n"
RAW_TOPIC = "/swarm/bus"
MODE_RGBA = {  # the dashboard's colours: APPROACH amber, SURROUND blue, TRANSPORT green
    0: (1.0, 0.7, 0.1, 1.0),
    1: (0.2, 0.45, 1.0, 1.0),
    2: (0.15, 0.75, 0.3, 1.0),
}
UNKNOWN_RGBA = (0.6, 0.6, 0.6, 1.0)
BASE_DEFAULTS = {"string": "", "bool": False}


def typestore() -> Any:
    """Jazzy's message definitions and the project's own BusSample."""
    store = get_typestore(Stores.ROS2_JAZZY)
    store.register(get_types_from_msg(BUS_SAMPLE_DEF, BUS_SAMPLE))
    return store


class Messages:
    """rosbags message objects with every field not given at its zero value, so a Marker is
    written as one line instead of twenty. Each type's defaults are planned once: the recorder
    builds thousands of messages a second."""

    def __init__(self, store: Any) -> None:
        self.store = store
        self._plans: dict[str, tuple[Any, list[tuple[str, Callable[[], Any]]]]] = {}

    def __call__(self, msgtype: str, **given: Any) -> Any:
        plan = self._plans.get(msgtype) or self._plan(msgtype)
        cls, fields = plan
        return cls(**{name: given[name] if name in given else zero() for name, zero in fields})

    def _plan(self, msgtype: str) -> tuple[Any, list[tuple[str, Callable[[], Any]]]]:
        _, defs = self.store.fielddefs[msgtype]
        fields: list[tuple[str, Callable[[], Any]]] = []
        for name, (kind, detail) in defs:
            if kind == Nodetype.NAME:
                fields.append((name, functools.partial(self, detail)))
            elif kind == Nodetype.BASE:
                fields.append((name, functools.partial(_same, BASE_DEFAULTS.get(detail[0], 0))))
            else:  # arrays and sequences
                inner, size = detail
                if inner[0] == Nodetype.BASE and inner[1][0] not in BASE_DEFAULTS:
                    zeros = functools.partial(np.zeros, size, dtype=_dtype(inner[1][0]))
                    fields.append((name, zeros))
                else:
                    fields.append((name, functools.partial(self._many, inner[1], size)))
        plan = (self.store.types[msgtype], fields)
        self._plans[msgtype] = plan
        return plan

    def _many(self, msgtype: str, size: int) -> list[Any]:
        return [self(msgtype) for _ in range(size)]

    def stamp(self, t: float) -> Any:
        sec = math.floor(t)
        return self("builtin_interfaces/msg/Time", sec=int(sec), nanosec=int((t - sec) * 1e9))

    def header(self, t: float, frame: str = "map") -> Any:
        return self("std_msgs/msg/Header", stamp=self.stamp(t), frame_id=frame)

    def point(self, x: float, y: float, z: float = 0.0) -> Any:
        return self("geometry_msgs/msg/Point", x=float(x), y=float(y), z=float(z))

    def yaw(self, theta: float) -> Any:
        return self("geometry_msgs/msg/Quaternion", z=math.sin(theta / 2), w=math.cos(theta / 2))

    def pose(self, t: float, x: float, y: float, theta: float) -> Any:
        body = self(
            "geometry_msgs/msg/Pose", position=self.point(x, y), orientation=self.yaw(theta)
        )
        return self("geometry_msgs/msg/PoseStamped", header=self.header(t), pose=body)

    def colour(self, rgba: tuple[float, float, float, float]) -> Any:
        return self("std_msgs/msg/ColorRGBA", r=rgba[0], g=rgba[1], b=rgba[2], a=rgba[3])


def _same(value: Any) -> Any:
    return value


def bus_sample_cdr(key: str, payload: bytes) -> bytes:
    """A BusSample (`BUS_SAMPLE_DEF`) as little-endian CDR, written by hand: every sample of a
    run goes through here, and the generic serializer costs several times as much."""
    name = key.encode() + b"\0"
    head = _CDR_LE + len(name).to_bytes(4, "little") + name
    pad = -(len(head) - len(_CDR_LE)) % 4  # the sequence's length is 4-aligned
    return head + b"\0" * pad + len(payload).to_bytes(4, "little") + payload


_CDR_LE = b"\x00\x01\x00\x00"  # the encapsulation header: CDR, little-endian


def _dtype(base: str) -> Any:
    return {
        "uint8": np.uint8,
        "int8": np.int8,
        "int32": np.int32,
        "uint32": np.uint32,
        "float32": np.float32,
        "float64": np.float64,
        "int64": np.int64,
        "uint64": np.uint64,
        "int16": np.int16,
        "uint16": np.uint16,
    }.get(base, np.float64)


class BagWriter:
    """One run's bag, written as the samples arrive. `run` is the run id whose keys it reads."""

    def __init__(self, path: Path, run: str, robot_radius: float = 0.15) -> None:
        self.path = Path(path)
        self.root = f"swarm/{run}/"
        self.robot_radius = robot_radius
        self.store = typestore()
        self.msg = Messages(self.store)
        self.writer = Writer(self.path, version=9, storage_plugin=StoragePlugin.MCAP)
        self.writer.open()
        self._connections: dict[str, Any] = {}
        self.counts: dict[str, int] = {}
        self._decoders = {
            kind: msgspec.msgpack.Decoder(cls)
            for kind, cls in (
                ("world/truth", WorldTruth),
                ("state", RobotState),
                ("cmd", MotorCommand),
                ("sensors", SensorFrame),
                ("task", Task),
                ("status", TaskStatus),
            )
        }
        self.states: dict[str, RobotState] = {}
        self.task: Task | None = None
        self.closed = False

    # --- writing -------------------------------------------------------------------------------

    def _write(self, topic: str, msgtype: str, wall_ns: int, message: Any) -> None:
        self._write_cdr(topic, msgtype, wall_ns, bytes(self.store.serialize_cdr(message, msgtype)))

    def _write_cdr(self, topic: str, msgtype: str, wall_ns: int, data: bytes) -> None:
        conn = self._connections.get(topic)
        if conn is None:
            conn = self.writer.add_connection(topic, msgtype, typestore=self.store)
            self._connections[topic] = conn
        self.writer.write(conn, wall_ns, data)
        self.counts[topic] = self.counts.get(topic, 0) + 1

    def record(self, key: str, wall_ns: int, payload: bytes) -> None:
        """One bus sample of this run: raw always, and its ROS 2 form when it has one. A payload
        that does not decode is kept raw only (the bus's own checks reject it elsewhere)."""
        if not key.startswith(self.root) or key.startswith(f"{self.root}replay/"):
            return  # another run's, or a replay's own traffic
        self._write_cdr(RAW_TOPIC, BUS_SAMPLE, wall_ns, bus_sample_cdr(key, payload))
        rest = key[len(self.root) :]  # as in swarm/protocol/bus.py's Keys
        parts = rest.split("/")
        kind = parts[2] if parts[0] == "robot" and len(parts) >= 3 else rest
        decoder = self._decoders.get(kind)
        if decoder is None:
            return
        try:
            value = decoder.decode(payload)
        except msgspec.DecodeError:
            return
        robot = parts[1] if parts[0] == "robot" else ""
        if isinstance(value, WorldTruth):
            self._truth(value, wall_ns)
        elif isinstance(value, RobotState):
            self.states[robot] = value
        elif isinstance(value, MotorCommand):
            twist = self.msg(
                "geometry_msgs/msg/Twist",
                linear=self.msg("geometry_msgs/msg/Vector3", x=value.v),
                angular=self.msg("geometry_msgs/msg/Vector3", z=value.w),
            )
            self._write(f"/robots/{robot}/cmd_vel", "geometry_msgs/msg/Twist", wall_ns, twist)
        elif isinstance(value, SensorFrame) and value.scan is not None:
            scan = value.scan
            laser = self.msg(
                "sensor_msgs/msg/LaserScan",
                header=self.msg.header(scan.stamp, f"{robot}/laser"),
                angle_min=scan.angle_min,
                angle_max=scan.angle_max,
                angle_increment=scan.angle_increment,
                range_min=scan.range_min,
                range_max=scan.range_max,
                ranges=np.asarray(scan.ranges, dtype=np.float32),
            )
            self._write(f"/robots/{robot}/scan", "sensor_msgs/msg/LaserScan", wall_ns, laser)
        elif isinstance(value, Task):
            self.task = value
            self._string("/swarm/task", wall_ns, msgspec.json.encode(value).decode())
        elif isinstance(value, TaskStatus):
            self._string("/swarm/status", wall_ns, msgspec.json.encode(value).decode())
            err = value.tracking_error
            point = self.msg(
                "geometry_msgs/msg/PointStamped",
                header=self.msg.header(value.stamp),
                point=self.msg.point(
                    math.nan if err is None else err, float(value.modes.get("TRANSPORT", 0))
                ),
            )
            self._write("/swarm/tracking", "geometry_msgs/msg/PointStamped", wall_ns, point)

    def _string(self, topic: str, wall_ns: int, text: str) -> None:
        self._write(
            topic, "std_msgs/msg/String", wall_ns, self.msg("std_msgs/msg/String", data=text)
        )

    def _truth(self, truth: WorldTruth, wall_ns: int) -> None:
        m, t = self.msg, truth.stamp

        def transform(child: str, x: float, y: float, theta: float) -> Any:
            return m(
                "geometry_msgs/msg/TransformStamped",
                header=m.header(t),
                child_frame_id=child,
                transform=m(
                    "geometry_msgs/msg/Transform",
                    translation=m("geometry_msgs/msg/Vector3", x=x, y=y),
                    rotation=m.yaw(theta),
                ),
            )

        o = truth.object
        frames = [transform("object", o.x, o.y, o.theta)]
        frames += [transform(r.key, r.x, r.y, r.theta) for r in truth.robots]
        self._write(
            "/tf", "tf2_msgs/msg/TFMessage", wall_ns, m("tf2_msgs/msg/TFMessage", transforms=frames)
        )
        self._write(
            "/object/pose", "geometry_msgs/msg/PoseStamped", wall_ns, m.pose(t, o.x, o.y, o.theta)
        )
        for r in truth.robots:
            self._write(
                f"/robots/{r.key}/pose",
                "geometry_msgs/msg/PoseStamped",
                wall_ns,
                m.pose(t, r.x, r.y, r.theta),
            )
        self._write(
            "/swarm/markers", "visualization_msgs/msg/MarkerArray", wall_ns, self._markers(truth)
        )

    def _markers(self, truth: WorldTruth) -> Any:
        """The dashboard's scene as markers: a disc per robot (its mode's colour), the caging
        circle about the reference, the path, the goal and the i± links."""
        m, t = self.msg, truth.stamp
        header = m.header(t)
        markers = []
        for i, r in enumerate(sorted(truth.robots, key=lambda r: r.key)):
            state = self.states.get(r.key)
            rgba = MODE_RGBA.get(state.mode, UNKNOWN_RGBA) if state else UNKNOWN_RGBA
            markers.append(
                m(
                    "visualization_msgs/msg/Marker",
                    header=header,
                    ns="robots",
                    id=i,
                    type=3,  # CYLINDER
                    pose=m.pose(t, r.x, r.y, r.theta).pose,
                    scale=m(
                        "geometry_msgs/msg/Vector3",
                        x=2 * self.robot_radius,
                        y=2 * self.robot_radius,
                        z=0.1,
                    ),
                    color=m.colour(rgba),
                )
            )
        task = self.task
        if task is not None:
            centre, _ = reference(task.trajectory, t)
            c = centre if centre is not None else np.array([truth.object.x, truth.object.y])
            if task.cage_radius is not None:
                angles = np.linspace(0.0, 2 * math.pi, 49)
                circle = [
                    m.point(
                        c[0] + task.cage_radius * math.cos(a), c[1] + task.cage_radius * math.sin(a)
                    )
                    for a in angles
                ]
                markers.append(self._line("cage", 0, header, circle, (0.47, 0.47, 1.0, 1.0), 4))
            origin = task.trajectory.origin
            if origin is not None:
                path = path_points(task.trajectory) + np.asarray(origin)
                line = [m.point(x, y) for x, y in path[:: max(1, len(path) // 200)]]
                markers.append(self._line("path", 0, header, line, (0.2, 0.2, 0.2, 1.0), 4))
                goal = path[-1]
                markers.append(
                    m(
                        "visualization_msgs/msg/Marker",
                        header=header,
                        ns="goal",
                        type=2,  # SPHERE
                        pose=m.pose(t, goal[0], goal[1], 0.0).pose,
                        scale=m("geometry_msgs/msg/Vector3", x=0.1, y=0.1, z=0.1),
                        color=m.colour((0.85, 0.15, 0.15, 1.0)),
                    )
                )
        by_key = {r.key: r for r in truth.robots}
        links = []
        for key, state in sorted(self.states.items()):
            for other in (state.i_plus, state.i_minus):
                if key in by_key and other in by_key:
                    a, b = by_key[key], by_key[other]
                    links += [m.point(a.x, a.y, 0.05), m.point(b.x, b.y, 0.05)]
        if links:
            markers.append(self._line("links", 0, header, links, (0.5, 0.5, 0.5, 0.8), 5))
        return m("visualization_msgs/msg/MarkerArray", markers=markers)

    def _line(
        self,
        ns: str,
        i: int,
        header: Any,
        points: list[Any],
        rgba: tuple[float, float, float, float],
        kind: int,
    ) -> Any:
        m = self.msg
        return m(
            "visualization_msgs/msg/Marker",
            header=header,
            ns=ns,
            id=i,
            type=kind,  # 4 LINE_STRIP, 5 LINE_LIST
            pose=m("geometry_msgs/msg/Pose", orientation=m.yaw(0.0)),
            scale=m("geometry_msgs/msg/Vector3", x=0.02),
            color=m.colour(rgba),
            points=points,
        )

    def close(self) -> None:
        """Finish the bag (its metadata.yaml); safe to call twice."""
        if not self.closed:
            self.closed = True
            self.writer.close()


def summary(writer: BagWriter) -> str:
    """One line per topic with its message count, for the recorder's log."""
    return json.dumps(dict(sorted(writer.counts.items())))
