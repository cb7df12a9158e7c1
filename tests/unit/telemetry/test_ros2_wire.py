"""rmw_zenoh's wire conventions as its design document writes them out: the talker's key
expressions and liveliness tokens rebuilt here byte for byte, and the attachment's layout."""

from __future__ import annotations

import struct

import numpy as np
import pytest
import yaml

from safehrc.config import PROJECT_ROOT, load_config
from safehrc.errors import ConfigError
from safehrc.telemetry import ros2
from safehrc.telemetry.ros2_node import decimation, node_namespace

STRING_HASH = "RIHS01_df668c740482bbd48fb39d76a70dfd4bd59db1288021743503259e948f6b1a18"
"""std_msgs/msg/String in rmw_zenoh's docs/design.md examples."""


def test_the_design_documents_talker_keys_and_tokens() -> None:
    zid = "aac3178e146ba6f1fc6e6a4085e77f21"
    assert ros2.type_hash("std_msgs/msg/String") == STRING_HASH
    assert ros2.topic_key(0, "/chatter", "std_msgs/msg/String") == (
        f"0/chatter/std_msgs::msg::dds_::String_/{STRING_HASH}"
    )
    assert ros2.node_token(0, zid, 0, "/", "talker") == f"@ros2_lv/0/{zid}/0/0/NN/%/%/talker"
    assert ros2.publisher_token(
        0, zid, 0, 11, "/", "talker", "/chatter", "std_msgs/msg/String", "::,7:,:,:,,"
    ) == (
        f"@ros2_lv/0/{zid}/0/11/MP/%/%/talker/%chatter/std_msgs::msg::dds_::String_/"
        f"{STRING_HASH}/::,7:,:,:,,"
    )


def test_a_namespaced_topic_keeps_its_slashes_in_the_key_and_not_in_the_token() -> None:
    key = ros2.topic_key(3, "/safehrc/planar3/joint_states", ros2.JOINT_STATE)
    assert key.startswith("3/safehrc/planar3/joint_states/sensor_msgs::msg::dds_::JointState_/")
    token = ros2.publisher_token(
        3, "z", 0, 1, "/safehrc/planar3", "safehrc", "/safehrc/planar3/joint_states",
        ros2.JOINT_STATE,
    )  # fmt: skip
    parts = token.split("/")
    assert len(parts) == 13 and all(parts)
    assert parts[7] == "%safehrc%planar3" and parts[9] == "%safehrc%planar3%joint_states"


def test_attachment_is_sequence_timestamp_and_a_length_prefixed_gid() -> None:
    gid = ros2.publisher_gid("@ros2_lv/0/z/0/1/MP/%/%/n/%t/T/H/q")
    data = ros2.attachment(7, 1_700_000_000_123_456_789, gid)
    assert len(data) == 33 and data[16] == 16 and data[17:] == gid
    assert struct.unpack_from("<qq", data) == (7, 1_700_000_000_123_456_789)
    assert ros2.parse_attachment(data) == (7, 1_700_000_000_123_456_789, gid)
    with pytest.raises(ValueError):
        ros2.parse_attachment(data[:-1])


def test_joint_state_round_trips_through_cdr_with_its_encapsulation_header() -> None:
    message = ros2.joint_state(["j1", "j2"], 1_500_000_123, [0.1, 0.2], [1.0, 2.0], [3.0, 4.0])
    data = ros2.serialize(message, ros2.JOINT_STATE)
    assert data[:4] == b"\x00\x01\x00\x00"  # CDR little endian, as rmw_zenoh's Fast-CDR
    back = ros2.deserialize(data, ros2.JOINT_STATE)
    assert back.name == ["j1", "j2"] and back.header.stamp.sec == 1
    assert back.header.stamp.nanosec == 500_000_123
    np.testing.assert_array_equal(back.effort, [3.0, 4.0])


def test_diagnostics_level_follows_the_mode_and_each_drive_has_its_status() -> None:
    status = {
        "mode": "FAULT",
        "lifecycle": "ACTIVE",
        "loop": {"cycles": 10, "overruns": 0, "compute_us": {"p99": 12.5}},
        "drives": [{"name": "j1", "node_id": 1, "state": "FAULT"}],
        "recent_events": [{"kind": "fault", "fault": "tpdo_timeout", "message": "node 1"}],
    }
    array = ros2.diagnostic_array(ros2.Health("safehrc/x", status, ("collision", 0.9)), 0)
    daemon, drive = array.status
    assert daemon.level == ros2.ERROR and daemon.message == "FAULT: tpdo_timeout"
    values = {kv.key: kv.value for kv in daemon.values}
    assert values["cdi_decision"] == "collision" and values["compute_us_p99"] == "12.5"
    assert drive.name == "safehrc/x/drive/j1" and drive.level == ros2.WARN


def test_namespace_and_rate_from_the_config(tmp_path) -> None:
    config = load_config(PROJECT_ROOT / "config/lwr4plus.yaml")
    assert node_namespace(config) == "/safehrc/lwr4plus" and decimation(config) == 10
    raw = yaml.safe_load((PROJECT_ROOT / "config/planar3.yaml").read_text())
    cases = (
        ({"ros2": {"rate_hz": 0}}, "rate_hz"),
        ({"ros2": {"namespace": "/a b"}}, "namespace"),
        ({"enabled": False, "ros2": {"enabled": True}}, "enabled"),
    )
    for bad, key in cases:
        path = tmp_path / "c.yaml"
        path.write_text(yaml.safe_dump({**raw, "telemetry": bad}))
        with pytest.raises(ConfigError, match=f"telemetry.ros2.{key}"):
            load_config(path)
