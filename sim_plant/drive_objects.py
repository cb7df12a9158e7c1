"""The object dictionary of a simulated drive: the values of every object, loaded from the DCF,
and the rules CiA 301 sets on reading and writing them over SDO and on configuring PDOs.

The drive (``sim_plant.drive``) owns one and gives the writes their effects (a controlword acts,
a new mapping recompiles the PDOs); this class only stores, checks and compiles. Abort codes are
CiA 301 Tab. 22's; PDO parameters follow CiA 301 §7.5.2.35–38.
"""

from __future__ import annotations

import struct
from dataclasses import dataclass
from typing import Final

import canopen
from canopen.objectdictionary import ODVariable, datatypes

from safehrc.drivers import cia402
from safehrc.drivers.cia402 import State402
from safehrc.drivers.codec import (
    SDO_ABORT_CANNOT_MAP,
    SDO_ABORT_CANNOT_STORE,
    SDO_ABORT_DEVICE_STATE,
    SDO_ABORT_LENGTH_MISMATCH,
    SDO_ABORT_OBJECT_DOES_NOT_EXIST,
    SDO_ABORT_PDO_LENGTH_EXCEEDED,
    SDO_ABORT_READ_ONLY,
    SDO_ABORT_SUBINDEX_DOES_NOT_EXIST,
    SDO_ABORT_UNSUPPORTED_ACCESS,
    SDO_ABORT_VALUE_RANGE,
    SDO_ABORT_VALUE_TOO_HIGH,
    SDO_ABORT_VALUE_TOO_LOW,
    SDO_ABORT_WRITE_ONLY,
)
from safehrc.drivers.od import iter_variables
from safehrc.drivers.pdo import MAX_PDO_BITS, STRUCT_CHARS

Value = int | float | bytes
Key = tuple[int, int]

PDO_NOT_VALID: Final = 1 << 31
SIGNATURE_SAVE: Final = 0x65766173  # "save" (0x1010)
SIGNATURE_LOAD: Final = 0x64616F6C  # "load" (0x1011)
_COB_EXTENDED: Final = 1 << 29
_ABSENT: Final = object()  # an object missing from the store
_VALID_TRANSMISSION_TYPES: Final = frozenset((*range(0, 241), 254, 255))

# CiA 402 modes of operation (0x6060) -> bit of supported drive modes 0x6502
_MODE_BITS: Final = {1: 0, 2: 1, 3: 2, 4: 3, 6: 5, 7: 6, 8: 7, 9: 8, 10: 9}


def _restricted_cob_id(cob: int) -> bool:
    """CiA 301 §7.3.5 restricted CAN-IDs (NMT, SYNC/EMCY, TIME, SDO, NMT error control, LSS)."""
    return (
        cob <= 0x07F
        or 0x101 <= cob <= 0x180
        or 0x581 <= cob <= 0x5FF
        or 0x601 <= cob <= 0x67F
        or 0x6E0 <= cob <= 0x6FF
        or cob >= 0x701
    )


@dataclass(frozen=True)
class Pdo:
    """A PDO as the object dictionary configures it, compiled for the cycle."""

    number: int  # 1..4
    receive: bool
    cob_id: int  # 11-bit
    valid: bool
    transmission_type: int
    entries: tuple[Key, ...]
    packer: struct.Struct | None  # None: mapping unusable or empty

    @property
    def size(self) -> int:
        return 0 if self.packer is None else self.packer.size


def error_register_for(error_code: int) -> int:
    """Error register 0x1001 bits for an emergency error code (CiA 301 §7.5.2.2): generic (0)
    plus current (1, 0x2xxx), voltage (2, 0x3xxx), temperature (3, 0x4xxx), communication
    (4, 0x81xx/0x82xx), device profile (5, other 0x8xxx), manufacturer (7, 0xFFxx)."""
    if error_code == 0:
        return 0
    register = 0x01
    group = error_code >> 12
    if group == 0x2:
        register |= 0x02
    elif group == 0x3:
        register |= 0x04
    elif group == 0x4:
        register |= 0x08
    elif error_code & 0xFF00 in (0x8100, 0x8200):
        register |= 0x10
    elif group == 0x8:
        register |= 0x20
    elif error_code & 0xFF00 == 0xFF00:
        register |= 0x80
    return register


class DriveObjects:
    """Every object of ``od`` for node ``node_id``: its variables (``vars``), the values after
    power-on (``initial``) and now (``values``, a dict the drive reads and writes directly).

    Initial values come from the DCF (``ParameterValue`` over ``DefaultValue``); COB-IDs a DCF
    gives absolute for its commissioned node follow ``node_id``; the motor rated torque 0x6076
    is set from ``rated_torque_nm`` in µN·m, as the EPOS4 stores it.
    """

    def __init__(self, node_id: int, od: canopen.ObjectDictionary, rated_torque_nm: float) -> None:
        self.node_id = node_id
        self.vars: dict[Key, ODVariable] = {(v.index, v.subindex): v for v in iter_variables(od)}
        self.indices = frozenset(index for index, _ in self.vars)
        self.initial: dict[Key, Value] = {k: self._initial_value(v) for k, v in self.vars.items()}
        self._initial_overrides(rated_torque_nm)
        self.values: dict[Key, Value] = dict(self.initial)
        # torque_limit_permille of the last values of the objects it reads (called each SYNC)
        self._limit_inputs: tuple[object, ...] | None = None
        self._limit = 0

    def reset_application(self) -> None:
        """NMT reset node: every object back to its power-on value (in place)."""
        self.values.clear()
        self.values.update(self.initial)

    def reset_communication(self) -> None:
        """NMT reset communication: 0x1000..0x1FFF back, except the error register 0x1001 and
        the error history 0x1003."""
        for key, value in self.initial.items():
            if 0x1000 <= key[0] <= 0x1FFF and key[0] not in (0x1001, 0x1003):
                self.values[key] = value

    def _initial_value(self, var: ODVariable) -> Value:
        raw = var.value if var.value is not None else var.default
        dt = var.data_type
        if dt in (datatypes.VISIBLE_STRING, datatypes.UNICODE_STRING):
            text = raw if isinstance(raw, str) else ""
            codec = "ascii" if dt == datatypes.VISIBLE_STRING else "utf_16_le"
            return text.encode(codec, errors="replace")
        if dt in (datatypes.OCTET_STRING, datatypes.DOMAIN):
            return bytes(raw) if isinstance(raw, (bytes, bytearray)) else b""
        if dt in datatypes.FLOAT_TYPES:
            return float(raw) if raw is not None else 0.0
        value = int(raw) if raw is not None else 0
        if var.relative and not self._parameter_value_relative(var) and value & 0x7F:
            # a DCF's absolute COB-ID for its commissioned node: follow our node ID
            value = (value & ~0x7F) | self.node_id
        return value

    @staticmethod
    def _parameter_value_relative(var: ODVariable) -> bool:
        raw = getattr(var, "value_raw", None)
        return isinstance(raw, str) and "$NODEID" in raw.upper()

    def _initial_overrides(self, rated_torque_nm: float) -> None:
        init = self.initial
        if (0x6076, 0) in init:  # µN·m on the EPOS4
            init[(0x6076, 0)] = round(rated_torque_nm * 1e6)
        if (0x6064, 0) in init:
            init[(0x6064, 0)] = 0
        if (0x6041, 0) in init:
            init[(0x6041, 0)] = cia402.encode_statusword(State402.NOT_READY_TO_SWITCH_ON)

    def exists(self, index: int, subindex: int) -> int:
        if (index, subindex) in self.vars:
            return 0
        if index in self.indices:
            return SDO_ABORT_SUBINDEX_DOES_NOT_EXIST
        return SDO_ABORT_OBJECT_DOES_NOT_EXIST

    def encode(self, key: Key) -> bytes:
        var = self.vars[key]
        value = self.values[key]
        if isinstance(value, bytes):
            return value
        packer = ODVariable.STRUCT_TYPES.get(var.data_type or -1)
        return b"" if packer is None else bytes(packer.pack(value))

    def upload(self, index: int, subindex: int) -> tuple[int, bytes]:
        """An expedited SDO upload: (abort code or 0, the value's bytes)."""
        code = self.exists(index, subindex)
        if code:
            return code, b""
        key = (index, subindex)
        if not readable(self.vars[key]):
            return SDO_ABORT_WRITE_ONLY, b""
        payload = self.encode(key)
        if not 1 <= len(payload) <= 4:
            return SDO_ABORT_UNSUPPORTED_ACCESS, b""
        return 0, payload

    def decode_download(
        self, index: int, subindex: int, payload: bytes, sized: bool
    ) -> tuple[int, Value]:
        """An expedited SDO download's value: (abort code or 0, the value), checked against the
        object's access, length and value range (LowLimit/HighLimit)."""
        code = self.exists(index, subindex)
        if code:
            return code, 0
        var = self.vars[(index, subindex)]
        if not writable(var):
            return SDO_ABORT_READ_ONLY, 0
        dt = var.data_type
        if dt not in ODVariable.STRUCT_TYPES:
            return 0, bytes(payload)
        packer = ODVariable.STRUCT_TYPES[dt]
        if not sized:
            payload = payload[: packer.size]
        if len(payload) != packer.size:
            return SDO_ABORT_LENGTH_MISMATCH, 0
        (unpacked,) = packer.unpack(payload)
        value = int(unpacked) if not isinstance(unpacked, float) else unpacked
        if var.min is not None and value < var.min:
            return SDO_ABORT_VALUE_TOO_LOW, 0
        if var.max is not None and value > var.max:
            return SDO_ABORT_VALUE_TOO_HIGH, 0
        return 0, value

    def accept_download(self, key: Key, value: Value) -> int | None:
        """CiA 301's and CiA 402's rules on writing ``value`` to ``key`` beyond its type and
        range: None to store it, else the transfer's result without storing (an abort code, or
        0 for a store/restore command 0x1010/0x1011 with its signature). Clearing the error
        history 0x1003 (value 0) is done here."""
        index, subindex = key
        if 0x1400 <= index <= 0x1403 or 0x1800 <= index <= 0x1803:
            return self.check_pdo_communication(index, subindex, int(value)) or None
        if 0x1600 <= index <= 0x1603 or 0x1A00 <= index <= 0x1A03:
            return self.check_pdo_mapping(index, subindex, int(value)) or None
        if index in (0x1010, 0x1011) and subindex >= 1:
            signature = SIGNATURE_SAVE if index == 0x1010 else SIGNATURE_LOAD
            return 0 if value == signature else SDO_ABORT_CANNOT_STORE
        if key == (0x1003, 0):
            if value != 0:
                return SDO_ABORT_VALUE_RANGE
            for sub in range(1, 256):
                if (0x1003, sub) in self.values:
                    self.values[(0x1003, sub)] = 0
        mode_refused = key == (0x6060, 0) and not self.mode_supported(int(value))
        if mode_refused or (key == (0x605A, 0) and not 0 <= int(value) <= 8):
            return SDO_ABORT_VALUE_RANGE
        return None

    def push_error(self, error_code: int) -> None:
        """Pre-defined error field 0x1003: the newest code first, the count in sub-index 0."""
        subs = sorted(s for (i, s) in self.vars if i == 0x1003 and s >= 1)
        if not subs:
            return
        for new, old in zip(reversed(subs[1:]), reversed(subs[:-1]), strict=True):
            self.values[(0x1003, new)] = self.values[(0x1003, old)]
        self.values[(0x1003, subs[0])] = error_code
        count = int(self.values.get((0x1003, 0), 0))
        self.values[(0x1003, 0)] = min(count + 1, len(subs))

    def set_analog_input(self, number: int, millivolts: int) -> None:
        """The voltage at analog input ``number`` (1, 2) as the drive samples it [mV]: EPOS4
        0x3160:number (INTEGER16, saturated), packed into the next TPDO that maps it."""
        key = (0x3160, number)
        if key in self.values:
            self.values[key] = max(-0x8000, min(0x7FFF, int(millivolts)))

    def torque_limit_permille(self) -> int:
        """The torque limit [per mille of 0x6076]: max torque 0x6072 if the dictionary has it
        (the EPOS4's has not), else output current limit 0x3001:02 / nominal current 0x3001:01;
        and the 0x6071 value range. Recomputed only when one of those values changed."""
        store = self.values
        inputs = (
            store.get((0x6072, 0), _ABSENT),
            store.get((0x3001, 1), _ABSENT),
            store.get((0x3001, 2), _ABSENT),
        )
        if inputs == self._limit_inputs:
            return self._limit
        limit = 0x7FFF
        if (0x6072, 0) in store:
            limit = min(limit, int(store[(0x6072, 0)]))
        elif (0x3001, 1) in store and (0x3001, 2) in store and int(store[(0x3001, 1)]) > 0:
            limit = min(limit, int(store[(0x3001, 2)]) * 1000 // int(store[(0x3001, 1)]))
        var = self.vars.get((0x6071, 0))
        if var is not None and var.max is not None and var.min is not None:
            limit = min(limit, int(var.max), -int(var.min))
        self._limit_inputs = inputs
        self._limit = max(limit, 0)
        return self._limit

    def check_pdo_communication(self, index: int, subindex: int, value: int) -> int:
        if subindex == 1:
            current = int(self.values[(index, 1)])
            if value & _COB_EXTENDED:
                return SDO_ABORT_VALUE_RANGE  # 29-bit identifiers not supported
            if not value & PDO_NOT_VALID:
                cob = value & 0x7FF
                if _restricted_cob_id(cob) or value & 0x1FFFF800:
                    return SDO_ABORT_VALUE_RANGE
                if not current & PDO_NOT_VALID and (current & 0x1FFFFFFF) != (value & 0x1FFFFFFF):
                    return SDO_ABORT_VALUE_RANGE  # COB-ID of an existing PDO cannot change
        elif subindex == 2 and value not in _VALID_TRANSMISSION_TYPES:
            return SDO_ABORT_VALUE_RANGE
        return 0

    def check_pdo_mapping(self, index: int, subindex: int, value: int) -> int:
        receive = index < 0x1A00
        communication = index - 0x200
        if not int(self.values.get((communication, 1), PDO_NOT_VALID)) & PDO_NOT_VALID:
            return SDO_ABORT_DEVICE_STATE  # PDO exists: mapping is read-only
        if subindex == 0:
            bits = 0
            for sub in range(1, value + 1):
                entry = self.values.get((index, sub))
                if entry is None:
                    return SDO_ABORT_VALUE_TOO_HIGH
                code = self.check_mapping_entry(int(entry), receive)
                if code or not entry:
                    return code or SDO_ABORT_CANNOT_MAP
                bits += int(entry) & 0xFF
            return SDO_ABORT_PDO_LENGTH_EXCEEDED if bits > MAX_PDO_BITS else 0
        if int(self.values.get((index, 0), 0)) != 0:
            return SDO_ABORT_DEVICE_STATE  # entries are writable only while sub-index 0 is 0
        return self.check_mapping_entry(value, receive)

    def check_mapping_entry(self, entry: int, receive: bool) -> int:
        if entry == 0:
            return 0
        key = (entry >> 16, (entry >> 8) & 0xFF)
        var = self.vars.get(key)
        if var is None:
            return SDO_ABORT_OBJECT_DOES_NOT_EXIST
        if not var.pdo_mappable or var.data_type not in STRUCT_CHARS:
            return SDO_ABORT_CANNOT_MAP
        if not (writable(var) if receive else readable(var)):
            return SDO_ABORT_CANNOT_MAP
        if entry & 0xFF != struct.calcsize(STRUCT_CHARS[var.data_type]) * 8:
            return SDO_ABORT_CANNOT_MAP
        return 0

    def mode_supported(self, mode: int) -> bool:
        bit = _MODE_BITS.get(mode)
        supported = int(self.values.get((0x6502, 0), 0))
        return bit is not None and bool(supported >> bit & 1)

    def compile_pdo(self, number: int, receive: bool) -> Pdo | None:
        communication = (0x1400 if receive else 0x1800) + number - 1
        mapping = communication + 0x200
        raw_cob = self.values.get((communication, 1))
        if raw_cob is None:
            return None
        cob = int(raw_cob)
        count = int(self.values.get((mapping, 0), 0))
        entries: list[Key] = []
        chars = ""
        usable = True
        for sub in range(1, count + 1):
            entry = int(self.values.get((mapping, sub), 0))
            key = (entry >> 16, (entry >> 8) & 0xFF)
            if self.check_mapping_entry(entry, receive) or entry == 0:
                usable = False
                break
            entries.append(key)
            chars += STRUCT_CHARS[self.vars[key].data_type or -1]  # checked by the entry test
        packer = struct.Struct("<" + chars) if usable and entries else None
        if packer is not None and packer.size * 8 > MAX_PDO_BITS:
            packer = None
        return Pdo(
            number=number,
            receive=receive,
            cob_id=cob & 0x7FF,
            valid=not cob & PDO_NOT_VALID,
            transmission_type=int(self.values.get((communication, 2), 255)),
            entries=tuple(entries),
            packer=packer,
        )


def readable(var: ODVariable) -> bool:
    return "r" in var.access_type or var.access_type == "const"


def writable(var: ODVariable) -> bool:
    return "w" in var.access_type
