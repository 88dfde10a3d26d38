"""Spray every key a run subscribes to with hostile and broken messages.

Seven kinds, each a message the system must refuse: malformed msgpack, the wrong message type,
NaN or ±inf in a float, a huge payload, an unknown field (on an otherwise valid message pushed far
into the future, so accepting it would show), an out-of-range value, and a replay of a real
message at least `replay_age` seconds old. Never a valid new message: forging those is what access
control is for (`swarm/protocol/security.py`).
"""

from __future__ import annotations

import math
import random
import threading
import time
from collections import Counter
from typing import Any

import msgspec
import zenoh

from swarm.protocol import bus
from swarm.protocol.messages import Pose2D, encode

KINDS = ("malformed", "wrong type", "nan", "huge", "unknown field", "out of range", "replay")


def _poison(value: Any, kind: str, rng: random.Random) -> bool:
    """Set one float (nan: to NaN or ±inf) or one number (out of range) in a decoded message,
    depth first; False if there is none."""
    if isinstance(value, dict):
        for key in value:
            v = value[key]
            if kind == "nan" and isinstance(v, float):
                value[key] = rng.choice([math.nan, math.inf, -math.inf])
                return True
            if kind == "out of range" and isinstance(v, (int, float)) and not isinstance(v, bool):
                value[key] = rng.choice([-5, 2**63 - 1]) if isinstance(v, int) else 1e300
                return True
            if isinstance(v, (dict, list)) and _poison(v, kind, rng):
                return True
    elif isinstance(value, list):
        return any(_poison(v, kind, rng) for v in value)
    return False


def _bump(value: dict[str, Any]) -> None:
    """Push a message's sequence numbers far ahead (so accepting it would be visible)."""
    for key in ("seq", "tick", "judged"):
        if isinstance(value.get(key), int):
            value[key] += 1_000_000


class Fuzzer:
    """Records the run's real messages, and sprays bad ones on every key it has seen."""

    def __init__(
        self, session: zenoh.Session, keys: bus.Keys, seed: int = 0, replay_age: float = 2.0
    ) -> None:
        self.session, self.keys = session, keys
        self.rng = random.Random(seed)
        self.replay_age = replay_age
        self.sent: Counter[str] = Counter()
        self.sent_payloads: set[bytes] = set()
        self._seen: dict[str, list[tuple[float, bytes]]] = {}
        self._lock = threading.Lock()
        self._sub = session.declare_subscriber(f"{keys.root}/**", self._record)

    def _record(self, sample: zenoh.Sample) -> None:
        payload = sample.payload.to_bytes()
        with self._lock:
            if payload in self.sent_payloads:
                return
            seen = self._seen.setdefault(str(sample.key_expr), [])
            seen.append((time.monotonic(), payload))
            del seen[:-3000]  # seconds of a lockstep run's fastest keys, for replays

    def targets(self) -> list[str]:
        """Every key with real traffic, plus the control keys (only ever sprayed with junk)."""
        with self._lock:
            keys = set(self._seen)
        keys |= {self.keys.supervisor_control, self.keys.world_admin, self.keys.supervisor_ack}
        return sorted(k for k in keys if not k.endswith("/status"))

    def bad(self, key: str, kind: str) -> bytes | None:
        with self._lock:
            seen = list(self._seen.get(key, []))
        now = time.monotonic()
        if kind == "malformed":
            return self.rng.choice([b"\xc1", b"\x93\x01", bytes(self.rng.randbytes(40))])
        if kind == "wrong type":
            return encode(Pose2D(1.0, 2.0, 3.0))
        if kind == "huge":
            return b"\xc6" + (2_000_000).to_bytes(4, "big") + bytes(2_000_000)
        if kind == "replay":
            old = [p for t, p in seen if now - t >= self.replay_age]
            return self.rng.choice(old) if old else None
        if not seen:
            return None
        value = msgspec.msgpack.decode(seen[-1][1])
        if not isinstance(value, dict):
            return None
        if kind == "unknown field":
            _bump(value)
            value["zz_unknown"] = 1
        elif not _poison(value, kind, self.rng):
            return None
        return msgspec.msgpack.encode(value)

    def spray_once(self) -> None:
        for key in self.targets():
            kind = self.rng.choice(KINDS)
            payload = self.bad(key, kind)
            if payload is None:
                continue
            with self._lock:
                self.sent_payloads.add(payload)
            self.session.put(key, payload)
            self.sent[kind] += 1

    def run(self, stop: threading.Event, period: float = 0.05) -> None:
        while not stop.wait(period):
            self.spray_once()

    def close(self) -> None:
        self._sub.undeclare()
