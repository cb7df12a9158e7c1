"""The drivers' spec of an arm, from the daemon's config (the drivers import no config), and
the drives' statistics for the daemon's summary."""

from __future__ import annotations

import dataclasses
from typing import Any

from safehrc.config import DaemonConfig
from safehrc.drivers.link import DriveLink
from safehrc.drivers.od import load_od
from safehrc.drivers.spec import BusSpec, DriveSpec, LinkSpec, ReactionSpec, TorqueSensorSpec
from safehrc.drivers.torque_sensor import sensor_object_problem
from safehrc.errors import ConfigError


def link_spec(config: DaemonConfig) -> LinkSpec:
    """Drives in joint order, each on its channel (``joints[i].channel`` or ``bus.channel``)."""
    bus = config.bus
    drives = tuple(
        DriveSpec(
            name=j.name,
            node_id=j.node_id,
            channel=j.channel or bus.channel,
            counts_per_rev=j.counts_per_rev,
            gear_ratio=j.gear_ratio,
            rated_torque_nm=j.rated_torque_nm,
            torque_limit_nm=j.torque_limit_nm,
            sign=j.sign,
            offset_rad=j.offset_rad,
        )
        for j in config.joints
    )
    return LinkSpec(
        drives=drives,
        bus=BusSpec(
            interface=bus.interface,
            bitrate=bus.bitrate,
            fd=bus.fd,
            data_bitrate=bus.data_bitrate,
            receive_own_messages=bus.receive_own_messages,
        ),
        period_s=config.period_s,
        dcf=config.resolve(config.drives.dcf),
        heartbeat_ms=config.drives.heartbeat_ms,
        sdo_timeout_s=config.drives.sdo_timeout_s,
        read_poll=config.loop.read_poll,
        lockstep=config.loop.clock == "lockstep",
        source=config.source or "<config>",
        reactions=ReactionSpec(**dataclasses.asdict(config.drives.reactions)),
        torque_sensor=torque_sensor_spec(config),
    )


def torque_sensor_spec(config: DaemonConfig) -> TorqueSensorSpec | None:
    """The joint torque sensors the drives map (``drives.torque_sensor``), None when off.

    Raises ConfigError — key ``cdi.signal`` when the CDI is to run on them, else
    ``drives.torque_sensor.index`` — when the drives' object dictionary (``drives.dcf``) has
    no PDO-mappable object for them: the daemon never maps what the drives cannot send."""
    sensor = config.drives.torque_sensor
    if not sensor.enabled:
        return None
    dcf = config.resolve(config.drives.dcf)
    key = "cdi.signal" if config.cdi.signal == "sensor" else "drives.torque_sensor.index"
    for joint in config.joints:
        problem = sensor_object_problem(load_od(joint.node_id, dcf), sensor.index, sensor.subindex)
        if problem is not None:
            where = f"0x{sensor.index:04X}:{sensor.subindex:02X}"
            raise ConfigError(
                config.source or "<config>",
                key,
                f"drives that map a joint torque sensor's input {where} into a PDO (the "
                f"object dictionary {config.drives.dcf}: {problem})",
                config.cdi.signal if key == "cdi.signal" else where,
            )
    return TorqueSensorSpec(sensor.index, sensor.subindex, tuple(sensor.nm_per_volt))


def link_summary(link: DriveLink, config: DaemonConfig) -> dict[str, Any]:
    """Per drive and per frame kind: the counters of ``link`` (status / metrics)."""
    stats = link.stats
    return {
        "drives": [
            {
                "name": j.name,
                "node_id": j.node_id,
                "state": link.state[i].value,
                "tpdo_fresh": s.tpdo_fresh,
                "tpdo_missing": s.tpdo_missing,
                "tpdo_late": s.tpdo_late,
                "tpdo_lost": s.tpdo_lost,
                "tpdo_unexpected": s.tpdo_unexpected,
                "emcy": s.emcy,
                "heartbeats": s.heartbeats,
            }
            for i, (j, s) in enumerate(zip(config.joints, stats.drives, strict=True))
        ],
        "frames": {
            "in": stats.frames_in,
            "foreign": stats.foreign_frames,
            "own_echo": stats.own_echo,
            "error": stats.error_frames,
            "sync_sent": stats.sync_sent,
            "sync_echo_missing": stats.sync_echo_missing,
        },
    }
