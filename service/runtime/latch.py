"""The persistent latch: a STOPPED or FAULT outlives the process (``safehrc run --latch-file``).

A collision stop and a fault are latched until an authenticated operator reset. Inside one
process that is the daemon's mode; across a restart it is this file. Without it a crash, a
watchdog kill (systemd ``WatchdogSec``), or a ``kill -9`` followed by ``Restart=on-failure``
would bring the arm back into its task with nobody having cleared anything.

The file holds the daemon's last latched or running state as one JSON object::

    {"state": "running" | "STOPPED" | "FAULT", "since": ISO-8601 UTC, "pid": …,
     "fault": kind or null, "message": "…"}

* written ``running`` at activation and after every accepted reset;
* written ``STOPPED`` / ``FAULT`` (with the fault) when the cycle enters that mode, and
  ``FAULT`` (``crash``) on an exception out of the cycle;
* removed at a clean stop from any other mode (SIGTERM while NOMINAL, COMPLIANT, …). A stop
  while STOPPED or FAULT keeps it: nothing was cleared.

At start, a file that is there — a latched state, or ``running`` left by a process that never
stopped cleanly — brings the daemon up in FAULT (``restart_latched``, drives held in their
safe state), reporting what the previous run left; an operator reset clears it as any FAULT.
A power cut therefore also needs a reset after the reboot: on this product that is the point.

Writes are atomic (a temporary file in the same directory, fsync, rename), at mode changes
only. With ``background=True`` (the daemon) they are done by a writer thread in order, so an
fsync never stalls the 1 kHz cycle; ``close()`` waits for them (the stop and exception paths
call it before the process ends). An unreadable or unparsable file counts as latched (its
text is in the message): a safety latch fails closed.
"""

from __future__ import annotations

import json
import os
import queue
import threading
import time
from pathlib import Path
from typing import Any

from safehrc.errors import ConfigError

RUNNING = "running"
LATCHED_STATES = ("STOPPED", "FAULT")


_CLEAR = None  # the writer's "remove the file" item; a dict is a record to write
_STOP = "stop"


class Latch:
    """The latch file at ``path`` (module doc); ``path=None``: no persistence (a no-op)."""

    def __init__(self, path: str | Path | None, background: bool = False) -> None:
        self.path = Path(path) if path is not None else None
        self.errors: list[str] = []
        """Writes the background thread could not do (OSError text), oldest first."""
        self._queue: queue.SimpleQueue[dict[str, Any] | str | None] | None = None
        self._thread: threading.Thread | None = None
        if background and self.path is not None:
            self._queue = queue.SimpleQueue()
            self._thread = threading.Thread(target=self._drain, name="safehrc-latch", daemon=True)
            self._thread.start()

    def previous(self) -> dict[str, Any] | None:
        """What the previous run left (read once at start): None if it stopped cleanly."""
        if self.path is None or not self.path.exists():
            return None
        try:
            record = json.loads(self.path.read_text(encoding="utf-8"))
            if not isinstance(record, dict) or not isinstance(record.get("state"), str):
                raise ValueError("not a latch record")
        except (OSError, ValueError) as exc:
            return {"state": "unreadable", "fault": None, "message": f"{self.path}: {exc}"}
        return record

    def check(self) -> None:
        """ConfigError unless the latch file can be written (checked at start, before any bus:
        a latch that could not be kept is bad input, exit 2)."""
        if self.path is None:
            return
        tmp = self.path.with_name(self.path.name + ".tmp")
        try:
            self.path.parent.mkdir(parents=True, exist_ok=True)
            with tmp.open("w", encoding="utf-8"):
                pass
            tmp.unlink()
        except OSError as exc:
            expected = "a writable latch file (--latch-file)"
            raise ConfigError(str(self.path), "", expected, str(exc)) from None

    def running(self) -> None:
        self._write({"state": RUNNING, "fault": None, "message": ""})

    def latched(self, state: str, fault: str | None, message: str) -> None:
        """Record a STOPPED or FAULT (``state``) with its cause."""
        self._write({"state": state, "fault": fault, "message": message})

    def clear(self) -> None:
        """A clean stop from an unlatched mode: the next start is a normal one."""
        if self._queue is not None:
            self._queue.put(_CLEAR)
        elif self.path is not None:
            self.path.unlink(missing_ok=True)

    def close(self, timeout_s: float = 5.0) -> None:
        """Wait until every requested write is on disk (the background writer stops)."""
        if self._queue is not None and self._thread is not None:
            self._queue.put(_STOP)
            self._thread.join(timeout_s)
            self._queue = None

    def _write(self, record: dict[str, Any]) -> None:
        if self.path is None:
            return
        record = {
            **record,
            "since": time.strftime("%Y-%m-%dT%H:%M:%SZ", time.gmtime()),
            "pid": os.getpid(),
        }
        if self._queue is not None:
            self._queue.put(record)
        else:
            self._store(record)

    def _drain(self) -> None:
        assert self._queue is not None and self.path is not None
        while True:
            item = self._queue.get()
            if item == _STOP:
                return
            try:
                if item is _CLEAR:
                    self.path.unlink(missing_ok=True)
                elif isinstance(item, dict):
                    self._store(item)
            except OSError as exc:  # reported by the daemon's log at stop; fails closed
                self.errors.append(str(exc))

    def _store(self, record: dict[str, Any]) -> None:
        assert self.path is not None
        self.path.parent.mkdir(parents=True, exist_ok=True)
        tmp = self.path.with_name(self.path.name + ".tmp")
        with tmp.open("w", encoding="utf-8") as fh:
            fh.write(json.dumps(record, sort_keys=True) + "\n")
            fh.flush()
            os.fsync(fh.fileno())
        os.replace(tmp, self.path)


def describe(record: dict[str, Any]) -> str:
    """One line for the ``restart_latched`` fault: what the previous run left."""
    state = record.get("state")
    since = record.get("since", "?")
    if state == RUNNING:
        return (
            f"the previous run (pid {record.get('pid', '?')}, running since {since}) did not "
            "stop cleanly (crash, kill or power loss); operator reset required"
        )
    if state in LATCHED_STATES:
        fault = record.get("fault")
        cause = f"{fault}: {record.get('message')}" if fault else "collision stop"
        return f"the previous run left {state} ({cause}, since {since}); operator reset required"
    return f"latch file unreadable ({record.get('message')}); operator reset required"
