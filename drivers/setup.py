"""The drives' SDO setup through ``canopen`` (blocking: before the cycle), recorded step by step
so that a drive that reboots can be set up again from the cycle (``drivers.resetup``).

Per drive, after NMT reset communication and pre-operational (``DriveLink.configure``):

1. supported drive modes 0x6502 bit 9 (CST), modes of operation 0x6060 = 10, the torque limit
   (max torque 0x6072, or the EPOS4's output current limit 0x3001:02), producer heartbeat 0x1017;
2. the safe state's drive side (``ReactionSpec``; docs/faults.md, "Drive-side reactions"):
   quick stop option code 0x605A, quick stop deceleration 0x6085 (the joint's rad/s² in the
   drive's acceleration unit, 0x60AA = rpm/s at the motor), fault reaction option code 0x605E,
   abort connection option code 0x6007, consumer heartbeat time 0x1016:01 (the master's node
   and time), and the holding brake's times 0x3158:01/02 when configured — each written and
   read back: a drive without one of them is refused (``DriveSetupError``), never run without
   its own safe state;
3. RPDO1 / TPDO1 mapped as CiA 301 §7.5.2.36 prescribes, every other PDO disabled, and the
   modes of operation display 0x6061 read back.

Every download and read-back is recorded in order (``SetupStep``): the script a re-setup
replays. What was read only to compute a value (0x6502, 0x3001:01, the other PDOs' COB-IDs)
is not: a reboot does not change it.
"""

from __future__ import annotations

import contextlib
import math
import struct
from collections.abc import Iterator
from dataclasses import dataclass

import canopen

from safehrc.drivers.pdo import PdoLayout
from safehrc.drivers.spec import DriveSpec, ReactionSpec
from safehrc.drivers.units import JointScaling
from safehrc.errors import DriveSetupError, DriveTimeoutError, SdoAbortError

CST_MODE = 10  # modes of operation 0x6060: cyclic synchronous torque
ACCELERATION_RPM_PER_S = 0x00C00300
"""SI unit acceleration 0x60AA of the EPOS4: rpm/s (at the motor)."""
RPM = 2.0 * math.pi / 60.0
"""rad/s per rpm."""
_COB_ID_INVALID = 1 << 31


@dataclass(frozen=True)
class SetupStep:
    """One expedited SDO transfer of a drive's setup: a download of ``data``, or (``verify``)
    an upload whose value must equal ``data``; ``what`` names it for errors."""

    index: int
    sub: int
    data: bytes
    verify: bool
    what: str


def reaction_values(spec: ReactionSpec, gear_ratio: float) -> list[tuple[int, int, int, str]]:
    """(index, sub-index, value, name) of the safe state's drive-side objects (module
    docstring, step 2), in setup order."""
    decel = round(spec.quick_stop_deceleration_rad_s2 * gear_ratio / RPM)  # rpm/s at the motor
    values = [
        (0x605A, 0, spec.quick_stop_option, "quick stop option code"),
        (0x6085, 0, decel, "quick stop deceleration"),
        (0x605E, 0, spec.fault_reaction_option, "fault reaction option code"),
        (0x6007, 0, spec.abort_connection_option, "abort connection option code"),
    ]
    if spec.master_heartbeat_ms and spec.consumer_heartbeat_ms:
        entry = (spec.master_node_id << 16) | spec.consumer_heartbeat_ms
        values.append((0x1016, 1, entry, "consumer heartbeat time"))
    if spec.brake_engage_ms is not None:
        values.append((0x3158, 1, spec.brake_engage_ms, "holding brake rise time (engage)"))
    if spec.brake_release_ms is not None:
        values.append((0x3158, 2, spec.brake_release_ms, "holding brake fall time (release)"))
    return values


class DriveSetup:
    """One drive's setup through a ``canopen`` node (module docstring); ``steps`` records it."""

    def __init__(
        self,
        node: canopen.RemoteNode,
        drive: DriveSpec,
        rpdo: PdoLayout,
        tpdo: PdoLayout,
        reactions: ReactionSpec,
        heartbeat_ms: int,
    ) -> None:
        self.node = node
        self.od = node.object_dictionary
        self.drive = drive
        self.scaling = JointScaling.of(drive)
        self.rpdo = rpdo
        self.tpdo = tpdo
        self.reactions = reactions
        self.heartbeat_ms = heartbeat_ms
        self.steps: list[SetupStep] = []

    @property
    def node_id(self) -> int:
        return -1 if self.node.id is None else int(self.node.id)

    def run(self) -> list[SetupStep]:
        """The whole setup (blocking SDO transfers); returns the recorded steps."""
        supported = self._upload_u32(0x6502, 0)
        if not supported & (1 << 9):  # bit 9: cyclic synchronous torque (CiA 402)
            raise DriveSetupError(
                f"node {self.node_id}: supported drive modes 0x{supported:08X} lack CST "
                "(0x6502 bit 9)"
            )
        scaling = self.scaling
        rated_joint_nm = scaling.gear_ratio * scaling.rated_torque_nm
        limit_permille = min(65535, round(self.drive.torque_limit_nm / rated_joint_nm * 1e3))
        self._download(0x6060, 0, struct.pack("<b", CST_MODE), "modes of operation")
        self._set_torque_limit(limit_permille)
        self._download(0x1017, 0, struct.pack("<H", self.heartbeat_ms), "producer heartbeat time")
        self._set_reactions()
        self._map_pdo(0x1400, 0x1600, self.rpdo)
        self._map_pdo(0x1800, 0x1A00, self.tpdo)
        for number in (2, 3, 4):  # only PDO 1 travels: the bus-load budget counts nothing else
            for comm in (0x1400, 0x1800):
                index = comm + number - 1
                if index in self.od:
                    cob = self._upload_u32(index, 1)
                    self._download(index, 1, struct.pack("<I", cob | _COB_ID_INVALID), "PDO off")
        self._verify(0x6061, 0, struct.pack("<b", CST_MODE), "modes of operation display (CST)")
        return self.steps

    def _set_reactions(self) -> None:
        unit = struct.pack("<I", ACCELERATION_RPM_PER_S)
        if 0x60AA not in self.od:
            raise DriveSetupError(
                f"node {self.node_id}: no SI unit acceleration 0x60AA to set the quick stop "
                "deceleration 0x6085 in"
            )
        self._verify(0x60AA, 0, unit, "SI unit acceleration (rpm/s)")
        for index, sub, value, what in reaction_values(self.reactions, self.scaling.gear_ratio):
            var = _variable(self.od, index, sub)
            if var is None:
                raise DriveSetupError(
                    f"node {self.node_id}: its object dictionary has no {what} "
                    f"0x{index:04X}:{sub:02X}, which its own safe state needs"
                )
            data = bytes(var.encode_raw(value))
            self._download(index, sub, data, what)
            self._verify(index, sub, data, what)

    def _set_torque_limit(self, permille: int) -> None:
        """Max torque 0x6072 where the drive has it; EPOS4 has not and limits the motor current:
        output current limit 0x3001:02 = permille × nominal current 0x3001:01 / 1000 [mA]."""
        if 0x6072 in self.od:
            self._download(0x6072, 0, struct.pack("<H", permille), "max torque")
        elif 0x3001 in self.od:
            nominal_ma = self._upload_u32(0x3001, 1)
            limit_ma = -(-permille * nominal_ma // 1000)  # ceil: never below the configured limit
            self._download(0x3001, 2, struct.pack("<I", limit_ma), "output current limit")
        else:
            raise DriveSetupError(f"node {self.node_id}: no max torque (0x6072) nor current limit")

    def _map_pdo(self, comm: int, mapping: int, layout: PdoLayout) -> None:
        """CiA 301 §7.5.2.36: invalidate, set type, clear, map, count, validate."""
        what = f"PDO 0x{comm:04X}"
        self._download(comm, 1, struct.pack("<I", layout.cob_id | _COB_ID_INVALID), what)
        self._download(comm, 2, struct.pack("<B", layout.transmission_type), what)
        self._download(mapping, 0, b"\x00", what)
        for sub, value in enumerate(layout.mapping_values(), start=1):
            self._download(mapping, sub, struct.pack("<I", value), what)
        self._download(mapping, 0, struct.pack("<B", len(layout.objects)), what)
        self._download(comm, 1, struct.pack("<I", layout.cob_id), what)

    # ------------------------------------------------------------------ transfers
    def _download(self, index: int, sub: int, data: bytes, what: str) -> None:
        self.steps.append(SetupStep(index, sub, data, False, what))
        with self._sdo_errors(index, sub):
            self.node.sdo.download(index, sub, data)

    def _verify(self, index: int, sub: int, data: bytes, what: str) -> None:
        self.steps.append(SetupStep(index, sub, data, True, what))
        got = self._upload(index, sub)
        if got[: len(data)] != data:
            raise DriveSetupError(
                f"node {self.node_id}: {what} 0x{index:04X}:{sub:02X} reads back "
                f"{got.hex()}, not {data.hex()}"
            )

    def _upload(self, index: int, sub: int) -> bytes:
        with self._sdo_errors(index, sub):
            return bytes(self.node.sdo.upload(index, sub))

    @contextlib.contextmanager
    def _sdo_errors(self, index: int, sub: int) -> Iterator[None]:
        """canopen's SDO errors as ours: an abort with its code, a timeout with the object."""
        try:
            yield
        except canopen.SdoAbortedError as exc:
            raise SdoAbortError(self.node_id, index, sub, exc.code) from None
        except canopen.SdoCommunicationError as exc:
            raise DriveTimeoutError(
                f"node {self.node_id}: SDO 0x{index:04X}:{sub:02X}: {exc}"
            ) from None

    def _upload_u32(self, index: int, sub: int) -> int:
        data = self._upload(index, sub).ljust(4, b"\x00")
        return int(struct.unpack("<I", data[:4])[0])


def _variable(
    od: canopen.ObjectDictionary, index: int, sub: int
) -> canopen.objectdictionary.ODVariable | None:
    """The variable at index:sub of ``od``, None when it has none."""
    if index not in od:
        return None
    obj = od[index]
    if isinstance(obj, canopen.objectdictionary.ODVariable):
        return obj if sub == 0 else None
    return obj.get(sub)
