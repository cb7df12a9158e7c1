"""The simulated plant: N simulated CiA 402 drives in front of rigid-body dynamics, on CAN.

``SimulatedPlant`` answers a CANopen master over python-can buses exactly as the real arm
would: NMT, SDO and RPDO frames go to the drives (``SimulatedDrive``); at SYNC number c
(COB-ID 0x080, c = 1, 2, …; plant time t = (c − 1) T, counted in SYNCs, never a clock) it does
what a CST drive does — latch the encoder at the SYNC and send the TPDO at once, apply the
torque received before the SYNC from the SYNC on:

1. every drive's ``on_sync()`` latches the RPDO buffered since SYNC c − 1 (controlword, target
   torque) and returns the joint torque to apply over (t, t + T] — zero unless OPERATION
   ENABLED — and its frames (EMCY; the heartbeat when 0x1017 is due, counted in SYNC periods);
2. every drive latches q_i(t) (``latch_position``; encoder quantisation is the drive's) — and,
   where the config maps joint torque sensors, their reading of τ_J over (t − T, t] into its
   analog input (``torque_sensor``) — and the TPDOs go out at once, unless the fault schedule
   drops them, then the frames of 1.
   The first SYNC reports the scenario's initial state q(0);
3. (once every bus has delivered its SYNC) the drive faults scheduled for cycle c are
   injected: EMCY, and that drive applies no torque from t on;
4. the ground truth row of SYNC c is recorded (``truth``): t, q(t), q̇(t), the torque applied
   over (t − T, t], τ_d(t, q(t)), mean acceleration and friction over (t − T, t], the
   interaction label at t — the instant whose encoder value the master receives in this cycle;
5. (3.1) is integrated ahead over (t, t + T] with those torques (held) and τ_d of the world
   (``dynamics``, ``world``), ready for SYNC c + 1.

Consequence (as on real hardware): a torque the master computes from the TPDO of SYNC k is
sent before SYNC k + 1, latched there and acts over (t_{k+1}, t_{k+2}] — one period of
transport delay; truth row k + 2 holds it as ``tau_applied``. The TPDO never waits for the
integration (what matters to the realtime plant process).

Steps 1 and 2 run in this order because the drive counts synchronous TPDO transmissions in
``on_sync()``: the TPDO of SYNC c carries q(t) latched before any integration, with the
statusword after the controlword transition of this SYNC, and a fault injected at SYNC c
shows in the statusword from SYNC c + 1 (its EMCY goes out at SYNC c).

Several buses: each drive sits on the bus of its joint's channel. The daemon sends one SYNC on
every bus per cycle; each bus's drives do steps 1–2 when its SYNC arrives, the plant does 3–5
when every bus has delivered its SYNC, and stops reading a bus that has delivered its SYNC
until the others have (so an RPDO that follows a SYNC is never taken for the cycle before it).

Determinism: ``pump()`` (lockstep) handles only the frames already queued, in bus order then
arrival order, in the caller's thread; nothing here reads a clock or draws a random number, so
the same frames give bit-identical ground truth. ``serve()`` blocks for frames (the realtime
plant process, or a background thread during the daemon's SDO setup phase).
"""

from __future__ import annotations

import bisect
import itertools
import threading
import time
from collections import deque
from collections.abc import Iterable, Mapping
from dataclasses import dataclass, field

import can
import numpy as np

from safehrc.codes import FREE
from safehrc.config import DaemonConfig
from safehrc.drivers.codec import (
    HEARTBEAT_BASE,
    NMT_COB_ID,
    SYNC_COB_ID,
    NmtCommand,
    encode_nmt,
)
from safehrc.drivers.od import load_od
from safehrc.drivers.units import JointScaling
from safehrc.errors import ConfigError, ModelError
from safehrc.models import load_robot_model
from safehrc.models.base import RobotModel
from safehrc.models.loader import with_drives
from safehrc.sim_plant.drive import SimulatedDrive
from safehrc.sim_plant.drive_motion import MAX_LOOP_GAIN
from safehrc.sim_plant.dynamics import RigidBodyPlant
from safehrc.sim_plant.faults import FaultSchedule
from safehrc.sim_plant.scenario import FrictionSpec, Scenario
from safehrc.sim_plant.torque_sensor import TorqueSensors, transmitted_torque
from safehrc.sim_plant.truth import GroundTruth
from safehrc.sim_plant.world import Disturbances

_RESET_COMM = {node: encode_nmt(NmtCommand.RESET_COMMUNICATION, node) for node in range(1, 128)}
"""NMT reset-communication frames per node (the ``nmt_reset`` fault)."""

Frames = Iterable[tuple[int, bytes | bytearray]]


@dataclass
class _Channel:
    """The drives on one CAN channel and the channel's SYNC bookkeeping."""

    name: str
    bus: can.BusABC
    joints: list[int] = field(default_factory=list)
    synced: bool = False  # this bus delivered the SYNC of the cycle being assembled


def plant_friction(friction: FrictionSpec, model: RobotModel) -> FrictionSpec:
    """The plant's joint friction: the scenario's vectors, and where one is empty the robot's
    gear friction (``RobotModel.joint_friction``: a URDF's ``<dynamics>``; zeros without)."""
    coulomb, viscous = model.joint_friction()
    return FrictionSpec(
        coulomb_nm=friction.coulomb_nm or tuple(float(v) for v in coulomb),
        viscous_nms=friction.viscous_nms or tuple(float(v) for v in viscous),
    )


class SimulatedPlant:
    """Simulated drives + plant dynamics + world on python-can buses (module docstring).

    Attributes: ``drives`` (joint order), ``model`` (the scenario's robot with the config's
    drive armature and the scenario's model error), ``friction`` (the joint friction it
    integrates, ``plant_friction``), ``dynamics`` (``RigidBodyPlant``; after SYNC c its
    state is q(c T), integrated ahead), ``truth`` (``GroundTruth``), ``cycle`` (SYNCs handled),
    ``disturbances``, ``faults``; per joint [N·m], shape (dof,), t = time of the last SYNC:
    ``tau_command`` (latched at it, applied over (t, t + T]), ``tau_applied`` (over (t − T, t],
    as in its truth row), ``tau_ext`` (τ_d(t)).
    """

    def __init__(
        self,
        config: DaemonConfig,
        scenario: Scenario,
        buses: Mapping[str, can.BusABC],
        *,
        truth_capacity: int | None = None,
        truth_ring: bool = False,
    ) -> None:
        self.config = config
        self.scenario = scenario
        n = config.dof
        self.dof = n
        self.period_s = config.period_s
        spec = scenario.plant
        robot = spec.robot if spec.robot is not None else config.robot
        base_dir = scenario.base_dir if spec.robot is not None else config.base_dir
        try:
            model = load_robot_model(robot, base_dir)
        except ModelError as exc:
            file, key = (
                (config.source or "<config>", "robot")
                if spec.robot is None
                else (scenario.source or "<scenario>", "plant.robot")
            )
            raise ConfigError(file, key, "a robot model that loads", str(exc)) from None
        if model.dof != n:
            raise ConfigError(
                scenario.source or "<scenario>",
                "plant.robot",
                f"a robot with {n} joints (the config's joints)",
                f"{model.dof} joints",
            )
        model = with_drives(model, config)  # the drives' rotor inertia, as the daemon's model
        if spec.model_error.inertia_scale != 1.0:
            model = model.scaled(spec.model_error.inertia_scale)
        self.model = model
        self.friction = plant_friction(spec.friction, model)
        self.dynamics = RigidBodyPlant(
            model,
            self.friction,
            self.period_s,
            spec.substeps,
            spec.initial.q or (0.0,) * n,
            spec.initial.dq or (0.0,) * n,
        )
        self.disturbances = Disturbances(
            scenario.disturbances,
            n,
            model=model,
            seed=scenario.seed,
            duration_s=scenario.duration_s,
            torque_limit_nm=[j.torque_limit_nm for j in config.joints],
        )
        self.faults = FaultSchedule(scenario.faults, self.period_s)
        capacity = truth_capacity if truth_capacity is not None else scenario.cycles(self.period_s)
        self.truth = GroundTruth(n, max(1, capacity), ring=truth_ring)
        self.cycle = 0
        self.frames_handled = 0
        # delay_tpdo: per node, (due cycle, frames) in the order they were latched
        self._delayed: dict[int, deque[tuple[int, list[tuple[int, bytes | bytearray]]]]] = {}
        self._fd = config.bus.fd

        dcf = config.resolve(config.drives.dcf)
        inertia, bandwidth = velocity_loop_tuning(np.array(model.mass_matrix(self.dynamics.q)))
        self.drives: list[SimulatedDrive] = []
        self.node_ids = [joint.node_id for joint in config.joints]
        self._channels: list[_Channel] = []
        by_name: dict[str, _Channel] = {}
        for i, joint in enumerate(config.joints):
            scaling = JointScaling(
                joint.counts_per_rev,
                joint.gear_ratio,
                joint.rated_torque_nm,
                joint.sign,
                joint.offset_rad,
            )
            self.drives.append(
                SimulatedDrive(
                    joint.node_id,
                    scaling,
                    load_od(joint.node_id, dcf),
                    torque_limit_nm=joint.torque_limit_nm,
                    heartbeat_every_syncs=True,  # 0x1017 counted in SYNC periods
                    sync_period_s=self.period_s,
                    inertia=inertia[i],
                    velocity_bandwidth_rad_s=bandwidth / self.period_s,
                )
            )
            name = joint.channel or config.bus.channel
            if name not in by_name:
                if name not in buses:
                    raise ConfigError(
                        config.source or "<config>",
                        f"joints[{i}].channel",
                        f"a channel with an open bus ({', '.join(buses) or 'none given'})",
                        name,
                    )
                by_name[name] = _Channel(name, buses[name])
                self._channels.append(by_name[name])
            by_name[name].joints.append(i)
        self._channel_of = [by_name[j.channel or config.bus.channel] for j in config.joints]
        self.brake_nm = spec.brake_nm or tuple(j.torque_limit_nm for j in config.joints)
        """Holding torque of each joint's brake [N·m] (``PlantSpec.brake_nm``)."""
        self._braked = [False] * n  # which brakes the dynamics hold with

        # Per-cycle work arrays [N·m], shape (n,); t is the time of the last SYNC.
        self.tau_applied = np.zeros(n)  # applied over (t − T, t] (truth row of the last SYNC)
        self.tau_command = np.zeros(n)  # latched at the last SYNC, applied over (t, t + T]
        self.tau_ext = np.zeros(n)  # τ_d(t)
        self._dist_buf = np.zeros(n)
        # q at the start of the period being integrated: a Cartesian interaction's J(q) is
        # held over the period (``world``), so τ_d stays a pure function of time there
        self._q_hold = np.zeros(n)
        disturbances = self.disturbances
        dist_buf = self._dist_buf
        q_hold = self._q_hold
        self._disturbance = lambda t: disturbances.torque(t, dist_buf, q_hold)
        # (start, end] of every pulse and interaction sorted by start, with the running
        # maximum of the ends, to skip τ_d where none can be active
        intervals = sorted(self.disturbances.intervals)
        self._pulse_starts = [a for a, _ in intervals]
        self._pulse_max_end = list(itertools.accumulate((b for _, b in intervals), max))
        self._joint_of_node = {node: i for i, node in enumerate(self.node_ids)}
        sensor = config.drives.torque_sensor
        self.sensors: TorqueSensors | None = None
        """The joint torque sensors on the drives' analog inputs, when the config maps them
        (``sim_plant.torque_sensor``); ``tau_joint`` [N·m] (n,): what they measure."""
        self.tau_joint = np.zeros(n)
        self._analog_input = sensor.subindex if sensor.index == 0x3160 else 1
        if sensor.enabled:
            self.sensors = TorqueSensors(spec.torque_sensor, sensor.nm_per_volt, scenario.seed)
            self.tau_joint[:] = model.gravity(self.dynamics.q)  # at rest: the static torque
            self.sensors.sample(self.tau_joint, 0.0)

        self._lock = threading.Lock()
        self._thread: threading.Thread | None = None
        self._stop = threading.Event()

    # -- lifecycle ------------------------------------------------------------------------

    def boot(self) -> None:
        """Every drive sends its boot-up frame (NMT state pre-operational follows)."""
        with self._lock:
            for i, drive in enumerate(self.drives):
                self._send(self._channel_of[i], drive.boot())

    def pump(self) -> int:
        """Handle every frame already waiting on the buses (lockstep); return how many."""
        with self._lock:
            return self._drain()

    def serve(self, timeout: float) -> int:
        """Wait up to ``timeout`` [s] for frames and handle them; return how many.

        Returns after the first batch (at least one frame) or at the timeout. With several
        buses the wait polls them in turn (1 ms slices).
        """
        deadline = time.monotonic() + max(0.0, timeout)
        while True:
            count = self.pump()
            if count:
                return count
            remaining = deadline - time.monotonic()
            if remaining <= 0.0:
                return 0
            channel = next((c for c in self._channels if not c.synced), self._channels[0])
            wait = remaining if len(self._channels) == 1 else min(remaining, 0.001)
            msg = channel.bus.recv(timeout=wait)
            if msg is not None:
                with self._lock:
                    self.frames_handled += 1
                    self._handle(channel, msg)
                    return 1 + self._drain()

    def start_background(self) -> None:
        """Serve the buses from a thread (the daemon's SDO setup phase in lockstep)."""
        if self._thread is not None:
            return
        self._stop.clear()
        self._thread = threading.Thread(
            target=self._serve_forever, name="safehrc-sim-plant", daemon=True
        )
        self._thread.start()

    def stop_background(self) -> None:
        """Stop the background thread and join it (frames still queued stay for pump())."""
        if self._thread is None:
            return
        self._stop.set()
        self._thread.join()
        self._thread = None

    def _serve_forever(self) -> None:
        while not self._stop.is_set():
            self.serve(0.01)

    # -- frames -----------------------------------------------------------------------------

    def _drain(self) -> int:
        """recv(timeout=0) on every bus until all are empty (a synced bus waits for the rest)."""
        count = 0
        progress = True
        while progress:
            progress = False
            for channel in self._channels:
                while not channel.synced:
                    msg = channel.bus.recv(timeout=0)
                    if msg is None:
                        break
                    count += 1
                    progress = True
                    self._handle(channel, msg)
        self.frames_handled += count
        return count

    def _handle(self, channel: _Channel, msg: can.Message) -> None:
        if msg.is_error_frame or msg.is_remote_frame or msg.is_extended_id:
            return
        cob_id = msg.arbitration_id
        if cob_id == SYNC_COB_ID:
            self._on_bus_sync(channel)
            return
        data = bytes(msg.data)
        for i in channel.joints:
            frames = self.drives[i].handle(cob_id, data)
            if frames:
                self._send(channel, frames)

    def _on_bus_sync(self, channel: _Channel) -> None:
        """Steps 1–2 of the module docstring for the drives on ``channel``."""
        cycle = self.cycle + 1  # the SYNC being assembled
        q = self.dynamics.q
        dq = self.dynamics.dq
        service: list[tuple[int, bytes]] = []
        faults = self.faults
        for i in channel.joints:
            torque, frames = self.drives[i].on_sync(float(dq[i]))
            self.tau_command[i] = torque
            if frames and faults.heartbeat_dropped(self.node_ids[i], cycle):
                frames = [f for f in frames if f[0] != HEARTBEAT_BASE + self.node_ids[i]]
            service += frames
        sensors = self.sensors
        for i in channel.joints:
            node = self.node_ids[i]
            if sensors is not None:  # sampled with the encoder, for this SYNC's TPDO
                self.drives[i].objects.set_analog_input(
                    self._analog_input, int(sensors.millivolts[i])
                )
            frames = self.drives[i].latch_position(float(q[i]))
            delay = faults.tpdo_delay(node, cycle)
            held = self._delayed.get(node)
            while held and (not delay or held[0][0] <= cycle):  # due (all, once on time again)
                self._send(channel, held.popleft()[1])
            if frames and not faults.tpdo_dropped(node, cycle):
                if delay:
                    self._delayed.setdefault(node, deque()).append((cycle + delay, list(frames)))
                else:
                    self._send(channel, frames)
        self._send(channel, service)
        for frame in faults.injected_at(cycle):
            joint = self._joint_of_node.get(frame.node)
            if joint is not None and self._channel_of[joint] is channel:
                channel.bus.send(
                    can.Message(
                        arbitration_id=frame.can_id,
                        data=frame.data,
                        is_extended_id=False,
                        is_error_frame=frame.error,
                    )
                )
        channel.synced = True
        if all(c.synced for c in self._channels):
            for c in self._channels:
                c.synced = False
            self._advance()

    def _advance(self) -> None:
        """Steps 3–5 of the module docstring (steps 1–2 ran per bus)."""
        self.cycle += 1
        cycle = self.cycle
        for node, error_code in self.faults.drive_faults_at(cycle):
            i = self._joint_of_node.get(node)
            if i is not None:
                drive = self.drives[i]
                self._send(self._channel_of[i], drive.inject_fault(error_code))
                self.tau_command[i] = drive.torque_nm  # zero from the fault on
        for node in self.faults.nmt_resets_at(cycle):
            i = self._joint_of_node.get(node)
            if i is not None:  # as if the drive had received NMT reset communication
                drive = self.drives[i]
                self._send(self._channel_of[i], drive.handle(NMT_COB_ID, _RESET_COMM[node]))
                self.tau_command[i] = drive.torque_nm
        dyn = self.dynamics
        braked = [drive.brake_engaged for drive in self.drives]
        if braked != self._braked:
            self._braked = braked
            holding = zip(self.brake_nm, braked, strict=True)
            dyn.set_brake_torque([nm if on else 0.0 for nm, on in holding])
        t = dyn.t  # (cycle − 1) T: steps integrated so far
        disturbed = self._disturbed(t)
        if disturbed:
            self.disturbances.torque(t, self.tau_ext, dyn.q)
            np.copyto(self._q_hold, dyn.q)
        else:
            self.tau_ext.fill(0.0)
        self.truth.record(
            cycle,
            t,
            dyn.q,
            dyn.dq,
            dyn.ddq_last,
            self.tau_applied,
            self.tau_ext,
            dyn.friction_last,
            self.disturbances.label(t) if disturbed else FREE,
        )
        dyn.step(self.tau_command, self._disturbance if disturbed else None)
        self.tau_applied[:] = self.tau_command
        if self.sensors is not None:  # the next SYNC's reading: τ_J over the period just run
            transmitted_torque(self.tau_applied, dyn.friction_last, self.tau_joint)
            self.sensors.sample(self.tau_joint, dyn.t)

    def _disturbed(self, t: float) -> bool:
        """Whether τ_d may be non-zero anywhere the integration of (t, t + T] samples it
        (conservatively: on [t − T, t + 2T], so that round-off in substep times is covered)."""
        period = self.period_s
        lo = t - period
        hi = t + 2.0 * period
        i = bisect.bisect_left(self._pulse_starts, hi) - 1  # last interval starting before hi
        return i >= 0 and self._pulse_max_end[i] >= lo

    def _send(self, channel: _Channel, frames: Frames) -> None:
        for cob_id, data in frames:
            channel.bus.send(
                can.Message(
                    arbitration_id=cob_id,
                    data=data,
                    is_extended_id=False,
                    is_fd=self._fd and len(data) > 8,
                )
            )


def velocity_loop_tuning(mass: np.ndarray) -> tuple[list[float], float]:
    """The drives' velocity loops tuned on the arm at M(q0) (``sim_plant.drive_motion``): each
    joint's inertia with the other joints free, J_j = 1/(M⁻¹)_jj, and ω_v T, the loops' common
    bandwidth in units of the period, chosen so that the fastest mode of the n loops together
    is ω_v T λ_max = 1 (λ_max of D^½ M⁻¹ D^½, D = diag(J)) but ω_v T ≤ ``MAX_LOOP_GAIN``."""
    inverse = np.linalg.inv(mass)
    inertia = 1.0 / np.diag(inverse)
    root = np.sqrt(inertia)
    fastest = float(np.linalg.eigvalsh(root[:, None] * inverse * root[None, :]).max())
    return inertia.tolist(), min(MAX_LOOP_GAIN, 1.0 / fastest)
