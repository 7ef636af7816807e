"""MAVLink plain-text missions, ``QGC WPL 110`` (QGroundControl's and Mission Planner's
``.waypoints`` / ``.txt`` export).

The first line is the header ``QGC WPL 110``; every other non-blank line is one item of 12
tab-separated fields::

    INDEX CURRENT_WP COORD_FRAME COMMAND PARAM1 PARAM2 PARAM3 PARAM4 LAT LON ALT AUTOCONTINUE

Row 0 is the home position (``LAT``, ``LON``, ``ALT`` AMSL), the origin of the local ENU
frame; the others are interpreted by :mod:`waypoint_mpc.missions.mavlink_mission`. A WPL
file carries no mission speed: it is the ``--speed`` of ``import``, else
``mavlink_mission.DEFAULT_SPEED``. Written as QGroundControl writes it: numbers with 18
significant digits (``%.18g``, exact for every double), lines ending in CR LF.
"""

from __future__ import annotations

import math

from waypoint_mpc.errors import ConfigError
from waypoint_mpc.missions.geodetic import GeodeticOrigin
from waypoint_mpc.missions.interchange_limits import MAX_MISSION_ITEMS
from waypoint_mpc.missions.mavlink_mission import MissionItem, RouteToWrite, route_items

HEADER = "QGC WPL 110"
FIELDS = 12


def is_wpl(text: str) -> bool:
    """Whether ``text`` starts like a WPL file (any version)."""
    return text.lstrip("\ufeff \t\r\n").startswith("QGC WPL")


def parse_wpl(text: str) -> tuple[GeodeticOrigin, list[MissionItem], list[str]]:
    """The home, the items after it and warnings; a ``ConfigError`` names the line."""
    lines = text.lstrip("\ufeff").splitlines()
    header = lines[0].strip() if lines else ""
    if not header.startswith("QGC WPL"):
        raise ConfigError(
            "line 1", header[:40], f"not a QGC WPL file: the header must be {HEADER!r}"
        )
    if header.split() != HEADER.split():
        raise ConfigError("line 1", header, f"unsupported version: only {HEADER!r} is read")
    items = sum(1 for line in lines[1:] if line.strip()) - 1  # row 0 is the home
    if items > MAX_MISSION_ITEMS:
        raise ConfigError(
            "(file)",
            f"{items} items",
            f"a mission may hold at most {MAX_MISSION_ITEMS} items; split it",
        )
    rows: list[tuple[int, list[str]]] = []
    for number, line in enumerate(lines[1:], start=2):
        if not line.strip():
            continue
        fields = line.rstrip("\r\n").split("\t")
        if len(fields) != FIELDS:
            raise ConfigError(
                f"line {number}",
                line.strip()[:60],
                f"{len(fields)} tab-separated field(s); a {HEADER} row has {FIELDS}: INDEX "
                "CURRENT_WP COORD_FRAME COMMAND PARAM1..4 LAT LON ALT AUTOCONTINUE",
            )
        rows.append((number, fields))
    if not rows:
        raise ConfigError("line 2", None, "no home row (row 0)")
    warnings: list[str] = []
    parsed = [_row(number, fields) for number, fields in rows]
    first = parsed[0]
    if int(first[0]) != 0:
        raise ConfigError(
            first[1].label, first[0], "the first row must be row 0, the home position"
        )
    lat, lon, alt = first[1].params[4:7]
    if lat is None or lon is None or alt is None:
        raise ConfigError(first[1].label, [lat, lon, alt], "the home position needs lat, lon, alt")
    try:
        home = GeodeticOrigin(lat, lon, alt)
    except ConfigError as exc:
        raise ConfigError(first[1].label, [lat, lon, alt], exc.reason) from None
    for expected, (index, item) in enumerate(parsed):
        if index != expected:
            warnings.append(f"{item.label}: INDEX {index}, expected {expected}; read in file order")
            break
    return home, [item for _, item in parsed[1:]], warnings


def _row(number: int, fields: list[str]) -> tuple[int, MissionItem]:
    label = f"line {number}"
    ints = []
    for k in (0, 1, 2, 3, 11):
        try:
            ints.append(int(fields[k].strip()))
        except ValueError:
            raise ConfigError(label, fields[k], f"field {k + 1} must be a whole number") from None
    params: list[float | None] = []
    for k in range(4, 11):
        try:
            value = float(fields[k].strip())
        except ValueError:
            raise ConfigError(label, fields[k], f"field {k + 1} must be a number") from None
        if math.isinf(value):
            raise ConfigError(label, fields[k], f"field {k + 1} must be finite")
        params.append(None if math.isnan(value) else value)
    index, _current, frame, command, auto = ints
    item = MissionItem(f"{label} (item {index})", command, frame, tuple(params), auto != 0)
    return index, item


def wpl_text(route: RouteToWrite) -> tuple[str, list[str]]:
    """The ``QGC WPL 110`` text of ``route`` and the warnings of :func:`route_items`."""
    items, warnings = route_items(route, leading_speed=True)
    o = route.origin
    lines = [HEADER, _line(0, 1, 0, 16, (0.0, 0.0, 0.0, 0.0, o.lat, o.lon, o.alt), True)]
    for k, item in enumerate(items, start=1):
        lines.append(_line(k, 0, item.frame, item.command, item.params, item.autocontinue))
    return "\r\n".join(lines) + "\r\n", warnings


def _line(
    index: int,
    current: int,
    frame: int,
    command: int,
    params: tuple[float | None, ...],
    auto: bool,
) -> str:
    values = ["nan" if p is None else f"{p:.18g}" for p in params]
    return "\t".join([str(index), str(current), str(frame), str(command), *values, str(int(auto))])
