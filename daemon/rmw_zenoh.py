"""rmw_zenoh's layout on a plain zenoh session: what a ROS 2 node running ``rmw_zenoh_cpp``
expects to find, so it sees seagripd's topics and services with no bridge in between.

Follows rmw_zenoh's design document (``docs/ros2.md`` names the version):

* data key ``<domain>/<fully qualified name without the leading />/<dds type>/<RIHS01 hash>``;
* liveliness tokens ``@ros2_lv/<domain>/<session id>/<node id>/<entity id>/<kind>/<enclave>/
  <namespace>/<node name>[/<name>/<dds type>/<hash>/<qos>]`` with every ``/`` inside a name
  written ``%`` (an empty enclave or the root namespace is ``%``), kinds ``NN`` (node), ``MP``
  (publisher), ``MS`` (subscription), ``SS`` (service server), ``SC`` (service client);
* QoS ``<reliability>:<durability>:<history>,<depth>:<deadline s>,<ns>:<lifespan s>,<ns>:
  <liveliness>,<lease s>,<ns>``, each value empty when it is rmw_zenoh's default (reliable,
  volatile, keep last, depth 42, infinite durations, automatic liveliness);
* an attachment on every sample, request and reply: int64 sequence number, int64 source time
  [ns since the UNIX epoch], both little endian, then the GID length (one byte, 16) and the 16
  GID bytes. A reply carries the request's sequence number and the client's GID.

The GID of an entity is 16 bytes derived from its liveliness key (BLAKE2b; rmw_zenoh uses XXH3
of the same key: peers treat it as opaque).
"""

from __future__ import annotations

import contextlib
import hashlib
import itertools
import struct
import threading
import time
from collections.abc import Callable
from dataclasses import dataclass
from typing import Any

import zenoh

from . import ros2_types

ADMIN_SPACE = "@ros2_lv"
GID_SIZE = 16
_ATTACHMENT = struct.Struct("<qqB16s")
ATTACHMENT_SIZE = _ATTACHMENT.size  # 33 bytes

NODE, PUBLISHER, SUBSCRIPTION, SERVICE, CLIENT = "NN", "MP", "MS", "SS", "SC"

# rmw enum values (rmw/types.h)
RELIABLE, BEST_EFFORT = 1, 2
TRANSIENT_LOCAL, VOLATILE = 1, 2
KEEP_LAST, KEEP_ALL = 1, 2


@dataclass(frozen=True)
class Qos:
    """The QoS a token announces (only what rmw_zenoh encodes; durations are infinite)."""

    reliability: int = RELIABLE
    durability: int = VOLATILE
    history: int = KEEP_LAST
    depth: int = 10

    def keyexpr(self) -> str:
        """rmw_zenoh's compact form; a field at rmw_zenoh's default is left empty."""
        rel = "" if self.reliability == RELIABLE else str(self.reliability)
        dur = "" if self.durability == VOLATILE else str(self.durability)
        hist = "" if self.history == KEEP_LAST else str(self.history)
        depth = "" if self.depth == 42 else str(self.depth)
        return f"{rel}:{dur}:{hist},{depth}:,:,:,,"


DEFAULT_QOS = Qos()  # rclcpp's default: reliable, volatile, keep last 10
SERVICES_QOS = Qos()  # rmw_qos_profile_services_default
STATUS_QOS = Qos(durability=TRANSIENT_LOCAL, depth=1)  # rcl_action's status topic


def mangle(name: str) -> str:
    """A name as one key chunk: ``/`` -> ``%`` (empty -> ``%``)."""
    return name.replace("/", "%") or "%"


def fully_qualified(namespace: str, name: str) -> str:
    """``/ns/name`` from a namespace (``""`` or ``/`` is the root) and a relative name."""
    ns = namespace.strip("/")
    return f"/{ns}/{name}" if ns else f"/{name}"


def data_key(domain_id: int, fq_name: str, type_name: str) -> str:
    """The key expression of a topic or service: ``<domain>/<name>/<dds type>/<hash>``."""
    return (
        f"{domain_id}/{fq_name.strip('/')}/{ros2_types.dds_type_name(type_name)}/"
        f"{ros2_types.type_hash(type_name)}"
    )


def session_id(zid: zenoh.ZenohId) -> str:
    """A zenoh id as rmw_zenoh writes it: the 16 bytes most significant first, each in hex
    without leading zeros."""
    value = int(str(zid), 16)
    return "".join(f"{b:x}" for b in value.to_bytes(16, "big"))


def gid_of(token: str) -> bytes:
    return hashlib.blake2b(token.encode(), digest_size=GID_SIZE).digest()


def pack_attachment(seq: int, gid: bytes, source_ns: int | None = None) -> bytes:
    """rmw_zenoh's attachment: sequence number, source time [ns since the epoch], GID."""
    return _ATTACHMENT.pack(seq, time.time_ns() if source_ns is None else source_ns, GID_SIZE, gid)


def unpack_attachment(data: bytes) -> tuple[int, int, bytes]:
    """``(sequence number, source time [ns], gid)`` of an attachment."""
    seq, source_ns, size, gid = _ATTACHMENT.unpack(bytes(data[:ATTACHMENT_SIZE]))
    if size != GID_SIZE:
        raise ValueError(f"attachment GID length {size}, expected {GID_SIZE}")
    return seq, source_ns, gid


class Node:
    """One ROS 2 node on an existing zenoh session: its token and its entities' tokens, keys and
    attachments. ``close()`` undeclares them (the session is the caller's)."""

    def __init__(
        self, session: zenoh.Session, domain_id: int, namespace: str, name: str, node_id: int = 0
    ):
        self.session = session
        self.domain_id = domain_id
        self.namespace = "/" + namespace.strip("/") if namespace.strip("/") else "/"
        self.name = name
        self.node_id = node_id
        self._zid = session_id(session.info.zid())
        self._ids = itertools.count(1)
        self._declared: list[Any] = []
        self.token = self._token(node_id, NODE)
        self._declared.append(session.liveliness().declare_token(self.token))

    def _token(self, entity_id: int, kind: str, suffix: str = "") -> str:
        token = (
            f"{ADMIN_SPACE}/{self.domain_id}/{self._zid}/{self.node_id}/{entity_id}/{kind}/%/"
            f"{mangle(self.namespace)}/{self.name}"
        )
        return token + suffix

    def _entity(self, kind: str, name: str, type_name: str, qos: Qos) -> tuple[str, str, bytes]:
        fq = fully_qualified(self.namespace, name)
        suffix = (
            f"/{mangle(fq)}/{ros2_types.dds_type_name(type_name)}/"
            f"{ros2_types.type_hash(type_name)}/{qos.keyexpr()}"
        )
        token = self._token(next(self._ids), kind, suffix)
        return data_key(self.domain_id, fq, type_name), token, gid_of(token)

    def publisher(self, name: str, type_name: str, qos: Qos = DEFAULT_QOS) -> Publisher:
        """A ROS 2 publisher of ``type_name`` on ``name`` (relative to the node's namespace)."""
        key, token, gid = self._entity(PUBLISHER, name, type_name, qos)
        reliable = qos.reliability == RELIABLE
        pub = self.session.declare_publisher(
            key,
            congestion_control=zenoh.CongestionControl.DROP,
            reliability=zenoh.Reliability.RELIABLE if reliable else zenoh.Reliability.BEST_EFFORT,
        )
        self._declared.append(pub)
        self._declared.append(self.session.liveliness().declare_token(token))
        return Publisher(pub, key, token, gid, type_name)

    def service(
        self,
        name: str,
        type_name: str,
        handler: Callable[[zenoh.Query], None],
        qos: Qos = SERVICES_QOS,
    ) -> ServiceServer:
        """A ROS 2 service server: ``handler(query)`` runs on a zenoh thread for each request."""
        key, token, gid = self._entity(SERVICE, name, type_name, qos)
        queryable = self.session.declare_queryable(key, handler, complete=True)
        self._declared.append(queryable)
        self._declared.append(self.session.liveliness().declare_token(token))
        return ServiceServer(key, token, gid, type_name)

    def close(self) -> None:
        for item in reversed(self._declared):
            with contextlib.suppress(zenoh.ZError):  # the session is already closed
                item.undeclare()
        self._declared.clear()


class Publisher:
    """Publishes ROS 2 messages (CDR) with rmw_zenoh's attachment; thread-safe."""

    def __init__(self, pub: zenoh.Publisher, key: str, token: str, gid: bytes, type_name: str):
        self._pub = pub
        self.key = key
        self.token = token
        self.gid = gid
        self.type_name = type_name
        self._seq = itertools.count(1)
        self._lock = threading.Lock()

    def publish(self, message: object) -> None:
        payload = ros2_types.serialize(message, self.type_name)
        with self._lock:
            seq = next(self._seq)
        self._pub.put(payload, attachment=pack_attachment(seq, self.gid))


@dataclass(frozen=True)
class ServiceServer:
    key: str
    token: str
    gid: bytes
    type_name: str


def reply(query: zenoh.Query, key: str, response: object, type_name: str) -> None:
    """Answer a service request: the CDR response with the request's sequence number and the
    client's GID in the attachment (from the request's attachment; zeros when it has none)."""
    seq, gid = 0, bytes(GID_SIZE)
    if query.attachment is not None:
        with contextlib.suppress(ValueError, struct.error):
            seq, _, gid = unpack_attachment(query.attachment.to_bytes())
    payload = ros2_types.serialize(response, type_name)
    query.reply(key, payload, attachment=pack_attachment(seq, gid))


__all__ = [
    "ADMIN_SPACE",
    "ATTACHMENT_SIZE",
    "DEFAULT_QOS",
    "Node",
    "Publisher",
    "Qos",
    "STATUS_QOS",
    "data_key",
    "fully_qualified",
    "mangle",
    "pack_attachment",
    "reply",
    "session_id",
    "unpack_attachment",
]
