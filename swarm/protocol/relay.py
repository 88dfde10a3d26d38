"""A user-space impairment relay for one TCP link between hosts (a router and its peer).

This kernel has no netem, so a lab's Wi-Fi between hosts is played by a relay in the middle:
each byte read on one side is written to the other after the link model's delay ± jitter
(`LinkSpec`, swarm/protocol/link.py), in order, and held through the radio's outages (the same
two-state Gilbert–Elliott chain as the link model's, `outage_every_s` and `outage_s`). TCP
delivers every byte it accepted, so loss shows as delay here: a Zenoh link over TCP retransmits
a lost segment, which is late, never missing. Each direction draws from its own named stream of
the relay's seed.

`StreamDelay` is the pure core (when a chunk read at `now` is written); `Relay` is the asyncio
shell around it (`swarm relay`).
"""

from __future__ import annotations

import asyncio
import logging
import math
import time
from collections import deque
from collections.abc import Callable
from dataclasses import dataclass, field

import numpy as np

from swarm.protocol.link import LinkConfig, LinkSpec, Radio

log = logging.getLogger("swarm.relay")

CHUNK = 65536  # bytes read at a time
Endpoint = tuple[str, int]


def parse_endpoint(text: str) -> Endpoint:
    """`tcp/HOST:PORT` (Zenoh's form) or `HOST:PORT` as (host, port); anything else is refused
    with what was given."""
    rest = text.removeprefix("tcp/")
    host, sep, port = rest.rpartition(":")
    if not sep or not host or not port.isdigit() or not 0 < int(port) < 65536:
        raise ValueError(f"relay: an endpoint is tcp/HOST:PORT, got {text!r}")
    return host.strip("[]"), int(port)


@dataclass
class StreamDelay:
    """When each chunk of one direction of a TCP stream is written: read at `now`, out at
    now + delay ± jitter, never before the chunk before it, and not while the radio is out."""

    spec: LinkSpec
    outage_every_s: float
    outage_s: float
    rng: np.random.Generator
    last: float = -math.inf
    held: int = 0  # chunks an outage held
    chunks: int = 0
    max_delay: float = 0.0
    _radio: Radio | None = None

    def __post_init__(self) -> None:
        if self.outage_every_s:
            self._radio = Radio(self.rng)
            self._radio.until = float(self.rng.exponential(self.outage_every_s))

    def release(self, now: float) -> float:
        """The time (same clock as `now`) at which a chunk read at `now` is written."""
        jitter = self.spec.jitter_ms * (2 * float(self.rng.random()) - 1)
        at = max(now + max(0.0, self.spec.delay_ms + jitter) / 1e3, self.last)
        radio = self._radio
        if radio is not None and radio.is_out(at, self.outage_every_s, self.outage_s):
            at = radio.until  # the radio is back: what it held goes out then
            self.held += 1
        self.last = at
        self.chunks += 1
        self.max_delay = max(self.max_delay, at - now)
        return at


@dataclass
class Relay:
    """Accepts TCP connections on `listen` and joins each to `upstream`, both directions through
    their own `StreamDelay` of `config` (its `state` spec and its outages)."""

    listen: Endpoint
    upstream: Endpoint
    config: LinkConfig
    rng: Callable[..., np.random.Generator]  # the relay's streams: Streams(seed).rng
    clock: Callable[[], float] = time.monotonic
    connections: int = 0
    delays: list[StreamDelay] = field(default_factory=list)
    bytes: int = 0

    def _delay(self, direction: str) -> StreamDelay:
        delay = StreamDelay(
            self.config.state,
            self.config.outage_every_s,
            self.config.outage_s,
            self.rng("relay", direction, str(self.connections)),
        )
        self.delays.append(delay)
        return delay

    async def serve(self, stop: asyncio.Event) -> None:
        """Serve until `stop` is set; each accepted connection is relayed until either side
        closes."""
        server = await asyncio.start_server(self._join, *self.listen)
        log.info(
            "relay %s:%d -> %s:%d, %s",
            *self.listen,
            *self.upstream,
            self.config.preset if self.config.preset != "off" else self.config.state,
        )
        async with server:
            await stop.wait()

    async def _join(self, reader: asyncio.StreamReader, writer: asyncio.StreamWriter) -> None:
        self.connections += 1
        try:
            up_reader, up_writer = await asyncio.open_connection(*self.upstream)
        except OSError as exc:
            log.warning("relay: upstream %s:%d refused: %s", *self.upstream, exc)
            writer.close()
            return
        await asyncio.gather(
            self._pump(reader, up_writer, self._delay("up")),
            self._pump(up_reader, writer, self._delay("down")),
            return_exceptions=True,
        )

    async def _pump(
        self, reader: asyncio.StreamReader, writer: asyncio.StreamWriter, delay: StreamDelay
    ) -> None:
        """Read chunks, write each at its release time, in order; close the other side at the
        end (after what is still held)."""
        queue: deque[tuple[float, bytes]] = deque()
        more = asyncio.Event()
        done = False

        async def write() -> None:
            while queue or not done:
                if not queue:
                    more.clear()
                    await more.wait()
                    continue
                at, data = queue[0]
                wait = at - self.clock()
                if wait > 0:
                    await asyncio.sleep(wait)
                queue.popleft()
                writer.write(data)
                await writer.drain()

        writing = asyncio.create_task(write())
        try:
            while data := await reader.read(CHUNK):
                self.bytes += len(data)
                queue.append((delay.release(self.clock()), data))
                more.set()
        except (ConnectionError, OSError):
            pass
        finally:
            done = True
            more.set()
            try:
                await writing
            except (ConnectionError, OSError):
                pass
            writer.close()

    def report(self) -> dict[str, object]:
        """What passed: connections, bytes, chunks, chunks an outage held, the longest delay."""
        return {
            "connections": self.connections,
            "bytes": self.bytes,
            "chunks": sum(d.chunks for d in self.delays),
            "held_by_outage": sum(d.held for d in self.delays),
            "max_delay_s": max((d.max_delay for d in self.delays), default=0.0),
        }
