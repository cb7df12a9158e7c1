"""Preallocated per-cycle record: the telemetry of ``safehrc sim`` and the flight recorder.

With ``ring=True`` the recorder keeps the last ``capacity`` cycles (the flight recorder of a
long-running daemon, as libfranka's ControlException log); otherwise it holds a whole run and
refuses to grow past its capacity (a sim knows its length up front).
"""

from __future__ import annotations

import numpy as np

SIGNALS_N = ("q", "dq_hat", "q_d", "q_r", "dq_r", "tau_c", "tau_ext_hat", "gamma")
"""Per-joint signals recorded each cycle, shape (cycles, n); ``gamma`` is the super-twisting
controller's adaptive gain γ (zeros for other controllers)."""
SENSOR_SIGNALS = ("tau_sensor", "tau_ext_sensor")
"""Per-joint signals of the joint torque sensors, recorded when the drives map them: τ_J as
decoded from the TPDOs and τ_ext from it (``estimation.make_sensor_observer``) [N·m]."""
CDI_INPUTS = {"estimate": "tau_ext_hat", "sensor": "tau_ext_sensor"}
"""The recorded signal the CDI is fed, by ``cdi.signal``: what data sets cut windows from."""
SIGNALS_1 = (
    "t",
    "mode",
    "compute_us",
    "fresh_mask",
    "cdi_prediction",
    "cdi_decision",
    "cdi_confidence",
)
"""Scalar signals recorded each cycle, shape (cycles,)."""


class CycleRecorder:
    def __init__(
        self, capacity: int, dof: int, *, ring: bool = False, sensor: bool = False
    ) -> None:
        self.capacity = int(capacity)
        self.dof = dof
        self.ring = ring
        self.count = 0
        names = SIGNALS_N + SENSOR_SIGNALS if sensor else SIGNALS_N
        self.data: dict[str, np.ndarray] = {name: np.zeros((self.capacity, dof)) for name in names}
        self.data["t"] = np.zeros(self.capacity)
        self.data["mode"] = np.zeros(self.capacity, dtype=np.int8)
        self.data["compute_us"] = np.zeros(self.capacity, dtype=np.float32)
        self.data["fresh_mask"] = np.zeros(self.capacity, dtype=np.int64)
        # CDI (class codes of safehrc.codes; FREE = 2 when no CDI runs)
        self.data["cdi_prediction"] = np.full(self.capacity, 2, dtype=np.int8)
        self.data["cdi_decision"] = np.full(self.capacity, 2, dtype=np.int8)
        self.data["cdi_confidence"] = np.zeros(self.capacity, dtype=np.float32)

    def row(self) -> int:
        """Index of the row to fill for the next cycle (call ``commit`` after filling it)."""
        if self.ring:
            return self.count % self.capacity
        if self.count >= self.capacity:
            return self.capacity - 1  # full: keep overwriting the last row, counted in dropped
        return self.count

    def commit(self) -> None:
        self.count += 1

    @property
    def dropped(self) -> int:
        return 0 if self.ring else max(0, self.count - self.capacity)

    def arrays(self) -> dict[str, np.ndarray]:
        """The recorded cycles in time order (copies)."""
        if not self.ring or self.count <= self.capacity:
            length = min(self.count, self.capacity)
            return {k: v[:length].copy() for k, v in self.data.items()}
        start = self.count % self.capacity
        return {k: np.concatenate([v[start:], v[:start]]) for k, v in self.data.items()}

    def last(self, cycles: int) -> dict[str, list]:
        """The last ``cycles`` rows as plain lists (a flight record for an event).

        Only those rows are copied: the cycle calls this at a fault or a stop, and the ring
        may be long (the telemetry thread reads it too)."""
        length = min(self.count, self.capacity)
        n = max(0, min(cycles, length))
        if self.ring:
            rows = np.arange(self.count - n, self.count) % self.capacity
        else:
            rows = np.arange(length - n, length)
        return {k: v[rows].tolist() for k, v in self.data.items()}
