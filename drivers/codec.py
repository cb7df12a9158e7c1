"""CANopen CiA 301 frame codec: bytes <-> values, no I/O.

Pure functions for the frames the 1 kHz cycle and the drive setup exchange: NMT module control,
SYNC, EMCY, heartbeat, expedited SDO (with abort) and the COB-ID classification of the
pre-defined connection set (CiA 301 §7.3.5). PDO payloads are packed by the layouts in
:mod:`safehrc.drivers.pdo`.

Every decoder checks the frame length and raises :class:`CodecError` (never ``IndexError`` or
``struct.error``) on a malformed frame; every encoder validates its arguments the same way.
"""

from __future__ import annotations

import struct
from dataclasses import dataclass
from enum import IntEnum
from typing import Final, Literal

from safehrc.errors import DriveError


class CodecError(DriveError, ValueError):
    """A CANopen frame (or an argument for one) violates CiA 301: length, field range, code."""


# --- COB-IDs of the pre-defined connection set (CiA 301 Tab. 72) ---------------------------------

NMT_COB_ID: Final = 0x000
SYNC_COB_ID: Final = 0x080
EMCY_BASE: Final = 0x080  # + node ID (0x081..0x0FF)
TPDO_BASE: Final = (0x180, 0x280, 0x380, 0x480)  # + node ID; drive -> master
RPDO_BASE: Final = (0x200, 0x300, 0x400, 0x500)  # + node ID; master -> drive
SDO_TX_BASE: Final = 0x580  # + node ID; server -> client (responses)
SDO_RX_BASE: Final = 0x600  # + node ID; client -> server (requests)
HEARTBEAT_BASE: Final = 0x700  # + node ID; NMT error control (boot-up, heartbeat)

MAX_NODE_ID: Final = 127

# Error frames (SocketCAN, linux/can/error.h): the error class is in the CAN id bits.
CAN_ERR_BUSOFF: Final = 0x040
CAN_ERR_CRTL: Final = 0x004  # controller problems (error warning / passive) in data[1]


class NmtCommand(IntEnum):
    """NMT module control command specifiers (CiA 301 §7.2.8.3.1)."""

    START_REMOTE_NODE = 0x01
    STOP_REMOTE_NODE = 0x02
    ENTER_PRE_OPERATIONAL = 0x80
    RESET_NODE = 0x81
    RESET_COMMUNICATION = 0x82


class NmtState(IntEnum):
    """NMT states as reported in the heartbeat / boot-up message (CiA 301 Tab. 59)."""

    BOOTUP = 0x00
    STOPPED = 0x04
    OPERATIONAL = 0x05
    PRE_OPERATIONAL = 0x7F


class FrameKind(IntEnum):
    """What a COB-ID carries in the pre-defined connection set."""

    NMT = 0
    SYNC = 1
    EMCY = 2
    TPDO = 3
    RPDO = 4
    SDO_RESPONSE = 5
    SDO_REQUEST = 6
    HEARTBEAT = 7
    UNKNOWN = 8


def _build_classify_table() -> tuple[tuple[FrameKind, int, int], ...]:
    # Function code (bits 10..7 of an 11-bit COB-ID) -> (kind, pdo number), CiA 301 Tab. 72.
    by_function: dict[int, tuple[FrameKind, int]] = {
        0x1: (FrameKind.EMCY, 0),
        0x3: (FrameKind.TPDO, 1),
        0x4: (FrameKind.RPDO, 1),
        0x5: (FrameKind.TPDO, 2),
        0x6: (FrameKind.RPDO, 2),
        0x7: (FrameKind.TPDO, 3),
        0x8: (FrameKind.RPDO, 3),
        0x9: (FrameKind.TPDO, 4),
        0xA: (FrameKind.RPDO, 4),
        0xB: (FrameKind.SDO_RESPONSE, 0),
        0xC: (FrameKind.SDO_REQUEST, 0),
        0xE: (FrameKind.HEARTBEAT, 0),
    }
    unknown = (FrameKind.UNKNOWN, 0, 0)
    table: list[tuple[FrameKind, int, int]] = []
    for cob_id in range(0x800):
        function, node_id = cob_id >> 7, cob_id & 0x7F
        if cob_id == NMT_COB_ID:
            table.append((FrameKind.NMT, 0, 0))
        elif cob_id == SYNC_COB_ID:
            table.append((FrameKind.SYNC, 0, 0))
        elif function in by_function and node_id != 0:
            kind, pdo_number = by_function[function]
            table.append((kind, node_id, pdo_number))
        else:
            table.append(unknown)
    return tuple(table)


_CLASSIFY: Final = _build_classify_table()
_UNKNOWN: Final = (FrameKind.UNKNOWN, 0, 0)


def classify(cob_id: int) -> tuple[FrameKind, int, int]:
    """Classify an 11-bit COB-ID: ``(kind, node_id, pdo_number)``.

    ``pdo_number`` is 1..4 for TPDO/RPDO frames and 0 otherwise; ``node_id`` is 0 for NMT, SYNC
    and unknown identifiers. SYNC is 0x080 exactly, EMCY 0x081..0x0FF. Identifiers outside the
    pre-defined connection set (TIME 0x100, LSS 0x7E4/0x7E5, node ID 0, 29-bit) are UNKNOWN.
    A table lookup: no allocation per call.
    """
    if 0 <= cob_id < 0x800:
        return _CLASSIFY[cob_id]
    return _UNKNOWN


def _check_len(data: bytes | bytearray | memoryview, expected: int, what: str) -> None:
    if len(data) != expected:
        raise CodecError(f"{what}: expected {expected} data bytes, got {len(data)}")


def _check_node_id(node_id: int, *, broadcast: bool) -> None:
    low = 0 if broadcast else 1
    if not low <= node_id <= MAX_NODE_ID:
        raise CodecError(f"node ID must be in {low}..{MAX_NODE_ID}, got {node_id}")


# --- NMT (CiA 301 §7.2.8.3.1): COB-ID 0x000, 2 bytes: command specifier, node ID (0 = all) ------


def encode_nmt(command: NmtCommand, node_id: int = 0) -> bytes:
    """NMT module control frame on 0x000; ``node_id`` 0 addresses every node."""
    _check_node_id(node_id, broadcast=True)
    return bytes((NmtCommand(command), node_id))


def decode_nmt(data: bytes | bytearray | memoryview) -> tuple[NmtCommand, int]:
    """``(command, node_id)`` of an NMT module control frame (node ID 0 = broadcast)."""
    _check_len(data, 2, "NMT")
    try:
        command = NmtCommand(data[0])
    except ValueError:
        raise CodecError(f"NMT: unknown command specifier 0x{data[0]:02X}") from None
    _check_node_id(data[1], broadcast=True)
    return command, data[1]


# --- Heartbeat / boot-up (CiA 301 §7.2.8.3.2): 0x700 + node ID, 1 byte: toggle bit 7, state ----


def encode_heartbeat(state: NmtState, toggle: bool = False) -> bytes:
    """Heartbeat (or, with state BOOTUP, boot-up) payload; ``toggle`` is node guarding's bit 7."""
    return bytes((NmtState(state) | (0x80 if toggle else 0),))


def decode_heartbeat(data: bytes | bytearray | memoryview) -> NmtState:
    """NMT state reported by a heartbeat / boot-up / node-guarding reply (toggle bit ignored)."""
    _check_len(data, 1, "heartbeat")
    try:
        return NmtState(data[0] & 0x7F)
    except ValueError:
        raise CodecError(f"heartbeat: unknown NMT state 0x{data[0] & 0x7F:02X}") from None


# --- EMCY (CiA 301 §7.2.7): 0x080 + node ID, 8 bytes: code LE16, error register, 5 vendor -----

_EMCY: Final = struct.Struct("<HB5s")


@dataclass(frozen=True)
class Emcy:
    """One emergency message. ``error_code`` 0x0000 = error reset / no error (CiA 301 Tab. 21);
    ``error_register`` mirrors object 0x1001; ``vendor`` is the 5-byte manufacturer field."""

    error_code: int
    error_register: int
    vendor: bytes = bytes(5)

    def __post_init__(self) -> None:
        if not 0 <= self.error_code <= 0xFFFF:
            raise CodecError(f"EMCY error code must be 16 bits, got {self.error_code:#x}")
        if not 0 <= self.error_register <= 0xFF:
            raise CodecError(f"EMCY error register must be 8 bits, got {self.error_register:#x}")
        if len(self.vendor) != 5:
            raise CodecError(f"EMCY vendor field must be 5 bytes, got {len(self.vendor)}")


def encode_emcy(e: Emcy) -> bytes:
    """8-byte EMCY payload."""
    return _EMCY.pack(e.error_code, e.error_register, bytes(e.vendor))


def decode_emcy(data: bytes | bytearray | memoryview) -> Emcy:
    """Decode an 8-byte EMCY payload."""
    _check_len(data, 8, "EMCY")
    code, register, vendor = _EMCY.unpack(bytes(data))
    return Emcy(code, register, vendor)


# --- SDO (CiA 301 §7.2.4.3): 8 bytes: command byte, index LE16, subindex, 4 data bytes --------


class SdoCommand(IntEnum):
    """Client command specifier ``ccs`` (bits 7..5 of a request's first byte)."""

    DOWNLOAD_SEGMENT = 0
    INITIATE_DOWNLOAD = 1
    INITIATE_UPLOAD = 2
    UPLOAD_SEGMENT = 3
    ABORT = 4
    BLOCK_UPLOAD = 5
    BLOCK_DOWNLOAD = 6


class SdoServerCommand(IntEnum):
    """Server command specifier ``scs`` (bits 7..5 of a response's first byte)."""

    UPLOAD_SEGMENT = 0
    DOWNLOAD_SEGMENT = 1
    INITIATE_UPLOAD = 2
    INITIATE_DOWNLOAD = 3
    ABORT = 4
    BLOCK_DOWNLOAD = 5
    BLOCK_UPLOAD = 6


# Abort codes (CiA 301 Tab. 22)
SDO_ABORT_TOGGLE_BIT: Final = 0x05030000
SDO_ABORT_TIMEOUT: Final = 0x05040000
SDO_ABORT_UNKNOWN_COMMAND: Final = 0x05040001
SDO_ABORT_UNSUPPORTED_ACCESS: Final = 0x06010000
SDO_ABORT_WRITE_ONLY: Final = 0x06010001  # attempt to read a write-only object
SDO_ABORT_READ_ONLY: Final = 0x06010002  # attempt to write a read-only object
SDO_ABORT_OBJECT_DOES_NOT_EXIST: Final = 0x06020000
SDO_ABORT_CANNOT_MAP: Final = 0x06040041
SDO_ABORT_PDO_LENGTH_EXCEEDED: Final = 0x06040042
SDO_ABORT_PARAMETER_INCOMPATIBLE: Final = 0x06040043
SDO_ABORT_LENGTH_MISMATCH: Final = 0x06070010
SDO_ABORT_SUBINDEX_DOES_NOT_EXIST: Final = 0x06090011
SDO_ABORT_VALUE_RANGE: Final = 0x06090030  # invalid value for parameter (download only)
SDO_ABORT_VALUE_TOO_HIGH: Final = 0x06090031
SDO_ABORT_VALUE_TOO_LOW: Final = 0x06090032
SDO_ABORT_GENERAL: Final = 0x08000000
SDO_ABORT_CANNOT_STORE: Final = 0x08000020  # data cannot be transferred/stored to the application
SDO_ABORT_DEVICE_STATE: Final = 0x08000022

_SDO: Final = struct.Struct("<BHB4s")
_SDO_ABORT: Final = struct.Struct("<BHBI")
_E: Final = 0x02  # expedited
_S: Final = 0x01  # size indicated

SdoKind = Literal["upload", "download", "abort", "other"]


@dataclass(frozen=True)
class SdoRequest:
    """A decoded client -> server SDO frame.

    ``kind`` "upload" / "download" are expedited initiate requests; ``data`` holds a download's
    payload (1..4 bytes when the size is indicated, all 4 bytes when it is not — the server then
    takes as many as the object is long). "abort" carries ``abort_code``. Everything else
    (segmented and block transfers) is "other", with ``command`` telling which.
    """

    kind: SdoKind
    index: int
    subindex: int
    data: bytes = b""
    command: SdoCommand = SdoCommand.INITIATE_UPLOAD
    abort_code: int = 0
    size_indicated: bool = True


@dataclass(frozen=True)
class SdoResponse:
    """A decoded server -> client SDO frame (``data``: an expedited upload's payload)."""

    kind: SdoKind
    index: int
    subindex: int
    data: bytes = b""
    abort_code: int = 0
    command: SdoServerCommand = SdoServerCommand.INITIATE_UPLOAD


def _check_multiplexer(index: int, subindex: int) -> None:
    if not 0 <= index <= 0xFFFF:
        raise CodecError(f"SDO index must be 16 bits, got {index:#x}")
    if not 0 <= subindex <= 0xFF:
        raise CodecError(f"SDO subindex must be 8 bits, got {subindex:#x}")


def _check_expedited_payload(payload: bytes) -> None:
    if not 1 <= len(payload) <= 4:
        raise CodecError(f"expedited SDO payload must be 1..4 bytes, got {len(payload)}")


def _expedited(base: int, index: int, subindex: int, payload: bytes) -> bytes:
    _check_multiplexer(index, subindex)
    _check_expedited_payload(payload)
    command = base | ((4 - len(payload)) << 2) | _E | _S
    return _SDO.pack(command, index, subindex, bytes(payload).ljust(4, b"\x00"))


def encode_sdo_upload_request(index: int, subindex: int) -> bytes:
    """Initiate SDO upload (read) request: ``40 ii ii ss 00 00 00 00``."""
    _check_multiplexer(index, subindex)
    return _SDO.pack(SdoCommand.INITIATE_UPLOAD << 5, index, subindex, bytes(4))


def encode_sdo_download_request(index: int, subindex: int, payload: bytes) -> bytes:
    """Expedited, size-indicated SDO download (write) request of 1..4 bytes (``23/27/2B/2F``)."""
    return _expedited(SdoCommand.INITIATE_DOWNLOAD << 5, index, subindex, payload)


def encode_sdo_upload_response(index: int, subindex: int, payload: bytes) -> bytes:
    """Expedited, size-indicated SDO upload response of 1..4 bytes (``43/47/4B/4F``)."""
    return _expedited(SdoServerCommand.INITIATE_UPLOAD << 5, index, subindex, payload)


def encode_sdo_download_response(index: int, subindex: int) -> bytes:
    """Initiate SDO download response: ``60 ii ii ss 00 00 00 00``."""
    _check_multiplexer(index, subindex)
    return _SDO.pack(SdoServerCommand.INITIATE_DOWNLOAD << 5, index, subindex, bytes(4))


def encode_sdo_abort(index: int, subindex: int, code: int) -> bytes:
    """Abort SDO transfer (either direction): ``80 ii ii ss cc cc cc cc`` (code LE32)."""
    _check_multiplexer(index, subindex)
    if not 0 <= code <= 0xFFFFFFFF:
        raise CodecError(f"SDO abort code must be 32 bits, got {code:#x}")
    return _SDO_ABORT.pack(SdoCommand.ABORT << 5, index, subindex, code)


def _expedited_data(command: int, raw: bytes) -> tuple[bytes, bool]:
    if command & _S:
        return raw[: 4 - ((command >> 2) & 0x3)], True
    return raw, False


def decode_sdo_request(data: bytes | bytearray | memoryview) -> SdoRequest:
    """Decode a client -> server SDO frame (always 8 bytes, CiA 301 §7.2.4.3)."""
    _check_len(data, 8, "SDO request")
    command, index, subindex, raw = _SDO.unpack(bytes(data))
    ccs = command >> 5
    if ccs == SdoCommand.INITIATE_UPLOAD:
        return SdoRequest("upload", index, subindex, b"", SdoCommand.INITIATE_UPLOAD)
    if ccs == SdoCommand.INITIATE_DOWNLOAD:
        if command & _E:
            payload, sized = _expedited_data(command, raw)
            return SdoRequest(
                "download", index, subindex, payload, SdoCommand.INITIATE_DOWNLOAD, 0, sized
            )
        # segmented download initiation: raw holds the size (if indicated)
        return SdoRequest(
            "other", index, subindex, raw, SdoCommand.INITIATE_DOWNLOAD, 0, bool(command & _S)
        )
    if ccs == SdoCommand.ABORT:
        (code,) = struct.unpack("<I", raw)
        return SdoRequest("abort", index, subindex, b"", SdoCommand.ABORT, code)
    if ccs in (SdoCommand.BLOCK_UPLOAD, SdoCommand.BLOCK_DOWNLOAD):
        return SdoRequest("other", index, subindex, raw, SdoCommand(ccs))
    if ccs in (SdoCommand.DOWNLOAD_SEGMENT, SdoCommand.UPLOAD_SEGMENT):
        # segment frames carry no multiplexer: bytes 1..7 are segment data
        return SdoRequest("other", 0, 0, bytes(data[1:]), SdoCommand(ccs))
    raise CodecError(f"SDO request: invalid client command specifier {ccs} (byte 0x{command:02X})")


def decode_sdo_response(data: bytes | bytearray | memoryview) -> SdoResponse:
    """Decode a server -> client SDO frame (always 8 bytes)."""
    _check_len(data, 8, "SDO response")
    command, index, subindex, raw = _SDO.unpack(bytes(data))
    scs = command >> 5
    if scs == SdoServerCommand.INITIATE_UPLOAD:
        if command & _E:
            payload, _ = _expedited_data(command, raw)
            return SdoResponse("upload", index, subindex, payload)
        return SdoResponse("other", index, subindex, raw)  # segmented upload follows
    if scs == SdoServerCommand.INITIATE_DOWNLOAD:
        return SdoResponse("download", index, subindex, b"", 0, SdoServerCommand.INITIATE_DOWNLOAD)
    if scs == SdoServerCommand.ABORT:
        (code,) = struct.unpack("<I", raw)
        return SdoResponse("abort", index, subindex, b"", code, SdoServerCommand.ABORT)
    if scs in (SdoServerCommand.BLOCK_DOWNLOAD, SdoServerCommand.BLOCK_UPLOAD):
        return SdoResponse("other", index, subindex, raw, 0, SdoServerCommand(scs))
    if scs in (SdoServerCommand.UPLOAD_SEGMENT, SdoServerCommand.DOWNLOAD_SEGMENT):
        return SdoResponse("other", 0, 0, bytes(data[1:]), 0, SdoServerCommand(scs))
    raise CodecError(f"SDO response: invalid server command specifier {scs} (byte 0x{command:02X})")
