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
only — never in the cycle's steady state. An unreadable or unparsable file counts as latched
(its text is in the message): a safety latch fails closed.
"""

from __future__ import annotations

import json
import os
import time
from pathlib import Path
from typing import Any

from safehrc.errors import ConfigError

RUNNING = "running"
LATCHED_STATES = ("STOPPED", "FAULT")


class Latch:
    """The latch file at ``path`` (module doc); ``path=None``: no persistence (a no-op)."""

    def __init__(self, path: str | Path | None) -> None:
        self.path = Path(path) if path is not None else None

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
        if self.path is not None:
            self.path.unlink(missing_ok=True)

    def _write(self, record: dict[str, Any]) -> None:
        if self.path is None:
            return
        record = {
            **record,
            "since": time.strftime("%Y-%m-%dT%H:%M:%SZ", time.gmtime()),
            "pid": os.getpid(),
        }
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
