"""`swarm replay BAG`: a recorded run played back onto the bus, sample by sample as it was sent,
so a dashboard (or any subscriber) sees the run as it saw it live.

Only the raw channel (`/swarm/bus`) is read: every sample goes out on its own key, under the run id
of the recording or the one given, at the recorded pace times `speed`, from `start` seconds in.
The player takes orders on the run's `replay/control` key (pause, play, one tick forward, go to a
time: the dashboard's replay panel sends them) and says where it is on `replay/position`.
"""

from __future__ import annotations

import bisect
import logging
import queue
import threading
import time
from pathlib import Path

import msgspec
import zenoh
from rosbags.rosbag2 import Reader

from swarm.protocol import bus
from swarm.protocol.messages import ReplayControl, ReplayPosition, encode
from swarm.record.bag import BUS_SAMPLE, RAW_TOPIC, typestore

log = logging.getLogger("swarm.replay")
POSITION_PERIOD_S = 0.2


def samples(bag: Path) -> list[tuple[int, str, bytes]]:
    """Every raw sample of a bag: (log time in ns, key, payload), in time order."""
    store = typestore()
    out = []
    with Reader(bag) as reader:
        connections = [c for c in reader.connections if c.topic == RAW_TOPIC]
        if not connections:
            raise ValueError(f"{bag}: no {RAW_TOPIC} channel (not a swarm recording?)")
        for _, t_ns, raw in reader.messages(connections=connections):
            msg = store.deserialize_cdr(raw, BUS_SAMPLE)
            out.append((t_ns, msg.key, bytes(msg.payload)))
    out.sort(key=lambda s: s[0])
    return out


class Player:
    """The samples of one recording and a cursor in them; `run` plays them onto the bus."""

    def __init__(
        self,
        session: zenoh.Session,
        rows: list[tuple[int, str, bytes]],
        run: str | None = None,
        speed: float = 1.0,
    ) -> None:
        if not rows:
            raise ValueError("a recording without samples")
        if not speed >= 0:
            raise ValueError(f"speed must be >= 0, got {speed}")
        self.session, self.speed = session, speed
        self.t0 = rows[0][0]
        self.times = [(t - self.t0) / 1e9 for t, _, _ in rows]
        recorded_run = rows[0][1].split("/")[1]
        self.run_id = run or recorded_run
        self.keys = bus.Keys(self.run_id)
        self.rows = [(key.split("/", 2)[2], payload) for _, key, payload in rows]
        self.duration = self.times[-1]
        self.cursor = 0
        self.playing = True
        self.orders: queue.Queue[ReplayControl] = queue.Queue()
        self._inbox = bus.Inbox(ReplayControl, "replay")
        self._truth_rest = "world/truth"
        self._served = {"world/info": self.keys.world_info, "task": self.keys.task}

    def seek(self, t: float) -> None:
        """Go to `t` s into the recording (the next sample at or after it)."""
        self.cursor = bisect.bisect_left(self.times, max(0.0, t))

    def _send(self, i: int) -> None:
        rest, payload = self.rows[i]
        self.session.put(
            f"{self.keys.root}/{rest}", payload, congestion_control=bus.congestion(True)
        )

    def _step(self) -> None:
        """Send samples up to and including the next truth: one tick of the floor."""
        while self.cursor < len(self.rows):
            rest = self.rows[self.cursor][0]
            self._send(self.cursor)
            self.cursor += 1
            if rest == self._truth_rest:
                return

    def _latest(self, rest: str) -> bytes | None:
        """The last sample of `rest` sent so far (else the recording's first): what the world's
        or the supervisor's queryable would have answered at this point of the run."""
        first = None
        for i, (r, payload) in enumerate(self.rows):
            if r != rest:
                continue
            if i >= self.cursor:
                return payload if first is None else first
            first = payload
        return first

    def _on_query(self, query: zenoh.Query) -> None:
        rest = str(query.key_expr)[len(self.keys.root) + 1 :]
        payload = self._latest(rest)
        if payload is not None:
            query.reply(str(query.key_expr), payload)

    def _on_control(self, sample: zenoh.Sample) -> None:
        order = self._inbox.decode(str(sample.key_expr), bus.payload_of(sample))
        if order is not None:
            self.orders.put(order)

    def _obey(self, order: ReplayControl) -> None:
        if order.action == "pause":
            self.playing = False
        elif order.action == "play":
            self.playing = True
        elif order.action == "step":
            self.playing = False
            self._step()
        elif order.action == "seek" and order.t is not None:
            self.seek(order.t)
        log.info("replay: %s at %.2f s", order.action, self.position())

    def position(self) -> float:
        return self.times[min(self.cursor, len(self.times) - 1)]

    def run(self, stop: threading.Event, exit_at_end: bool = True) -> int:
        """Play until the end (or `stop`); with `exit_at_end` False, wait for orders there."""
        sub = self.session.declare_subscriber(self.keys.replay_control, self._on_control)
        pos_pub = self.session.declare_publisher(self.keys.replay_position)
        served = [self.session.declare_queryable(k, self._on_query) for k in self._served.values()]
        sent_at = time.monotonic()
        last_position = 0.0
        clock_origin: tuple[float, float] | None = None  # (wall, recording time) of the pace
        try:
            while not stop.is_set():
                try:
                    order = self.orders.get_nowait()
                except queue.Empty:
                    order = None
                if order is not None:
                    self._obey(order)
                    clock_origin = None
                now = time.monotonic()
                if now - last_position >= POSITION_PERIOD_S:
                    pos = ReplayPosition(
                        t=self.position(),
                        duration=self.duration,
                        playing=self.playing,
                        speed=self.speed,
                    )
                    pos_pub.put(encode(pos))
                    last_position = now
                at_end = self.cursor >= len(self.rows)
                if at_end and exit_at_end:
                    break
                if not self.playing or at_end:
                    stop.wait(0.05)
                    continue
                if clock_origin is None:
                    clock_origin = (now, self.times[self.cursor])
                due = self.times[self.cursor]
                if self.speed > 0:
                    wait = clock_origin[0] + (due - clock_origin[1]) / self.speed - now
                    if wait > 0:
                        stop.wait(min(wait, 0.05))
                        continue
                self._send(self.cursor)
                self.cursor += 1
                sent_at = now
        finally:
            bus.undeclare_all(sub, pos_pub, *served)
        log.info(
            "replay of run %s stopped at %.2f s (last sample %.1f s ago)",
            self.run_id,
            self.position(),
            time.monotonic() - sent_at,
        )
        return 0


def replay(
    session: zenoh.Session,
    bag: Path,
    run: str | None,
    speed: float = 1.0,
    start: float = 0.0,
    stop: threading.Event | None = None,
    exit_at_end: bool = True,
) -> int:
    """Play the bag (onto run `run` if given, else the recording's) from `start` s in."""
    if not start >= 0:
        raise ValueError(f"--from must be >= 0, got {start}")
    player = Player(session, samples(bag), run, speed)
    player.seek(start)
    log.info("replaying %s (%.1f s) as run %s at %gx", bag, player.duration, player.run_id, speed)
    return player.run(stop or threading.Event(), exit_at_end)


def order(session: zenoh.Session, run: str, action: str, t: float | None = None) -> None:
    """Send one order to a running replay of `run` (scripts and tests; the dashboard has its own
    panel)."""
    seq = time.time_ns() // 1000 % 2**31
    msg = msgspec.convert({"seq": seq, "action": action, "t": t}, ReplayControl)
    session.put(bus.Keys(run).replay_control, encode(msg))
