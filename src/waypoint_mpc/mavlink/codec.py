"""MAVLink 2 encoding and decoding: pymavlink's ``common`` dialect, loaded on first use.

pymavlink is LGPL-3.0, so it is an optional extra (``pip install waypoint-mpc[mavlink]``),
never a dependency of the installed package: only the ``serve`` and ``offboard`` code paths
import it, through :func:`dialect`, which names the extra when it is missing.

The vehicle speaks the **PX4 flavour** (docs/mavlink.md, "Flavour"): HEARTBEAT with
``MAV_AUTOPILOT_PX4`` and PX4's custom modes, so QGroundControl loads its PX4 plugin (flight
modes by name, mission start, RTL, offboard) and MAVSDK its PX4 code paths. PX4's custom
mode is ``main << 16 | sub << 24`` (PX4 ``px4_custom_mode.h``).
"""

from __future__ import annotations

import enum
import importlib
from types import ModuleType
from typing import Any

from waypoint_mpc.errors import ConfigError

MISSING_MESSAGE = (
    "MAVLink support needs pymavlink (LGPL-3.0, an optional extra): "
    "pip install 'waypoint-mpc[mavlink]'"
)


def dialect() -> ModuleType:
    """pymavlink's MAVLink 2 ``common`` dialect (ConfigError naming the extra when absent)."""
    try:
        return importlib.import_module("pymavlink.dialects.v20.common")
    except ImportError:
        raise ConfigError("mavlink", "pymavlink", MISSING_MESSAGE) from None


def new_parser(system_id: int = 1, component_id: int = 1) -> Any:
    """A MAVLink object that encodes as ``(system_id, component_id)`` and parses bytes
    robustly: a corrupt frame becomes a ``BAD_DATA`` message, never an exception."""
    mav = dialect().MAVLink(None, srcSystem=system_id, srcComponent=component_id)
    mav.robust_parsing = True
    return mav


PX4_MAIN_SHIFT = 16
PX4_SUB_SHIFT = 24
PX4_MAIN_AUTO = 4
PX4_MAIN_OFFBOARD = 6
PX4_MAIN_POSCTL = 3


class FlightMode(enum.Enum):
    """The vehicle's modes, with PX4's (main, sub) custom mode numbers."""

    HOLD = (PX4_MAIN_AUTO, 3)  # AUTO.LOITER
    TAKEOFF = (PX4_MAIN_AUTO, 2)
    MISSION = (PX4_MAIN_AUTO, 4)
    RETURN = (PX4_MAIN_AUTO, 5)  # AUTO.RTL
    LAND = (PX4_MAIN_AUTO, 6)
    OFFBOARD = (PX4_MAIN_OFFBOARD, 0)
    POSITION = (PX4_MAIN_POSCTL, 0)

    @property
    def custom_mode(self) -> int:
        main, sub = self.value
        return (main << PX4_MAIN_SHIFT) | (sub << PX4_SUB_SHIFT)

    @classmethod
    def from_px4(cls, main: int, sub: int) -> FlightMode | None:
        """The mode of PX4's numbers (``DO_SET_MODE`` params 2, 3), or None if unknown."""
        for mode in cls:
            if mode.value == (main, sub if main == PX4_MAIN_AUTO else 0):
                return mode
        return None

    @classmethod
    def from_custom_mode(cls, custom_mode: int) -> FlightMode | None:
        main = (custom_mode >> PX4_MAIN_SHIFT) & 0xFF
        sub = (custom_mode >> PX4_SUB_SHIFT) & 0xFF
        return cls.from_px4(main, sub)
