"""Opening python-can buses for a ``LinkSpec`` (one bus per CAN channel).

The bus is python-can's: ``interface`` and ``channel`` come from the spec, so production
(``socketcan`` on ``can0``), the VM suite (``socketcan`` on ``vcan0``), multi-process tests
(``udp_multicast`` in a private network namespace), in-process tests (``virtual``) and
``safehrc sim`` (``lockstep``: ``drivers.lockstep_bus``, a ``can.BusABC`` of ours that shares
frames instead of copying them) share one code path. Frame timestamps are only used for
statistics, never for control.
"""

from __future__ import annotations

from collections.abc import Iterator, Mapping
from contextlib import contextmanager
from typing import Any

import can

from safehrc.drivers.can_log import CanLog, LoggingBus
from safehrc.drivers.lockstep_bus import LockstepBus
from safehrc.drivers.spec import BusSpec, LinkSpec
from safehrc.errors import BusError

LOCKSTEP = "lockstep"
"""Interface name of ``LockstepBus`` (opened here, not through python-can's registry)."""

_IN_PROCESS = {"virtual", LOCKSTEP}
_FD_CAPABLE = {"socketcan", "udp_multicast", "virtual", LOCKSTEP}
_OWN_BITRATE = {"virtual", "udp_multicast", "socketcan", LOCKSTEP}


def in_process(interface: str) -> bool:
    """Whether a bus of this interface lives in this process (a sent frame is queued before
    ``send`` returns)."""
    return interface in _IN_PROCESS


def sync_echo_supported(bus: BusSpec) -> bool:
    """Whether our own SYNC comes back in the receive stream (udp_multicast cannot echo)."""
    return bus.receive_own_messages and bus.interface != "udp_multicast"


def bus_kwargs(bus: BusSpec, channel: str, *, receive_own_messages: bool | None = None) -> dict:
    """Keyword arguments for ``can.Bus`` for one channel of this bus. A udp_multicast channel
    ``a.b.c.d:port`` is that group on that UDP port (python-can's default port otherwise):
    sockets bound to one port hear every group joined on it, so separate buses need separate
    ports."""
    kwargs: dict[str, Any] = {"interface": bus.interface, "channel": channel}
    own = bus.receive_own_messages if receive_own_messages is None else receive_own_messages
    if bus.interface == "udp_multicast":
        own = False  # not implemented by python-can; cycles are cut by timestamps instead
        group, sep, port = channel.rpartition(":")
        if sep and "." in group and port.isdigit():  # IPv4 "group:port": a bus per port
            kwargs["channel"] = group
            kwargs["port"] = int(port)
    if bus.interface in _OWN_BITRATE:
        kwargs["receive_own_messages"] = own
    if bus.interface == "virtual":
        kwargs["preserve_timestamps"] = False
    if bus.interface not in _OWN_BITRATE:
        kwargs["bitrate"] = bus.bitrate  # vendor adapters set their own bit rate
    if bus.fd:
        if bus.interface not in _FD_CAPABLE:
            raise BusError(f"interface {bus.interface!r} is not known to support CAN FD")
        kwargs["fd"] = True
        if bus.interface not in _OWN_BITRATE:
            kwargs["data_bitrate"] = bus.data_bitrate
    return kwargs


def open_bus(bus: BusSpec, channel: str, *, receive_own_messages: bool | None = None) -> can.BusABC:
    """Open one python-can bus; any failure becomes a one-line ``BusError``."""
    kwargs = bus_kwargs(bus, channel, receive_own_messages=receive_own_messages)
    try:
        if kwargs.pop("interface") == LOCKSTEP:
            return LockstepBus(**kwargs)
        return can.Bus(interface=bus.interface, **kwargs)
    except (can.CanError, OSError, ValueError, ImportError) as exc:
        raise BusError(f"cannot open {bus.interface} bus on channel {channel!r}: {exc}") from None


@contextmanager
def open_buses(
    spec: LinkSpec,
    *,
    receive_own_messages: bool | None = None,
    can_log: CanLog | None = None,
    log_names: Mapping[str, str] | None = None,
) -> Iterator[Mapping[str, can.BusABC]]:
    """Open one bus per channel of the spec (joint order) and shut all down on exit.

    With ``can_log`` every bus is a ``drivers.can_log.LoggingBus``: each frame sent and received
    goes into the trace, under the channel's name in ``log_names`` (a run's own channel names,
    e.g. ``safehrc sim``'s per-run ones, logged as the config spells them) or its own."""
    buses: dict[str, can.BusABC] = {}
    names = log_names or {}
    try:
        for channel in spec.channels():
            bus = open_bus(spec.bus, channel, receive_own_messages=receive_own_messages)
            if can_log is not None:
                bus = LoggingBus(bus, can_log, names.get(channel, channel))
            buses[channel] = bus
        yield buses
    finally:
        for bus in buses.values():
            bus.shutdown()
