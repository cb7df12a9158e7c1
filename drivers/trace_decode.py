"""CANopen reading of recorded frames: what ``safehrc trace`` prints, one line per frame.

``FrameDecoder`` knows the arm's drives (``LinkSpec``): their node IDs, PDO layouts
(``drivers.pdo``, from the object dictionary as the link maps them) and unit scaling
(``drivers.units``). ``describe(msg)`` names the frame in CiA 301/402 words — NMT command and
target, SYNC, EMCY code and error register, SDO request/response with index:subindex, heartbeat
NMT state, TPDO statusword → CiA 402 state and position [counts → rad], RPDO controlword →
command and target torque [per mille of 0x6076 → joint N·m] — through the codec that decodes
them in the cycle (``drivers.codec``, ``drivers.cia402``), never a second one.
"""

from __future__ import annotations

import can

from safehrc.drivers import cia402, codec
from safehrc.drivers.od import load_od
from safehrc.drivers.pdo import PdoLayout, cst_rpdo_layout, cst_tpdo_layout
from safehrc.drivers.spec import LinkSpec
from safehrc.drivers.units import JointScaling
from safehrc.errors import Cia402Error


class FrameDecoder:
    """Frames of one arm's buses in CANopen terms (module docstring)."""

    def __init__(self, spec: LinkSpec) -> None:
        self.spec = spec
        sensor = spec.torque_sensor
        mapped = None if sensor is None else (sensor.index, sensor.subindex)
        self.node_ids = [d.node_id for d in spec.drives]
        self.names = {d.node_id: d.name for d in spec.drives}
        self.tpdo: dict[int, tuple[int, PdoLayout]] = {}
        self.rpdo: dict[int, tuple[int, PdoLayout]] = {}
        self.scaling = [JointScaling.of(d) for d in spec.drives]
        for j, drive in enumerate(spec.drives):
            od = load_od(drive.node_id, spec.dcf)
            tpdo = cst_tpdo_layout(od, drive.node_id, mapped)
            rpdo = cst_rpdo_layout(od, drive.node_id)
            self.tpdo[tpdo.cob_id] = (j, tpdo)
            self.rpdo[rpdo.cob_id] = (j, rpdo)

    def describe(self, msg: can.Message) -> str:
        """One frame in CANopen terms; a frame that does not decode says why."""
        cob = msg.arbitration_id
        data = bytes(msg.data)
        if msg.is_error_frame:
            return "error frame" + (" (bus-off)" if cob & codec.CAN_ERR_BUSOFF else "")
        if msg.is_extended_id:
            return "29-bit frame (not CANopen's pre-defined connection set)"
        try:
            return self._describe(cob, data)
        except (codec.CodecError, Cia402Error) as exc:
            return f"undecodable: {exc}"

    def _node(self, node_id: int) -> str:
        name = self.names.get(node_id)
        return f"node {node_id}" + (f" ({name})" if name else " (not in the config)")

    def _describe(self, cob: int, data: bytes) -> str:
        if cob in self.tpdo:
            return self._tpdo(*self.tpdo[cob], data)
        if cob in self.rpdo:
            return self._rpdo(*self.rpdo[cob], data)
        kind, node_id, pdo_number = codec.classify(cob)
        if kind is codec.FrameKind.SYNC:
            return "SYNC"
        if kind is codec.FrameKind.NMT:
            command, target = codec.decode_nmt(data)
            return f"NMT {command.name} -> {'all nodes' if target == 0 else self._node(target)}"
        if kind is codec.FrameKind.HEARTBEAT:
            state = codec.decode_heartbeat(data)
            what = "boot-up" if state is codec.NmtState.BOOTUP else f"heartbeat {state.name}"
            return f"{what} {self._node(node_id)}"
        if kind is codec.FrameKind.EMCY:
            emcy = codec.decode_emcy(data)
            return (
                f"EMCY {self._node(node_id)}: error code 0x{emcy.error_code:04X}, "
                f"error register 0x{emcy.error_register:02X}"
                + (" (error reset)" if emcy.error_code == 0 else "")
            )
        if kind is codec.FrameKind.SDO_REQUEST:
            request = codec.decode_sdo_request(data)
            return f"SDO request -> {self._node(node_id)}: {_sdo(request)}"
        if kind is codec.FrameKind.SDO_RESPONSE:
            response = codec.decode_sdo_response(data)
            return f"SDO response <- {self._node(node_id)}: {_sdo(response)}"
        if kind in (codec.FrameKind.TPDO, codec.FrameKind.RPDO):
            return f"{kind.name}{pdo_number} {self._node(node_id)} (no layout in the config)"
        return f"unknown COB-ID 0x{cob:03X}"

    def _tpdo(self, joint: int, layout: PdoLayout, data: bytes) -> str:
        values = layout.unpack(data)
        statusword, counts = int(values[0]), int(values[1])
        state = cia402.decode_statusword(statusword)
        q = self.scaling[joint].counts_to_rad(counts)
        text = (
            f"TPDO1 {self._node(self.node_ids[joint])}: statusword 0x{statusword:04X} "
            f"{state.value}, position {counts} counts = {q:+.6f} rad"
        )
        if len(values) > 2:
            text += f", torque sensor input {int(values[2])}"
        return text

    def _rpdo(self, joint: int, layout: PdoLayout, data: bytes) -> str:
        controlword, permille = (int(v) for v in layout.unpack(data))
        command = cia402.decode_command(controlword)
        tau = self.scaling[joint].permille_to_nm(permille)
        return (
            f"RPDO1 {self._node(self.node_ids[joint])}: controlword 0x{controlword:04X} "
            f"{command.name}, target torque {permille} per mille = {tau:+.4f} N·m"
        )


def _sdo(frame: codec.SdoRequest | codec.SdoResponse) -> str:
    where = f"0x{frame.index:04X}:{frame.subindex:02X}"
    if frame.kind == "upload":
        return f"upload {where}" + (f" = {frame.data.hex(' ')}" if frame.data else "")
    if frame.kind == "download":
        return f"download {where}" + (f" = {frame.data.hex(' ')}" if frame.data else " done")
    if frame.kind == "abort":
        return f"abort {where}, code 0x{frame.abort_code:08X}"
    return f"{frame.command.name.lower()} {where}"
