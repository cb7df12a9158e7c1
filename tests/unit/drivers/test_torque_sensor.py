"""Joint torque sensors on the drives' analog input (drivers/torque_sensor.py): the TPDO1 layout
that carries them, its decoding, which objects may carry them, and the bus load they cost."""

from __future__ import annotations

import dataclasses
import itertools
import struct
import time
from pathlib import Path

import can
import numpy as np
import pytest

from safehrc.config import PROJECT_ROOT, load_config
from safehrc.drivers import pdo
from safehrc.drivers.link import DriveLink
from safehrc.drivers.od import DEFAULT_DCF, load_od
from safehrc.drivers.torque_sensor import sensor_object_problem
from safehrc.runtime.drives import link_spec

_channels = itertools.count()


def _with_sensor(config_name: str = "planar3.yaml", gains: tuple[float, ...] | None = None):
    config = load_config(PROJECT_ROOT / "config" / config_name)
    gains = gains if gains is not None else (10.0,) * config.dof
    sensor = dataclasses.replace(
        config.drives.torque_sensor, enabled=True, nm_per_volt=tuple(gains)
    )
    return dataclasses.replace(
        config, drives=dataclasses.replace(config.drives, torque_sensor=sensor)
    )


def test_tpdo1_with_the_sensor_is_statusword_position_and_the_analog_input() -> None:
    od = load_od(3)
    layout = pdo.cst_tpdo_layout(od, 3, (0x3160, 0x01))
    assert layout.cob_id == 0x183 and layout.transmission_type == 1
    assert [(o.index, o.subindex, o.bit_length) for o in layout.objects] == [
        (0x6041, 0, 16),
        (0x6064, 0, 32),
        (0x3160, 1, 16),
    ]
    assert layout.struct.format == "<Hih" and layout.size == 8
    assert layout.mapping_values() == (0x60410010, 0x60640020, 0x31600110)
    frame = bytes.fromhex("3702a086010018fc")  # 0x0237, 100000 counts, −1000 mV
    assert layout.unpack(frame) == (0x0237, 100_000, -1000)
    # without the sensor: CST's TPDO1 as before
    assert pdo.cst_tpdo_layout(od, 3).struct.format == "<Hi"


def test_the_link_decodes_the_sensor_into_joint_torque_byte_exact() -> None:
    gains = (10.0, -2.5, 0.125)  # N·m/V, the middle one wired the other way round
    config = _with_sensor(gains=gains)
    channel = f"safehrc-jts-{next(_channels)}"
    config = dataclasses.replace(
        config,
        bus=dataclasses.replace(config.bus, interface="virtual", channel=channel),
        joints=tuple(dataclasses.replace(j, channel=None) for j in config.joints),
        loop=dataclasses.replace(config.loop, clock="lockstep"),
    )
    master = can.Bus(interface="virtual", channel=channel, receive_own_messages=True)
    drives = can.Bus(interface="virtual", channel=channel)
    try:
        link = DriveLink(link_spec(config), {channel: master})
        assert [layout.size for layout in link.tpdo] == [8, 8, 8]
        millivolts = (1234, -1234, 32767)
        link.begin_cycle()
        link.send_sync()
        for layout, mv in zip(link.tpdo, millivolts, strict=True):
            data = struct.pack("<Hih", 0x0237, 4242, mv)
            drives.send(can.Message(arbitration_id=layout.cob_id, data=data, is_extended_id=False))
        assert link.collect(time.monotonic() + 0.05)
        link.decode()
        assert link.sensor_counts.tolist() == list(millivolts)
        expected = [mv * 1e-3 * g for mv, g in zip(millivolts, gains, strict=True)]
        assert link.tau_sensor.tolist() == expected  # exactly: count × (gain · 1 mV)
        assert (link.position_counts == 4242).all() and (link.statusword == 0x0237).all()
    finally:
        master.shutdown()
        drives.shutdown()


@pytest.mark.parametrize(
    ("index", "sub", "problem"),
    [
        (0x3160, 1, None),  # analog input 1 voltage: INTEGER16 [mV], mappable
        (0x3162, 1, None),  # analog input general purpose A
        (0x3161, 1, "is not PDO-mappable"),  # its configuration
        (0x6064, 0, "not a signed value of at most 16 bits"),  # INTEGER32
        (0x3160, 3, "has no object 0x3160:03"),
        (0x2FFF, 0, "has no object 0x2FFF:00"),
    ],
)
def test_which_objects_can_carry_the_sensor(index: int, sub: int, problem: str | None) -> None:
    got = sensor_object_problem(load_od(1), index, sub)
    if problem is None:
        assert got is None
    else:
        assert got is not None and problem in got


def test_a_dcf_without_the_mappable_input_is_named(tmp_path: Path) -> None:
    text = DEFAULT_DCF.read_text(encoding="latin-1")
    head, _, tail = text.partition("[3160sub1]")
    body, sep, rest = tail.partition("[3160sub2]")
    dcf = tmp_path / "no-analog-pdo.dcf"
    dcf.write_text(head + "[3160sub1]" + body.replace("PDOMapping=1", "PDOMapping=0") + sep + rest)
    problem = sensor_object_problem(load_od(1, dcf), 0x3160, 1)
    assert (
        problem is not None and "0x3160:01 (Analog input 1 voltage) is not PDO-mappable" in problem
    )


def test_bus_load_counts_the_sensor() -> None:
    """8-byte TPDOs: 135 bits worst case instead of 115 (``busload``); the 3-DoF arm on one bus
    and the 7-DoF arm's three buses stay within the 80 % budget."""
    for name, loads in (("planar3.yaml", [74.5]), ("lwr4plus.yaml", [74.5, 51.5, 51.5])):
        plain = load_config(PROJECT_ROOT / "config" / name)
        with_sensor = _with_sensor(name)
        for config, expected in ((with_sensor, loads), (plain, None)):
            channels = {
                ch: can.Bus(interface="virtual", channel=f"jts-{next(_channels)}")
                for ch in config.channels()
            }
            try:
                link = DriveLink(link_spec(config), channels)
                got = [round(load.load_pct, 1) for load in link.check_bus_load(print).values()]
            finally:
                for bus in channels.values():
                    bus.shutdown()
            if expected is not None:
                assert got == expected
                assert max(got) <= 80.0
            else:
                assert all(g < e for g, e in zip(got, loads, strict=True))


def test_no_sensor_no_change_to_the_spec() -> None:
    config = load_config(PROJECT_ROOT / "config/planar3.yaml")
    assert link_spec(config).torque_sensor is None
    spec = link_spec(_with_sensor()).torque_sensor
    assert spec is not None and (spec.index, spec.subindex, spec.nm_per_volt) == (
        0x3160,
        1,
        (10.0, 10.0, 10.0),
    )
    assert np.isclose(spec.nm_per_volt[0] * 1e-3, 0.01)
