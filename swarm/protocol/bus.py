"""The Zenoh bus: sessions (their configuration is `swarm/protocol/zenoh_config.py`) and validated
receiving (inboxes, freshness). The key layout, what travels on each key and its QoS are
`swarm/protocol/wire.py`; `Keys`, `robot_key` and `congestion` are re-exported here.

Topology (docs/DEPLOYMENT.md): one router per host, every other process a client of it;
multicast scouting off everywhere; loopback by default; a 1.5 s lease so a hung process's
liveliness token goes within the swarm's tolerance. Every key lives under `swarm/<run>/`, so
concurrent runs never cross.
"""

from __future__ import annotations

import contextlib
import json
import logging
import os
import signal
import threading
import time
from collections import Counter
from collections.abc import Callable, Iterator
from dataclasses import dataclass, field
from typing import Any, Generic, TypeVar, cast

import msgspec
import zenoh

from swarm.protocol.wire import Keys, congestion, qos, robot_key
from swarm.protocol.zenoh_config import (
    CLIENT_RUNTIME,
    client_config,
    router_config,
    use_client_runtime,
)

__all__ = ["Keys", "congestion", "qos", "robot_key"]  # and what is defined below

T = TypeVar("T")
log = logging.getLogger("swarm.bus")


def open_client(connect: str, role: str, wait_for_router: bool = True) -> zenoh.Session:
    """Open a client session, logging (once) while it waits for the router."""
    log.info("%s: connecting to router %s", role, connect)
    done = threading.Event()

    def warn() -> None:
        if not done.wait(2.0):
            log.warning("%s: no router reachable at %s yet; waiting for one", role, connect)

    threading.Thread(target=warn, daemon=True).start()
    use_client_runtime()
    try:
        return zenoh.open(client_config(connect, wait_for_router))
    finally:
        done.set()


@contextlib.contextmanager
def role_session(connect: str, role: str) -> Iterator[tuple[zenoh.Session, threading.Event]]:
    """A process role's life: SIGINT/SIGTERM set the returned event, the client session is opened
    (waiting for a router) and always closed on the way out (the exit-hang trap)."""
    stop = threading.Event()
    install_stop_handlers(stop)
    session = open_client(connect, role)
    try:
        yield session, stop
    finally:
        close_quietly(session)


def run_router(
    listen: str | list[str] | None,
    connect: list[str] | None = None,
    file: str | os.PathLike[str] | None = None,
) -> int:
    """Run a Zenoh router in this process until SIGINT/SIGTERM (`router_config`'s arguments)."""
    stop = threading.Event()
    install_stop_handlers(stop)
    if os.environ.get("ZENOH_RUNTIME") == CLIENT_RUNTIME:
        del os.environ["ZENOH_RUNTIME"]  # inherited from a client parent (swarm up), not chosen
    config = router_config(listen, connect, file)
    endpoints = json.loads(config.get_json("listen/endpoints"))
    with zenoh.open(config) as session:
        log.info("router %s listening on %s", session.zid(), endpoints)
        print(f"router listening on {endpoints}", flush=True)
        stop.wait()
    return 0


def install_stop_handlers(stop: threading.Event) -> None:
    """Turn SIGINT and SIGTERM into `stop.set()`, so sessions close cleanly (the exit-hang trap)."""

    def handler(signum: int, frame: object) -> None:
        stop.set()

    signal.signal(signal.SIGINT, handler)
    signal.signal(signal.SIGTERM, handler)


def undeclare_all(*entities: Any) -> None:
    """Undeclare publishers, subscribers, queryables and tokens; one already gone with its
    session (or its router) is logged at debug level and the rest still go."""
    for entity in entities:
        try:
            entity.undeclare()
        except Exception as exc:
            log.debug("undeclare failed: %s", exc)


def close_quietly(session: zenoh.Session, *entities: Any) -> None:
    """Undeclare entities, then close the session; a close that times out under load is logged."""
    undeclare_all(*entities)
    close = cast(Callable[[], None], session.close)  # zenoh's stub leaves it untyped
    try:
        close()
    except Exception as exc:
        log.warning("session close failed: %s", exc)


@dataclass
class Inbox(Generic[T]):
    """Decode and validate incoming payloads of one type; count and log (rate-limited) rejects.

    A rejected message is never applied: `decode` returns None and the reason is counted under
    "<what> <reason>", and logged at most once per `interval` seconds per key expression and
    reason.
    """

    kind: type[T]
    role: str
    interval: float = 5.0
    rejected: Counter[str] = field(default_factory=Counter)
    _decoder: msgspec.msgpack.Decoder[T] = field(init=False)
    _last_log: dict[tuple[str, str], float] = field(default_factory=dict)
    _lock: threading.Lock = field(default_factory=threading.Lock)

    def __post_init__(self) -> None:
        self._decoder = msgspec.msgpack.Decoder(self.kind)

    def decode(self, key_expr: str, payload: bytes) -> T | None:
        if len(payload) > 1_000_000:
            self.reject(key_expr, "payload too large", f"{len(payload)} bytes")
            return None
        try:
            return self._decoder.decode(payload)
        except msgspec.ValidationError as exc:
            self.reject(key_expr, "invalid", str(exc))
        except msgspec.DecodeError as exc:
            self.reject(key_expr, "malformed", str(exc))
        return None

    def reject_stale(self, key_expr: str, why: str) -> None:
        """Count and log a message `Freshness` did not believe, under its verdict's first word
        (stale, held)."""
        self.reject(key_expr, why.split(":")[0], why)

    def reject(self, key_expr: str, reason: str, detail: str = "") -> None:
        name = self.kind.__name__
        with self._lock:
            self.rejected[f"{name} {reason}"] += 1
            now = time.monotonic()
            last = self._last_log.get((key_expr, reason), -1e9)
            if now - last < self.interval:
                return
            self._last_log[(key_expr, reason)] = now
            total = sum(self.rejected.values())
        log.warning(
            "%s: dropped %s on %s (%s%s); %d rejected so far",
            self.role,
            name,
            key_expr,
            reason,
            f": {detail}" if detail else "",
            total,
        )


def payload_of(sample: zenoh.Sample) -> bytes:
    return sample.payload.to_bytes()


@dataclass
class Freshness:
    """Which messages on one key are news: one rule for every counter a receiver orders by
    (sequence numbers, ticks, stamps).

    A message is news when its publisher is the one believed so far and its counter moved ahead
    by at most `window` (or stayed put, with `repeats`, for re-broadcasts). Anything else is held,
    not believed: a jump beyond the window, or a message from another publisher (a restarted
    process, or a forger), becomes the newest only once the same publisher confirms it with a
    second message within the window of the first. So one forged message with a huge counter
    never takes a key over. Publishers name themselves by Zenoh's source info (`source_of`,
    `named`); until one does (query replies carry none, nor does the in-process runner) the
    window alone decides.
    """

    window: float
    repeats: bool = False
    last: float | None = None
    source: str | None = None
    _held: tuple[str | None, float] | None = None

    def check(self, counter: float, source: str | None = None) -> str | None:
        """None if the message is news (its counter is now the newest); otherwise why not."""
        if self.last is None:
            self.last, self.source = counter, source
            return None
        if source == self.source or self.source is None:
            if self._ahead(self.last, counter):
                # While no publisher has named itself the window alone decides; the first one
                # that names itself then holds the key.
                self.last, self.source, self._held = counter, source, None
                return None
        held = self._held
        # Only a publisher that names itself takes a named key over: replays and forgeries sent
        # without source info never confirm one another.
        named = source is not None or self.source is None
        if named and held is not None and held[0] == source and self._ahead(held[1], counter):
            self.last, self.source, self._held = counter, source, None
            return None
        if source == self.source and counter <= self.last:
            return f"stale: {counter:g} after {self.last:g}"
        self._held = (source, counter)
        if source == self.source:
            return (
                f"held: {counter:g} jumps ahead of {self.last:g} by more than {self.window:g}; "
                "believed once its publisher confirms it"
            )
        return f"held: {counter:g} from another publisher; believed once it confirms it"

    def forget(self) -> None:
        """The publisher is gone (its liveliness token went): the next one starts fresh."""
        self.last, self.source, self._held = None, None, None

    def _ahead(self, base: float, counter: float) -> bool:
        step = counter - base
        return 0 < step <= self.window or (self.repeats and step == 0)


# How far each kind's counter may move ahead between two messages of one publisher before the
# jump must be confirmed (`Freshness`), and whether a repeat is news (re-broadcasts).
FRESHNESS: dict[str, tuple[float, bool]] = {
    "RobotState": (100_000, False),  # seq, one per control period: 83 min at 20 Hz
    "MotorCommand": (100_000, False),  # seq, one per command
    "Task": (1_000, True),  # seq, one per change; re-broadcast every second
    "SupervisorAck": (100_000, True),  # the tick judged; re-sent every second in lockstep
    "TaskStatus": (600.0, True),  # simulated time
}


def freshness(kind: str) -> Freshness:
    """A new `Freshness` for one key carrying messages of `kind` (a name in FRESHNESS)."""
    window, repeats = FRESHNESS[kind]
    return Freshness(window, repeats)


class FreshnessBook:
    """A `Freshness` per key (a robot's, say) for messages of one kind."""

    def __init__(self, kind: str) -> None:
        self.kind = kind
        self._by_key: dict[str, Freshness] = {}

    def check(self, key: str, counter: float, source: str | None = None) -> str | None:
        """`Freshness.check` for `key`'s messages."""
        fresh = self._by_key.get(key)
        if fresh is None:
            fresh = self._by_key[key] = freshness(self.kind)
        return fresh.check(counter, source)

    def forget(self, key: str) -> None:
        """`key`'s publisher is gone: the next one starts fresh."""
        self._by_key.pop(key, None)


def named(publisher: zenoh.Publisher, sn: int) -> zenoh.SourceInfo:
    """Source info naming `publisher` (its Zenoh entity) for a message with sequence number sn.
    Zenoh's field is 32 bits wide; receivers order by the message's own counter, not by it."""
    return zenoh.SourceInfo(publisher.id, sn & 0xFFFF_FFFF)


def source_of(sample: zenoh.Sample) -> str | None:
    """The publishing entity a sample names (Zenoh's source info), if its sender set one."""
    info = sample.source_info
    return None if info is None else str(info.source_id)
