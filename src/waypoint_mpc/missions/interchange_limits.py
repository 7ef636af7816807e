"""Limits on what ``import``, ``export`` and ``inspect`` accept (docs/bad-input.md, "Mission
and building files").

Every limit is checked before the step it protects, so that a hostile or careless file is
refused in well under a second with the limit it broke, and every accepted input bounds
each expensive call (a convex decomposition, a hull) to a fraction of a second, where a
signal can reach the process between calls.
"""

from __future__ import annotations

import math
from pathlib import Path

from waypoint_mpc.errors import ConfigError

MiB = 1024 * 1024

MAX_MISSION_FILE_BYTES = 16 * MiB
"""A ``.plan`` or WPL file may hold at most this many bytes (as a scenario file)."""
MAX_GEOJSON_FILE_BYTES = 64 * MiB
"""A GeoJSON file of buildings may hold at most this many bytes."""
MAX_MISSION_ITEMS = 10_000
"""Mission items per file (PX4 and ArduPilot store a few thousand at most)."""
MAX_FOOTPRINTS = 10_000
"""Footprints (polygons: a ``MultiPolygon`` counts each) per GeoJSON file."""
MAX_FOOTPRINT_CORNERS = 1_000
"""Corners per footprint, outline and holes together (the decomposition into convex pieces
grows faster than linearly with them)."""
MAX_ROOF_POINTS = 1_000
"""``inspect``: roof points (waypoints) per tour; the tour's 2-opt grows with their square."""
MIN_FOOTPRINT_AREA_M2 = 1.0
"""A footprint (or geofence polygon) must cover at least this area [m^2]."""
MIN_FOOTPRINT_WIDTH_M = 0.2
"""... and be at least this wide [m] somewhere: the diameter of its largest inscribed
circle (slivers are drawing mistakes, and nothing a vehicle could hit sensibly)."""

MAX_BUFFER_M = 100.0
"""``--buffer`` [m]: at most this much growth of every footprint."""
MAX_STANDOFF_M = 1_000.0
"""``inspect --standoff`` [m]."""
MAX_HOLD_S = 86_400.0
"""``inspect --hold`` [s] (a scenario's ``mission.holds_s`` allows as much)."""
MAX_SPEED_MPS = 100.0
"""``--speed`` [m/s] (a scenario's ``mission.speed`` allows as much)."""
MIN_ALTITUDE_M = -11_000.0
MAX_ALTITUDE_M = 100_000.0
"""Altitudes [m] of a geodetic origin (``--origin``, a plan's home): as a scenario's
``geodetic_origin.alt``."""


def check_range(option: str, value: float, low: float, high: float, unit: str) -> float:
    """``value`` when it is a finite number in ``[low, high]``, else a ``ConfigError``
    naming ``option``, the value and the range."""
    if not (isinstance(value, int | float) and math.isfinite(value) and low <= value <= high):
        raise ConfigError(option, value, f"must be a number in [{low:g}, {high:g}] {unit}")
    return float(value)


def check_file_size(path: Path, limit: int, what: str, field: str) -> None:
    """Refuse a file over ``limit`` bytes before reading it (``field`` names it)."""
    try:
        size = path.stat().st_size
    except OSError:
        return  # reading it reports the problem
    if size > limit:
        raise ConfigError(
            field,
            str(path),
            f"is {size} bytes; {what} may hold at most {limit} bytes ({limit // MiB} MiB)",
        )
