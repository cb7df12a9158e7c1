"""A simulated CiA 402 drive (CANopen slave) in cyclic synchronous torque, one per joint.

The drive is what the simulated plant puts on the CAN bus in front of the rigid-body dynamics.
It answers exactly the frames an EPOS4 would, from an object-dictionary value store loaded from
the DCF, and it is fully deterministic: no threads, no clocks — frames (:meth:`handle`), SYNCs
(:meth:`on_sync`), position samples (:meth:`latch_position`) and elapsed time (:meth:`tick`)
are its only inputs.

One period, as the plant drives it (DESIGN.md "One cycle")::

    SYNC  -> tau, frames = drive.on_sync(v)         # latch RPDOs, 402 transition, torque
             plant integrates (k, k+1] with tau
             frames += drive.latch_position(q)      # 0x6064 <- counts(q); TPDOs
    other frames on the bus -> drive.handle(cob_id, data) -> frames to send

Modelled (CiA 301 / CiA 402):

- NMT: boot-up message (0x700 + node ID, ``00``) from :meth:`boot` and after reset node /
  reset communication; PRE-OPERATIONAL, OPERATIONAL, STOPPED (no SDO, no PDO, no EMCY).
  Leaving OPERATIONAL while OPERATION ENABLED applies the abort connection option code 0x6007
  (DCF: 3 = quick stop; 1 = fault 0x8130, 2 = disable voltage, 0 = nothing). Reset
  communication restores 0x1000..0x1FFF except the error register 0x1001 and history 0x1003.
- SDO server (expedited only, ``sim_plant.sdo_server``) on 0x600/0x580 + node ID against the
  object dictionary (``sim_plant.drive_objects``: values from the DCF, CiA 301's access, length,
  range and PDO-parameter rules).
- PDOs: the four RPDOs and TPDOs as configured in the store (any mapping written over SDO).
  RPDOs of transmission type 0..240 are buffered and applied at the next SYNC, 254/255 on
  reception; a too-short RPDO is dropped with EMCY 0x8210, a too-long one used with EMCY 0x8220.
  TPDOs of type 1..240 are sent every n-th SYNC, 0 on a SYNC after a change, 254/255 on change;
  a TPDO with nothing mapped is not sent.
- CiA 402 state machine (:mod:`safehrc.drivers.cia402`) run at each SYNC on the controlword
  0x6040 (an SDO write of 0x6040 acts at once). After boot the drive is in SWITCH ON DISABLED
  (transitions 0 and 1 happen during initialisation).
- Torque: zero unless OPERATION ENABLED with modes of operation display 0x6061 = 10 (CST);
  then target torque 0x6071 [per mille of 0x6076] saturated at the drive's torque limit — max
  torque 0x6072 if the dictionary has it (the EPOS4 DCF has not), else the EPOS4 output current
  limit 0x3001:02 / nominal current 0x3001:01 (DCF: 9520 / 4760 mA = 2000 per mille), and the
  0x6071 value range — and at ``torque_limit_nm`` at the joint. Statusword bit 11 (internal
  limit active) reports saturation. The torque set at a SYNC acts for the whole coming period.
- Quick stop and fault reaction on the drive's own velocity loop (``sim_plant.drive_motion``,
  v = the joint velocity the plant gives at each SYNC). Quick stop option code 0x605A: 0 = no
  ramp, 1/5 = slow down ramp 0x6084, 2/6 (3, 4, 7, 8 taken as 2, 6) = quick stop ramp 0x6085,
  from the velocity at the first SYNC in QUICK STOP ACTIVE to standstill (0x30E0); then 0..4 ->
  SWITCH ON DISABLED (transition 12), 5..8 -> stay in QUICK STOP ACTIVE holding rest, target
  reached (bit 10), until disable voltage (12) or enable operation (16). Fault reaction option
  code 0x605E likewise: 0 = FAULT one SYNC after :meth:`inject_fault`, 1 / 2 = the slow down /
  quick stop ramp in FAULT REACTION ACTIVE, FAULT at standstill. Decelerations in rpm/s and the
  standstill window in rpm at the motor (0x60AA, 0x60A9), divided by the gear ratio.
- Holding brake (0x3158, ``brake_engaged``): engaged 0x3158:01 after the drive stops producing
  torque (OPERATION ENABLED, or a stop ramp), released 0x3158:02 after it starts again; the
  drive holds rest until it grips.
- Heartbeat consumer 0x1016: a producer silent for longer than its time (from its first
  heartbeat on) sends EMCY 0x8130; then error behaviour 0x1029:01 (0 = PRE-OPERATIONAL, 2 =
  STOPPED, both leaving OPERATIONAL; 1 = no change, the abort connection option alone).
- Motor rated torque 0x6076: the EPOS4 stores it in µN·m (DCF: 512871 µN·m = nominal current
  4760 mA × torque constant 107746 µN·m/A; CiA 402 says mN·m). The drive sets it from
  ``scaling.rated_torque_nm`` and converts with the stored value (an SDO write changes it).
- Heartbeat 0x1017 [ms] on the drive's own time base, advanced by ``sync_period_s`` at every
  SYNC (``heartbeat_every_syncs``) or by :meth:`tick`. ``$NODEID``-relative COB-IDs follow it.
- Analog input voltages 0x3160:01/02 [mV], as the plant sets them (``objects.set_analog_input``).

Not modelled: segmented/block SDO, RTR, SYNC counter, node guarding, LSS, store/restore to
non-volatile memory (the signatures are accepted), modes other than CST producing torque,
analog input functions 0x3161 and adjustments 0x3163. Not thread-safe: one owner calls all.
"""

from __future__ import annotations

import math
from dataclasses import replace
from typing import Final

import canopen

from safehrc.drivers import cia402
from safehrc.drivers.cia402 import State402
from safehrc.drivers.codec import (
    HEARTBEAT_BASE,
    NMT_COB_ID,
    CodecError,
    Emcy,
    NmtCommand,
    NmtState,
    decode_nmt,
    encode_emcy,
    encode_heartbeat,
)
from safehrc.drivers.od import load_od
from safehrc.drivers.units import JointScaling
from safehrc.errors import DriveError
from safehrc.sim_plant.drive_motion import (
    VELOCITY_LOOP_BANDWIDTH_RAD_S,
    DriveStop,
    HeartbeatConsumer,
    HoldingBrake,
)
from safehrc.sim_plant.drive_objects import (
    PDO_NOT_VALID,
    DriveObjects,
    Key,
    Pdo,
    Value,
    error_register_for,
)
from safehrc.sim_plant.drive_pdo import TpdoSchedule, write_rpdo
from safehrc.sim_plant.sdo_server import SdoServer

Frame = tuple[int, bytes]
_TORQUE_STATES: Final = frozenset(
    {State402.OPERATION_ENABLED, State402.QUICK_STOP_ACTIVE, State402.FAULT_REACTION_ACTIVE}
)

MODE_CST: Final = 10

EMCY_PDO_LENGTH_ERROR: Final = 0x8210  # PDO not processed due to length error
EMCY_PDO_LENGTH_EXCEEDED: Final = 0x8220
EMCY_CONNECTION_LOST: Final = 0x8130  # life guard error or heartbeat error (0x6007 = 1)

_INT32: Final = 1 << 32


class SimulatedDrive:
    """A simulated CiA 402 slave (EPOS4 class) for joint scaling ``scaling``.

    ``od``: the object dictionary (default: :func:`safehrc.drivers.od.load_od` of the shipped
    EPOS4 DCF for ``node_id``); ``torque_limit_nm``: saturation of the applied joint torque
    [N·m]; ``heartbeat_every_syncs``: advance the heartbeat time base by ``sync_period_s`` [s] at
    every SYNC (otherwise the owner calls :meth:`tick`); ``inertia`` [kg·m²] and
    ``velocity_bandwidth_rad_s``: its velocity loop's tuning (``sim_plant.drive_motion``).

    The drive starts in INITIALISATION and ignores the bus until :meth:`boot` (which returns the
    boot-up frame) is called.
    """

    def __init__(
        self,
        node_id: int,
        scaling: JointScaling,
        od: canopen.ObjectDictionary | None = None,
        *,
        torque_limit_nm: float | None = None,
        heartbeat_every_syncs: bool = True,
        sync_period_s: float = 0.001,
        inertia: float = 1.0,
        velocity_bandwidth_rad_s: float = VELOCITY_LOOP_BANDWIDTH_RAD_S,
    ) -> None:
        if not 1 <= node_id <= 127:
            raise DriveError(f"node ID must be in 1..127, got {node_id}")
        if torque_limit_nm is not None and not (
            math.isfinite(torque_limit_nm) and torque_limit_nm >= 0
        ):
            raise DriveError(f"torque limit must be finite and >= 0, got {torque_limit_nm!r}")
        if not (math.isfinite(sync_period_s) and sync_period_s > 0):
            raise DriveError(f"SYNC period must be positive, got {sync_period_s!r}")
        self.node_id = node_id
        self.scaling = scaling
        self.od = load_od(node_id) if od is None else od
        self.torque_limit_nm = torque_limit_nm
        self.heartbeat_every_syncs = heartbeat_every_syncs
        self.sync_period_s = sync_period_s

        self.objects = DriveObjects(node_id, self.od, scaling.rated_torque_nm)
        self._vars = self.objects.vars
        self._store = self.objects.values  # the same dict: the drive reads and writes it
        self._sdo = SdoServer(self.objects, self._write)
        self._nmt = NmtState.BOOTUP
        self._state = State402.NOT_READY_TO_SWITCH_ON
        self._prev_controlword = 0
        self._controlword_stale = False  # see _leave_operational
        self._torque_nm = 0.0
        self._position_counts = 0
        self._sync_count = 0
        self._sw_extra = 0
        self._heartbeat_us = 0
        self._time_us = 0  # the drive's own time base (heartbeat consumer)
        self._velocity = 0.0  # joint velocity at the last SYNC [rad/s]
        self._stop = DriveStop(inertia, sync_period_s, velocity_bandwidth_rad_s)
        self._brake = HoldingBrake(0.0, 0.0)
        self._consumer = HeartbeatConsumer()
        self._rpdo_buffer: dict[int, bytes] = {}
        self._rpdos: tuple[Pdo, ...] = ()
        self._tpdos: tuple[Pdo, ...] = ()
        self._rpdo_by_cob: dict[int, Pdo] = {}
        self._tpdo_schedule = TpdoSchedule()
        self._torque_scaling = scaling
        self._refresh()

    # --- properties ------------------------------------------------------------------------------

    @property
    def state_402(self) -> State402:
        """CiA 402 state."""
        return self._state

    @property
    def nmt_state(self) -> NmtState:
        """NMT state (BOOTUP until :meth:`boot`: the node is initialising)."""
        return self._nmt

    @property
    def torque_nm(self) -> float:
        """Joint torque applied for the current period [N·m]."""
        return self._torque_nm

    @property
    def brake_engaged(self) -> bool:
        """The holding brake grips the joint (0x3158:03)."""
        return self._brake.engaged

    @property
    def position_counts(self) -> int:
        """Last latched position actual value 0x6064 [counts]."""
        return self._position_counts

    @property
    def statusword(self) -> int:
        """Statusword 0x6041 as the drive would send it now."""
        return int(self._store.get((0x6041, 0), 0))

    @property
    def sdo_rx_errors(self) -> int:
        """Malformed SDO requests ignored."""
        return self._sdo.rx_errors

    @property
    def sync_count(self) -> int:
        """SYNCs received since boot."""
        return self._sync_count

    def value(self, index: int, subindex: int = 0) -> Value:
        """Current value of an object in the store (KeyError if absent)."""
        return self._store[(index, subindex)]

    # --- NMT -------------------------------------------------------------------------------------

    def boot(self) -> list[Frame]:
        """Power-on: initialise every object from the DCF, enter PRE-OPERATIONAL and SWITCH ON
        DISABLED, return the boot-up frame (0x700 + node ID, ``00``)."""
        return self._reset(application=True)

    def _reset(self, *, application: bool) -> list[Frame]:
        if self._nmt is NmtState.OPERATIONAL:
            self._leave_operational()
        if application:
            self.objects.reset_application()
            self._prev_controlword = 0
            self._sw_extra = 0
            self._torque_nm = 0.0
            self._position_counts = 0
            self._sync_count = 0
            self._set_state(State402.SWITCH_ON_DISABLED)  # transitions 0 and 1
            self._stop.end()  # power lost with the reset: nothing holds until the brake grips
        else:
            self.objects.reset_communication()
        self._nmt = NmtState.PRE_OPERATIONAL
        self._rpdo_buffer.clear()
        self._heartbeat_us = 0
        self._refresh()
        return [(HEARTBEAT_BASE + self.node_id, encode_heartbeat(NmtState.BOOTUP))]

    def _set_nmt(self, new: NmtState) -> list[Frame]:
        frames: list[Frame] = []
        if self._nmt is NmtState.OPERATIONAL and new is not NmtState.OPERATIONAL:
            frames = self._leave_operational()
        if new is NmtState.OPERATIONAL and self._nmt is not NmtState.OPERATIONAL:
            self._tpdo_schedule.restart()
        self._nmt = new
        return frames

    def _leave_operational(self) -> list[Frame]:
        """Abort connection option code 0x6007 (CiA 402-2 §6.3.1) when the PDO link goes.

        The last controlword stays in 0x6040, but it is the master's command from before the
        link went: the state machine ignores it until a new one is written (an ENABLE
        OPERATION still stored would otherwise undo the quick stop at the next SYNC)."""
        self._rpdo_buffer.clear()
        return self._abort_connection()

    def _abort_connection(self) -> list[Frame]:
        self._controlword_stale = True
        if self._state is not State402.OPERATION_ENABLED:
            return []
        option = int(self._store.get((0x6007, 0), 0))
        if option == 1:
            return self._fault(EMCY_CONNECTION_LOST)
        if option == 2:
            self._set_state(State402.SWITCH_ON_DISABLED)
        elif option == 3:
            self._set_state(State402.QUICK_STOP_ACTIVE)
        self._torque_nm = 0.0
        return []

    def _handle_nmt(self, data: bytes) -> list[Frame]:
        try:
            command, node = decode_nmt(data)
        except CodecError:
            return []
        if node not in (0, self.node_id):
            return []
        if command is NmtCommand.START_REMOTE_NODE:
            return self._set_nmt(NmtState.OPERATIONAL)
        if command is NmtCommand.STOP_REMOTE_NODE:
            return self._set_nmt(NmtState.STOPPED)
        if command is NmtCommand.ENTER_PRE_OPERATIONAL:
            return self._set_nmt(NmtState.PRE_OPERATIONAL)
        if command is NmtCommand.RESET_NODE:
            return self._reset(application=True)
        return self._reset(application=False)

    # --- frame input -----------------------------------------------------------------------------

    def handle(self, cob_id: int, data: bytes | bytearray) -> list[Frame]:
        """Process one received frame; return the frames to send ``(cob_id, data)``.

        NMT, SDO requests, RPDOs and the heartbeats 0x1016 watches are handled; SYNC is not
        (the plant calls :meth:`on_sync`), and frames of other nodes are ignored."""
        if self._nmt is NmtState.BOOTUP:
            return []
        if HEARTBEAT_BASE < cob_id <= HEARTBEAT_BASE + 127:
            self._consumer.heard(cob_id - HEARTBEAT_BASE, self._time_us)
            return []
        if cob_id == NMT_COB_ID:
            return self._handle_nmt(bytes(data))
        if cob_id == self._sdo_rx:
            if self._nmt is NmtState.STOPPED:
                return []
            return self._sdo.handle(bytes(data))
        if self._nmt is NmtState.OPERATIONAL:
            pdo = self._rpdo_by_cob.get(cob_id)
            if pdo is not None:
                return self._receive_rpdo(pdo, bytes(data))
        return []

    def _write(self, key: Key, value: Value) -> tuple[int, list[Frame]]:
        """Store an SDO-written value with the object's semantics; (abort code or 0, frames)."""
        index = key[0]
        frames: list[Frame] = []
        code = self.objects.accept_download(key, value)
        if code is not None:
            return code, frames  # refused, or a command that stores nothing (0x1010/0x1011)
        self._store[key] = value
        if key == (0x6060, 0):
            if (0x6061, 0) in self._store:  # modes of operation display follows
                self._store[(0x6061, 0)] = value
        elif key == (0x6040, 0):
            self._controlword_stale = False
            frames = self._apply_controlword()
        elif key == (0x1017, 0):
            self._heartbeat_us = 0
        elif key == (0x6076, 0):
            self._refresh_torque_scaling()
        if 0x1400 <= index <= 0x1BFF or index in (0x1016, 0x3158):
            self._refresh()
        return 0, frames

    # --- PDO configuration -----------------------------------------------------------------------

    def _refresh(self) -> None:
        """Recompile the PDO, SDO, heartbeat consumer and brake configuration from the store."""
        rpdos = [p for n in range(1, 5) if (p := self.objects.compile_pdo(n, True)) is not None]
        tpdos = [p for n in range(1, 5) if (p := self.objects.compile_pdo(n, False)) is not None]
        self._rpdos = tuple(rpdos)
        self._tpdos = tuple(tpdos)
        self._rpdo_by_cob = {p.cob_id: p for p in rpdos if p.valid and p.packer is not None}
        self._sdo_rx = int(self._store.get((0x1200, 1), 0x600 + self.node_id)) & 0x7FF
        self._sdo.tx_cob = int(self._store.get((0x1200, 2), 0x580 + self.node_id)) & 0x7FF
        self._refresh_torque_scaling()
        store = self._store
        self._consumer.configure([int(v) for (i, s), v in store.items() if i == 0x1016 and s])
        self._brake.engage_s = int(store.get((0x3158, 1), 0)) * 1e-3
        self._brake.release_s = int(store.get((0x3158, 2), 0)) * 1e-3

    def _refresh_torque_scaling(self) -> None:
        rated_micro = int(self._store.get((0x6076, 0), 0))
        if rated_micro > 0:
            self._torque_scaling = replace(self.scaling, rated_torque_nm=rated_micro / 1e6)
        else:
            self._torque_scaling = self.scaling

    def _receive_rpdo(self, pdo: Pdo, data: bytes) -> list[Frame]:
        if len(data) < pdo.size:
            return self._emcy(EMCY_PDO_LENGTH_ERROR, transient=True)
        frames: list[Frame] = []
        if len(data) > pdo.size:
            frames = self._emcy(EMCY_PDO_LENGTH_EXCEEDED, transient=True)
            data = data[: pdo.size]
        if pdo.transmission_type <= 240:
            self._rpdo_buffer[pdo.number] = data  # applied at the next SYNC
            return frames
        return frames + self._apply_rpdo(pdo, data, immediate=True)

    def _apply_rpdo(self, pdo: Pdo, data: bytes, *, immediate: bool) -> list[Frame]:
        if not write_rpdo(self.objects, pdo, data):
            return []
        self._controlword_stale = False  # a new controlword: the master's command again
        return self._apply_controlword() if immediate else []

    # --- CiA 402 ---------------------------------------------------------------------------------

    def _quick_stop_option(self) -> int:
        return int(self._store.get((0x605A, 0), 2))

    def _set_state(self, state: State402) -> None:
        if state is not self._state:
            enabled = self._state is State402.OPERATION_ENABLED
            was_producing = enabled or self._stop.active
            if state is State402.QUICK_STOP_ACTIVE:
                self._sw_extra &= ~cia402.SW_TARGET_REACHED
                self._stop.begin_from(self._store, quick_stop=True, gear=self.scaling.gear_ratio)
            elif state is State402.FAULT_REACTION_ACTIVE:
                self._stop.begin_from(self._store, quick_stop=False, gear=self.scaling.gear_ratio)
            elif self._state in (State402.QUICK_STOP_ACTIVE, State402.FAULT_REACTION_ACTIVE):
                self._sw_extra &= ~cia402.SW_TARGET_REACHED
                self._stop.end()
            if state is not State402.OPERATION_ENABLED:
                self._sw_extra &= ~cia402.SW_INTERNAL_LIMIT
            self._state = state
            if was_producing and state not in _TORQUE_STATES and not self._stop.active:
                # power off once the brake grips; bumpless from the torque applied until now
                self._stop.hold_for_brake(self._torque_nm if enabled else None)
        self._update_statusword()

    def _update_statusword(self) -> None:
        if (0x6041, 0) in self._store:
            self._store[(0x6041, 0)] = cia402.encode_statusword(self._state, self._sw_extra)

    def _apply_controlword(self) -> list[Frame]:
        if self._controlword_stale:
            return []  # superseded by the drive's own reaction: wait for a new command
        controlword = int(self._store.get((0x6040, 0), 0))
        previous = self._prev_controlword
        self._prev_controlword = controlword
        old = self._state
        new = cia402.slave_transition(
            old, controlword, previous, quick_stop_option_code=self._quick_stop_option()
        )
        if new is old:
            return []
        self._set_state(new)
        if old is State402.FAULT:  # transition 15: fault reset
            return self._clear_error()
        return []

    def _fault(self, error_code: int) -> list[Frame]:
        """Transition 13: fault signal -> FAULT REACTION ACTIVE, zero torque, EMCY."""
        if self._state not in (State402.FAULT, State402.FAULT_REACTION_ACTIVE):
            self._set_state(State402.FAULT_REACTION_ACTIVE)
        self._torque_nm = 0.0
        if (0x603F, 0) in self._store:
            self._store[(0x603F, 0)] = error_code
        self.objects.push_error(error_code)
        return self._emcy(error_code)

    def _clear_error(self) -> list[Frame]:
        if (0x603F, 0) in self._store:
            self._store[(0x603F, 0)] = 0
        if (0x1001, 0) in self._store:
            self._store[(0x1001, 0)] = 0
        return self._send_emcy(0x0000, 0x00)

    def _emcy(self, error_code: int, *, transient: bool = False) -> list[Frame]:
        register = int(self._store.get((0x1001, 0), 0)) | error_register_for(error_code)
        if not transient and (0x1001, 0) in self._store:
            self._store[(0x1001, 0)] = register
        return self._send_emcy(error_code, register)

    def _send_emcy(self, error_code: int, register: int) -> list[Frame]:
        if self._nmt not in (NmtState.PRE_OPERATIONAL, NmtState.OPERATIONAL):
            return []
        cob = int(self._store.get((0x1014, 0), 0x80 + self.node_id))
        if cob & PDO_NOT_VALID:
            return []
        return [(cob & 0x7FF, encode_emcy(Emcy(error_code, register)))]

    def inject_fault(self, error_code: int = 0x2310) -> list[Frame]:
        """A drive fault (default 0x2310: continuous over-current): FAULT REACTION ACTIVE now,
        FAULT after the fault reaction 0x605E (module docstring); 0x603F error code and 0x1001
        error register set; returns the EMCY frame. A fault reset (rising edge of controlword
        bit 7) later returns the drive to SWITCH ON DISABLED with an EMCY error reset (0x0000)."""
        if not 0x0001 <= error_code <= 0xFFFF:
            raise DriveError(f"EMCY error code must be in 0x0001..0xFFFF, got {error_code:#x}")
        return self._fault(error_code)

    # --- the cycle -------------------------------------------------------------------------------

    def on_sync(self, velocity_rad_s: float = 0.0) -> tuple[float, list[Frame]]:
        """A SYNC: before the plant integrates the coming period; ``velocity_rad_s``: the joint
        velocity at the SYNC (what the drive's velocity loop reads).

        Completes a fault reaction (14) or quick stop, latches buffered RPDOs, runs the 402
        transition on the controlword, and returns ``(joint torque [N·m] for the period, frames)``
        — frames: EMCY (fault reset) and, with ``heartbeat_every_syncs``, a heartbeat when due.
        """
        if self._nmt is NmtState.BOOTUP:
            return 0.0, []
        self._sync_count += 1
        self._velocity = velocity_rad_s
        period = self.sync_period_s
        frames: list[Frame] = []
        if self._state is State402.FAULT_REACTION_ACTIVE and not self._stop.active:
            self._set_state(State402.FAULT)  # transition 14, no ramp
        if self._rpdo_buffer:
            for pdo in self._rpdos:
                data = self._rpdo_buffer.get(pdo.number)
                if data is not None and pdo.valid and pdo.packer is not None:
                    frames += self._apply_rpdo(pdo, data, immediate=False)
            self._rpdo_buffer.clear()
        frames += self._apply_controlword()
        if self._stop.step(velocity_rad_s):  # the stop ramp reached standstill
            if self._state is State402.FAULT_REACTION_ACTIVE:
                self._set_state(State402.FAULT)  # transition 14
            elif self._quick_stop_option() in cia402.QUICK_STOP_STAYS:
                self._sw_extra |= cia402.SW_TARGET_REACHED  # stopped, staying
                self._update_statusword()
            else:
                self._set_state(State402.SWITCH_ON_DISABLED)  # transition 12 (completed)
        self._apply_torque()
        enabled = self._state is State402.OPERATION_ENABLED
        if self._stop.step_brake(self._brake, enabled, period) and (0x3158, 3) in self._store:
            self._store[(0x3158, 3)] = int(self._brake.engaged)
        if self._nmt is NmtState.OPERATIONAL:
            self._tpdo_schedule.on_sync(self._tpdos)
        if self.heartbeat_every_syncs:
            frames += self.tick(period)
        return self._torque_nm, frames

    def _apply_torque(self) -> None:
        store = self._store
        limited = False
        torque = 0.0
        if self._state is State402.OPERATION_ENABLED and store.get((0x6061, 0)) == MODE_CST:
            target = int(store.get((0x6071, 0), 0))
            limit = self.objects.torque_limit_permille()
            permille = max(-limit, min(limit, target))
            limited = permille != target
            torque = self._torque_scaling.permille_to_nm(permille)
            if self.torque_limit_nm is not None and abs(torque) > self.torque_limit_nm:
                torque = math.copysign(self.torque_limit_nm, torque)
                limited = True
        elif self._stop.active:
            limit = self.objects.torque_limit_permille()
            limit_nm = abs(self._torque_scaling.permille_to_nm(limit))
            if self.torque_limit_nm is not None:
                limit_nm = min(limit_nm, self.torque_limit_nm)
            torque = self._stop.torque(self._velocity, limit_nm)
        self._torque_nm = torque
        if (0x6077, 0) in store:
            actual = round(torque / self._torque_scaling.permille_to_nm(1)) if torque else 0
            store[(0x6077, 0)] = max(-0x8000, min(0x7FFF, actual))
        extra = self._sw_extra
        self._sw_extra = (
            extra | cia402.SW_INTERNAL_LIMIT if limited else extra & ~cia402.SW_INTERNAL_LIMIT
        )
        if self._sw_extra != extra:
            self._update_statusword()

    def latch_position(self, q_rad: float) -> list[Frame]:
        """After the plant integrated: quantise ``q_rad`` [rad] to counts into 0x6064 (wrapping
        like an INTEGER32 counter) and return the TPDOs due (NMT OPERATIONAL only)."""
        counts = self.scaling.rad_to_counts(q_rad)
        counts = (counts + 0x8000_0000) % _INT32 - 0x8000_0000
        self._position_counts = counts
        if (0x6064, 0) in self._store:
            self._store[(0x6064, 0)] = counts
        if self._nmt is not NmtState.OPERATIONAL:
            return []
        return self._tpdo_schedule.frames(self._tpdos, self.objects)

    def tick(self, elapsed_s: float) -> list[Frame]:
        """Advance the drive's time base by ``elapsed_s`` [s]; return the heartbeat frame
        (0x700 + node ID, NMT state) when the producer heartbeat time 0x1017 [ms] is due, after
        the frames of a heartbeat consumer event (0x1016, module docstring)."""
        if self._nmt is NmtState.BOOTUP:
            return []
        elapsed_us = round(elapsed_s * 1e6)
        self._time_us += elapsed_us
        frames: list[Frame] = []
        for _node in self._consumer.expired(self._time_us):
            frames += self._heartbeat_event()
        period_ms = int(self._store.get((0x1017, 0), 0))
        if period_ms <= 0:
            self._heartbeat_us = 0
            return frames
        self._heartbeat_us += elapsed_us
        period_us = period_ms * 1000
        if self._heartbeat_us < period_us:
            return frames
        self._heartbeat_us %= period_us
        return [*frames, (HEARTBEAT_BASE + self.node_id, encode_heartbeat(self._nmt))]

    def _heartbeat_event(self) -> list[Frame]:
        """A watched producer fell silent: EMCY 0x8130, then error behaviour 0x1029:01."""
        frames = self._emcy(EMCY_CONNECTION_LOST)
        if self._nmt is NmtState.OPERATIONAL:
            behaviour = int(self._store.get((0x1029, 1), 0))
            if behaviour == 1:
                return frames + self._abort_connection()
            new = NmtState.STOPPED if behaviour == 2 else NmtState.PRE_OPERATIONAL
            frames += self._set_nmt(new)
        return frames
