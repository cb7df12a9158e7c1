"""The daemon as a ROS 2 node on its Zenoh session (``telemetry.ros2``; keys, tokens and
messages: safehrc.telemetry.ros2).

``Ros2Node`` lives in the telemetry thread (``TelemetryService``), never in the cycle: it is
handed the state samples the thread has taken out of the flight recorder and publishes every
``decimation``-th cycle's as ``joint_states`` and ``external_torque``; ``/diagnostics`` goes out
once a second and at once when the daemon's mode, CDI decision or events change. Publishers
drop under congestion (a slow or absent subscriber costs samples, never a cycle); samples that
could not be put are counted in ``counters``.
"""

from __future__ import annotations

import contextlib
import time
from collections.abc import Callable
from typing import Any

import numpy as np

from safehrc.config import DaemonConfig
from safehrc.telemetry import ros2
from safehrc.telemetry.session import robot_name

DIAGNOSTICS_PERIOD_S = 1.0


def node_namespace(config: DaemonConfig) -> str:
    """``telemetry.ros2.namespace``, default ``/safehrc/<robot>``."""
    if config.telemetry.ros2.namespace:
        return config.telemetry.ros2.namespace
    return ros2.namespace(("safehrc", robot_name(config)))


def decimation(config: DaemonConfig) -> int:
    """Cycles per joint_states sample: round(loop.rate_hz / telemetry.ros2.rate_hz), ≥ 1."""
    return max(1, round(config.loop.rate_hz / config.telemetry.ros2.rate_hz))


class Ros2Node:
    """One daemon's ROS 2 node: ``open(session)``, ``publish_samples``, ``publish_health``."""

    def __init__(self, config: DaemonConfig, health_name: str) -> None:
        r = config.telemetry.ros2
        self.domain = r.domain_id
        self.namespace = node_namespace(config)
        self.names = [j.name for j in config.joints]
        self.every = decimation(config)
        self.health_name = health_name
        self.topics = {
            "joint_states": f"{self.namespace}/joint_states",
            "external_torque": f"{self.namespace}/external_torque",
            "diagnostics": ros2.DIAGNOSTICS_TOPIC,
        }
        self.types = {
            "joint_states": ros2.JOINT_STATE,
            "external_torque": ros2.JOINT_STATE,
            "diagnostics": ros2.DIAGNOSTIC_ARRAY,
        }
        ros2.typestore()  # load the typestore now, not in the first publish
        self._publishers: dict[str, Any] = {}
        self._tokens: list[Any] = []
        self._gid: dict[str, bytes] = {}
        self._sequence = dict.fromkeys(self.topics, 0)
        self._health_key: tuple[Any, ...] | None = None
        self._health_due = 0.0
        self.counters = {"joint_states": 0, "external_torque": 0, "diagnostics": 0, "put_errors": 0}
        self.declared_after_s: float | None = None
        """Time from the telemetry thread's start to the tokens' declaration [s]."""

    def open(self, session: Any) -> None:
        """Declare the node's and the publishers' tokens and the publishers on ``session``."""
        import zenoh

        zid = str(session.info.zid())
        nid = 0
        keys = [ros2.node_token(self.domain, zid, nid, self.namespace, ros2.NODE_NAME)]
        drop = zenoh.CongestionControl.DROP
        for eid, (name, topic) in enumerate(self.topics.items(), start=1):
            msgtype = self.types[name]
            token = ros2.publisher_token(
                self.domain, zid, nid, eid, self.namespace, ros2.NODE_NAME, topic, msgtype
            )
            keys.append(token)
            self._gid[name] = ros2.publisher_gid(token)
            self._publishers[name] = session.declare_publisher(
                ros2.topic_key(self.domain, topic, msgtype),
                congestion_control=drop,
                reliability=zenoh.Reliability.RELIABLE,
            )
        self._tokens = [session.liveliness().declare_token(k) for k in keys]

    def close(self) -> None:
        for entity in (*self._publishers.values(), *self._tokens):
            with contextlib.suppress(Exception):  # the session may be closing already
                entity.undeclare()
        self._publishers, self._tokens = {}, []

    def _put(self, name: str, message: Any) -> None:
        publisher = self._publishers.get(name)
        if publisher is None:
            return
        sequence = self._sequence[name] + 1
        self._sequence[name] = sequence
        payload = ros2.serialize(message, self.types[name])
        try:
            publisher.put(
                payload, attachment=ros2.attachment(sequence, time.time_ns(), self._gid[name])
            )
        except Exception:
            self.counters["put_errors"] += 1
            return
        self.counters[name] += 1

    def publish_samples(self, first_seq: int, samples: np.ndarray, t0_unix_ns: int) -> None:
        """The state samples (``wire.state_dtype`` records, the first being sample
        ``first_seq``) whose index is a multiple of ``every``: JointState messages stamped
        ``t0_unix_ns`` + t."""
        if not self._publishers:
            return
        offset = (-first_seq) % self.every
        for s in samples[offset :: self.every]:
            stamp = t0_unix_ns + round(float(s["t"]) * 1e9)
            self._put(
                "joint_states",
                ros2.joint_state(self.names, stamp, s["q"], s["dq_hat"], s["tau_c"]),
            )
            self._put(
                "external_torque", ros2.joint_state(self.names, stamp, effort=s["tau_ext_hat"])
            )

    def publish_health(
        self, key: tuple[Any, ...], health: Callable[[], ros2.Health], *, now: float | None = None
    ) -> bool:
        """``/diagnostics`` if its period is due or ``key`` (what a change of is reported at
        once: mode, CDI decision, events) changed; True if published. ``health`` is only
        built then (the status it reads costs more than the key)."""
        if "diagnostics" not in self._publishers:
            return False
        now = time.monotonic() if now is None else now
        if now < self._health_due and key == self._health_key:
            return False
        self._health_key = key
        self._health_due = now + DIAGNOSTICS_PERIOD_S
        self._put("diagnostics", ros2.diagnostic_array(health(), time.time_ns()))
        return True

    def stats(self) -> dict[str, Any]:
        return {
            "namespace": self.namespace,
            "domain_id": self.domain,
            "tokens_declared_after_start_s": self.declared_after_s,
            **self.counters,
        }
