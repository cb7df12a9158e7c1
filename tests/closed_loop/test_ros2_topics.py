"""The daemon as ROS 2 tools on rmw_zenoh see it, checked by readers written here: a Zenoh
subscriber on the key expression rmw_zenoh's design document gives, a liveliness query on
``@ros2_lv/<domain>/**``, rosbags' CDR deserializer, and the ROS 2 MCAP read back by
mcap-ros2-support (a different library from the rosbags writer that wrote it)."""

from __future__ import annotations

import dataclasses
import struct
import threading
import time
from typing import Any

import numpy as np
import pytest
from rosbags.typesys import Stores, get_typestore

from safehrc.config import DaemonConfig
from safehrc.telemetry.publisher import TelemetryService
from safehrc.telemetry.session import build_zenoh_config
from tests.closed_loop.test_telemetry_zenoh import (
    PREFIX,
    client_session,
    free_port,
    lockstep_daemon,
    scenario,
    telemetry_config,
    wait_for,
)

pytestmark = pytest.mark.timeout(120)

JAZZY = get_typestore(Stores.ROS2_JAZZY)
JOINT_STATE = "sensor_msgs/msg/JointState"
DIAGNOSTICS = "diagnostic_msgs/msg/DiagnosticArray"
DOMAIN = 7
NAMESPACE = "/lab/arm_a"


def ros2_config(port: int, rate_hz: float = 100.0) -> DaemonConfig:
    config = telemetry_config(port)
    ros2 = dataclasses.replace(
        config.telemetry.ros2, enabled=True, domain_id=DOMAIN, namespace=NAMESPACE, rate_hz=rate_hz
    )
    return dataclasses.replace(config, telemetry=dataclasses.replace(config.telemetry, ros2=ros2))


def key(topic: str, msgtype: str) -> str:
    """docs/design.md: <domain>/<topic>/<pkg>::msg::dds_::<Type>_/<RIHS01 hash>."""
    package, _, name = msgtype.split("/")
    return f"{DOMAIN}/{topic.strip('/')}/{package}::msg::dds_::{name}_/{JAZZY.hash_rihs01(msgtype)}"


def test_ros2_subscribers_see_joint_states_external_torque_and_diagnostics():
    port = free_port()
    received: dict[str, list[tuple[bytes, bytes]]] = {"js": [], "ext": [], "diag": []}

    def keep(name: str) -> Any:
        def on_sample(sample: Any) -> None:
            attachment = sample.attachment.to_bytes() if sample.attachment is not None else b""
            received[name].append((sample.payload.to_bytes(), attachment))

        return on_sample

    with (
        lockstep_daemon(ros2_config(port), scenario(duration_s=2.0)) as daemon,
        TelemetryService(daemon.config, log=lambda m: None) as service,
        client_session(port) as session,
    ):
        session.declare_subscriber(key(f"{NAMESPACE}/joint_states", JOINT_STATE), keep("js"))
        session.declare_subscriber(key(f"{NAMESPACE}/external_torque", JOINT_STATE), keep("ext"))
        session.declare_subscriber(key("/diagnostics", DIAGNOSTICS), keep("diag"))
        service.attach(daemon)
        service.start()

        def tokens() -> list[str]:
            return [str(r.ok.key_expr) for r in session.liveliness().get(f"@ros2_lv/{DOMAIN}/**")
                    if r.ok is not None]  # fmt: skip

        wait_for(lambda: len(tokens()) >= 4, timeout_s=10.0)
        found = tokens()
        time.sleep(0.5)  # the subscribers' interest reaches the daemon's session
        for _ in range(1000):
            daemon.step()
        service.stop()
        wait_for(lambda: len(received["js"]) >= 100 and len(received["diag"]) >= 1)
        rec = daemon.recorder.arrays()

    nodes = [t for t in found if "/NN/" in t]
    publishers = sorted(t.split("/")[9] for t in found if "/MP/" in t)
    assert len(nodes) == 1 and nodes[0].endswith("/NN/%/%lab%arm_a/safehrc")
    assert publishers == ["%diagnostics", "%lab%arm_a%external_torque", "%lab%arm_a%joint_states"]
    assert all(t.split("/")[12] == "::,10:,:,:,," for t in found if "/MP/" in t)

    # every 10th cycle (100 Hz of 1 kHz), in order, each with rmw_zenoh's 33-byte attachment
    js = [JAZZY.deserialize_cdr(p, JOINT_STATE) for p, _ in received["js"]]
    assert len(js) == 100
    sequences, gids = [], set()
    for _, attachment in received["js"]:
        assert len(attachment) == 33 and attachment[16] == 16
        sequence, stamp_ns = struct.unpack_from("<qq", attachment)
        sequences.append(sequence)
        gids.add(attachment[17:])
        assert abs(stamp_ns - time.time_ns()) < 120e9
    assert sequences == list(range(1, 101)) and len(gids) == 1
    rows = np.arange(0, 1000, 10)
    assert [m.name for m in js[:1]] == [["j1", "j2", "j3"]]
    np.testing.assert_array_equal(np.array([m.position for m in js]), rec["q"][rows])
    np.testing.assert_array_equal(np.array([m.velocity for m in js]), rec["dq_hat"][rows])
    np.testing.assert_array_equal(np.array([m.effort for m in js]), rec["tau_c"][rows])
    stamps = np.array([m.header.stamp.sec * 10**9 + m.header.stamp.nanosec for m in js])
    np.testing.assert_allclose(np.diff(stamps), 10_000_000, atol=2)  # 10 ms apart, ns rounding

    ext = [JAZZY.deserialize_cdr(p, JOINT_STATE) for p, _ in received["ext"]]
    assert len(ext) == 100 and len(ext[0].position) == 0
    np.testing.assert_array_equal(np.array([m.effort for m in ext]), rec["tau_ext_hat"][rows])

    diag = JAZZY.deserialize_cdr(received["diag"][-1][0], DIAGNOSTICS)
    names = [s.name for s in diag.status]
    assert names == [PREFIX, f"{PREFIX}/drive/j1", f"{PREFIX}/drive/j2", f"{PREFIX}/drive/j3"]
    values = {kv.key: kv.value for kv in diag.status[0].values}
    assert {"mode", "lifecycle", "cdi_decision", "cdi_confidence", "loop_cycles"} <= set(values)
    stats = service.stats()["ros2"]
    assert stats["joint_states"] == 100 and stats["put_errors"] == 0


def test_record_ros2_profile_is_read_back_by_another_library(tmp_path):
    from mcap.reader import make_reader
    from mcap_ros2.decoder import DecoderFactory

    from safehrc.telemetry.mcap_recorder import run_record

    port = free_port()
    out = tmp_path / "live.mcap"
    stop, ready = threading.Event(), threading.Event()
    result: dict[str, Any] = {}
    with (
        lockstep_daemon(telemetry_config(port), scenario(duration_s=2.0)) as daemon,
        TelemetryService(daemon.config, log=lambda m: None) as service,
    ):
        service.attach(daemon)
        service.start()
        zconf = build_zenoh_config(connect=[f"tcp/127.0.0.1:{port}"])
        recorder = threading.Thread(
            target=lambda: result.update(
                run_record(
                    zconf, out, [PREFIX], stop=stop, status_period_s=0.2,
                    log=lambda m: None, ready=ready, profile="ros2",
                )
            )
        )  # fmt: skip
        recorder.start()
        ready.wait(10)
        wait_for(lambda: service.state_subscribed() and service.subscribed("events"))
        for _ in range(400):
            daemon.step()
        service.stop()
        time.sleep(0.7)  # a status answer after the last state
        stop.set()
        recorder.join(10)
        rec = daemon.recorder.arrays()

    assert not list(tmp_path.glob(".*")), "the writer's bag directory is left behind"
    with out.open("rb") as f:
        reader = make_reader(f)
        header = reader.get_header()
        summary = reader.get_summary()
        metadata = {m.name: m.metadata for m in reader.iter_metadata()}
    assert header.profile == "ros2"
    assert {s.encoding for s in summary.schemas.values()} == {"ros2msg"}
    assert {c.message_encoding for c in summary.channels.values()} == {"cdr"}
    assert all("offered_qos_profiles" in c.metadata for c in summary.channels.values())
    assert "rosbag2" in metadata and "serialized_metadata" in metadata["rosbag2"]

    messages: dict[str, list[Any]] = {}
    with out.open("rb") as f:
        decoded = make_reader(f, decoder_factories=[DecoderFactory()]).iter_decoded_messages()
        for _, channel, _, message in decoded:
            messages.setdefault(channel.topic, []).append(message)
    ns = f"/{PREFIX}"
    js = messages[f"{ns}/joint_states"]
    assert len(js) == 400 and list(js[0].name) == ["j1", "j2", "j3"]
    np.testing.assert_array_equal(np.array([m.position for m in js]), rec["q"][:400])
    ext = messages[f"{ns}/external_torque"]
    np.testing.assert_array_equal(np.array([m.effort for m in ext]), rec["tau_ext_hat"][:400])
    assert messages["/diagnostics"] and messages["/diagnostics"][0].status[0].name == PREFIX
    assert any('"to":"NOMINAL"' in m.msg for m in messages["/rosout"])
    assert result["profile"] == "ros2" and result["lost_samples"] == {}
