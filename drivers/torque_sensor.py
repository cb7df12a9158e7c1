"""Joint torque sensors on the drives' analog inputs: what the master maps, checks and decodes.

Wiring (docs/cdi.md, "Joint torque sensor"): each joint's strain-gauge torque sensor sits on
the link side of the gear and measures the torque the drive train transmits to the link,
τ_J. Its bridge amplifier's ±10 V output goes to the drive's differential analog input 1; the
EPOS4 reports that input's voltage in 0x3160:01 "Analog input 1 voltage" (INTEGER16 [mV],
read-only, PDO-mappable), which TPDO1 carries after the position (``pdo.cst_tpdo_layout``):
sampled with the encoder at the SYNC, one frame per drive as before, 8 data bytes instead of 6.
The joint torque is τ_J = g · U [N·m], g the amplifier's calibration [N·m/V]
(``TorqueSensorSpec.nm_per_volt``, signed by the wiring).

The object must hold a signed integer count of millivolts and fit the 16 bits left in a
classic CAN TPDO after statusword and position; ``sensor_object_problem`` says why one does not.
"""

from __future__ import annotations

from typing import Final

import canopen
import numpy as np
from canopen.objectdictionary import datatypes

from safehrc.drivers.od import od_variable
from safehrc.drivers.spec import TorqueSensorSpec

VOLT_PER_COUNT: Final = 1e-3
"""The analog input's value is in mV (EPOS4 0x3160:01 / 0x3162:01)."""
_SIGNED_16: Final = (datatypes.INTEGER8, datatypes.INTEGER16)


def sensor_object_problem(od: canopen.ObjectDictionary, index: int, subindex: int) -> str | None:
    """Why ``index:subindex`` of ``od`` cannot carry a joint torque sensor in TPDO1 (after the
    statusword and the position), or None when it can."""
    where = f"0x{index:04X}:{subindex:02X}"
    var = od_variable(od, index, subindex)
    if var is None:
        return f"it has no object {where}"
    if not var.pdo_mappable:
        return f"its {where} ({var.name}) is not PDO-mappable"
    if not var.readable:
        return f"its {where} ({var.name}) is not readable"
    if var.data_type not in _SIGNED_16:
        return f"its {where} ({var.name}) is not a signed value of at most 16 bits [mV]"
    return None


def nm_per_count(spec: TorqueSensorSpec) -> np.ndarray:
    """Joint torque [N·m] per count of the input's value, per drive (n,)."""
    return np.asarray(spec.nm_per_volt, dtype=np.float64) * VOLT_PER_COUNT
