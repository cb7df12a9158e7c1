"""Master side of the CiA 402 drives: setup through ``canopen``, then a hot path of our own.

Two phases, as ros2_control's hardware interface (``on_configure`` / ``read`` / ``write``):

* ``configure()`` — NMT reset communication (waits for every boot-up), pre-operational, SDO
  setup through the ``canopen`` library (``drivers.setup``: modes of operation 0x6060 = 10
  (CST), the torque limit, producer heartbeat 0x1017, the drive-side safe state, RPDO1 =
  controlword 0x6040 + target torque 0x6071 and TPDO1 = statusword 0x6041 + position actual
  value 0x6064 (+ the joint torque sensor's input with ``LinkSpec.torque_sensor``,
  ``drivers.torque_sensor``), both transmission type 1 (synchronous), every other PDO
  disabled), recorded per drive. Then ``canopen``'s notifier thread is stopped: from here on
  the cycle owns the bus.
* The cycle — ``send_sync()``, ``collect()``, ``write()`` — reads and writes frames itself with
  preallocated arrays and structs: no per-frame callback threads. The CiA 402 state machine is
  stepped once per cycle (``master_step``), never a blocking setter. ``write()`` also sends the
  master's heartbeat (0x700 + ``ReactionSpec.master_node_id``, which the drives' heartbeat
  consumer watches) and the transfers of a drive being set up again after it rebooted
  (``start_resetup``, ``drivers.resetup``); ``booted`` flags a boot-up heard while cycling.

Late vs lost: with ``receive_own_messages`` the bus echoes our SYNC, so the receive stream is cut
into cycles. A TPDO that comes after the cycle's read deadline but before the next SYNC echo was
*late* (counted, its data used as the newest measurement), not lost. Where the bus cannot echo
(python-can's udp_multicast), the cut is the SYNC's send time against the frames' receive
timestamps (both wall clock, kernel-stamped on receive). In lockstep without echo every frame
read in a cycle is that cycle's: the plant ran between our SYNC and the read.
"""

from __future__ import annotations

import contextlib
import math
import threading
import time
from collections.abc import Callable, Mapping

import can
import canopen
import numpy as np

from safehrc.drivers import cia402, codec
from safehrc.drivers.bus import sync_echo_supported
from safehrc.drivers.busload import BusLoad, cycle_load, frame_bits
from safehrc.drivers.encode import torque_to_permille
from safehrc.drivers.link_stats import DriveStats, EmcyEvent, LinkStats
from safehrc.drivers.od import load_od
from safehrc.drivers.pdo import PdoLayout, cst_rpdo_layout, cst_tpdo_layout
from safehrc.drivers.resetup import Resetup
from safehrc.drivers.setup import DriveSetup, SetupStep
from safehrc.drivers.spec import LinkSpec
from safehrc.drivers.torque_sensor import nm_per_count
from safehrc.drivers.units import JointScaling
from safehrc.errors import BusError, BusLoadError, DriveTimeoutError


def _sent_copy(msg: can.Message) -> can.Message:
    """A fresh frame with its own copy of ``msg``'s data: a frame handed to ``send`` is never
    changed again (receivers on ``drivers.lockstep_bus`` hold the object itself), and the
    preallocated RPDO buffers are rewritten every cycle."""
    return can.Message(
        arbitration_id=msg.arbitration_id,
        data=bytearray(msg.data),
        is_extended_id=False,
        is_fd=msg.is_fd,
    )


class _BusGroup:
    """The drives on one CAN channel, with their frame structs preallocated."""

    def __init__(self, channel: str, bus: can.BusABC, joints: list[int]) -> None:
        self.channel = channel
        self.bus = bus
        self.joints = joints  # indices into the joint arrays
        self.sync_msg = can.Message(
            arbitration_id=codec.SYNC_COB_ID, data=b"", is_extended_id=False
        )
        self.network: canopen.Network | None = None
        self.echo_seen = False


class DriveLink:
    """The CiA 402 drives of one robot on one or more buses (joint order = config order).

    Per-cycle outputs (preallocated, overwritten every cycle; shapes (n,)):
    ``statusword`` [-], ``position_counts`` [counts], ``q`` [rad], ``fresh`` [bool],
    ``state`` (CiA 402 states), ``missing_streak`` [cycles without this cycle's TPDO, in a
    row], ``sample_age`` [cycles since the SYNC the newest encoder sample answers];
    ``tau_sensor`` [N·m] with joint torque sensors.

    Which SYNC a TPDO answers: a drive answers every SYNC with one TPDO (transmission type
    1), in order, so the n-th TPDO of a drive answers the n-th SYNC it saw — counted from its
    first TPDO, which answers the newest SYNC (then ``fresh``, ``sample_age`` 0). A drive that
    fell behind (a stalled simulated plant; a drive that sent late) shows as TPDOs of older
    SYNCs arriving after the newer SYNC: they are late, never this cycle's reading. A SYNC
    that is never answered (a lost TPDO — CAN retransmits, so a drive that skipped a SYNC)
    leaves the count behind for good, which by counts alone looks exactly like a drive that
    lags: the samples are then treated as old, no cycle has a current TPDO, and the hold
    budget (on ``missing_streak``) turns that into a ``tpdo_timeout`` — fail safe rather than
    control on readings of unknown age. In lockstep the plant has handled the cycle's SYNC
    before the read, so a TPDO after our SYNC answers it: there a gap is booked as lost
    (``tpdo_lost``) and the count resynchronises.
    """

    def __init__(self, spec: LinkSpec, buses: Mapping[str, can.BusABC]) -> None:
        self.spec = spec
        n = spec.n
        self.n = n
        self.period_s = spec.period_s
        self.node_ids = [d.node_id for d in spec.drives]
        self.scaling = [JointScaling.of(d) for d in spec.drives]
        self.ods = [load_od(d.node_id, spec.dcf) for d in spec.drives]
        self.rpdo: list[PdoLayout] = [
            cst_rpdo_layout(od, d.node_id) for od, d in zip(self.ods, spec.drives, strict=True)
        ]
        sensor = spec.torque_sensor
        mapped = None if sensor is None else (sensor.index, sensor.subindex)
        self.tpdo: list[PdoLayout] = [
            cst_tpdo_layout(od, d.node_id, mapped)
            for od, d in zip(self.ods, spec.drives, strict=True)
        ]
        self.setup_steps: list[list[SetupStep]] = [[] for _ in range(n)]
        """Each drive's recorded SDO setup (``drivers.setup``): what a re-setup replays."""
        self.groups: list[_BusGroup] = []
        for channel in spec.channels():
            if channel not in buses:
                raise BusError(f"no bus open for channel {channel!r}")
            members = [i for i, d in enumerate(spec.drives) if d.channel == channel]
            self.groups.append(_BusGroup(channel, buses[channel], members))
        self._group_of = {j: group for group in self.groups for j in group.joints}
        # Hot-path lookup tables: TPDO COB-ID -> joint index; EMCY / heartbeat likewise.
        self._tpdo_joint = {layout.cob_id: i for i, layout in enumerate(self.tpdo)}
        self._node_joint = {node: i for i, node in enumerate(self.node_ids)}
        reactions = spec.reactions
        heartbeat_cob = codec.HEARTBEAT_BASE + reactions.master_node_id
        self._own_cobs = {layout.cob_id for layout in self.rpdo} | {codec.NMT_COB_ID, heartbeat_cob}
        self._master_heartbeat = can.Message(
            arbitration_id=heartbeat_cob,
            data=codec.encode_heartbeat(codec.NmtState.OPERATIONAL),
            is_extended_id=False,
        )
        self._heartbeat_every = (
            max(1, round(reactions.master_heartbeat_ms * 1e-3 / spec.period_s))
            if reactions.master_heartbeat_ms
            else 0
        )
        """The master's heartbeat goes out every this many cycles (0: never)."""
        self.booted = np.zeros(n, dtype=bool)
        """A drive's boot-up heard while cycling (it rebooted); cleared by whoever sets it up."""
        self.resetups: dict[int, Resetup] = {}
        """Drives being set up again from the cycle (``drivers.resetup``), by joint."""
        self._resetup_timeout = max(1, round(spec.sdo_timeout_s / spec.period_s))
        self._resetup_interval = {
            channel: resetup_interval(load, spec.bus.bitrate, spec.period_s)
            for channel, load in self.bus_loads().items()
        }
        """Cycles between two re-setup transfers on a channel (``resetup_interval``)."""
        self._rpdo_msgs = [
            can.Message(
                arbitration_id=layout.cob_id,
                data=bytearray(layout.size),
                is_extended_id=False,
                is_fd=spec.bus.fd,
            )
            for layout in self.rpdo
        ]
        # Per-mille per joint N·m, as a vector (joint torque -> 0x6071).
        self._permille_per_nm = np.array(
            [1000.0 / (s.gear_ratio * s.rated_torque_nm * s.sign) for s in self.scaling]
        )
        self._rad_per_count = np.array(
            [s.sign * 2.0 * np.pi / (s.counts_per_rev * s.gear_ratio) for s in self.scaling]
        )
        self._offset = np.array([s.offset_rad for s in self.scaling])
        self.statusword = np.zeros(n, dtype=np.int64)
        self.position_counts = np.zeros(n, dtype=np.int64)
        self.sensor_counts = np.zeros(n, dtype=np.int64)
        """The joint torque sensors' input values of the newest TPDOs [mV] (``torque_sensor``)."""
        self.tau_sensor = np.zeros(n)
        """τ_J [N·m] (n,) decoded from ``sensor_counts`` by ``decode``; zeros without sensors."""
        self._nm_per_count = None if sensor is None else nm_per_count(sensor)
        self.q = np.zeros(n)
        self.fresh = np.zeros(n, dtype=bool)
        self.fresh_bits = 0
        """``fresh`` as an integer: bit j set when joint j has this cycle's TPDO."""
        self.ever_received = np.zeros(n, dtype=bool)
        self.missing_streak = np.zeros(n, dtype=np.int64)
        self.sample_age = np.zeros(n, dtype=np.int64)
        # SYNC ↔ TPDO accounting (class docstring): index of the SYNC the newest TPDO answers
        # (Python lists: read and written per TPDO in the cycle, where numpy scalars cost more)
        self._answered = [0] * n
        self._answering = [False] * n  # the drive's first TPDO has been seen
        self.controlword = np.zeros(n, dtype=np.int64)
        self.state: list[cia402.State402] = [cia402.State402.NOT_READY_TO_SWITCH_ON] * n
        self.nmt_state: list[codec.NmtState | None] = [None] * n
        self.last_heartbeat_cycle = np.full(n, -1, dtype=np.int64)
        self.torque_permille = np.zeros(n, dtype=np.int64)
        self._scratch_permille = np.zeros(n)
        self._applied_nm = np.zeros(n)
        self._shares_frames = spec.bus.interface == "lockstep"
        """The bus hands the sent Message itself to its receivers (drivers.lockstep_bus): the
        preallocated RPDO frames go out as copies. Every other interface serialises (or, python-
        can's virtual bus, deep-copies) a frame in ``send``."""
        self.stats = LinkStats(drives=[DriveStats() for _ in range(n)])
        self.emcy_events: list[EmcyEvent] = []
        self.cycle = 0
        self.echo = sync_echo_supported(spec.bus)
        self.read_poll = spec.read_poll
        # Lockstep without echo: the plant ran between our SYNC and this read, so every frame
        # read in a cycle is that cycle's — no cut needed (and no echo frames to copy around).
        self._lockstep = spec.lockstep
        self._order_cut = not self.echo and self._lockstep
        self._sync_wall_time = 0.0

    # ------------------------------------------------------------------ budget
    def bus_loads(self) -> dict[str, BusLoad]:
        """Bus load per channel from the PDO layouts: SYNC + TPDO + RPDO per drive per cycle."""
        loads = {}
        bus = self.spec.bus
        for group in self.groups:
            first = group.joints[0]  # every drive of a group carries the same CST layout
            loads[group.channel] = cycle_load(
                0,
                (self.tpdo[first].size, self.rpdo[first].size),
                bus.bitrate,
                self.period_s,
                drives=len(group.joints),
                fd=bus.fd,
                data_bitrate_ratio=bus.data_bitrate / bus.bitrate,
            )
        return loads

    def check_bus_load(self, warn: Callable[[str], None]) -> dict[str, BusLoad]:
        """Refuse a layout above 100 % of a bus (BusLoadError), warn above 80 %."""
        loads = self.bus_loads()
        for channel, load in loads.items():
            if load.load_pct > 100.0:
                raise BusLoadError(
                    self.spec.source,
                    "joints",
                    f"at most {load.max_drives} drives on channel {channel} at "
                    f"{1.0 / self.period_s:g} Hz and {self.spec.bus.bitrate} bit/s "
                    "(split the joints over several channels, lower the rate or use CAN FD)",
                    f"a bus load of {load.load_pct:.1f} %",
                )
            if load.load_pct > 80.0:
                warn(f"bus load on {channel} is {load.load_pct:.1f} % (> 80 %)")
        return loads

    # ------------------------------------------------------------------ setup
    def configure(self) -> None:
        """NMT + SDO setup of every drive through ``canopen`` (blocking, before the cycle)."""
        for group in self.groups:
            network = canopen.Network(group.bus)
            network.notifier = can.Notifier(group.bus, network.listeners, 0.05)
            group.network = network
            try:
                self._configure_group(group, network, self.spec.sdo_timeout_s)
            finally:
                network.notifier.stop()
                network.notifier = None
        self._drain()

    def _configure_group(
        self, group: _BusGroup, network: canopen.Network, timeout_s: float
    ) -> None:
        booted = {self.node_ids[i]: threading.Event() for i in group.joints}

        def on_heartbeat(can_id: int, data: bytearray, _ts: float) -> None:
            node = can_id - codec.HEARTBEAT_BASE
            if node in booted and len(data) >= 1 and data[0] & 0x7F == codec.NmtState.BOOTUP:
                booted[node].set()

        nodes: dict[int, canopen.RemoteNode] = {}
        for i in group.joints:
            node_id = self.node_ids[i]
            network.subscribe(codec.HEARTBEAT_BASE + node_id, on_heartbeat)
            node = canopen.RemoteNode(node_id, self.ods[i])
            node.sdo.RESPONSE_TIMEOUT = timeout_s
            node.sdo.MAX_RETRIES = 2
            network.add_node(node)
            nodes[node_id] = node
        network.send_message(
            codec.NMT_COB_ID, codec.encode_nmt(codec.NmtCommand.RESET_COMMUNICATION, 0)
        )
        deadline = time.monotonic() + max(2.0, 4 * timeout_s)
        for node_id, event in booted.items():
            if not event.wait(max(0.0, deadline - time.monotonic())):
                raise DriveTimeoutError(f"node {node_id}: no boot-up after NMT reset communication")
        network.send_message(
            codec.NMT_COB_ID, codec.encode_nmt(codec.NmtCommand.ENTER_PRE_OPERATIONAL, 0)
        )
        for i in group.joints:
            setup = DriveSetup(
                nodes[self.node_ids[i]],
                self.spec.drives[i],
                self.rpdo[i],
                self.tpdo[i],
                self.spec.reactions,
                self.spec.heartbeat_ms,
            )
            self.setup_steps[i] = setup.run()

    def start(self) -> None:
        """NMT start remote node (all): TPDOs flow from the next SYNC on."""
        for group in self.groups:
            group.bus.send(self._nmt(codec.NmtCommand.START_REMOTE_NODE))

    def stop_nmt(self) -> None:
        """NMT enter pre-operational: PDOs stop; SDO stays available."""
        for group in self.groups:
            # Shutting down anyway: on a dead bus there is nothing left to command.
            with contextlib.suppress(can.CanError):
                group.bus.send(self._nmt(codec.NmtCommand.ENTER_PRE_OPERATIONAL))

    @staticmethod
    def _nmt(command: codec.NmtCommand) -> can.Message:
        return can.Message(
            arbitration_id=codec.NMT_COB_ID, data=codec.encode_nmt(command, 0), is_extended_id=False
        )

    def _drain(self) -> None:
        for group in self.groups:
            while group.bus.recv(timeout=0) is not None:
                pass

    # ------------------------------------------------------------------ cycle
    def send_sync(self) -> None:
        """SYNC (0x080, no data) on every bus: drives latch encoders and apply last torques."""
        self._sync_wall_time = time.time()
        for group in self.groups:
            group.bus.send(group.sync_msg)
        self.stats.sync_sent += 1

    def begin_cycle(self) -> None:
        """Start of a cycle's read: clear the freshness flags."""
        self.fresh[:] = False
        self.fresh_bits = 0
        self.cycle += 1
        for group in self.groups:
            group.echo_seen = self._order_cut

    def wait_sync_echo(self, deadline: float) -> float | None:
        """Block until every bus has echoed a SYNC (periodic SYNC mode); its arrival time.

        Frames queued before the echo belong to the previous cycle and are consumed as late.
        """
        self.begin_cycle()
        for group in self.groups:
            self._collect_group(group, deadline, until_echo=True)
        if all(group.echo_seen for group in self.groups):
            return time.monotonic()
        return None

    def collect(self, deadline: float | None) -> bool:
        """Read this cycle's frames; return True when every TPDO arrived.

        ``deadline`` is a ``time.monotonic()`` instant (realtime) or None (lockstep: take what
        is already queued, never wait). Frames before this cycle's SYNC echo belong to the
        previous cycle (late); EMCY and heartbeat frames are consumed on the way.
        """
        complete = True
        for group in self.groups:
            complete &= self._collect_group(group, deadline)
        return complete

    def _collect_group(
        self, group: _BusGroup, deadline: float | None, *, until_echo: bool = False
    ) -> bool:
        bus = group.bus
        echo_seen = group.echo_seen
        remaining = len(group.joints) - sum(1 for j in group.joints if self.fresh[j])
        while remaining > 0 and not (until_echo and echo_seen):
            if deadline is None:
                msg = bus.recv(timeout=0)
            elif self.read_poll and not until_echo:  # busy-poll the TPDOs (not the idle
                # wait for a periodic SYNC's echo): no wake-up latency when a frame lands
                msg = bus.recv(timeout=0)
                if msg is None and time.monotonic() < deadline:
                    continue
            else:
                left = deadline - time.monotonic()
                msg = bus.recv(timeout=left) if left > 0 else bus.recv(timeout=0)
            if msg is None:
                break
            self.stats.frames_in += 1
            if msg.is_error_frame:
                self.stats.error_frames += 1
                if msg.arbitration_id & codec.CAN_ERR_BUSOFF:
                    self.stats.bus_off += 1
                continue
            cob = msg.arbitration_id
            if cob == codec.SYNC_COB_ID:
                echo_seen = group.echo_seen = True
                continue
            if not self.echo and not echo_seen and msg.timestamp >= self._sync_wall_time:
                echo_seen = group.echo_seen = True  # the first frame received after our SYNC
            joint = self._tpdo_joint.get(cob)
            if joint is not None:
                if not self._unpack_tpdo(joint, msg.data):
                    continue  # wrong DLC: neither a position nor this cycle's TPDO
                if not self._answers_this_sync(joint, echo_seen):
                    self.stats.drives[joint].tpdo_late += 1  # an older SYNC's: not this q
                    continue
                if not self.fresh[joint]:
                    remaining -= 1
                self.fresh[joint] = True
                self.fresh_bits |= 1 << joint
                continue
            self._consume_service_frame(cob, msg.data)
        if self.echo and not echo_seen and not until_echo:
            self.stats.sync_echo_missing += 1
        return remaining == 0

    def _answers_this_sync(self, joint: int, after_sync: bool) -> bool:
        """Book one TPDO of ``joint``; True when it answers this cycle's SYNC."""
        sent = self.stats.sync_sent
        if self._answering[joint]:
            self._answered[joint] += 1
        else:  # its first TPDO: drives answer SYNC only from OPERATIONAL on
            self._answering[joint] = True
            self._answered[joint] = sent if after_sync else sent - 1
        if self._answered[joint] > sent:  # more TPDOs than SYNCs
            self.stats.drives[joint].tpdo_unexpected += 1
            self._answered[joint] = sent
        elif self._lockstep and after_sync and self._answered[joint] < sent:
            # Lockstep: the plant has handled this cycle's SYNC before the read, so a TPDO
            # after it answers it — the SYNCs between were never answered (lost TPDOs).
            self.stats.drives[joint].tpdo_lost += sent - self._answered[joint]
            self._answered[joint] = sent
        return after_sync and self._answered[joint] == sent

    def rebase_sync_count(self) -> None:
        """Count afresh from each drive's next TPDO (an operator reset out of FAULT: the
        arm was held safe, so a count left behind by lost TPDOs is cleared here)."""
        self._answering = [False] * self.n

    def _sample_age(self, j: int) -> int:
        """Cycles since the SYNC the newest TPDO of joint j answers (class docstring); ≥ 1,
        called for a joint without this cycle's TPDO."""
        if not self._answering[j]:
            return int(self.missing_streak[j])
        return max(1, self.stats.sync_sent - self._answered[j])

    def _unpack_tpdo(self, joint: int, data: bytearray) -> bool:
        """Decode a TPDO into statusword, position (and the torque sensor's input); False
        (counted) on a wrong DLC."""
        layout = self.tpdo[joint]
        if len(data) < layout.size:
            self.stats.foreign_frames += 1  # wrong DLC: never decode garbage into a position
            return False
        if self._nm_per_count is None:
            statusword, counts = layout.struct.unpack_from(data)
        else:
            statusword, counts, self.sensor_counts[joint] = layout.struct.unpack_from(data)
        self.statusword[joint] = statusword
        self.position_counts[joint] = counts
        self.ever_received[joint] = True
        return True

    def _consume_service_frame(self, cob: int, data: bytearray) -> None:
        if cob in self._own_cobs:
            self.stats.own_echo += 1
            return
        kind, node_id, _ = codec.classify(cob)
        joint = self._node_joint.get(node_id)
        if joint is None:
            self.stats.foreign_frames += 1
            return
        if kind is codec.FrameKind.EMCY:
            emcy = codec.decode_emcy(bytes(data))
            self.stats.drives[joint].emcy += 1
            self.emcy_events.append(EmcyEvent(self.cycle, node_id, emcy))
        elif kind is codec.FrameKind.HEARTBEAT:
            self.stats.drives[joint].heartbeats += 1
            state = codec.decode_heartbeat(bytes(data))
            self.nmt_state[joint] = state
            self.last_heartbeat_cycle[joint] = self.cycle
            if state is codec.NmtState.BOOTUP:
                self.booted[joint] = True
        elif kind is codec.FrameKind.SDO_RESPONSE and joint in self.resetups:
            self.resetups[joint].on_response(data)
        else:
            self.stats.foreign_frames += 1

    def decode(self) -> np.ndarray:
        """Update missing streaks and CiA 402 states; return q [rad] (n,) of this cycle."""
        for j in range(self.n):
            if self.fresh[j]:
                self.missing_streak[j] = 0
                self.sample_age[j] = 0
                self.stats.drives[j].tpdo_fresh += 1
            else:
                self.missing_streak[j] += 1
                self.sample_age[j] = self._sample_age(j)
                self.stats.drives[j].tpdo_missing += 1
            self.state[j] = cia402.decode_statusword(int(self.statusword[j]))
        np.multiply(self.position_counts, self._rad_per_count, out=self.q)
        self.q += self._offset
        if self._nm_per_count is not None:
            np.multiply(self.sensor_counts, self._nm_per_count, out=self.tau_sensor)
        return self.q

    def step_state_machine(self, target: cia402.State402) -> bool:
        """One per-cycle CiA 402 step of every drive towards ``target``; True when all are there."""
        done = True
        for j in range(self.n):
            if self.state[j] is target:
                self.controlword[j] = cia402.HOLD_CONTROLWORD.get(target, int(self.controlword[j]))
                continue
            done = False
            self.controlword[j] = cia402.master_step(
                self.state[j], target, int(self.controlword[j])
            )
        return done

    def write(self, tau_nm: np.ndarray) -> None:
        """Encode τ_c [N·m] (n,) as per-mille of rated torque (0x6071) + controlword; send RPDOs.

        Torque is forced to zero on every drive that is not OPERATION ENABLED.
        """
        torque_to_permille(tau_nm, self._permille_per_nm, self._scratch_permille)
        for j in range(self.n):
            permille = int(self._scratch_permille[j])
            if self.state[j] is not cia402.State402.OPERATION_ENABLED:
                permille = 0
            self.torque_permille[j] = permille
            msg = self._rpdo_msgs[j]
            self.rpdo[j].struct.pack_into(msg.data, 0, int(self.controlword[j]), permille)
        shared = self._shares_frames
        for group in self.groups:
            for j in group.joints:
                msg = self._rpdo_msgs[j]
                group.bus.send(_sent_copy(msg) if shared else msg)
        if self._heartbeat_every and self.cycle % self._heartbeat_every == 0:
            for group in self.groups:
                group.bus.send(self._master_heartbeat)
        if self.resetups:
            self._service_resetups()

    # ------------------------------------------------------------- re-setup
    def start_resetup(self, j: int) -> Resetup:
        """Set drive ``j`` up again from the cycle (it rebooted): its recorded setup replayed,
        one SDO transfer per cycle at most, then NMT start of that node (``drivers.resetup``)."""
        resetup = Resetup(
            self.node_ids[j],
            self.setup_steps[j],
            self._resetup_timeout,
            interval_cycles=self._resetup_interval[self._group_of[j].channel],
        )
        self.resetups[j] = resetup
        return resetup

    def _service_resetups(self) -> None:
        for j, resetup in self.resetups.items():
            resetup.tick()
            request = resetup.request()
            group = self._group_of[j]
            if request is not None:
                cob = codec.SDO_RX_BASE + self.node_ids[j]
                group.bus.send(can.Message(arbitration_id=cob, data=request, is_extended_id=False))
            elif resetup.state == "done" and not resetup.node_started:
                resetup.node_started = True
                # PDOs flow from its next SYNC; its first TPDO answers the newest SYNC, and its
                # NMT state is unknown until its next heartbeat
                node_start = codec.encode_nmt(codec.NmtCommand.START_REMOTE_NODE, self.node_ids[j])
                group.bus.send(
                    can.Message(
                        arbitration_id=codec.NMT_COB_ID, data=node_start, is_extended_id=False
                    )
                )
                self._answering[j] = False
                self.nmt_state[j] = None
                self.last_heartbeat_cycle[j] = self.cycle

    def applied_torque_nm(self) -> np.ndarray:
        """Joint torque [N·m] (n,) that the RPDOs just sent encode (after quantisation)."""
        np.divide(self.torque_permille, self._permille_per_nm, out=self._applied_nm)
        return self._applied_nm


def resetup_interval(load: BusLoad, bitrate: int, period_s: float) -> int:
    """Cycles between two SDO transfers (an 8-byte request and its answer) of a re-setup,
    so that the channel's cycle stays within 90 % of its bit budget on average."""
    transfer = 2 * frame_bits(8)
    spare = 0.9 * bitrate * period_s - load.bits_per_cycle
    return max(1, math.ceil(transfer / spare)) if spare > 0 else 100
