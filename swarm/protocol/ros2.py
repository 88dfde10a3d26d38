"""ROS 2 spoken directly over Zenoh: no ROS installation, no bridge process.

Two key layouts, chosen by `Ros2Layout.style`:

- ``rmw_zenoh`` (ROS 2 nodes running `rmw_zenoh_cpp`, Jazzy and later): a topic's key is
  ``<domain_id>/<topic without its leading slash>/<DDS type name>/<RIHS01 type hash>``; each
  sample carries the attachment rmw_zenoh expects (sequence number, source time stamp, source GID)
  and every node, publisher and subscription has a liveliness token under ``@ros2_lv/<domain_id>/``,
  which is how `ros2 topic list` on the robot's side sees us. We publish with the exact type hash
  and subscribe with a wildcard in its place, so a peer on another distribution still reaches us
  (a mismatching hash is logged once per key).
- ``bridge`` (robots on a DDS middleware behind `zenoh-bridge-ros2dds`): the key is the topic name
  without its leading slash, the payload the same CDR, no attachment; the bridge owns discovery.

Payloads are CDR with the little-endian encapsulation header, serialized by `rosbags` from its
message definitions; type hashes are REP 2011's RIHS01, computed by `rosbags` from the same
definitions.
"""

from __future__ import annotations

import functools
import hashlib
import itertools
import logging
import threading
import time
from collections.abc import Callable
from dataclasses import dataclass
from typing import Any, Literal

import zenoh
import zenoh.ext
from rosbags.typesys import Stores, get_typestore

from swarm.protocol import bus

log = logging.getLogger("swarm.ros2")

ADMIN_SPACE = "@ros2_lv"
GID_SIZE = 16
DISTRIBUTIONS = {
    "humble": Stores.ROS2_HUMBLE,
    "jazzy": Stores.ROS2_JAZZY,
    "kilted": Stores.ROS2_KILTED,
    "rolling": Stores.LATEST,
}
# rmw_zenoh on Humble predates REP 2011: its keys and tokens carry this placeholder for the hash.
HUMBLE_TYPE_HASH = "TypeHashNotSupported"

Style = Literal["rmw_zenoh", "bridge"]
AttachmentLayout = Literal["positional", "labelled"]
ATTACHMENT_POSITIONAL_SIZE = 8 + 8 + 1 + GID_SIZE  # two int64, the GID's length byte, the GID


@dataclass(frozen=True)
class Qos:
    """The QoS a topic is declared with (rmw enum values; only what rmw_zenoh puts in tokens)."""

    reliability: Literal["reliable", "best_effort"] = "reliable"
    depth: int = 10

    def token_chunk(self) -> str:
        """rmw_zenoh's QoS chunk: components equal to its defaults (reliable, volatile, keep last,
        infinite deadline, lifespan and lease, automatic liveliness) are left empty."""
        reliability = "" if self.reliability == "reliable" else "2"  # RMW_QOS_POLICY_*_BEST_EFFORT
        return f"{reliability}::,{self.depth}:,:,:,,"


SENSOR_QOS = Qos("best_effort", 5)  # rclcpp's SensorDataQoS
COMMAND_QOS = Qos("reliable", 10)


@dataclass(frozen=True)
class Ros2Layout:
    """Where a ROS 2 graph lives on Zenoh: its key layout, domain and message distribution."""

    style: Style = "rmw_zenoh"
    domain_id: int = 0
    distribution: str = "jazzy"
    # The per-sample attachment rmw_zenoh reads (`Attachment`): "positional" since its
    # 2025-04 change (Jazzy 0.2.4 on, Kilted, Rolling), "labelled" before it (Jazzy 0.2.0-0.2.3).
    attachment: AttachmentLayout = "positional"

    def __post_init__(self) -> None:
        if self.style not in ("rmw_zenoh", "bridge"):
            raise ValueError(f"ROS 2 layout style must be rmw_zenoh or bridge, got {self.style!r}")
        if self.attachment not in ("positional", "labelled"):
            raise ValueError(
                f"ROS 2 attachment must be positional or labelled, got {self.attachment!r}"
            )
        if not 0 <= self.domain_id <= 232:
            raise ValueError(f"ROS domain id must be in [0, 232], got {self.domain_id}")
        if self.distribution not in DISTRIBUTIONS:
            raise ValueError(
                f"ROS 2 distribution must be one of {sorted(DISTRIBUTIONS)}, "
                f"got {self.distribution!r}"
            )

    def topic_key(self, topic: str, msgtype: str, type_hash: str | None = None) -> str:
        """The Zenoh key of `topic` (a fully qualified name). `type_hash` None gives the wildcard
        a subscriber uses."""
        name = check_topic(topic).strip("/")
        if self.style == "bridge":
            return name
        return f"{self.domain_id}/{name}/{dds_type_name(msgtype)}/{type_hash or '*'}"


def check_topic(topic: str) -> str:
    """A fully qualified ROS 2 topic name, or a ValueError saying what is wrong with it."""
    if not topic.startswith("/") or topic.endswith("/") or "//" in topic:
        raise ValueError(f"topic {topic!r} must be fully qualified: /name or /namespace/name")
    for part in topic[1:].split("/"):
        if not part.replace("_", "a").isalnum() or part[0].isdigit():
            raise ValueError(f"topic {topic!r}: {part!r} is not a valid ROS 2 name token")
    return topic


def resolve(namespace: str, name: str) -> str:
    """A topic name resolved against a node namespace, as rcl does (absolute names stay)."""
    if name.startswith("/"):
        return check_topic(name)
    ns = "/" + namespace.strip("/") if namespace.strip("/") else ""
    return check_topic(f"{ns}/{name}")


def dds_type_name(msgtype: str) -> str:
    """`geometry_msgs/msg/Twist` → `geometry_msgs::msg::dds_::Twist_` (rosidl's DDS mangling)."""
    package, kind, name = msgtype.split("/")
    return f"{package}::{kind}::dds_::{name}_"


def mangle(name: str) -> str:
    """rmw_zenoh's liveliness mangling: every '/' becomes '%'."""
    return name.replace("/", "%")


@functools.cache
def typestore(distribution: str = "jazzy") -> Any:
    return get_typestore(DISTRIBUTIONS[distribution])


@functools.cache
def type_hash(msgtype: str, distribution: str = "jazzy") -> str:
    """REP 2011's RIHS01 hash of a message type, from its definition in `distribution` (Humble,
    which has no type hashes: rmw_zenoh's placeholder)."""
    if distribution == "humble":
        typestore(distribution).types[msgtype]  # an unknown type still fails here
        return HUMBLE_TYPE_HASH
    return str(typestore(distribution).hash_rihs01(msgtype))


def serialize(message: Any, msgtype: str, distribution: str = "jazzy") -> bytes:
    """CDR bytes (little-endian encapsulation header first) of a rosbags message object."""
    return bytes(typestore(distribution).serialize_cdr(message, msgtype))


def deserialize(payload: bytes, msgtype: str, distribution: str = "jazzy") -> Any:
    return typestore(distribution).deserialize_cdr(payload, msgtype)


def message(msgtype: str, distribution: str = "jazzy", **fields: Any) -> Any:
    """A rosbags message object of `msgtype`."""
    return typestore(distribution).types[msgtype](**fields)


# --- rmw_zenoh's per-sample attachment ---------------------------------------------------------


@dataclass(frozen=True)
class Attachment:
    """rmw_zenoh's per-sample attachment: int64 sequence number (from 1), int64 source time
    stamp (ns since the UNIX epoch), the publisher's 16-byte GID, zenoh-ext serialized. Two
    layouts since rmw_zenoh moved to Zenoh 1.0: "labelled", each field after its name as a
    string ("sequence_number", "source_timestamp", "source_gid"; Jazzy up to 0.2.3), and
    "positional", the three fields alone (33 bytes; rmw_zenoh's change of 2025-04, in Jazzy
    0.2.4 on, Kilted and Rolling). Before Zenoh 1.0 (rmw_zenoh of 2024) it was a bytes map with
    the numbers as decimal strings, on a Zenoh that 1.x cannot talk to: such a robot needs a
    bridge (docs/DEPLOYMENT.md)."""

    sequence_number: int
    source_timestamp: int
    source_gid: bytes

    def encode(self, layout: AttachmentLayout = "positional") -> bytes:
        if len(self.source_gid) != GID_SIZE:
            raise ValueError(f"source GID must be {GID_SIZE} bytes, got {len(self.source_gid)}")
        seq, stamp = zenoh.ext.Int64(self.sequence_number), zenoh.ext.Int64(self.source_timestamp)
        if layout == "labelled":
            fields: tuple[Any, ...] = (
                *("sequence_number", seq), *("source_timestamp", stamp),
                *("source_gid", self.source_gid),
            )  # fmt: skip
        else:
            fields = (seq, stamp, self.source_gid)
        return bytes(zenoh.ext.z_serialize(fields).to_bytes())

    @classmethod
    def decode(cls, data: bytes) -> Attachment:
        """Either layout (what each distribution sends); raises ValueError on anything else."""
        try:
            if len(data) == ATTACHMENT_POSITIONAL_SIZE:
                seq, stamp, gid = zenoh.ext.z_deserialize(
                    tuple[zenoh.ext.Int64, zenoh.ext.Int64, bytes], zenoh.ZBytes(data)
                )
            else:
                names = zenoh.ext.z_deserialize(
                    tuple[str, zenoh.ext.Int64, str, zenoh.ext.Int64, str, bytes],
                    zenoh.ZBytes(data),
                )
                if names[0::2] != ("sequence_number", "source_timestamp", "source_gid"):
                    raise ValueError(f"unknown attachment labels {names[0::2]}")
                seq, stamp, gid = names[1::2]
        except Exception as exc:
            raise ValueError(f"malformed rmw_zenoh attachment ({len(data)} bytes): {exc}") from exc
        if len(gid) != GID_SIZE:
            raise ValueError(f"attachment GID has {len(gid)} bytes, expected {GID_SIZE}")
        return cls(int(seq), int(stamp), bytes(gid))


# --- liveliness tokens -------------------------------------------------------------------------


def node_token(layout: Ros2Layout, zid: str, node_id: int, namespace: str, node: str) -> str:
    """`@ros2_lv/<domain>/<zid>/<nid>/<nid>/NN/<enclave>/<namespace>/<node>`."""
    return (
        f"{ADMIN_SPACE}/{layout.domain_id}/{zid}/{node_id}/{node_id}/NN/%/"
        f"{mangle(_namespace(namespace))}/{node}"
    )


def entity_token(
    layout: Ros2Layout,
    zid: str,
    node_id: int,
    entity_id: int,
    kind: Literal["MP", "MS"],
    namespace: str,
    node: str,
    topic: str,
    msgtype: str,
    qos: Qos,
) -> str:
    """A publisher's (MP) or subscription's (MS) token: the node's chunks, then topic, DDS type
    name, type hash and QoS."""
    return (
        f"{ADMIN_SPACE}/{layout.domain_id}/{zid}/{node_id}/{entity_id}/{kind}/%/"
        f"{mangle(_namespace(namespace))}/{node}/{mangle(topic)}/{dds_type_name(msgtype)}/"
        f"{type_hash(msgtype, layout.distribution)}/{qos.token_chunk()}"
    )


def _namespace(namespace: str) -> str:
    return "/" + namespace.strip("/")


# --- a node ------------------------------------------------------------------------------------


class Publisher:
    """One ROS 2 publisher: CDR payload, rmw_zenoh attachment (in that layout)."""

    def __init__(self, node: Node, topic: str, msgtype: str, qos: Qos) -> None:
        self.topic, self.msgtype, self.node = topic, msgtype, node
        layout = node.layout
        self.key = layout.topic_key(topic, msgtype, type_hash(msgtype, layout.distribution))
        self._pub = node.session.declare_publisher(
            self.key,
            congestion_control=zenoh.CongestionControl.DROP,
            priority=zenoh.Priority.INTERACTIVE_HIGH,
            express=True,
        )
        self._seq = itertools.count(1)
        self._token, self.gid = node.announce("MP", topic, msgtype, qos)

    def publish(self, msg: Any) -> None:
        payload = serialize(msg, self.msgtype, self.node.layout.distribution)
        if self.node.layout.style == "bridge":
            self._pub.put(payload)
            return
        attachment = Attachment(next(self._seq), time.time_ns(), self.gid).encode(
            self.node.layout.attachment
        )
        self._pub.put(payload, attachment=attachment)

    def close(self) -> None:
        for entity in (self._pub, self._token):
            if entity is not None:
                bus.undeclare_all(entity)


class Subscription:
    """One ROS 2 subscription: decoded messages to `callback`, bad ones counted and logged."""

    def __init__(
        self,
        node: Node,
        topic: str,
        msgtype: str,
        callback: Callable[[Any], None],
        qos: Qos,
    ) -> None:
        self.topic, self.msgtype, self.node, self.callback = topic, msgtype, node, callback
        layout = node.layout
        self.key = layout.topic_key(topic, msgtype)
        self.expected_hash = type_hash(msgtype, layout.distribution)
        self.received = 0
        self.rejected = 0
        self._hash_warned: set[str] = set()
        self._last_log = -1e9
        self._sub = node.session.declare_subscriber(self.key, self._on_sample)
        self._token, _ = node.announce("MS", topic, msgtype, qos)

    def _on_sample(self, sample: zenoh.Sample) -> None:
        key = str(sample.key_expr)
        if self.node.layout.style == "rmw_zenoh":
            got = key.rsplit("/", 1)[-1]
            if got != self.expected_hash and key not in self._hash_warned:
                self._hash_warned.add(key)
                log.warning(
                    "%s: type hash %s on %s differs from %s's %s (another ROS distribution?); "
                    "decoding anyway",
                    self.topic,
                    got,
                    key,
                    self.msgtype,
                    self.expected_hash,
                )
        try:
            msg = deserialize(
                sample.payload.to_bytes(), self.msgtype, self.node.layout.distribution
            )
        except Exception as exc:
            self._reject(key, f"not a CDR {self.msgtype}: {exc}")
            return
        self.received += 1
        try:
            self.callback(msg)
        except ValueError as exc:  # the handler found the content out of range
            self._reject(key, f"invalid: {exc}")
        except Exception as exc:  # a handler's bug must not kill zenoh's thread
            self._reject(key, f"handler failed: {exc!r}")

    def _reject(self, key: str, why: str) -> None:
        self.rejected += 1
        now = time.monotonic()
        if now - self._last_log >= 5.0:
            self._last_log = now
            log.warning(
                "%s: dropped a message on %s (%s); %d so far", self.topic, key, why, self.rejected
            )

    def close(self) -> None:
        for entity in (self._sub, self._token):
            if entity is not None:
                bus.undeclare_all(entity)


class Node:
    """A ROS 2 node on a Zenoh session: its liveliness token and its entities' (rmw_zenoh layout).

    Not an rclpy node: it has topics only (no services, parameters or actions), which is all a HAL
    needs. Entity ids count from 0 per node, the node itself taking the first.
    """

    def __init__(self, session: zenoh.Session, layout: Ros2Layout, namespace: str, name: str):
        if not name.replace("_", "a").isalnum():
            raise ValueError(f"node name {name!r} is not a valid ROS 2 name")
        self.session, self.layout, self.namespace, self.name = session, layout, namespace, name
        self.zid = str(session.zid())
        self._ids = itertools.count(0)
        self._node_id = next(self._ids)
        self._lock = threading.Lock()
        self._entities: list[Publisher | Subscription] = []
        self._token = None
        if layout.style == "rmw_zenoh":
            self._token = session.liveliness().declare_token(
                node_token(layout, self.zid, self._node_id, namespace, name)
            )

    def announce(
        self, kind: Literal["MP", "MS"], topic: str, msgtype: str, qos: Qos
    ) -> tuple[Any, bytes]:
        """Declare an entity's liveliness token (rmw_zenoh layout); returns it and the entity's
        GID. rmw_zenoh derives GIDs by hashing the token; any 16 stable unique bytes serve."""
        with self._lock:
            entity_id = next(self._ids)
        token_key = entity_token(
            self.layout,
            self.zid,
            self._node_id,
            entity_id,
            kind,
            self.namespace,
            self.name,
            topic,
            msgtype,
            qos,
        )
        gid = hashlib.blake2b(token_key.encode(), digest_size=GID_SIZE).digest()
        if self.layout.style != "rmw_zenoh":
            return None, gid
        return self.session.liveliness().declare_token(token_key), gid

    def publisher(self, topic: str, msgtype: str, qos: Qos = COMMAND_QOS) -> Publisher:
        pub = Publisher(self, resolve(self.namespace, topic), msgtype, qos)
        self._entities.append(pub)
        return pub

    def subscription(
        self,
        topic: str,
        msgtype: str,
        callback: Callable[[Any], None],
        qos: Qos = SENSOR_QOS,
    ) -> Subscription:
        sub = Subscription(self, resolve(self.namespace, topic), msgtype, callback, qos)
        self._entities.append(sub)
        return sub

    def close(self) -> None:
        for entity in self._entities:
            entity.close()
        self._entities.clear()
        if self._token is not None:
            bus.undeclare_all(self._token)
            self._token = None
