"""A few PX4 parameters over the MAVLink parameter protocol, the ones that shape the flight.

INT32 values travel byte-wise in the float field (PX4's MAV_PROTOCOL_CAPABILITY_PARAM_ENCODE_
BYTEWISE), as PX4 does.
"""

from __future__ import annotations

import struct
from dataclasses import replace

from sitl.flight import FlightConfig

__all__ = ["PARAM_INT32", "PARAM_REAL32", "ParamStore"]

PARAM_INT32 = 6
PARAM_REAL32 = 9

_DEFAULTS: dict[str, tuple[float, int]] = {
    "MIS_TAKEOFF_ALT": (2.5, PARAM_REAL32),
    "RTL_RETURN_ALT": (30.0, PARAM_REAL32),
    "MPC_XY_CRUISE": (5.0, PARAM_REAL32),
    "MPC_XY_VEL_MAX": (12.0, PARAM_REAL32),
    "MPC_Z_VEL_MAX_UP": (3.0, PARAM_REAL32),
    "MPC_Z_VEL_MAX_DN": (1.5, PARAM_REAL32),
    "MPC_LAND_SPEED": (0.7, PARAM_REAL32),
    "NAV_ACC_RAD": (10.0, PARAM_REAL32),
    "NAV_MC_ALT_RAD": (0.8, PARAM_REAL32),
    "COM_DISARM_LAND": (2.0, PARAM_REAL32),
    "COM_DISARM_PRFLT": (10.0, PARAM_REAL32),
    "SYS_AUTOSTART": (10040, PARAM_INT32),
    "MAV_SYS_ID": (1, PARAM_INT32),
    "MIS_DIST_1WP": (10000.0, PARAM_REAL32),
}


def _wire(value: float, ptype: int) -> float:
    if ptype == PARAM_INT32:
        return float(struct.unpack("<f", struct.pack("<i", int(value)))[0])
    return float(value)


def _unwire(value: float, ptype: int) -> float:
    if ptype == PARAM_INT32:
        return float(struct.unpack("<i", struct.pack("<f", value))[0])
    return float(value)


class ParamStore:
    """Parameter names, values and types; ``apply`` maps them onto the flight config."""

    def __init__(self, sysid: int) -> None:
        self._values = dict(_DEFAULTS)
        self._values["MAV_SYS_ID"] = (sysid, PARAM_INT32)
        self.names = sorted(self._values)

    def __len__(self) -> int:
        return len(self.names)

    def get(self, name: str) -> tuple[float, int, int] | None:
        """(wire value, type, index) or None when unknown."""
        if name not in self._values:
            return None
        value, ptype = self._values[name]
        return _wire(value, ptype), ptype, self.names.index(name)

    def name_at(self, index: int) -> str | None:
        """The name with ``index``, None when out of range."""
        return self.names[index] if 0 <= index < len(self.names) else None

    def set(self, name: str, wire_value: float) -> bool:
        """Set a known parameter from its wire form (decoded by its own type); False if unknown."""
        if name not in self._values:
            return False
        _, own_type = self._values[name]
        self._values[name] = (_unwire(wire_value, own_type), own_type)
        return True

    def value(self, name: str) -> float:
        """Decoded value of a known parameter."""
        return self._values[name][0]

    def apply(self, config: FlightConfig) -> FlightConfig:
        """The flight config with these parameter values."""
        model = replace(
            config.model,
            max_speed_m_s=self.value("MPC_XY_VEL_MAX"),
            climb_m_s=self.value("MPC_Z_VEL_MAX_UP"),
            descent_m_s=self.value("MPC_Z_VEL_MAX_DN"),
            alt_accept_m=self.value("NAV_MC_ALT_RAD"),
        )
        return replace(
            config,
            model=model,
            cruise_speed_m_s=self.value("MPC_XY_CRUISE"),
            takeoff_alt_m=self.value("MIS_TAKEOFF_ALT"),
            rtl_alt_m=self.value("RTL_RETURN_ALT"),
            land_speed_m_s=self.value("MPC_LAND_SPEED"),
            disarm_land_s=self.value("COM_DISARM_LAND"),
            disarm_preflight_s=self.value("COM_DISARM_PRFLT"),
        )
