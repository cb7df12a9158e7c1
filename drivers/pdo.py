"""PDO layouts derived from the object dictionary (CiA 301 §7.2.2, mapping objects 0x16xx/0x1Axx).

A :class:`PdoLayout` is what the master needs in the cycle: the COB-ID, and a little-endian
packed ``struct.Struct`` whose fields are the mapped objects in order, so that a TPDO is read
with ``layout.struct.unpack_from(frame)`` and an RPDO written with
``layout.struct.pack_into(buffer, 0, ...)`` into a preallocated ``bytearray(layout.size)``.
Bit lengths and data types come from the EDS/DCF, never from the caller.
"""

from __future__ import annotations

import struct
from collections.abc import Sequence
from dataclasses import dataclass, field
from typing import Final

import canopen
from canopen.objectdictionary import datatypes

from safehrc.drivers.codec import MAX_NODE_ID, RPDO_BASE, TPDO_BASE, CodecError, FrameKind, classify
from safehrc.drivers.od import od_variable
from safehrc.errors import DriveSetupError

#: CANopen data type -> struct format character, for the types a byte-aligned PDO can carry.
STRUCT_CHARS: Final[dict[int, str]] = {
    datatypes.INTEGER8: "b",
    datatypes.INTEGER16: "h",
    datatypes.INTEGER32: "i",
    datatypes.INTEGER64: "q",
    datatypes.UNSIGNED8: "B",
    datatypes.UNSIGNED16: "H",
    datatypes.UNSIGNED32: "I",
    datatypes.UNSIGNED64: "Q",
    datatypes.REAL32: "f",
    datatypes.REAL64: "d",
}

MAX_PDO_BITS: Final = 64  # classic CAN: 8 data bytes

#: Transmission types CiA 301 defines: 0 acyclic synchronous, 1..240 every n-th SYNC, 252/253
#: RTR-only (TPDO), 254/255 event-driven. 241..251 are reserved.
_RESERVED_TRANSMISSION_TYPES: Final = range(241, 252)


@dataclass(frozen=True)
class MappedObject:
    """One object mapped into a PDO: ``struct_char`` is its little-endian struct format."""

    index: int
    subindex: int
    bit_length: int
    name: str
    struct_char: str

    @property
    def mapping_value(self) -> int:
        """The 0x16xx/0x1Axx sub-entry: ``(index << 16) | (subindex << 8) | bit_length``."""
        return (self.index << 16) | (self.subindex << 8) | self.bit_length


@dataclass(frozen=True)
class PdoLayout:
    """A PDO's COB-ID, transmission type, mapped objects and their packed struct (``<``...)."""

    cob_id: int
    transmission_type: int
    objects: tuple[MappedObject, ...]
    struct: struct.Struct = field(compare=False, repr=False)
    size: int  # bytes = DLC

    def mapping_values(self) -> tuple[int, ...]:
        """The mapping sub-entries 1..n to write into 0x16xx / 0x1Axx."""
        return tuple(o.mapping_value for o in self.objects)

    def unpack(self, data: bytes | bytearray | memoryview) -> tuple[int | float, ...]:
        """Values of a received frame, checking its length (CodecError on mismatch)."""
        if len(data) != self.size:
            raise CodecError(
                f"PDO 0x{self.cob_id:03X}: expected {self.size} data bytes, got {len(data)}"
            )
        return self.struct.unpack(data)


def layout_from_od(
    od: canopen.ObjectDictionary,
    entries: Sequence[tuple[int, int]],
    cob_id: int,
    transmission_type: int = 1,
) -> PdoLayout:
    """Build the layout of a PDO mapping ``entries`` ((index, subindex) in frame order).

    Data types and bit lengths are the dictionary's. Refuses (:class:`DriveSetupError`) objects
    absent from the dictionary, not PDO-mappable, of a type that is not byte-aligned, not
    readable (in a TPDO) or not writable (in an RPDO, when ``cob_id`` is in the pre-defined
    connection set), more than 64 bits in total, an invalid COB-ID or a reserved transmission type.
    """
    if not 0x001 <= cob_id <= 0x7FF:
        raise DriveSetupError(f"PDO COB-ID must be an 11-bit identifier, got 0x{cob_id:X}")
    if not 0 <= transmission_type <= 255 or transmission_type in _RESERVED_TRANSMISSION_TYPES:
        raise DriveSetupError(f"PDO 0x{cob_id:03X}: invalid transmission type {transmission_type}")
    if not entries:
        raise DriveSetupError(f"PDO 0x{cob_id:03X}: no objects to map")
    kind = classify(cob_id)[0]
    objects: list[MappedObject] = []
    for index, subindex in entries:
        where = f"PDO 0x{cob_id:03X}: object 0x{index:04X}:{subindex:02X}"
        var = od_variable(od, index, subindex)
        if var is None:
            raise DriveSetupError(f"{where} is not in the object dictionary")
        if not var.pdo_mappable:
            raise DriveSetupError(f"{where} ({var.name}) cannot be mapped to a PDO")
        if var.data_type not in STRUCT_CHARS:
            raise DriveSetupError(f"{where} ({var.name}) has unsupported data type {var.data_type}")
        if kind is FrameKind.TPDO and not var.readable:
            raise DriveSetupError(f"{where} ({var.name}) is not readable: cannot go in a TPDO")
        if kind is FrameKind.RPDO and not var.writable:
            raise DriveSetupError(f"{where} ({var.name}) is not writable: cannot go in an RPDO")
        char = STRUCT_CHARS[var.data_type]
        objects.append(MappedObject(index, subindex, struct.calcsize(char) * 8, var.name, char))
    bits = sum(o.bit_length for o in objects)
    if bits > MAX_PDO_BITS:
        raise DriveSetupError(f"PDO 0x{cob_id:03X}: {bits} bits mapped, more than {MAX_PDO_BITS}")
    packed = struct.Struct("<" + "".join(o.struct_char for o in objects))
    return PdoLayout(cob_id, transmission_type, tuple(objects), packed, packed.size)


def _check_node_id(node_id: int) -> None:
    if not 1 <= node_id <= MAX_NODE_ID:
        raise DriveSetupError(f"node ID must be in 1..{MAX_NODE_ID}, got {node_id}")


#: Cyclic synchronous torque (mode 10) RPDO1: controlword, target torque [per mille of 0x6076].
CST_RPDO_ENTRIES: Final = ((0x6040, 0x00), (0x6071, 0x00))
#: Cyclic synchronous torque TPDO1: statusword, position actual value [counts].
CST_TPDO_ENTRIES: Final = ((0x6041, 0x00), (0x6064, 0x00))


def cst_rpdo_layout(od: canopen.ObjectDictionary, node_id: int) -> PdoLayout:
    """RPDO1 for CST: 0x6040 controlword (UNSIGNED16) + 0x6071 target torque (INTEGER16) on
    0x200 + node ID, transmission type 1 (applied at the next SYNC): ``'<Hh'``, 4 bytes."""
    _check_node_id(node_id)
    return layout_from_od(od, CST_RPDO_ENTRIES, RPDO_BASE[0] + node_id, 1)


def cst_tpdo_layout(
    od: canopen.ObjectDictionary, node_id: int, sensor: tuple[int, int] | None = None
) -> PdoLayout:
    """TPDO1 for CST: 0x6041 statusword (UNSIGNED16) + 0x6064 position actual value
    (INTEGER32) on 0x180 + node ID, transmission type 1 (sent on every SYNC): ``'<Hi'``, 6 B;
    with ``sensor`` ((index, subindex) of a joint torque sensor's input, ``drivers.torque_sensor``)
    that object follows: EPOS4 0x3160:01 (INTEGER16) gives ``'<Hih'``, 8 B."""
    _check_node_id(node_id)
    entries = CST_TPDO_ENTRIES if sensor is None else (*CST_TPDO_ENTRIES, sensor)
    return layout_from_od(od, entries, TPDO_BASE[0] + node_id, 1)
