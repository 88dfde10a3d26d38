"""Ground truth for real robots: the motion-capture poses (ROS 2) as the world's truth message.

With real robots there is no world server: the supervisor still judges, and the dashboard still
draws, from `WorldTruth`, which this bridge builds from the tracker's PoseStamped topics (each
robot's pose in its namespace and the object's pose) and publishes at a fixed rate on the run's
truth key. Robots are the ones whose agents announce themselves on the swarm bus; each keeps being
tracked after its agent leaves (it still stands on the floor). Overlaps are counted from the
tracked positions with a tolerance for the tracker's noise.

`smoothing` (s, default 0: raw) reports the object's position averaged over that window. The
supervisor acts on this view (`WorldTruth.tracker`, the same poses) and its goal correction
averages the object over its own stillness window, so raw poses do even with a tracker as noisy
as the simulated one (2.5 cm).

Never run it beside a world server on the same run: both publish the truth.
"""

from __future__ import annotations

import logging
import math
import threading
from collections import deque
from typing import Any

import numpy as np
import zenoh

from swarm.protocol import bus
from swarm.protocol import scarab_ros2 as ri
from swarm.protocol.messages import (
    Pose2D,
    RobotTruth,
    TrackedPose,
    TrackerView,
    WorldInfo,
    WorldTruth,
    encode,
)
from swarm.protocol.ros2 import SENSOR_QOS, Node, Subscription, resolve
from swarm.protocol.scarab_ros2 import ScarabConfig
from swarm.sim.physics import robot_gaps

log = logging.getLogger("swarm.tracker")


class TrackerBridge:
    """Tracker poses in, `WorldTruth` out at `rate` Hz (once the object has been seen)."""

    def __init__(
        self,
        session: zenoh.Session,
        keys: bus.Keys,
        config: ScarabConfig,
        info: WorldInfo,
        rate: float = 20.0,
        overlap_tolerance: float = 0.01,
        smoothing: float = 0.0,
    ) -> None:
        if not (math.isfinite(rate) and 0.5 <= rate <= 200.0):
            raise ValueError(f"tracker rate must be in [0.5, 200] Hz, got {rate}")
        if not (math.isfinite(smoothing) and 0.0 <= smoothing <= 10.0):
            raise ValueError(f"tracker smoothing must be in [0, 10] s, got {smoothing}")
        self.smoothing = smoothing
        self._object_track: deque[tuple[float, float, float]] = deque()
        self.session, self.keys, self.config, self.info = session, keys, config, info
        self.rate, self.overlap_tolerance = rate, overlap_tolerance
        self.node = Node(session, config.ros2, "/", "swarm_truth")
        self._lock = threading.Lock()
        self._poses: dict[str, tuple[float, Pose2D]] = {}
        self._object: tuple[float, Pose2D] | None = None
        self._subs: dict[str, Subscription] = {}
        self._pending: list[str] = []
        self._tick = 0
        self._object_sub = self.node.subscription(
            config.topics.object_pose,  # a relative name resolves at the root here
            ri.POSE_STAMPED,
            self._on_object,
            SENSOR_QOS,
        )

    def _on_object(self, msg: Any) -> None:
        stamp, pose = ri.pose_from_msg(msg)
        with self._lock:
            track = self._object_track
            track.append((stamp, pose.x, pose.y))
            while track[0][0] < stamp - self.smoothing:
                track.popleft()
            if len(track) > 1:
                x = sum(p[1] for p in track) / len(track)
                y = sum(p[2] for p in track) / len(track)
                pose = Pose2D(x, y, pose.theta)
            self._object = (stamp, pose)

    def _on_alive(self, sample: zenoh.Sample) -> None:
        if sample.kind == zenoh.SampleKind.PUT:
            with self._lock:
                self._pending.append(bus.Keys.robot_of(str(sample.key_expr)))

    def _track(self, robot: str) -> None:
        """Subscribe to one robot's tracker pose (not from a zenoh callback)."""
        if robot in self._subs or not robot:
            return
        topic = resolve(robot, self.config.topics.pose)  # a robot's key is its namespace

        def on_pose(msg: Any) -> None:
            stamp, pose = ri.pose_from_msg(msg)
            with self._lock:
                self._poses[robot] = (stamp, pose)

        self._subs[robot] = self.node.subscription(topic, ri.POSE_STAMPED, on_pose, SENSOR_QOS)
        log.info("tracking robot %s on %s", robot, self._subs[robot].key)

    def truth(self) -> WorldTruth | None:
        """The current truth, or None before the object has been seen."""
        with self._lock:
            if self._object is None:
                return None
            stamp, obj = self._object
            poses = dict(self._poses)
        robots = [RobotTruth(k, p.x, p.y, p.theta, 0.0, 0.0) for k, (_, p) in sorted(poses.items())]
        pos = np.array([[r.x, r.y] for r in robots]) if robots else np.zeros((0, 2))
        overlaps, min_gap = robot_gaps(pos, self.info.robot_radius, self.overlap_tolerance)
        self._tick += 1
        return WorldTruth(
            tick=self._tick,
            stamp=max([stamp, *(s for s, _ in poses.values())]),
            clock="realtime",
            robots=robots,
            object=obj,
            object_contacts=0,  # not observable by a tracker
            overlaps=overlaps,
            min_robot_gap=min(min_gap, 1e6),
            # Motion capture is both the lab's truth and what the supervisor acts on.
            tracker=TrackerView(
                object=obj, robots=[TrackedPose(r.key, r.x, r.y, r.theta) for r in robots]
            ),
        )

    def _on_info_query(self, query: zenoh.Query) -> None:
        query.reply(self.keys.world_info, encode(self.info))

    def run(self, stop: threading.Event) -> None:
        entities = [
            self.session.liveliness().declare_subscriber(
                self.keys.all_alive, self._on_alive, history=True
            ),
            self.session.declare_queryable(self.keys.world_info, self._on_info_query),
            self.session.liveliness().declare_token(self.keys.world_alive),
        ]
        warned = False
        try:
            while not stop.wait(1.0 / self.rate):
                with self._lock:
                    pending, self._pending = self._pending, []
                for robot in pending:
                    self._track(robot)
                truth = self.truth()
                if truth is None:
                    if not warned and self._tick == 0:
                        log.warning(
                            "no object pose yet on %s; no truth is published until there is one",
                            self._object_sub.key,
                        )
                        warned = True
                    continue
                self.session.put(self.keys.truth, encode(truth), **bus.qos("truth"))
        finally:
            bus.undeclare_all(*entities)
            self.node.close()
