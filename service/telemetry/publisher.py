"""The telemetry service: the cycle's tap, and the thread that talks Zenoh (DESIGN.md, publish).

* ``TelemetryTap.on_cycle`` runs in the cycle's record stage (``Daemon.telemetry``): the
  sample is already in the cycle's flight recorder, which the thread reads
  (safehrc.telemetry.ring); the tap notes CDI changes, marks a wake-up due once per batch
  and executes at most one accepted operator command. No lock, no wait, no copy, no
  allocation on the sample path.
* ``TelemetryService`` owns one thread, at a low SCHED_FIFO priority when permitted (see
  ``_scheduling``). Woken by the cycle once per batch (``TelemetryTap.hand_off``, right
  before the cycle sleeps), it publishes complete batches of
  ``telemetry.batch`` samples on ``…/state``, new daemon events on ``…/events``, CDI changes
  on ``…/cdi``, answers ``…/status`` queries, and verifies ``…/cmd/*`` queries
  (safehrc.telemetry.auth) into the cycle's inbox, answering each with its result. The Zenoh
  session is (re)opened by this thread with retries; while it is not open the samples are
  counted as unpublished. Lost telemetry is never a fault (DESIGN.md, Safety policy): nothing
  here can stop or slow the cycle; every loss is counted.
"""

from __future__ import annotations

import contextlib
import dataclasses
import hashlib
import json
import os
import secrets
import select
import threading
import time
from collections import deque
from collections.abc import Callable
from typing import TYPE_CHECKING, Any

import numpy as np

from safehrc.codes import CLASSES, FREE, MODE_NAMES
from safehrc.config import DaemonConfig
from safehrc.telemetry.auth import REASONS, CommandVerifier, Verdict, load_secret
from safehrc.telemetry.commands import CommandInbox, PendingCommand, execute, task_state
from safehrc.telemetry.ring import RecordReader
from safehrc.telemetry.ros2 import Health
from safehrc.telemetry.ros2_node import Ros2Node
from safehrc.telemetry.session import daemon_zenoh_config, key_prefix
from safehrc.telemetry.wire import (
    JSON_ENCODING,
    STATE_ENCODING,
    STATE_SCHEMA,
    Keys,
    encode_json,
    pack_state,
)

if TYPE_CHECKING:
    from safehrc.telemetry.port import DaemonPort

REOPEN_S = 2.0
"""Retry period of a Zenoh session that could not be opened [s]."""
REJECTION_LOG_BURST = 20
"""Rejections logged (and appended to the daemon's events) in a burst; then 1 per second."""
RECENT_EVENTS = 20
FLUSH_S = 0.2
"""Time given to Zenoh to send the last messages before the session closes at stop [s]."""


class TelemetryTap:
    """What the cycle calls (``Daemon.telemetry``); see the module docstring."""

    def __init__(self, inbox: CommandInbox, *, wake_every: int = 10) -> None:
        self.inbox = inbox
        self.cdi: deque[tuple[float, Any, float]] = deque(maxlen=256)
        self.cdi_noted = 0
        self.wake_fd: int | None = None
        """Non-blocking pipe to the telemetry thread, written once per batch (see below)."""
        self.wake_every = wake_every
        self._countdown = wake_every
        self._wake_due = False
        self._kappa = FREE  # the last κ* noted: a change is published on …/cdi

    def on_cycle(self, daemon: DaemonPort) -> None:
        """Note a CDI change; run one command. The sample itself (t, q, q̂̇, τ_c, τ̂_d, q_r,
        mode) the cycle has just recorded: the thread reads it from the flight recorder.

        Once per batch it marks a wake-up of the telemetry thread due; ``hand_off`` sends it.
        """
        cdi = daemon.cdi
        if cdi is not None and cdi.decision != self._kappa:
            self._kappa = cdi.decision
            self.note_cdi(daemon.t, CLASSES[cdi.decision], cdi.confidence)
        self._countdown -= 1
        if self._countdown <= 0:
            self._countdown = self.wake_every
            self._wake_due = True
        if self.inbox:
            command = self.inbox.popleft()
            try:
                command.result = execute(daemon, command)
            except Exception as exc:  # a command must never take the cycle down
                command.result = {"v": 1, "ok": False, "status": "error", "detail": repr(exc)}

    def hand_off(self) -> None:
        """Wake the telemetry thread if a batch is due; the cycle calls it as it goes to sleep.

        The pipe write gives up the GIL, and the woken thread may take it before the cycle
        has it back: written in the record stage it would stall that stage (per-cycle traces,
        docs/telemetry.md; ``safehrc bench telemetry``). Written just before the sleep,
        the thread's turn falls in the cycle's slack towards its next deadline, where the
        cycle gives up the GIL anyway — not at a random moment, and not inside the cycle.
        """
        if self._wake_due:
            self._wake_due = False
            if self.wake_fd is not None:
                with contextlib.suppress(OSError):  # full pipe: the thread is awake anyway
                    os.write(self.wake_fd, b"\0")

    def note_cdi(self, t: float, kappa: Any, iota: float) -> None:
        """The diagnoser's decision changed: κ* (class), ι (confidence); published on …/cdi."""
        self.cdi.append((t, kappa, iota))
        self.cdi_noted += 1


def config_hash(config: DaemonConfig) -> str:
    """SHA-256 (first 16 hex digits) of the frozen config, independent of the file's layout."""
    plain = dataclasses.asdict(config)
    plain.pop("source", None)
    text = json.dumps(plain, sort_keys=True, separators=(",", ":"), default=str)
    return hashlib.sha256(text.encode()).hexdigest()[:16]


class TelemetryService:
    """Zenoh telemetry and operator commands of one daemon; ``attach``, ``start``, ``stop``."""

    def __init__(
        self,
        config: DaemonConfig,
        *,
        log: Callable[[str], None] = print,
        wall_clock: Callable[[], float] = time.time,
    ) -> None:
        tel = config.telemetry
        self.config = config
        self.log = log
        self.prefix = key_prefix(config)
        self.keys = Keys(self.prefix)
        self.batch = tel.batch
        self.timeout_s = tel.commands.timeout_s
        self.ring: RecordReader | None = None
        """The daemon's flight recorder as wire records (``attach``)."""
        self.inbox: CommandInbox = deque()
        self.tap = TelemetryTap(self.inbox, wake_every=tel.batch)
        secret = None
        if tel.commands.secret_file is not None:
            secret = load_secret(config.resolve(tel.commands.secret_file), config.source)
        self.verifier = CommandVerifier(
            secret,
            self.prefix,
            max_skew_s=tel.commands.max_skew_s,
            nonce_capacity=tel.commands.nonce_cache,
            wall_clock=wall_clock,
        )
        daemon_zenoh_config(config)  # a bad Zenoh config file is a ConfigError here, not later
        self.boot_id = secrets.randbits(32)
        self.config_hash = config_hash(config)
        self.idle_wake_s = 0.02  # without a cycle to wake it (before/after the run, sim pauses)
        self.daemon: DaemonPort | None = None
        self._thread: threading.Thread | None = None
        self._stop = threading.Event()
        self._session: Any = None
        self._entities: dict[str, Any] = {}
        self._next_open = 0.0
        self._open_failed_logged = False
        self._started_mono = time.monotonic()
        self._t0_unix_ns = 0
        self._events_sent = 0
        self._pending: list[PendingCommand] = []
        self._log_tokens = float(REJECTION_LOG_BURST)
        self._log_refill = time.monotonic()
        self.counters = {
            "published": 0,
            "batches": 0,
            "unpublished": 0,
            "put_errors": 0,
            "events_published": 0,
            "cdi_published": 0,
            "status_queries": 0,
            "session_opens": 0,
        }
        self.accepted = 0
        self.rejected = dict.fromkeys(REASONS, 0)
        self.ros2 = Ros2Node(config, self.prefix) if tel.ros2.enabled else None
        """The daemon as a ROS 2 node (``telemetry.ros2``), or None."""

    # ------------------------------------------------------------------ lifecycle
    def attach(self, daemon: DaemonPort) -> None:
        """Hook the tap into the daemon's cycle (``Daemon.telemetry``) and read its flight
        recorder (a ring, ``Daemon(..., ring=True)``; the service's holds at least
        ``telemetry.ring_capacity`` cycles: how far the thread may fall behind)."""
        self.ring = RecordReader(daemon.recorder)
        self.daemon = daemon
        daemon.telemetry = self.tap

    def start(self) -> None:
        """Start the thread (before realtime setup, so it and Zenoh's threads stay SCHED_OTHER)."""
        if self._thread is not None:
            return
        self._started_mono = time.monotonic()
        self._thread = threading.Thread(target=self._run, name="safehrc-telemetry", daemon=True)
        self._thread.start()

    def stop(self, timeout_s: float = 5.0) -> None:
        """Publish what is left (partial batch, events, answers), close the session, join."""
        self._stop.set()
        if self._thread is not None:
            self._thread.join(timeout_s)
            self._thread = None
        if self.daemon is not None and self.daemon.telemetry is self.tap:
            self.daemon.telemetry = None

    def __enter__(self) -> TelemetryService:
        """``with service:`` stops it on the way out (start it after ``attach``)."""
        return self

    def __exit__(self, *exc: object) -> None:
        self.stop()

    @property
    def session_open(self) -> bool:
        return self._session is not None

    def state_subscribed(self) -> bool:
        """Whether a subscriber matches ``…/state`` (Zenoh's matching status)."""
        return self.subscribed("state")

    def subscribed(self, channel: str) -> bool:
        """Whether a subscriber matches ``…/<channel>`` (state, events, cdi)."""
        publisher = self._entities.get(channel)
        try:
            return publisher is not None and bool(publisher.matching_status.matching)
        except Exception:  # the session closed meanwhile
            return False

    def stats(self) -> dict[str, Any]:
        """Counters for status and summaries; ``samples`` = samples the cycle produced."""
        return {
            "samples": 0 if self.ring is None else self.ring.written,
            "dropped": 0 if self.ring is None else self.ring.dropped,
            **self.counters,
            "cdi_dropped": max(
                0, self.tap.cdi_noted - self.counters["cdi_published"] - len(self.tap.cdi)
            ),
            "session": "open" if self._session is not None else "closed",
            **({"ros2": self.ros2.stats()} if self.ros2 is not None else {}),
        }

    # ------------------------------------------------------------------ the thread
    def _scheduling(self, realtime: bool) -> None:
        """SCHED_FIFO at ``telemetry.thread_priority`` (below the cycle's), or SCHED_OTHER.

        The thread shares the GIL with the cycle: preempted by an ordinary process while it
        holds the GIL, it would keep the cycle waiting (priority inversion). At a low FIFO
        priority only realtime threads preempt it; its work per wake is short and bounded.
        Zenoh sessions are opened at SCHED_OTHER so that Zenoh's own threads stay ordinary.
        """
        priority = self.config.telemetry.thread_priority
        with contextlib.suppress(OSError, AttributeError):  # refused: stays SCHED_OTHER
            if realtime and priority > 0:
                os.sched_setscheduler(0, os.SCHED_FIFO, os.sched_param(priority))
            else:
                os.sched_setscheduler(0, os.SCHED_OTHER, os.sched_param(0))

    def _run(self) -> None:
        self._scheduling(realtime=False)
        wake_r, wake_w = os.pipe()
        os.set_blocking(wake_r, False)
        os.set_blocking(wake_w, False)
        self.tap.wake_fd = wake_w
        try:
            while not self._stop.is_set():
                if self._session is None and time.monotonic() >= self._next_open:
                    self._scheduling(realtime=False)
                    self._open()
                    self._scheduling(realtime=True)
                self._pump(final=False)
                readable, _, _ = select.select([wake_r], [], [], self.idle_wake_s)
                if readable:
                    with contextlib.suppress(OSError):
                        os.read(wake_r, 4096)
            self._scheduling(realtime=False)
            if self._session is None:
                self._open()
            self._pump(final=True)
            if self._session is not None:
                time.sleep(FLUSH_S)  # Zenoh drops what is still queued when a session closes
        except Exception as exc:  # telemetry dies alone, the cycle goes on (never a fault)
            self.log(f"telemetry: stopped by {exc!r}")
        finally:
            self.tap.wake_fd = None
            self._close()
            os.close(wake_r)
            os.close(wake_w)

    def _open(self) -> None:
        import zenoh

        try:
            session = zenoh.open(daemon_zenoh_config(self.config))
        except Exception as exc:  # e.g. a router not reachable in client mode
            self._next_open = time.monotonic() + REOPEN_S
            if not self._open_failed_logged:
                self.log(f"telemetry: Zenoh session not open ({exc}); retrying every {REOPEN_S} s")
                self._open_failed_logged = True
            return
        keys = self.keys
        json_enc = zenoh.Encoding(JSON_ENCODING)
        drop = zenoh.CongestionControl.DROP
        self._entities = {
            "state": session.declare_publisher(
                keys.state,
                encoding=zenoh.Encoding(STATE_ENCODING).with_schema(STATE_SCHEMA),
                congestion_control=drop,
                priority=zenoh.Priority.DATA,
            ),
            # events (faults with their flight record) are rare and must not be lost to a
            # burst of state batches: this thread waits for queue space (never the cycle)
            "events": session.declare_publisher(
                keys.events,
                encoding=json_enc,
                congestion_control=zenoh.CongestionControl.BLOCK,
                priority=zenoh.Priority.INTERACTIVE_HIGH,
            ),
            "cdi": session.declare_publisher(
                keys.cdi,
                encoding=json_enc,
                congestion_control=drop,
                priority=zenoh.Priority.INTERACTIVE_HIGH,
            ),
            "status": session.declare_queryable(keys.status, zenoh.handlers.RingChannel(16)),
            "cmd": session.declare_queryable(keys.commands, zenoh.handlers.RingChannel(64)),
        }
        if self.ros2 is not None:
            self.ros2.open(session)
            self.ros2.declared_after_s = round(time.monotonic() - self._started_mono, 4)
        self._session = session
        self.counters["session_opens"] += 1
        self._open_failed_logged = False
        self.log(f"telemetry: Zenoh {self.config.telemetry.zenoh.mode} session on {self.prefix}")

    def _put_blocking(self, key: str, payload: bytes) -> None:
        import zenoh

        self._session.put(
            key,
            payload,
            encoding=zenoh.Encoding(STATE_ENCODING).with_schema(STATE_SCHEMA),
            congestion_control=zenoh.CongestionControl.BLOCK,
        )

    def _close(self) -> None:
        session, self._session = self._session, None
        self._entities = {}
        if self.ros2 is not None:
            self.ros2.close()
        if session is not None:
            with contextlib.suppress(Exception):
                session.close()

    def _pump(self, *, final: bool) -> None:
        self._publish_state(final)
        self._publish_events()
        self._publish_cdi()
        if self._session is not None:
            self._serve_status()
            self._serve_commands()
            self._publish_health()
        self._answer_pending(final)

    # ------------------------------------------------------------------ publishing
    def _publish_state(self, final: bool) -> None:
        ring = self.ring
        if ring is None:  # not attached to a daemon yet
            return
        n = ring.dof
        while True:
            available = ring.available()
            if available == 0 or (available < self.batch and not final):
                return
            seq, count, records = ring.take(self.batch)
            if count == 0:
                continue
            if self._t0_unix_ns == 0:
                last_t = float(np.frombuffer(records[-ring.dtype.itemsize :], ring.dtype)["t"][0])
                self._t0_unix_ns = time.time_ns() - int(last_t * 1e9)
            publisher = self._entities.get("state")
            if publisher is None:
                self.counters["unpublished"] += count
                continue
            if self.ros2 is not None:
                samples = np.frombuffer(records, ring.dtype)
                self.ros2.publish_samples(seq, samples, self._t0_unix_ns)
            payload = pack_state(
                n,
                count,
                records,
                boot_id=self.boot_id,
                seq=seq,
                dropped=ring.dropped,
                t0_unix_ns=self._t0_unix_ns,
            )
            try:
                if final:  # the last ones: wait for room rather than drop (see _run)
                    self._put_blocking(self.keys.state, payload)
                else:
                    publisher.put(payload)
            except Exception:
                self.counters["put_errors"] += 1
                continue
            self.counters["published"] += count
            self.counters["batches"] += 1
            time.sleep(0)  # let a waiting cycle have the GIL between batches

    def _publish_events(self) -> None:
        daemon = self.daemon
        publisher = self._entities.get("events")
        if daemon is None or publisher is None:
            return
        events = daemon.events
        while self._events_sent < len(events):
            index = self._events_sent
            self._events_sent += 1
            message = {"v": 1, "boot_id": self.boot_id, "index": index, **events[index]}
            with contextlib.suppress(Exception):
                publisher.put(encode_json(message))
                self.counters["events_published"] += 1

    def _publish_cdi(self) -> None:
        publisher = self._entities.get("cdi")
        cdi = self.tap.cdi
        while publisher is not None and cdi:
            t, kappa, iota = cdi.popleft()
            message = {"v": 1, "boot_id": self.boot_id, "t": t, "kappa": kappa, "iota": iota}
            with contextlib.suppress(Exception):
                publisher.put(encode_json(message))
                self.counters["cdi_published"] += 1

    def _publish_health(self) -> None:
        """``/diagnostics`` of the ROS 2 node: at 1 Hz, and when the mode, the CDI's decision
        or the events change."""
        daemon = self.daemon
        if self.ros2 is None or daemon is None:
            return
        cdi = daemon.cdi
        key = (daemon.mode, cdi.decision if cdi is not None else None, len(daemon.events))

        def health() -> Health:
            view = None if cdi is None else (CLASSES[cdi.decision], float(cdi.confidence))
            return Health(self.prefix, self.status(), view)

        self.ros2.publish_health(key, health)

    # ------------------------------------------------------------------ status
    def status(self) -> dict[str, Any]:
        """The ``…/status`` answer: identity, config hash, uptime, mode, statistics, drops."""
        daemon = self.daemon
        config = self.config
        base: dict[str, Any] = {
            "v": 1,
            "key_prefix": self.prefix,
            "boot_id": self.boot_id,
            "config_hash": self.config_hash,
            "config_file": config.source,
            "robot": config.robot if isinstance(config.robot, str) else config.robot.urdf,
            "joints": [j.name for j in config.joints],
            "modes": list(MODE_NAMES),
            "rate_hz": config.loop.rate_hz,
            "uptime_s": round(time.monotonic() - self._started_mono, 3),
            "telemetry": self.stats(),
            "commands": {
                "enabled": self.verifier.enabled,
                "accepted": self.accepted,
                "rejected": {k: v for k, v in self.rejected.items() if v},
            },
        }
        if daemon is not None:
            base.update(daemon.summary())
            base["t_s"] = round(daemon.t, 6)
            base["task"] = task_state(daemon)
            recent = daemon.events[-RECENT_EVENTS:]
            base["recent_events"] = [
                {k: v for k, v in e.items() if k != "flight_record"} for e in recent
            ]
        return base

    def _serve_status(self) -> None:
        queryable = self._entities["status"]
        while (query := queryable.try_recv()) is not None:
            with query:
                self.counters["status_queries"] += 1
                with contextlib.suppress(Exception):
                    query.reply(self.keys.status, encode_json(self.status()))

    # ------------------------------------------------------------------ commands
    def _serve_commands(self) -> None:
        queryable = self._entities["cmd"]
        while (query := queryable.try_recv()) is not None:
            key = str(query.key_expr)
            name = key.rsplit("/", 1)[-1]
            if key != self.keys.command(name) or "*" in key or "$" in key:
                query.drop()  # a wildcard query (e.g. **/status) is not a command for us
                continue
            payload = query.payload.to_bytes() if query.payload is not None else None
            verdict = self.verifier.verify(name, payload)
            if verdict.accepted and self.daemon is None:
                verdict = Verdict(False, name, "not_running", "no daemon cycle to execute it")
            if not verdict.accepted:
                self._reject(query, verdict)
                continue
            self.accepted += 1
            command = PendingCommand(
                verdict.name,
                verdict.args,
                verdict.nonce,
                time.monotonic() + self.timeout_s,
                query,
            )
            self._pending.append(command)
            self.inbox.append(command)
            args = f" {verdict.args}" if verdict.args else ""
            self.log(f"telemetry: operator command {name}{args} accepted")

    def _reject(self, query: Any, verdict: Verdict) -> None:
        reason = verdict.reason or "malformed"
        self.rejected[reason] = self.rejected.get(reason, 0) + 1
        answer = {
            "v": 1,
            "ok": False,
            "status": "rejected",
            "cmd": verdict.name,
            "reason": reason,
            "detail": verdict.detail,
        }
        with query, contextlib.suppress(Exception):
            query.reply(self.keys.command(verdict.name), encode_json(answer))
        if self._may_log_rejection():
            daemon = self.daemon
            t_s = round(daemon.t, 6) if daemon is not None else None
            event = {
                "kind": "operator_rejected",
                "command": verdict.name,
                "reason": reason,
                "detail": verdict.detail,
                "t_s": t_s,
            }
            if daemon is not None:
                daemon.record_event(event)
            self.log(f"telemetry: operator command {verdict.name!r} rejected: {reason}")

    def _may_log_rejection(self) -> bool:
        """Token bucket: a flood of bad commands cannot flood the log or the event list."""
        now = time.monotonic()
        self._log_tokens = min(REJECTION_LOG_BURST, self._log_tokens + (now - self._log_refill))
        self._log_refill = now
        if self._log_tokens >= 1.0:
            self._log_tokens -= 1.0
            return True
        return False

    def _answer_pending(self, final: bool) -> None:
        still: list[PendingCommand] = []
        now = time.monotonic()
        for command in self._pending:
            result = command.result
            if result is None and (final or now > command.deadline):
                try:
                    self.inbox.remove(command)  # atomic: the cycle has not taken it
                except ValueError:
                    still.append(command)  # the cycle is executing it right now
                    continue
                result = {
                    "v": 1,
                    "ok": False,
                    "status": "timeout",
                    "cmd": command.name,
                    "nonce": command.nonce,
                    "detail": "not executed: the cycle did not take the command in time",
                }
            if result is None:
                still.append(command)
                continue
            query = command.query
            if query is not None:
                with query, contextlib.suppress(Exception):
                    query.reply(self.keys.command(command.name), encode_json(result))
        self._pending = still
