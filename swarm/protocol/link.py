"""The link model: what a lab's Wi-Fi does to the swarm's messages, in one place for every runner.

Per message kind (`LINK_KINDS`) a `LinkSpec` gives a delay with uniform jitter, an independent
loss and a bandwidth cap at the receiving radio; `LinkConfig` adds burst outages of each robot's
radio (a two-state Gilbert–Elliott chain in time: a radio is out for `outage_s` on average, every
`outage_every_s` on average, and loses everything it would send or receive meanwhile). Named
presets (`PRESETS`) give a lab's usual conditions; a scenario's `link` key names one and may
override any field.

`Links` is the pure core: asked to `send` one message from one endpoint to another at a time, it
says when it arrives, or that it is lost, and counts both. Each directed channel (kind, sender,
receiver) draws from its own "link" stream of the run's seed (swarm/scenario/streams.py, handed
in as `rng`), so a message's
fate depends on nothing but its channel's history; channels are FIFO, as a Zenoh link over TCP
is: a message never overtakes the one sent before it. Endpoints in `WIRED` (the world server,
the supervisor) sit on the lab's wired network and have no outages.

Motor commands travel inside a real robot (agent to motor board), so the presets leave the
`command` kind clean; it exists for the simulated HAL, whose motors are the world server's.
"""

from __future__ import annotations

import heapq
import logging
import math
import threading
import time
from collections.abc import Callable
from dataclasses import dataclass, field
from typing import Any

import msgspec
import numpy as np

log = logging.getLogger("swarm.link")

# A run's named random streams (`swarm.scenario.streams.Streams.rng`): purpose, then key parts.
StreamFactory = Callable[..., np.random.Generator]

LINK_KINDS = ("state", "sensors", "task", "command")
WIRED = frozenset({"world", "supervisor"})
MAX_QUEUE_S = 1.0  # a message that would wait longer than this for a capped radio is dropped
MAX_DELAY_MS = 10_000.0


class LinkSpec(msgspec.Struct, frozen=True, forbid_unknown_fields=True):
    """One kind of message's link: delay_ms ± jitter_ms (uniform, never below 0), loss (the
    probability a message is lost), bandwidth_kbps (the receiving radio's capacity for this
    kind; 0: unlimited)."""

    delay_ms: float = 0.0
    jitter_ms: float = 0.0
    loss: float = 0.0
    bandwidth_kbps: float = 0.0

    @property
    def clean(self) -> bool:
        return not (self.delay_ms or self.jitter_ms or self.loss or self.bandwidth_kbps)

    def check(self, where: str) -> None:
        """Refuse a value out of range, naming `where` (the key) and the range."""
        ranges = {
            "delay_ms": (0.0, MAX_DELAY_MS, "[0, 10000] ms"),
            "jitter_ms": (0.0, MAX_DELAY_MS, "[0, 10000] ms"),
            "loss": (0.0, 1.0, "[0, 1)"),
            "bandwidth_kbps": (0.0, math.inf, ">= 0 kbit/s (0: unlimited)"),
        }
        for name, (lo, hi, text) in ranges.items():
            value = getattr(self, name)
            ok = math.isfinite(value) and lo <= value <= hi and (name != "loss" or value < 1.0)
            if not ok:
                raise ValueError(f"{where}.{name} must be in {text}, got {value}")


class LinkConfig(msgspec.Struct, frozen=True, forbid_unknown_fields=True):
    """The whole link model: a spec per kind and the radios' outages."""

    state: LinkSpec = LinkSpec()  # robot → robot: neighbours' published states
    sensors: LinkSpec = LinkSpec()  # world → robot: the tracker's frames (pose, object)
    task: LinkSpec = LinkSpec()  # supervisor → robot: the broadcast task
    command: LinkSpec = LinkSpec()  # robot → world: motor commands of the simulated HAL
    outage_every_s: float = 0.0  # mean time between a radio's outages (0: no outages)
    outage_s: float = 0.0  # mean length of an outage
    preset: str = "off"  # the preset this was made from (for the report)

    def spec(self, kind: str) -> LinkSpec:
        spec: LinkSpec = getattr(self, kind)
        return spec

    @property
    def clean(self) -> bool:
        """No kind is impaired and no radio goes out: every message arrives at once."""
        return all(self.spec(k).clean for k in LINK_KINDS) and not self.outage_every_s

    def check(self, where: str = "link") -> None:
        for kind in LINK_KINDS:
            self.spec(kind).check(f"{where}.{kind}")
        for name in ("outage_every_s", "outage_s"):
            value = getattr(self, name)
            if not (math.isfinite(value) and value >= 0):
                raise ValueError(f"{where}.{name} must be a number of seconds >= 0, got {value}")
        if bool(self.outage_every_s) != bool(self.outage_s):
            raise ValueError(
                f"{where}: outage_every_s and outage_s go together (both > 0, or both 0), got "
                f"{self.outage_every_s} and {self.outage_s}"
            )


def _wireless(spec: LinkSpec, name: str, every: float = 0.0, length: float = 0.0) -> LinkConfig:
    """A preset: `spec` on the kinds a robot's Wi-Fi carries (not its motor commands, which stay
    on board)."""
    return LinkConfig(spec, spec, spec, outage_every_s=every, outage_s=length, preset=name)


PRESETS: dict[str, LinkConfig] = {
    "off": LinkConfig(),
    "wifi-lab": _wireless(LinkSpec(20.0, 10.0, 0.005), "wifi-lab"),
    "wifi-busy": _wireless(LinkSpec(100.0, 30.0, 0.10), "wifi-busy"),
    "wifi-bad": _wireless(LinkSpec(200.0, 50.0, 0.30), "wifi-bad", every=30.0, length=2.0),
}


def parse_link(raw: Any, where: str = "scenario: link") -> LinkConfig:
    """A scenario's `link`: a preset's name, or a table with an optional `preset` and overrides
    of any of its fields (`state = {delay_ms = 50}` changes only that field of the preset's)."""
    if isinstance(raw, LinkConfig):
        raw.check(where)
        return raw
    if isinstance(raw, str):
        raw = {"preset": raw}
    if not isinstance(raw, dict):
        raise ValueError(f"{where} must be a preset name or a table, got {raw!r}")
    name = raw.get("preset", "off")
    if name not in PRESETS:
        raise ValueError(f"{where}.preset must be one of {', '.join(PRESETS)}, got {name!r}")
    base = PRESETS[name]
    values: dict[str, Any] = msgspec.to_builtins(base)
    for key, value in raw.items():
        if key in LINK_KINDS:
            if not isinstance(value, dict):
                raise ValueError(f"{where}.{key} must be a table, got {value!r}")
            values[key] = {**values[key], **value}
        else:
            values[key] = value
    try:
        config = msgspec.convert(values, LinkConfig)
    except msgspec.ValidationError as exc:
        raise ValueError(f"{where}: {exc}") from None
    config.check(where)
    return config


@dataclass
class _Channel:
    rng: np.random.Generator
    last_arrival: float = -math.inf


@dataclass
class Radio:
    """A robot radio's outages: alternating up and out intervals drawn as time goes on."""

    rng: np.random.Generator
    out: bool = False
    until: float = 0.0  # the current interval ends here

    def is_out(self, now: float, every: float, length: float) -> bool:
        while now >= self.until:
            self.out = not self.out
            self.until += float(self.rng.exponential(length if self.out else every))
        return self.out


@dataclass
class KindCounts:
    sent: int = 0
    delivered: int = 0
    lost: int = 0  # to the kind's loss
    outage: int = 0  # a radio was out
    queue: int = 0  # waited longer than MAX_QUEUE_S for the capped radio
    late: int = 0  # delivered, but older than `late_after` on arrival

    def as_dict(self) -> dict[str, int]:
        return dict(self.__dict__)


@dataclass
class Links:
    """The link model of one run: when each message arrives, or that it does not."""

    config: LinkConfig
    rng: StreamFactory  # the run's streams: Streams(seed).rng
    late_after: float  # seconds: a message older than this on arrival counts as late
    counts: dict[str, KindCounts] = field(default_factory=dict)
    _channels: dict[tuple[str, str, str], _Channel] = field(default_factory=dict)
    _radios: dict[str, Radio] = field(default_factory=dict)
    _free_at: dict[tuple[str, str], float] = field(default_factory=dict)

    def __post_init__(self) -> None:
        self.counts = {k: KindCounts() for k in LINK_KINDS}

    def send(
        self, kind: str, sender: str, receiver: str, now: float, size: int = 0
    ) -> float | None:
        """The arrival time of a message of `size` bytes sent at `now`, or None if it is lost."""
        spec = self.config.spec(kind)
        counts = self.counts[kind]
        counts.sent += 1
        channel = self._channels.get((kind, sender, receiver))
        if channel is None:
            channel = _Channel(self.rng("link", kind, sender, receiver))
            self._channels[(kind, sender, receiver)] = channel
        u_loss, u_jitter = channel.rng.random(2)  # both drawn always: the stream stays aligned
        if self.config.outage_every_s and (self._out(sender, now) or self._out(receiver, now)):
            counts.outage += 1
            return None
        if u_loss < spec.loss:
            counts.lost += 1
            return None
        start = now
        if spec.bandwidth_kbps:
            start = max(now, self._free_at.get((kind, receiver), now))
            if start - now > MAX_QUEUE_S:
                counts.queue += 1
                return None
            start += size * 8 / (spec.bandwidth_kbps * 1e3)
            self._free_at[(kind, receiver)] = start
        delay = max(0.0, spec.delay_ms + spec.jitter_ms * (2 * u_jitter - 1)) / 1e3
        arrival = max(start + delay, channel.last_arrival)
        channel.last_arrival = arrival
        counts.delivered += 1
        if arrival - now > self.late_after:
            counts.late += 1
        return arrival

    def _out(self, endpoint: str, now: float) -> bool:
        if endpoint in WIRED:
            return False
        radio = self._radios.get(endpoint)
        if radio is None:
            radio = Radio(self.rng("link", "outage", endpoint))
            radio.until = float(radio.rng.exponential(self.config.outage_every_s))
            self._radios[endpoint] = radio
        return radio.is_out(now, self.config.outage_every_s, self.config.outage_s)

    def report(self) -> dict[str, Any]:
        """The model and, per kind, what was sent, delivered, lost (by cause) and late."""
        return link_report(self.config, self.late_after, [self.totals()])

    def totals(self) -> dict[str, int]:
        """The counts as flat totals, "<kind> <count>" (what a robot's state carries)."""
        return {
            f"{kind} {name}": value
            for kind, c in self.counts.items()
            if c.sent
            for name, value in c.as_dict().items()
        }


def link_report(
    config: LinkConfig, late_after: float, totals: list[dict[str, int]]
) -> dict[str, Any]:
    """The run report's `link`: the model and the counts per kind, added up over `totals`
    (`Links.totals` of every process that ran the model)."""
    counts: dict[str, dict[str, int]] = {}
    for flat in totals:
        for key, value in flat.items():
            kind, _, name = key.partition(" ")
            per_kind = counts.setdefault(kind, KindCounts().as_dict())
            per_kind[name] = per_kind.get(name, 0) + value
    return {
        "model": msgspec.to_builtins(config),
        "late_after_s": late_after,
        "counts": {k: counts[k] for k in LINK_KINDS if k in counts},
    }


class DelayLine:
    """Runs each callable it is given at its due time (`time.monotonic()`), in due order, on its
    own thread: the link model's delays in a live process."""

    def __init__(self, name: str) -> None:
        self._heap: list[tuple[float, int, Callable[[], None]]] = []
        self._cond = threading.Condition()
        self._order = 0
        self._closed = False
        self._thread = threading.Thread(target=self._run, name=name, daemon=True)
        self._thread.start()

    def put(self, at: float, call: Callable[[], None]) -> None:
        with self._cond:
            self._order += 1
            heapq.heappush(self._heap, (at, self._order, call))
            self._cond.notify()

    def close(self) -> None:
        with self._cond:
            self._closed = True
            self._cond.notify()
        self._thread.join(timeout=2.0)

    def _run(self) -> None:
        while True:
            with self._cond:
                while not self._closed and (not self._heap or self._heap[0][0] > time.monotonic()):
                    wait = self._heap[0][0] - time.monotonic() if self._heap else None
                    self._cond.wait(wait)
                if self._closed:
                    return
                _, _, call = heapq.heappop(self._heap)
            try:
                call()
            except Exception:
                log.exception("a delayed message's delivery failed")


class SimLink:
    """The link model in simulated time, for lockstep runs: a message `send` says arrives later
    is held until `due` is asked at a time at or after its arrival (the first tick there).

    Held messages come out in the order (arrival, kind, sender, order sent), which depends on
    nothing but the messages themselves: the in-process runner, which holds every robot's, and
    a robot's own process, which holds its own, hand each robot the same messages at the same
    ticks in the same order."""

    def __init__(self, links: Links) -> None:
        self.links = links
        self._held: list[tuple[float, str, str, int, str, Any]] = []
        self._order = 0

    def send(
        self, kind: str, sender: str, receiver: str, now: float, message: Any, size: int = 0
    ) -> bool:
        """True if `message`, sent at `now`, arrives at once; False if it is lost or held."""
        at = self.links.send(kind, sender, receiver, now, size)
        if at is None:
            return False
        if at <= now:
            return True
        self._order += 1
        heapq.heappush(self._held, (at, kind, sender, self._order, receiver, message))
        return False

    def due(self, now: float) -> list[tuple[str, str, str, Any]]:
        """The held messages that have arrived by `now`: (kind, sender, receiver, message)."""
        out = []
        while self._held and self._held[0][0] <= now:
            _, kind, sender, _, receiver, message = heapq.heappop(self._held)
            out.append((kind, sender, receiver, message))
        return out
