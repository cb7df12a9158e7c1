"""MCAP recording: ``safehrc record --out FILE.mcap`` live over Zenoh, ``safehrc sim --mcap``.

This module's profile (the default, ``--profile json``) is described below; ``--profile ros2``
writes ROS 2 messages instead (safehrc.telemetry.mcap_ros2).

MCAP with JSON messages and JSON Schemas (message encoding ``json``, schema encoding
``jsonschema``), which Foxglove and PlotJuggler open as they are. Topics, per daemon prefix P:

* ``/P/state`` (schema ``safehrc.State``): one message per cycle sample — t [s], q [rad],
  dq_hat [rad/s], tau_c [N·m], tau_ext_hat [N·m], q_r [rad] (arrays, one entry per joint),
  mode (code) and mode_name, seq and boot_id; log time = the daemon's wall clock at t
  (``t0_unix_ns`` + t) when known, else the time of arrival;
* ``/P/events`` (``safehrc.Event``), ``/P/cdi`` (``safehrc.Cdi``), ``/P/status``
  (``safehrc.Status``, once a second): the JSON messages of the key space as they are;
* ``/P/truth`` (``safehrc.Truth``, sim only): the plant's ground truth beside the estimates.

A sim's MCAP stamps samples at t from the Unix epoch (deterministic files).
"""

from __future__ import annotations

import contextlib
import json
import threading
import time
from collections.abc import Callable, Sequence
from pathlib import Path
from typing import IO, TYPE_CHECKING, Any

import numpy as np

from safehrc.codes import MODE_NAMES
from safehrc.telemetry.wire import StateBatch, WireError, decode_json, decode_state

if TYPE_CHECKING:
    from safehrc.telemetry.mcap_ros2 import Ros2McapRecorder

_VECTOR = {"type": "array", "items": {"type": "number"}}
SCHEMAS: dict[str, dict[str, Any]] = {
    "safehrc.State": {
        "title": "safehrc.State",
        "description": "one 1 kHz cycle sample of the safehrc daemon",
        "type": "object",
        "properties": {
            "t": {"type": "number", "description": "cycle time [s]"},
            "q": {**_VECTOR, "description": "joint angles [rad]"},
            "dq_hat": {**_VECTOR, "description": "estimated joint velocities [rad/s]"},
            "tau_c": {**_VECTOR, "description": "commanded joint torques [N·m]"},
            "tau_ext_hat": {**_VECTOR, "description": "estimated external torques [N·m]"},
            "q_r": {**_VECTOR, "description": "reference joint angles [rad]"},
            "mode": {"type": "integer", "description": "reaction mode code"},
            "mode_name": {"type": "string", "enum": list(MODE_NAMES)},
            "seq": {"type": "integer", "description": "sample index since the daemon started"},
            "boot_id": {"type": "integer"},
        },
        "required": ["t", "q", "dq_hat", "tau_c", "tau_ext_hat", "q_r", "mode"],
    },
    "safehrc.Event": {
        "title": "safehrc.Event",
        "description": "a daemon event: mode change, fault (with flight record), operator command",
        "type": "object",
        "properties": {
            "kind": {"type": "string"},
            "t_s": {"type": ["number", "null"]},
            "from": {"type": "string"},
            "to": {"type": "string"},
            "fault": {"type": "string"},
            "message": {"type": "string"},
            "command": {"type": "string"},
            "reason": {"type": "string"},
        },
        "required": ["kind"],
    },
    "safehrc.Cdi": {
        "title": "safehrc.Cdi",
        "description": "collision/contact diagnosis: decision κ* and confidence ι",
        "type": "object",
        "properties": {
            "t": {"type": "number"},
            "kappa": {"type": ["string", "integer", "null"]},
            "iota": {"type": ["number", "null"]},
        },
    },
    "safehrc.Status": {
        "title": "safehrc.Status",
        "description": "the daemon's status query answer (loop, bus, drives, telemetry)",
        "type": "object",
    },
    "safehrc.Truth": {
        "title": "safehrc.Truth",
        "description": "simulated plant ground truth",
        "type": "object",
        "properties": {
            "t": {"type": "number"},
            "q": {**_VECTOR, "description": "true joint angles [rad]"},
            "dq": {**_VECTOR, "description": "true joint velocities [rad/s]"},
            "tau_applied": {**_VECTOR, "description": "torque applied by the drives [N·m]"},
            "tau_ext": {**_VECTOR, "description": "true external torque [N·m]"},
            "friction": {**_VECTOR, "description": "friction torque [N·m]"},
        },
    },
}
TOPIC_SCHEMA = {
    "state": "safehrc.State",
    "events": "safehrc.Event",
    "cdi": "safehrc.Cdi",
    "status": "safehrc.Status",
    "truth": "safehrc.Truth",
}


def _dumps(obj: Any) -> bytes:
    from safehrc.telemetry.wire import encode_json

    return encode_json(obj)


class McapRecorder:
    """An MCAP file with one channel per (prefix, topic); thread-safe ``write_*``."""

    def __init__(self, path: str | Path, *, library: str = "safehrc") -> None:
        from mcap.writer import CompressionType, Writer

        self.path = Path(path)
        self.path.parent.mkdir(parents=True, exist_ok=True)
        self._file: IO[bytes] = self.path.open("wb")
        self._writer = Writer(self._file, compression=CompressionType.ZSTD)
        self._writer.start(profile="", library=library)
        self._schemas: dict[str, int] = {}
        self._channels: dict[tuple[str, str], int] = {}
        self._sequence: dict[int, int] = {}
        self.counts: dict[str, int] = {}
        self.lock = threading.Lock()
        self.closed = False

    def _channel(self, prefix: str, topic: str) -> int:
        key = (prefix, topic)
        channel = self._channels.get(key)
        if channel is None:
            name = TOPIC_SCHEMA[topic]
            schema = self._schemas.get(name)
            if schema is None:
                data = json.dumps(SCHEMAS[name]).encode()
                schema = self._schemas[name] = self._writer.register_schema(
                    name=name, encoding="jsonschema", data=data
                )
            channel = self._channels[key] = self._writer.register_channel(
                topic=f"/{prefix.strip('/')}/{topic}", message_encoding="json", schema_id=schema
            )
            self._sequence[channel] = 0
        return channel

    def write(self, prefix: str, topic: str, message: dict[str, Any], log_time_ns: int) -> None:
        with self.lock:
            if self.closed:
                return
            channel = self._channel(prefix, topic)
            seq = self._sequence[channel]
            self._sequence[channel] = seq + 1
            stamp = max(0, int(log_time_ns))
            self._writer.add_message(
                channel, log_time=stamp, data=_dumps(message), publish_time=stamp, sequence=seq
            )
            name = f"/{prefix.strip('/')}/{topic}"
            self.counts[name] = self.counts.get(name, 0) + 1

    def write_state(self, prefix: str, batch: StateBatch, arrival_ns: int) -> None:
        """One message per sample of a decoded ``state`` batch."""
        samples = batch.samples
        for i in range(batch.count):
            s = samples[i]
            t = float(s["t"])
            stamp = batch.t0_unix_ns + int(t * 1e9) if batch.t0_unix_ns else arrival_ns
            self.write(prefix, "state", _state_message(s, batch.seq + i, batch.boot_id), stamp)

    def metadata(self, name: str, data: dict[str, str]) -> None:
        with self.lock:
            self._writer.add_metadata(name, data)

    def close(self) -> None:
        with self.lock:
            if self.closed:
                return
            self.closed = True
            self._writer.finish()
            self._file.close()


def _state_message(sample: Any, seq: int, boot_id: int) -> dict[str, Any]:
    mode = int(sample["mode"])
    return {
        "t": float(sample["t"]),
        "q": sample["q"].tolist(),
        "dq_hat": sample["dq_hat"].tolist(),
        "tau_c": sample["tau_c"].tolist(),
        "tau_ext_hat": sample["tau_ext_hat"].tolist(),
        "q_r": sample["q_r"].tolist(),
        "mode": mode,
        "mode_name": MODE_NAMES[mode] if mode < len(MODE_NAMES) else str(mode),
        "seq": seq,
        "boot_id": boot_id,
    }


# ---------------------------------------------------------------------------- offline (sim)
def write_sim_mcap(
    path: str | Path,
    prefix: str,
    telemetry: dict[str, np.ndarray],
    truth: dict[str, np.ndarray],
    events: list[dict[str, Any]],
    meta: dict[str, Any],
) -> dict[str, int]:
    """The MCAP of a ``safehrc sim`` run: the same state/events topics as a live recording,
    plus the ground truth; returns messages per topic."""
    recorder = McapRecorder(path)
    try:
        recorder.metadata("safehrc", {k: json.dumps(v) for k, v in meta.items()})
        t = telemetry["t"]
        for i in range(len(t)):
            mode = int(telemetry["mode"][i])
            message = {
                "t": float(t[i]),
                **{
                    k: telemetry[k][i].tolist()
                    for k in ("q", "dq_hat", "tau_c", "tau_ext_hat", "q_r")
                },
                "mode": mode,
                "mode_name": MODE_NAMES[mode] if mode < len(MODE_NAMES) else str(mode),
                "seq": i,
                "boot_id": 0,
            }
            recorder.write(prefix, "state", message, round(float(t[i]) * 1e9))
        t_true = truth.get("t", np.zeros(0))
        for i in range(len(t_true)):
            message = {"t": float(t_true[i])}
            for k in ("q", "dq", "tau_applied", "tau_ext", "friction"):
                if k in truth and len(truth[k]) > i:
                    message[k] = truth[k][i].tolist()
            recorder.write(prefix, "truth", message, round(float(t_true[i]) * 1e9))
        for event in events:
            stamp = round(float(event.get("t_s") or 0.0) * 1e9)
            recorder.write(prefix, "events", event, stamp)
    finally:
        recorder.close()
    return dict(recorder.counts)


# ---------------------------------------------------------------------------- live (Zenoh)
def run_record(
    zenoh_config: Any,
    out: str | Path,
    prefixes: Sequence[str],
    *,
    stop: threading.Event,
    duration_s: float | None = None,
    status_period_s: float = 1.0,
    log: Callable[[str], None] = print,
    ready: threading.Event | None = None,
    profile: str = "json",
) -> dict[str, Any]:
    """Subscribe to every matching daemon and write the MCAP until ``stop``/``duration_s``:
    ``profile`` json (this module's schemas) or ros2 (``mcap_ros2.Ros2McapRecorder``)."""
    import zenoh

    recorder: McapRecorder | Ros2McapRecorder
    if profile == "ros2":
        from safehrc.telemetry.mcap_ros2 import Ros2McapRecorder

        recorder = Ros2McapRecorder(out)
    else:
        recorder = McapRecorder(out)
    lost: dict[str, int] = {}
    next_seq: dict[tuple[str, int], int] = {}
    decode_errors = [0]

    def on_state(sample: Any) -> None:
        key = str(sample.key_expr)
        prefix = key.rsplit("/", 1)[0]
        try:
            batch = decode_state(sample.payload.to_bytes())
        except WireError:
            decode_errors[0] += 1
            return
        expected = next_seq.get((prefix, batch.boot_id))
        if expected is not None and batch.seq > expected:
            lost[prefix] = lost.get(prefix, 0) + batch.seq - expected
        next_seq[(prefix, batch.boot_id)] = batch.seq + batch.count
        recorder.write_state(prefix, batch, time.time_ns())

    def json_topic(topic: str) -> Callable[[Any], None]:
        def on_json(sample: Any) -> None:
            key = str(sample.key_expr)
            try:
                message = decode_json(sample.payload.to_bytes())
            except WireError:
                decode_errors[0] += 1
                return
            if isinstance(message, dict):
                recorder.write(key.rsplit("/", 1)[0], topic, message, time.time_ns())

        return on_json

    on_status = json_topic("status")

    def on_reply(reply: Any) -> None:
        if reply.ok is not None:
            on_status(reply.ok)

    session = zenoh.open(zenoh_config)
    subscribers = []
    try:
        for prefix in prefixes:
            subscribers.append(session.declare_subscriber(f"{prefix}/state", on_state))
            subscribers.append(session.declare_subscriber(f"{prefix}/events", json_topic("events")))
            subscribers.append(session.declare_subscriber(f"{prefix}/cdi", json_topic("cdi")))
        log(f"record: writing {out} ({profile} profile; prefixes {', '.join(prefixes)})")
        if ready is not None:
            ready.set()
        end = None if duration_s is None else time.monotonic() + duration_s
        while not stop.is_set() and (end is None or time.monotonic() < end):
            for prefix in prefixes:
                session.get(f"{prefix}/status", on_reply, timeout=0.5)
            stop.wait(
                status_period_s if end is None else min(status_period_s, end - time.monotonic())
            )
    finally:
        for sub in subscribers:
            with contextlib.suppress(Exception):  # the session may be closing already
                sub.undeclare()
        with contextlib.suppress(Exception):  # Zenoh's close can time out; the file is closed
            session.close()
        recorder.close()
    return {
        "out": str(out),
        "profile": profile,
        "messages": dict(recorder.counts),
        "lost_samples": lost,
        "decode_errors": decode_errors[0],
    }
