"""MCAP in the ROS 2 profile: ``safehrc record --profile ros2 --out FILE.mcap``.

The same live recording as ``mcap_recorder`` (the daemons' own keys over Zenoh), written as
ROS 2 messages that ``ros2 bag play`` and Foxglove open: schemas ``ros2msg``, messages CDR,
the channels' ``offered_qos_profiles`` and the ``rosbag2`` metadata, all by rosbags' rosbag2
writer (MCAP storage; its ``metadata.yaml`` is also inside the file as the ``rosbag2`` metadata
record, so the single file is the recording). Topics, per daemon prefix P (namespace ``/P``,
the ROS 2 node's default):

* ``/P/joint_states`` (sensor_msgs/msg/JointState): every cycle sample — q [rad], q̂̇ [rad/s],
  applied τ [N·m] — stamped at the daemon's wall clock of t;
* ``/P/external_torque`` (sensor_msgs/msg/JointState, effort = τ̂_d [N·m]);
* ``/diagnostics`` (diagnostic_msgs/msg/DiagnosticArray): each status answer (1 Hz) with the
  latest CDI decision, as the live node publishes it (``ros2.diagnostic_array``);
* ``/rosout`` (rcl_interfaces/msg/Log): the daemon's events (mode changes, faults, operator
  commands) as log lines — faults ERROR, stops WARN, the rest INFO — for rqt_console.

Joint names come from the daemon's status; state that arrives before its first status answer
waits for it (at most ``PENDING_BATCHES`` batches per daemon, then numbered names).
"""

from __future__ import annotations

import json
import shutil
import threading
from collections.abc import Mapping
from pathlib import Path
from typing import Any

import numpy as np

from safehrc.telemetry import ros2
from safehrc.telemetry.wire import StateBatch

LOG = "rcl_interfaces/msg/Log"
ROSOUT = "/rosout"
PENDING_BATCHES = 100
INFO, WARN, ERROR = 20, 30, 40
"""rcl_interfaces/msg/Log levels."""


def namespace_of(prefix: str) -> str:
    """The ROS 2 namespace of a daemon's key prefix (``safehrc/planar3`` → ``/safehrc/planar3``)."""
    return ros2.namespace(prefix.strip("/").split("/"))


def _qos() -> Any:
    from rosbags.interfaces import (
        Qos,
        QosDurability,
        QosHistory,
        QosLiveliness,
        QosReliability,
        QosTime,
    )

    infinite = QosTime(sec=0, nsec=0)
    return Qos(
        history=QosHistory.KEEP_LAST,
        depth=10,
        reliability=QosReliability.RELIABLE,
        durability=QosDurability.VOLATILE,
        deadline=infinite,
        lifespan=infinite,
        liveliness=QosLiveliness.AUTOMATIC,
        liveliness_lease_duration=infinite,
        avoid_ros_namespace_conventions=False,
    )


def _level(event: Mapping[str, Any]) -> int:
    if event.get("kind") == "fault":
        return ERROR
    if event.get("to") in ("STOPPED", "FAULT") or event.get("kind") == "operator_rejected":
        return WARN
    return INFO


class Ros2McapRecorder:
    """``McapRecorder``'s interface (``write``, ``write_state``, ``metadata``, ``close``,
    ``counts``) writing the ROS 2 profile; thread-safe."""

    def __init__(self, path: str | Path) -> None:
        from rosbags.rosbag2 import StoragePlugin, Writer

        self.path = Path(path)
        self.path.parent.mkdir(parents=True, exist_ok=True)
        # rosbags writes a bag directory: <dir>/<dir>.mcap and metadata.yaml; the .mcap moves
        # to ``path`` at close
        self._bag = self.path.with_name(f".{self.path.stem}.rosbag2")
        if self._bag.exists():
            shutil.rmtree(self._bag)
        self._writer = Writer(self._bag, version=9, storage_plugin=StoragePlugin.MCAP)
        self._writer.open()
        self._connections: dict[str, Any] = {}
        self._names: dict[str, list[str]] = {}
        self._pending: dict[str, list[tuple[StateBatch, int]]] = {}
        self._cdi: dict[str, tuple[str, float]] = {}
        self.counts: dict[str, int] = {}
        self.lock = threading.Lock()
        self.closed = False

    def _connection(self, topic: str, msgtype: str) -> Any:
        connection = self._connections.get(topic)
        if connection is None:
            connection = self._connections[topic] = self._writer.add_connection(
                topic, msgtype, typestore=ros2.typestore(), offered_qos_profiles=[_qos()]
            )
        return connection

    def _put(self, topic: str, msgtype: str, message: Any, stamp_ns: int) -> None:
        connection = self._connection(topic, msgtype)
        self._writer.write(connection, max(0, int(stamp_ns)), ros2.serialize(message, msgtype))
        self.counts[topic] = self.counts.get(topic, 0) + 1

    def write(self, prefix: str, topic: str, message: dict[str, Any], log_time_ns: int) -> None:
        """A JSON message of the key space: ``status`` → /diagnostics (and the joint names),
        ``cdi`` → the decision the next diagnostics report, ``events`` → /rosout."""
        with self.lock:
            if self.closed:
                return
            if topic == "status":
                joints = message.get("joints")
                if isinstance(joints, list) and prefix not in self._names:
                    self._names[prefix] = [str(j) for j in joints]
                    for batch, arrival in self._pending.pop(prefix, []):
                        self._state(prefix, batch, arrival)
                health = ros2.Health(prefix, message, self._cdi.get(prefix))
                self._put(
                    ros2.DIAGNOSTICS_TOPIC,
                    ros2.DIAGNOSTIC_ARRAY,
                    ros2.diagnostic_array(health, log_time_ns),
                    log_time_ns,
                )
            elif topic == "cdi":
                kappa, iota = message.get("kappa"), message.get("iota")
                if kappa is not None:
                    self._cdi[prefix] = (str(kappa), float(iota or 0.0))
            elif topic == "events":
                self._put(ROSOUT, LOG, self._log(prefix, message, log_time_ns), log_time_ns)

    def _log(self, prefix: str, event: Mapping[str, Any], stamp_ns: int) -> Any:
        types = ros2.typestore().types
        text = {k: v for k, v in event.items() if k not in ("flight_record", "v", "boot_id")}
        return types[LOG](
            stamp=ros2.header_stamp(stamp_ns),
            level=_level(event),
            name=f"{namespace_of(prefix).lstrip('/').replace('/', '.')}.{ros2.NODE_NAME}",
            msg=json.dumps(text, separators=(",", ":"), default=str),
            file="",
            function="",
            line=0,
        )

    def write_state(self, prefix: str, batch: StateBatch, arrival_ns: int) -> None:
        """Every sample of a decoded ``state`` batch as joint_states and external_torque."""
        with self.lock:
            if self.closed:
                return
            if prefix not in self._names:
                pending = self._pending.setdefault(prefix, [])
                pending.append((batch, arrival_ns))
                if len(pending) <= PENDING_BATCHES:
                    return
                self._names[prefix] = [f"joint{i + 1}" for i in range(batch.samples["q"].shape[1])]
                for held, arrival in self._pending.pop(prefix):
                    self._state(prefix, held, arrival)
                return
            self._state(prefix, batch, arrival_ns)

    def _state(self, prefix: str, batch: StateBatch, arrival_ns: int) -> None:
        names = self._names[prefix]
        namespace = namespace_of(prefix)
        samples = batch.samples
        for i in range(batch.count):
            s = samples[i]
            t = float(s["t"])
            stamp = batch.t0_unix_ns + round(t * 1e9) if batch.t0_unix_ns else arrival_ns
            self._put(
                f"{namespace}/joint_states",
                ros2.JOINT_STATE,
                ros2.joint_state(names, stamp, s["q"], s["dq_hat"], s["tau_c"]),
                stamp,
            )
            self._put(
                f"{namespace}/external_torque",
                ros2.JOINT_STATE,
                ros2.joint_state(names, stamp, effort=np.asarray(s["tau_ext_hat"])),
                stamp,
            )

    def metadata(self, name: str, data: dict[str, str]) -> None:
        """Kept in the bag's custom data (rosbag2's metadata has no other free-form place)."""
        with self.lock:
            self._writer.set_custom_data(name, json.dumps(data, sort_keys=True))

    def close(self) -> None:
        with self.lock:
            if self.closed:
                return
            self.closed = True
            for prefix in list(self._pending):
                if self._pending[prefix]:
                    first = self._pending[prefix][0][0]
                    count = first.samples["q"].shape[1]
                    self._names[prefix] = [f"joint{i + 1}" for i in range(count)]
                    for held, arrival in self._pending.pop(prefix):
                        self._state(prefix, held, arrival)
            self._writer.close()
            mcap = next(self._bag.glob("*.mcap"))
            mcap.replace(self.path)
            shutil.rmtree(self._bag)
