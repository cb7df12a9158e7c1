"""The daemon: lifecycle and the 1 kHz cycle of DESIGN.md (read → … → write → record).

Lifecycle (ros2_control's): UNCONFIGURED → CONFIGURED (buses open, drives set up over SDO) →
ACTIVE (cycle running; drives stepped to OPERATION ENABLED inside it) → STOPPING (torque ramped
to zero, drives disabled) → FINALIZED; FAULT from anywhere, latched until an operator reset.

Fail safe first, then report: a fault detected in a cycle commands the safe state *in that same
cycle* — the controlled stop on the joints the master still controls, every other drive's own
quick stop (``runtime.safe_stop``); the event (with the last cycles of state and command, the
flight record) is appended to ``events`` afterwards. In FAULT a drive that rebooted is set up
again (``runtime.recovery``) before a reset may enable it.
"""

from __future__ import annotations

import time
from collections.abc import Callable, Mapping
from pathlib import Path
from typing import Any, Protocol

import can
import numpy as np

from safehrc.codes import FREE, FaultKind, Lifecycle, Mode
from safehrc.config import DaemonConfig
from safehrc.control import make_controller, make_reference_shaper, sanitize
from safehrc.control.reaction import ReactionModes
from safehrc.control.trajectory import Trajectory
from safehrc.diagnosis.online import OnlineCdi, load_cdi
from safehrc.drivers import cia402
from safehrc.drivers.link import DriveLink
from safehrc.errors import Cia402Error, ConfigError
from safehrc.estimation import make_estimator, make_sensor_observer
from safehrc.models.base import RobotModel
from safehrc.models.loader import robot_model
from safehrc.runtime import kernels
from safehrc.runtime.drives import link_spec, link_summary
from safehrc.runtime.estimation import EstimatorFeed
from safehrc.runtime.flight_recorder import CycleRecorder
from safehrc.runtime.recovery import DriveRecovery
from safehrc.runtime.safe_stop import SafeStop, safe_controlword
from safehrc.runtime.stats import LoopStats
from safehrc.runtime.supervisor import Fault, Supervisor

FLIGHT_RECORD_CYCLES = 200
"""Cycles of state and command attached to every fault event."""
CDI_WARMUP_S = 0.1
"""Observer samples skipped before the CDI's window starts filling (its convergence)."""


class Clock(Protocol):
    realtime: bool

    def start(self, link: DriveLink) -> None: ...
    def begin_cycle(self, link: DriveLink, stats: LoopStats) -> float | None: ...
    def end_cycle(self, stats: LoopStats) -> None: ...
    def stop(self) -> None: ...


class CycleTap(Protocol):
    """What the cycle calls of an attached telemetry (``Daemon.telemetry``), and nothing else:
    ``hand_off`` as the cycle goes to sleep, ``on_cycle`` in its record stage."""

    def hand_off(self) -> None: ...
    def on_cycle(self, daemon: Daemon) -> None: ...


class Daemon:
    """One robot: its drive link, model, estimator, controller and supervisor."""

    def __init__(
        self,
        config: DaemonConfig,
        buses: Mapping[str, can.BusABC],
        clock: Clock,
        *,
        record_capacity: int,
        ring: bool = False,
        model: RobotModel | None = None,
        log: Callable[[str], None] | None = None,
        link: DriveLink | None = None,
    ) -> None:
        """``link``: a drive link built by the caller (``safehrc replay``'s, which plays a
        recorded trace back) instead of the CANopen link over ``buses``."""
        built = time.perf_counter()
        self.config = config
        self.clock = clock
        self.log = log or (lambda _msg: None)
        self.lifecycle = Lifecycle.UNCONFIGURED
        self.model = model or robot_model(config)
        n = config.dof
        if self.model.dof != n:
            raise ConfigError(
                config.source or "<config>",
                "joints",
                f"{self.model.dof} joints (the robot model's degrees of freedom)",
                f"{n} joints",
            )
        self.link = link if link is not None else DriveLink(link_spec(config), buses)
        self._independent_sync = config.loop.clock == "realtime" and config.loop.sync == "periodic"
        self.supervisor = Supervisor(config, watched=watched_files(config))
        self.stats = LoopStats()
        self.trajectory = Trajectory(config.task, n)
        self.estimator = make_estimator(config, self.model)
        self.sensor = make_sensor_observer(config, self.model)  # τ_ext from τ_J, or None
        self.recorder = CycleRecorder(record_capacity, n, ring=ring, sensor=bool(self.sensor))
        self._cdi_input = (  # τ̂_d, or τ_ext from the joint torque sensors (cdi.signal)
            self.sensor.tau_ext_hat
            if self.sensor is not None and config.cdi.signal == "sensor"
            else self.estimator.tau_ext_hat
        )
        self.controller = make_controller(config, self.model)
        self.shaper = make_reference_shaper(config, self.model)  # SPEC §4: q_d → q_r
        self.reaction = ReactionModes(config.reaction, n, config.period_s)
        self.reaction.bind(self.trajectory)
        self._gamma: np.ndarray | None = getattr(self.controller, "gamma", None)  # ST's γ
        self.cdi: OnlineCdi | None = load_cdi(config)
        self.build_s = time.perf_counter() - built
        """Time to build the model and the algorithms, their kernels compiled or loaded [s]."""
        # The observer converges from x̂(0) within CDI_WARMUP_S (docs/observer.md; `safehrc
        # bench observer`): its transient would look like an interaction, so the CDI window
        # starts filling after it.
        self._cdi_warmup_cycles = round(CDI_WARMUP_S / config.period_s)
        self._q_now = np.zeros(n)
        self.torque_limit = np.array([j.torque_limit_nm for j in config.joints])
        self.tau_c = np.zeros(n)
        self.tau_prev = np.zeros(n)
        # τ sent in cycle k acts over (t_{k+1}, t_{k+2}] (synchronous RPDO): keep two cycles so
        # the estimator gets the torque applied over the period ending at this cycle's SYNC.
        self._tau_sent = np.zeros((2, n))
        self._measuring = False
        self.feed = EstimatorFeed(
            self.estimator, self.sensor, self.link, config.supervisor.tpdo_hold_cycles
        )
        self.mode = Mode.ENABLING
        self.events: list[dict[str, Any]] = []
        self.mode_changes: list[dict[str, Any]] = []
        self.bus_loads = self.link.check_bus_load(self.log)
        self._enable_deadline_cycles = int(config.drives.enable_timeout_s / config.period_s)
        self._enabling_cycles = 0
        self._fault: Fault | None = None
        self._stop_event: dict[str, Any] | None = None
        """A collision stop's mode event, reported with its flight record after the write."""
        self._stop_ramp: tuple[int, np.ndarray] | None = None
        self.safe_stop = SafeStop(config, self.model, self.link)
        self.recovery = DriveRecovery(self.link, [j.name for j in config.joints])
        self.reset_refusal: str | None = None
        """Why the last operator reset was refused (a drive not set up again), or None."""
        self.telemetry: CycleTap | None = None
        """Set by an attached telemetry: CDI changes, the wake-up, operator commands."""

    # ------------------------------------------------------------- lifecycle
    def configure(self) -> None:
        """Set up every drive over SDO and start NMT; the cycle can run afterwards."""
        self.link.configure()
        self.link.start()
        self.lifecycle = Lifecycle.CONFIGURED
        self.log(f"algorithms built in {self.build_s:.2f} s; {kernels.report().describe()}")
        self.log(f"configured {self.link.n} drives on {len(self.link.groups)} bus(es)")
        cdi = self.config.cdi
        self.log(
            f"CDI: {cdi.model} on {cdi.signal} ({cdi.rule}, s = {cdi.s}); reactions: collision "
            f"{self.config.reaction.collision}, contact {self.config.reaction.contact}"
            if self.cdi is not None
            else "CDI: off (cdi.enabled is false): no collision/contact reactions"
        )

    def activate(self) -> None:
        self.clock.start(self.link)
        self.lifecycle = Lifecycle.ACTIVE

    @property
    def q_r(self) -> np.ndarray:
        """This cycle's reference [rad] (n,): q_d shaped into the safe set (SPEC §4)."""
        return self.shaper.q_r

    @property
    def t(self) -> float:
        """Time of the current cycle [s]: (SYNC count − 1) × T, never a measured dt.

        The first SYNC latches the encoders at t = 0 (the plant's initial state)."""
        return (self.link.cycle - 1) * self.config.period_s

    def step(self) -> None:
        """One cycle: read, decode, estimate, supervise, shape, control, sanitize, write, record."""
        stats = self.stats
        if self.telemetry is not None:
            self.telemetry.hand_off()  # wake the publisher as the cycle goes to sleep
        deadline = self.clock.begin_cycle(self.link, stats)  # sleeps to the slot, sends SYNC
        t0 = time.perf_counter_ns()
        self.link.collect(deadline)
        t1 = time.perf_counter_ns()
        c1 = time.thread_time_ns()  # thread CPU time of compute: immune to the host's steal
        q = self.link.decode()
        t2 = time.perf_counter_ns()
        if self._measuring or self.link.ever_received.all():
            # Start the estimator only once every encoder has reported: before that q holds
            # zeros, and an observer started from them sees a jump of q(0)/T (hundreds of rad/s).
            self._measuring = True
            q = self.feed.step(q, self._tau_sent[self.link.cycle % 2], self.mode is Mode.FAULT)
        dq_hat = self.estimator.dq_hat
        t3 = time.perf_counter_ns()
        if self.cdi is not None and self.feed.cycles > self._cdi_warmup_cycles:
            self.cdi.update(self._cdi_input)
        t3d = time.perf_counter_ns()
        tau = self._control(q, dq_hat)
        t4 = time.perf_counter_ns()
        self.link.write(tau)
        t5 = time.perf_counter_ns()
        applied = self.link.applied_torque_nm()
        self.tau_prev[:] = applied
        self._tau_sent[self.link.cycle % 2] = applied  # overwrites τ_{k−2}, used just above
        # A run's record (sim) ends with the run; the flight recorder (a ring) keeps the stop
        # ramp too: telemetry publishes from it
        if self.recorder.ring or self.mode is not Mode.STOPPING:
            self._record(q, dq_hat, applied, (t5 - t1) / 1e3)
        if self.telemetry is not None:  # telemetry off: this branch is its whole cost
            self.telemetry.on_cycle(self)
        t6 = time.perf_counter_ns()
        c6 = time.thread_time_ns()
        times = stats.t_ns
        times[0], times[1], times[2], times[3] = t0, t1, t2, t3
        times[4], times[5], times[6], times[7] = t3d, t4, t5, t6
        stats.add_stages()
        stats.compute_cpu.add((c6 - c1) / 1e3)
        stats.cycles += 1
        self.clock.end_cycle(stats)
        if stats.overrun_streak and self._independent_sync:
            # The RPDO went out after the next SYNC (produced by the kernel's BCM, not by this
            # thread): the drive latches the previous target once more and this one is
            # superseded before it acts. Tell the estimator so. With ``sync: loop`` this
            # thread sends the next SYNC itself, after this RPDO: a late cycle delays the SYNC
            # (counted as an overrun) but the drive still latches this target.
            k = self.link.cycle
            self._tau_sent[k % 2] = self._tau_sent[(k - 1) % 2]
        if self._stop_event is not None:
            self._report_stop(self._stop_event)
            self._stop_event = None
        if self._fault is not None:
            self._report_fault(self._fault)
            self._fault = None

    def _control(self, q: np.ndarray, dq_hat: np.ndarray) -> np.ndarray:
        """Mode machine + reference + controller + sanitize; returns τ_c [N·m] (n,)."""
        link = self.link
        tau = self.tau_c
        self._q_now = q
        supervisor = self.supervisor
        fault = supervisor.check_overruns(self.stats.overrun_streak)
        if fault is None:
            fault = supervisor.check_drives(link, active=self.mode is not Mode.ENABLING)
        if fault is None:
            fault = supervisor.check_files(link.cycle)
        if fault is None and self._measuring:
            fault = supervisor.check_constraints(q)
        if fault is None and self.mode is Mode.ENABLING:
            fault = self._step_enabling()
        reaction = self.reaction
        if self.mode in _REACTING and fault is None:
            decision = self.cdi.decision if self.cdi is not None else FREE
            self._set_mode(Mode(int(reaction.on_decision(decision, q))))
        if self.mode in _CONTROLLED:
            reaction.reference(self.estimator.tau_ext_hat)
        ref = self.shaper
        ref.shape(reaction.q_r, reaction.dq_r, reaction.ddq_r)
        if self.mode in _CONTROLLED and fault is None:
            tau[:] = self.controller.torque(
                q, dq_hat, ref.q_r, ref.dq_r, ref.ddq_r, self.estimator.tau_ext_hat
            )
            fault = self.supervisor.check_command(tau, dq_hat)
        if fault is not None and self.mode is not Mode.FAULT:
            self._enter_fault(fault)
        if self.mode is Mode.FAULT:
            return self._fault_torque(q, dq_hat)
        if self.mode is Mode.STOPPING:
            return self._stopping_torque()
        sanitize.clamp(tau, self.torque_limit)
        sanitize.rate_limit(tau, self.tau_prev, self.config.controller.rate_limit_nm_per_cycle)
        if not self.feed.started:
            # ENABLING with drives already enabled, waiting for the estimator's start: the
            # controller's torque stands on a q̇ of zero, not on a measured one — none is sent
            tau[:] = 0.0
        if self.mode in _REACTING:
            link.step_state_machine(cia402.State402.OPERATION_ENABLED)
        return tau

    def _step_enabling(self) -> Fault | None:
        self._enabling_cycles += 1
        try:
            done = self.link.step_state_machine(cia402.State402.OPERATION_ENABLED)
        except Cia402Error as exc:
            return Fault(FaultKind.ENABLE_FAILED, str(exc))
        if done and self.feed.started:
            self._set_mode(Mode.NOMINAL)
        elif self._enabling_cycles > self._enable_deadline_cycles:
            if done:
                return Fault(
                    FaultKind.ENABLE_TIMEOUT,
                    "drives OPERATION ENABLED, but no two consecutive cycles with every "
                    "drive's TPDO to start the estimator on",
                )
            states = ", ".join(s.value for s in self.link.state)
            return Fault(
                FaultKind.ENABLE_TIMEOUT, f"drives not OPERATION ENABLED in time ({states})"
            )
        return None

    def _enter_fault(self, fault: Fault) -> None:
        # a controlled stop stands on the estimate of drives that were under control
        estimated = self.feed.started and self.mode in _CONTROLLED
        self._set_mode(Mode.FAULT)
        dq_hat = self.estimator.dq_hat
        self.safe_stop.begin(fault.kind, fault.joint, self._q_now, dq_hat, estimated)
        self._fault = fault  # reported after the safe command has been written

    def _fault_torque(self, q: np.ndarray, dq_hat: np.ndarray) -> np.ndarray:
        """FAULT: the safe state's torque and controlwords (``runtime.safe_stop``), and the
        re-setup of a drive that rebooted (``runtime.recovery``)."""
        ended = self.safe_stop.command(q, dq_hat, self.tau_prev, self.tau_c)
        if ended is not None:
            self.events.append({"t_s": round(self.t, 6), **ended})
        events, fault = self.recovery.step(self.t)
        self.events.extend(events)
        if fault is not None and self._fault is None:
            self._fault = fault
        return self.tau_c

    def latch_fault(self, fault: Fault) -> None:
        """Start in FAULT (before the first cycle, e.g. ``restart_latched``): the drives are
        never enabled until an operator reset; the first cycle commands the safe state and
        reports ``fault`` with its flight record."""
        self._enter_fault(fault)

    def _command_safe_state(self) -> None:
        """Every drive's own quick stop (the exception path: no controlled stop)."""
        for j, state in enumerate(self.link.state):
            self.link.controlword[j] = safe_controlword(state)

    def _report_fault(self, fault: Fault) -> None:
        event = {
            "t_s": round(self.t, 6),
            "cycle": self.link.cycle,
            "kind": "fault",
            "fault": fault.kind,
            "message": fault.message,
            "joint": fault.joint,
            "stop": self.safe_stop.describe(),
            "flight_record": self.recorder.last(FLIGHT_RECORD_CYCLES),
        }
        self.events.append(event)
        self.log(f"FAULT at t={self.t:.3f} s: {fault.kind}: {fault.message}")

    def _report_stop(self, event: dict[str, Any]) -> None:
        """A collision stop (STOPPED) goes out as a fault does: with the last cycles of state
        and command, taken once the cycle's torque is written — what the CDI saw, and whether
        every drive was reporting (``fresh_mask``), is what one asks of a stop afterwards."""
        event["flight_record"] = self.recorder.last(FLIGHT_RECORD_CYCLES)
        self.events.append(event)

    def _set_mode(self, mode: Mode) -> None:
        if mode is self.mode:
            return
        change = {"t_s": round(self.t, 6), "from": self.mode.name, "to": mode.name}
        self.mode = mode
        self.mode_changes.append(change)
        event = {"kind": "mode", **change, "cycle": self.link.cycle}
        if mode is Mode.STOPPED:
            self._stop_event = event  # reported at the end of the cycle, after the write
        else:
            self.events.append(event)

    def operator_reset(self) -> bool:
        """Clear a latched STOPPED (return to the task) or FAULT (drives fault-reset and
        re-enabled inside the cycle, then a return from where the arm is); False otherwise,
        and while a drive that rebooted is not set up again (``reset_refusal`` says which)."""
        self.reset_refusal = None
        if self.mode is Mode.STOPPED:
            self.reaction.reset()
            self._set_mode(Mode.NOMINAL)
        elif self.mode is Mode.FAULT:
            self.reset_refusal = self.recovery.blocking()
            if self.reset_refusal is not None:
                self.record_event(
                    {
                        "kind": "operator",
                        "command": "reset",
                        "t_s": round(self.t, 6),
                        "refused": self.reset_refusal,
                    }
                )
                return False
            self._enabling_cycles = 0
            self.link.rebase_sync_count()  # e.g. after a tpdo_timeout from lost TPDOs
            self.reaction.resume_from(self._q_now)
            self._set_mode(Mode.ENABLING)
        else:
            return False
        if self.cdi is not None:
            self.cdi.reset()  # the window still holds the event that stopped the arm
        self.events.append({"kind": "operator", "command": "reset", "t_s": round(self.t, 6)})
        return True

    def operator_pause(self) -> bool:
        """Ramp the task's clock to rest (control/reaction.py); False if already paused."""
        if not self.reaction.pause():
            return False
        self.record_event({"kind": "operator", "command": "pause", "t_s": round(self.t, 6)})
        return True

    def operator_resume(self) -> bool:
        """Ramp the task's clock back to its speed; False if it was not paused."""
        if not self.reaction.resume():
            return False
        self.record_event({"kind": "operator", "command": "resume", "t_s": round(self.t, 6)})
        return True

    @property
    def task_paused(self) -> bool:
        """The operator paused the task (its clock ramps to rest and stays there)."""
        return self.reaction.paused

    def record_event(self, event: dict[str, Any]) -> None:
        """Append an event (operator commands and their rejections, from any thread: a list
        append is atomic)."""
        self.events.append(event)

    @property
    def task_t(self) -> float:
        """The task's own clock [s] (stops while STOPPED/COMPLIANT/paused)."""
        return self.reaction.task_t

    # ------------------------------------------------------------------ stop
    def emergency_stop(self) -> None:
        """Zero torque and quick stop on every drive, now (exception path: no ramp)."""
        self.tau_c[:] = 0.0
        self._command_safe_state()
        try:
            self.link.write(self.tau_c)
        finally:
            self.clock.stop()
            self.lifecycle = Lifecycle.FINALIZED

    def shutdown(self, ramp_s: float = 0.05, disable_s: float = 0.02) -> None:
        """Ramp torque to zero, disable the drives, NMT pre-operational (SIGTERM path)."""
        if self.lifecycle is not Lifecycle.ACTIVE:
            return
        self.lifecycle = Lifecycle.STOPPING
        if self.mode is not Mode.FAULT:
            ramp_cycles = max(1, int(ramp_s / self.config.period_s))
            self._stop_ramp = (ramp_cycles, self.tau_prev.copy())
            self._stop_index = 0
            self._set_mode(Mode.STOPPING)
            for _ in range(ramp_cycles + max(1, int(disable_s / self.config.period_s))):
                self.step()
        self.clock.stop()
        self.link.stop_nmt()
        self.lifecycle = Lifecycle.FINALIZED

    def _stopping_torque(self) -> np.ndarray:
        assert self._stop_ramp is not None  # set by shutdown() before entering STOPPING
        ramp_cycles, start = self._stop_ramp
        self._stop_index += 1
        scale = max(0.0, 1.0 - self._stop_index / ramp_cycles)
        np.multiply(start, scale, out=self.tau_c)
        if scale == 0.0:
            for j, state in enumerate(self.link.state):
                self.link.controlword[j] = _disable_controlword(state)
        else:
            self.link.step_state_machine(cia402.State402.OPERATION_ENABLED)
        return self.tau_c

    # ---------------------------------------------------------------- record
    def _record(
        self, q: np.ndarray, dq_hat: np.ndarray, applied: np.ndarray, compute_us: float
    ) -> None:
        rec = self.recorder
        row = rec.row()
        data = rec.data
        traj = self.trajectory
        data["t"][row] = self.t
        data["q"][row] = q
        data["dq_hat"][row] = dq_hat
        data["q_d"][row] = traj.q_d
        data["q_r"][row] = self.shaper.q_r
        data["dq_r"][row] = self.shaper.dq_r
        data["tau_c"][row] = applied
        data["tau_ext_hat"][row] = self.estimator.tau_ext_hat
        if self._gamma is not None:
            data["gamma"][row] = self._gamma
        if self.sensor is not None:
            data["tau_sensor"][row] = self.link.tau_sensor
            data["tau_ext_sensor"][row] = self.sensor.tau_ext_hat
        data["mode"][row] = int(self.mode)
        cdi = self.cdi
        if cdi is not None:
            data["cdi_prediction"][row] = cdi.prediction
            data["cdi_decision"][row] = cdi.decision
            data["cdi_confidence"][row] = cdi.confidence
        data["compute_us"][row] = compute_us
        data["fresh_mask"][row] = self.link.fresh_bits
        rec.commit()

    def summary(self) -> dict[str, Any]:
        """Loop, bus and drive statistics (status / metrics)."""
        return {
            "lifecycle": self.lifecycle,
            "mode": self.mode.name,
            "loop": self.stats.summary(),
            "bus": {
                ch: {"load_pct": round(load.load_pct, 1), "max_drives": load.max_drives}
                for ch, load in self.bus_loads.items()
            },
            **link_summary(self.link, self.config),
        }


_REACTING = (Mode.NOMINAL, Mode.COMPLIANT, Mode.STOPPED)
"""Modes in which the CDI's decisions act (the drives are enabled and the task runs)."""
_CONTROLLED = (Mode.ENABLING, *_REACTING)
"""Modes in which the controller computes the torque. ENABLING: sent only to drives already
OPERATION ENABLED (``DriveLink.write`` zeroes the others), and to none before the estimator's
start (``_control``)."""


def watched_files(config: DaemonConfig) -> list[Path]:
    """Files the running daemon depends on: config, URDF, DCF, CDI model (supervised)."""
    files = [Path(config.source)] if config.source else []
    if not isinstance(config.robot, str):
        files.append(config.resolve(config.robot.urdf))
    files.append(config.resolve(config.drives.dcf))
    if config.cdi.enabled:
        files.append(config.resolve(config.cdi.model))
    return [f.resolve() for f in files]


def _disable_controlword(state: cia402.State402) -> int:
    """After the ramp: OPERATION ENABLED → SWITCHED ON (disable operation), then voltage off."""
    if state is cia402.State402.OPERATION_ENABLED:
        return cia402.CW_DISABLE_OPERATION
    return cia402.CW_DISABLE_VOLTAGE
