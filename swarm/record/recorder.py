"""`swarm record`: the bus node that writes a live run into its bag as the run goes.

It subscribes to every key of the run (`swarm/<run>/**`), hands each sample from Zenoh's thread to
its own writer thread through a queue (no file I/O in a callback), and finishes the bag when it
stops, so `ros2 bag info` and Foxglove open it. A recorder that cannot keep up drops nothing:
the queue is unbounded, and it runs niced (`RecordOptions.nice`) so that the control's processes
come first; it logs the count of samples it wrote and the longest its queue grew.
"""

from __future__ import annotations

import logging
import queue
import threading
import time
from pathlib import Path

import zenoh

from swarm.protocol import bus
from swarm.record.bag import BagWriter, summary

log = logging.getLogger("swarm.record")


class Recorder:
    """Records run `keys.run` into the bag at `path` until `run` is stopped."""

    def __init__(
        self, session: zenoh.Session, keys: bus.Keys, path: Path, robot_radius: float = 0.15
    ) -> None:
        self.session, self.keys, self.path = session, keys, Path(path)
        self.robot_radius = robot_radius
        self._samples: queue.Queue[tuple[str, int, bytes] | None] = queue.Queue()

    def _on_sample(self, sample: zenoh.Sample) -> None:
        if sample.kind == zenoh.SampleKind.PUT:
            self._samples.put((str(sample.key_expr), time.time_ns(), bus.payload_of(sample)))

    def _ask_world_info(self) -> bool:
        """Record the world's description (its queryable's reply) as a sample of its key."""
        try:
            for reply in self.session.get(self.keys.world_info, timeout=0.5):
                if reply.ok is not None:
                    info = bus.payload_of(reply.ok)
                    self._samples.put((self.keys.world_info, time.time_ns(), info))
                    return True
        except zenoh.ZError as exc:
            log.debug("no world description yet: %s", exc)
        return False

    def run(self, stop: threading.Event) -> None:
        """Record until `stop`; the bag is complete when this returns."""
        # Subscribe first: the bag's folder appearing tells a launcher the recorder listens.
        sub = self.session.declare_subscriber(f"{self.keys.root}/**", self._on_sample)
        try:
            writer = BagWriter(self.path, self.keys.run, self.robot_radius)
        except Exception:
            bus.undeclare_all(sub)
            raise
        log.info("recording run %s into %s", self.keys.run, self.path)
        info_asked = 0.0  # the world's description is served, not sent: ask for it
        have_info = False
        backlog = 0  # the most samples waiting at once: how far a niced recorder fell behind
        try:
            while not stop.is_set() or not self._samples.empty():
                if not have_info and time.monotonic() - info_asked > 1.0:
                    info_asked = time.monotonic()
                    have_info = self._ask_world_info()
                try:
                    item = self._samples.get(timeout=0.1)
                except queue.Empty:
                    continue
                if item is not None:
                    writer.record(*item)
                    backlog = max(backlog, self._samples.qsize())
        finally:
            bus.undeclare_all(sub)
            while not self._samples.empty():
                item = self._samples.get_nowait()
                if item is not None:
                    writer.record(*item)
            writer.close()
            log.info(
                "bag %s closed (at most %d samples waited): %s", self.path, backlog, summary(writer)
            )
