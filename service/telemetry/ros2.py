"""ROS 2 messages on Zenoh as ROS 2's Zenoh middleware keys them (ros2/rmw_zenoh, Jazzy).

A plain Zenoh session of the daemon follows rmw_zenoh's wire conventions, so ``ros2 topic
list`` / ``ros2 topic echo`` on a machine running ``rmw_zenoh_cpp`` against the same router
see the daemon as a ROS 2 node, with no bridge (docs/telemetry.md: the revision followed):

* data key ``<domain>/<topic without its leading '/'>/<pkg>::msg::dds_::<Type>_/<RIHS01 hash>``;
* every sample carries the attachment rmw_zenoh's subscribers require (33 bytes): the
  sequence number (int64 LE, from 1), the source timestamp (int64 LE, ns since the Unix epoch),
  the length 16 as one byte, the publisher's 16-byte GID;
* a node token ``@ros2_lv/<domain>/<zid>/<nid>/<nid>/NN/<enclave>/<namespace>/<node>`` and one
  publisher token per topic ``…/<nid>/<eid>/MP/<enclave>/<namespace>/<node>/<topic>/<type>/
  <hash>/<qos>``, each '/' inside a part written '%';
* the payload is CDR with its encapsulation header, from rosbags' Jazzy typestore, which
  also gives the RIHS01 type hashes (no hand-written serializer).

Messages: ``sensor_msgs/msg/JointState`` (names, q [rad], q̂̇ [rad/s], the applied τ [N·m])
on ``<ns>/joint_states``; the same type with effort = τ̂_d [N·m] (position and velocity empty)
on ``<ns>/external_torque``; ``diagnostic_msgs/msg/DiagnosticArray`` on ``/diagnostics``: the
daemon's health (mode, lifecycle, the CDI's decision and confidence, faults, loop statistics)
and one status per drive, as rqt_robot_monitor shows them.
"""

from __future__ import annotations

import functools
import hashlib
import re
import struct
from collections.abc import Iterable, Mapping, Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np

DISTRO = "jazzy"
JOINT_STATE = "sensor_msgs/msg/JointState"
DIAGNOSTIC_ARRAY = "diagnostic_msgs/msg/DiagnosticArray"
ADMIN_SPACE = "@ros2_lv"
NODE_NAME = "safehrc"
DIAGNOSTICS_TOPIC = "/diagnostics"
QOS_RELIABLE_VOLATILE_KEEP_LAST_10 = "::,10:,:,:,,"
"""rmw_zenoh's QoS field: reliability:durability:history,depth:deadline:lifespan:liveliness,
each left empty where it is rmw_zenoh's default (reliable, volatile, keep_last; depth 42)."""
GID_SIZE = 16

OK, WARN, ERROR, STALE = 0, 1, 2, 3
"""diagnostic_msgs/msg/DiagnosticStatus levels."""


@functools.cache
def typestore() -> Any:
    """rosbags' typestore of ROS 2 Jazzy (message classes, CDR, RIHS01 hashes)."""
    from rosbags.typesys import Stores, get_typestore

    return get_typestore(Stores.ROS2_JAZZY)


def dds_type(msgtype: str) -> str:
    """``sensor_msgs/msg/JointState`` → ``sensor_msgs::msg::dds_::JointState_``."""
    package, kind, name = msgtype.split("/")
    return f"{package}::{kind}::dds_::{name}_"


@functools.cache
def type_hash(msgtype: str) -> str:
    """The RIHS01 type hash of a message type (``RIHS01_`` + 64 hex digits)."""
    return str(typestore().hash_rihs01(msgtype))


def mangle(name: str) -> str:
    """A liveliness token's part: every '/' written '%'."""
    return name.replace("/", "%")


def name_token(text: str) -> str:
    """``text`` as one ROS 2 name token: [A-Za-z0-9_], not digit-first."""
    token = re.sub(r"[^A-Za-z0-9_]", "_", text) or "_"
    return "_" + token if token[0].isdigit() else token


def namespace(parts: Iterable[str]) -> str:
    """A fully qualified ROS 2 namespace of name tokens (``("safehrc", "planar3")`` →
    ``/safehrc/planar3``)."""
    return "/" + "/".join(name_token(p) for p in parts)


def topic_key(domain: int, topic: str, msgtype: str) -> str:
    """The data key expression of a fully qualified topic."""
    return f"{domain}/{topic.strip('/')}/{dds_type(msgtype)}/{type_hash(msgtype)}"


def node_token(domain: int, zid: str, nid: int, namespace: str, node: str) -> str:
    return f"{ADMIN_SPACE}/{domain}/{zid}/{nid}/{nid}/NN/%/{mangle(namespace)}/{node}"


def publisher_token(
    domain: int,
    zid: str,
    nid: int,
    eid: int,
    namespace: str,
    node: str,
    topic: str,
    msgtype: str,
    qos: str = QOS_RELIABLE_VOLATILE_KEEP_LAST_10,
) -> str:
    return (
        f"{ADMIN_SPACE}/{domain}/{zid}/{nid}/{eid}/MP/%/{mangle(namespace)}/{node}/"
        f"{mangle(topic)}/{dds_type(msgtype)}/{type_hash(msgtype)}/{qos}"
    )


def publisher_gid(token: str) -> bytes:
    """A publisher's 16-byte GID, fixed by its liveliness token (receivers only report it)."""
    return hashlib.sha256(token.encode()).digest()[:GID_SIZE]


def attachment(sequence: int, source_timestamp_ns: int, gid: bytes) -> bytes:
    """rmw_zenoh's per-sample attachment (module docstring)."""
    return struct.pack("<qqB", sequence, source_timestamp_ns, GID_SIZE) + gid


def parse_attachment(data: bytes) -> tuple[int, int, bytes]:
    """(sequence number, source timestamp [ns], GID) of an attachment; ValueError if malformed."""
    if len(data) != 17 + GID_SIZE or data[16] != GID_SIZE:
        raise ValueError(f"an rmw_zenoh attachment is 33 bytes with 0x10 at 16, got {data!r}")
    sequence, stamp = struct.unpack_from("<qq", data)
    return sequence, stamp, bytes(data[17:])


def serialize(message: Any, msgtype: str) -> bytes:
    """CDR with its encapsulation header, as rmw_zenoh sends it."""
    return bytes(typestore().serialize_cdr(message, msgtype))


def deserialize(data: bytes, msgtype: str) -> Any:
    return typestore().deserialize_cdr(data, msgtype)


def header_stamp(stamp_ns: int) -> Any:
    """A ``builtin_interfaces/msg/Time`` of ns since the Unix epoch."""
    return typestore().types["builtin_interfaces/msg/Time"](
        sec=stamp_ns // 1_000_000_000, nanosec=stamp_ns % 1_000_000_000
    )


def _header(stamp_ns: int, frame_id: str = "") -> Any:
    return typestore().types["std_msgs/msg/Header"](stamp=header_stamp(stamp_ns), frame_id=frame_id)


_EMPTY = np.zeros(0, dtype=np.float64)


def joint_state(
    names: Sequence[str],
    stamp_ns: int,
    position: Any = None,
    velocity: Any = None,
    effort: Any = None,
) -> Any:
    """A ``sensor_msgs/msg/JointState``; a field left None is empty (ROS's "not known")."""

    def vector(value: Any) -> np.ndarray:
        return _EMPTY if value is None else np.asarray(value, dtype=np.float64)

    return typestore().types[JOINT_STATE](
        header=_header(stamp_ns),
        name=list(names),
        position=vector(position),
        velocity=vector(velocity),
        effort=vector(effort),
    )


_MODE_LEVEL = {"FAULT": ERROR, "STOPPED": WARN, "STOPPING": WARN, "ENABLING": WARN}
_DRIVE_OK = "OPERATION_ENABLED"


def _value(value: Any) -> str:
    if isinstance(value, float):
        return f"{value:g}"
    return str(value)


@dataclass(frozen=True)
class Health:
    """What ``/diagnostics`` reports, taken from the daemon's status (``TelemetryService.status``
    or a recorded ``…/status`` answer) and the CDI's decision."""

    name: str
    """The daemon's diagnostic name, e.g. ``safehrc/planar3``."""
    status: Mapping[str, Any]
    cdi: tuple[str, float] | None = None
    """(decision, confidence ι) or None when the CDI is off."""


def diagnostic_array(health: Health, stamp_ns: int) -> Any:
    """A ``diagnostic_msgs/msg/DiagnosticArray``: the daemon's status, then one per drive."""
    types = typestore().types
    status_cls = types["diagnostic_msgs/msg/DiagnosticStatus"]
    pair = types["diagnostic_msgs/msg/KeyValue"]
    s = health.status
    mode = str(s.get("mode", "UNKNOWN"))
    loop = s.get("loop", {})
    values = [("mode", mode), ("lifecycle", str(s.get("lifecycle", "")))]
    if health.cdi is not None:
        values += [("cdi_decision", health.cdi[0]), ("cdi_confidence", f"{health.cdi[1]:.3f}")]
    else:
        values.append(("cdi_decision", "off"))
    faults = [e for e in s.get("recent_events", ()) if e.get("kind") == "fault"]
    if faults:
        last = faults[-1]
        values.append(("last_fault", f"{last.get('fault')}: {last.get('message', '')}"))
    for key in ("cycles", "overruns", "skipped_slots"):
        if key in loop:
            values.append((f"loop_{key}", _value(loop[key])))
    compute = loop.get("compute_us", {})
    for key in ("p50", "p99", "max"):
        if key in compute:
            values.append((f"compute_us_{key}", _value(compute[key])))
    level = _MODE_LEVEL.get(mode, OK)
    message = mode if not faults or mode != "FAULT" else f"FAULT: {faults[-1].get('fault')}"
    statuses = [
        status_cls(
            level=level,
            name=health.name,
            message=message,
            hardware_id=health.name,
            values=[pair(key=k, value=v) for k, v in values],
        )
    ]
    for drive in s.get("drives", ()):
        state = str(drive.get("state", ""))
        keys = ("node_id", "state", "tpdo_missing", "tpdo_late", "tpdo_lost", "emcy")
        statuses.append(
            status_cls(
                level=OK if state == _DRIVE_OK else WARN,
                name=f"{health.name}/drive/{drive.get('name')}",
                message=state,
                hardware_id=f"node {drive.get('node_id')}",
                values=[pair(key=k, value=_value(drive[k])) for k in keys if k in drive],
            )
        )
    return types[DIAGNOSTIC_ARRAY](header=_header(stamp_ns), status=statuses)
