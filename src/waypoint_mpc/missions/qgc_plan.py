"""QGroundControl ``.plan`` files (JSON): reading their mission and geofence, writing them.

A plan is ``{"fileType": "Plan", "version": 1, "groundStation": ..., "mission": {...},
"geoFence": {...}, "rallyPoints": {...}}``. Read:

- ``mission.plannedHomePosition`` ``[lat, lon, alt AMSL]``: the home, origin of the local
  ENU frame (the ground, z = 0);
- ``mission.hoverSpeed`` [m/s]: the mission speed (multirotors fly it between waypoints);
- ``mission.items``: each ``SimpleItem`` (``command``, ``frame``, ``params`` [7], null for
  NaN, ``autoContinue``) is interpreted by :mod:`waypoint_mpc.missions.mavlink_mission`;
  an item in ``AltitudeMode`` 3 ("calculated above terrain") whose AMSL altitude
  (``params[6]``) is null, because QGroundControl had no terrain data, is read as frame 10
  with its ``Altitude`` (above terrain), which needs ``--terrain flat``;
  a ``ComplexItem`` (survey, corridor scan, structure scan) is refused: it is a pattern
  QGroundControl expands into waypoints on upload, and not the waypoints themselves;
- ``geoFence.polygons`` (``{"inclusion", "polygon": [[lat, lon], ...], "version"}``) and
  ``geoFence.circles`` (``{"inclusion", "circle": {"center": [lat, lon], "radius"}}``);
- ``rallyPoints`` are ignored, with a warning when there are any.

Written as QGroundControl writes a plan for a PX4 multirotor (4-space indentation, keys in
order, whole numbers without a decimal point): mission version 2, ``firmwareType`` 12,
``vehicleType`` 2, ``globalPlanAltitudeMode`` 1 (relative), ``cruiseSpeed`` 15, and per
item ``AltitudeMode`` 1, ``Altitude`` the relative altitude, ``AMSLAltAboveTerrain`` null.
"""

from __future__ import annotations

import json
import math
from dataclasses import dataclass, field
from typing import Any

from waypoint_mpc.errors import ConfigError
from waypoint_mpc.missions.geodetic import GeodeticOrigin
from waypoint_mpc.missions.interchange_limits import (
    MAX_FOOTPRINT_CORNERS,
    MAX_FOOTPRINTS,
    MAX_MISSION_ITEMS,
)
from waypoint_mpc.missions.mavlink_mission import (
    FRAME_GLOBAL_TERRAIN_ALT,
    FRAME_GLOBAL_TERRAIN_ALT_INT,
    FRAME_MISSION,
    MissionItem,
    RouteToWrite,
    route_items,
)

LatLon = tuple[float, float]


@dataclass(frozen=True, slots=True)
class FenceZone:
    """One geofence zone: a polygon ``[(lat, lon), ...]`` or a circle (centre, radius [m]).

    Attributes:
        where: its place in the file (``geoFence.polygons.0``).
        inclusion: True: fly inside it; False: never enter it.
        polygon: corners (lat, lon) [deg], not closed; empty for a circle.
        center: a circle's centre (lat, lon) [deg], or None.
        radius: a circle's radius [m] (0 for a polygon).
    """

    where: str
    inclusion: bool
    polygon: tuple[LatLon, ...] = ()
    center: LatLon | None = None
    radius: float = 0.0


@dataclass(frozen=True, slots=True)
class PlanFile:
    """What a ``.plan`` holds for this package."""

    origin: GeodeticOrigin
    items: tuple[MissionItem, ...]
    hover_speed: float | None
    fence: tuple[FenceZone, ...] = ()
    warnings: tuple[str, ...] = field(default_factory=tuple)


def parse_plan(text: str) -> PlanFile:
    """Read a ``.plan`` (module docstring); a ``ConfigError`` names the offending part."""
    try:
        data = json.loads(text)
    except json.JSONDecodeError as exc:
        raise ConfigError(
            "(file)", f"line {exc.lineno}, column {exc.colno}", f"not valid JSON: {exc.msg}"
        ) from None
    if not isinstance(data, dict) or data.get("fileType") != "Plan":
        kind = data.get("fileType") if isinstance(data, dict) else type(data).__name__
        raise ConfigError("fileType", kind, 'not a QGroundControl plan (fileType "Plan")')
    warnings: list[str] = []
    if data.get("version") != 1:
        warnings.append(f"version {data.get('version')!r}: plans of version 1 are read")
    mission = data.get("mission")
    if not isinstance(mission, dict):
        raise ConfigError("mission", _short(mission), "a plan needs a mission object")
    raw_items = mission.get("items")
    try:
        origin = _home(mission.get("plannedHomePosition"))
    except ConfigError:
        _refuse_terrain_without_home(raw_items)
        raise
    hover = mission.get("hoverSpeed")
    hover_speed: float | None = None
    if hover is not None:
        if not (_is_number(hover) and math.isfinite(hover) and hover > 0):
            raise ConfigError("mission.hoverSpeed", hover, "must be a speed > 0 [m/s]")
        hover_speed = float(hover)
    if not isinstance(raw_items, list):
        raise ConfigError("mission.items", _short(raw_items), "must be a list of mission items")
    if len(raw_items) > MAX_MISSION_ITEMS:
        raise ConfigError(
            "mission.items",
            f"{len(raw_items)} items",
            f"a mission may hold at most {MAX_MISSION_ITEMS} items; split it",
        )
    items = tuple(_item(raw, f"mission.items.{i}") for i, raw in enumerate(raw_items))
    fence = _fence(data.get("geoFence"))
    rally = data.get("rallyPoints")
    if isinstance(rally, dict) and rally.get("points"):
        warnings.append(f"rallyPoints: {len(rally['points'])} rally point(s) ignored")
    return PlanFile(origin, items, hover_speed, fence, tuple(warnings))


def _home(home: Any) -> GeodeticOrigin:
    where = "mission.plannedHomePosition"
    if not (isinstance(home, list) and len(home) == 3 and all(_is_number(c) for c in home)):
        raise ConfigError(where, _short(home), "must be [latitude, longitude, altitude AMSL]")
    try:
        return GeodeticOrigin(float(home[0]), float(home[1]), float(home[2]))
    except ConfigError as exc:
        raise ConfigError(where, home, exc.reason) from None


ALTITUDE_MODE_CALC_ABOVE_TERRAIN = 3
"""QGroundControl's ``AltitudeMode`` "calculated above terrain": written in frame 0 with the
AMSL altitude it computed from its terrain data (null without), ``Altitude`` above terrain."""


def _above_terrain(raw: Any) -> bool:
    return isinstance(raw, dict) and (
        raw.get("frame") in (FRAME_GLOBAL_TERRAIN_ALT, FRAME_GLOBAL_TERRAIN_ALT_INT)
        or raw.get("AltitudeMode") == ALTITUDE_MODE_CALC_ABOVE_TERRAIN
    )


def _refuse_terrain_without_home(raw_items: Any) -> None:
    """Heights above terrain are read above a ground at the home's altitude: without a
    home, name the first such item."""
    if not isinstance(raw_items, list):
        return
    for i, raw in enumerate(raw_items):
        if _above_terrain(raw):
            raise ConfigError(
                f"mission.items.{i}",
                "above terrain",
                "an altitude above terrain is read above a flat ground at the planned home "
                "position's altitude (--terrain flat), and the plan has no valid "
                "mission.plannedHomePosition [latitude, longitude, altitude AMSL]",
            )


def _item(raw: Any, where: str) -> MissionItem:
    if not isinstance(raw, dict):
        raise ConfigError(where, _short(raw), "a mission item is an object")
    kind = raw.get("type")
    if kind == "ComplexItem":
        raise ConfigError(
            where,
            raw.get("complexItemType", "ComplexItem"),
            "complex items (survey, corridor scan, structure scan) are not read: they are "
            "patterns the ground station expands on upload; export the expanded mission "
            "or replace the item with waypoints",
        )
    if kind != "SimpleItem":
        raise ConfigError(f"{where}.type", kind, 'expected "SimpleItem"')
    command, frame = raw.get("command"), raw.get("frame")
    if not (isinstance(command, int) and not isinstance(command, bool)):
        raise ConfigError(f"{where}.command", command, "must be a MAV_CMD number")
    if not (isinstance(frame, int) and not isinstance(frame, bool)):
        raise ConfigError(f"{where}.frame", frame, "must be a MAV_FRAME number")
    params = raw.get("params")
    if not (isinstance(params, list) and len(params) == 7):
        raise ConfigError(f"{where}.params", _short(params), "must be a list of 7 numbers or nulls")
    values: list[float | None] = []
    for k, value in enumerate(params):
        if value is None:
            values.append(None)
        elif _is_number(value) and math.isfinite(value):
            values.append(float(value))
        else:
            raise ConfigError(f"{where}.params.{k}", value, "must be a finite number or null")
    auto = raw.get("autoContinue", True)
    if not isinstance(auto, bool):
        raise ConfigError(f"{where}.autoContinue", auto, "must be true or false")
    mode = raw.get("AltitudeMode")
    above: Any = raw.get("Altitude")
    if (
        mode == ALTITUDE_MODE_CALC_ABOVE_TERRAIN
        and values[6] is None
        and _is_number(above)
        and math.isfinite(float(above))
    ):
        # No AMSL altitude was computed: what is known is the height above terrain.
        values[6] = float(above)
        return MissionItem(where, command, FRAME_GLOBAL_TERRAIN_ALT, tuple(values), auto, mode)
    return MissionItem(where, command, frame, tuple(values), auto)


def _fence(fence: Any) -> tuple[FenceZone, ...]:
    if fence is None:
        return ()
    if not isinstance(fence, dict):
        raise ConfigError("geoFence", _short(fence), "must be an object")
    zones: list[FenceZone] = []
    polygons = fence.get("polygons", [])
    if not isinstance(polygons, list):
        raise ConfigError("geoFence.polygons", _short(polygons), "must be a list")
    circles = fence.get("circles", [])
    zones_given = len(polygons) + (len(circles) if isinstance(circles, list) else 0)
    if zones_given > MAX_FOOTPRINTS:
        raise ConfigError(
            "geoFence",
            f"{zones_given} zones",
            f"a geofence may have at most {MAX_FOOTPRINTS} polygons and circles",
        )
    for i, raw in enumerate(polygons):
        where = f"geoFence.polygons.{i}"
        if not isinstance(raw, dict):
            raise ConfigError(where, _short(raw), "a fence polygon is an object")
        inclusion = raw.get("inclusion", True)
        if not isinstance(inclusion, bool):
            raise ConfigError(f"{where}.inclusion", inclusion, "must be true or false")
        corners = raw.get("polygon")
        if not isinstance(corners, list):
            raise ConfigError(f"{where}.polygon", _short(corners), "must be [[lat, lon], ...]")
        if len(corners) > MAX_FOOTPRINT_CORNERS:
            raise ConfigError(
                f"{where}.polygon",
                f"{len(corners)} corners",
                f"a fence polygon may have at most {MAX_FOOTPRINT_CORNERS} corners",
            )
        points = [_lat_lon(c, f"{where}.polygon.{k}") for k, c in enumerate(corners)]
        if len(points) > 1 and points[0] == points[-1]:
            points = points[:-1]  # QGroundControl leaves the ring open; accept it closed too
        if len(set(points)) < 3:
            raise ConfigError(f"{where}.polygon", len(points), "a fence polygon needs 3 corners")
        zones.append(FenceZone(where, inclusion, tuple(points)))
    if not isinstance(circles, list):
        raise ConfigError("geoFence.circles", _short(circles), "must be a list")
    for i, raw in enumerate(circles):
        where = f"geoFence.circles.{i}"
        circle = raw.get("circle") if isinstance(raw, dict) else None
        if not isinstance(circle, dict):
            raise ConfigError(where, _short(raw), 'expected {"circle": {"center", "radius"}}')
        center = _lat_lon(circle.get("center"), f"{where}.circle.center")
        radius: Any = circle.get("radius")
        if not (_is_number(radius) and math.isfinite(radius) and radius > 0):
            raise ConfigError(f"{where}.circle.radius", radius, "must be a radius > 0 [m]")
        inclusion = raw.get("inclusion", True)
        if not isinstance(inclusion, bool):
            raise ConfigError(f"{where}.inclusion", inclusion, "must be true or false")
        zones.append(FenceZone(where, inclusion, (), center, float(radius)))
    return tuple(zones)


def _lat_lon(value: Any, where: str) -> LatLon:
    if not (
        isinstance(value, list)
        and len(value) >= 2
        and all(_is_number(c) and math.isfinite(c) for c in value[:2])
    ):
        raise ConfigError(where, _short(value), "must be [latitude, longitude] [deg]")
    lat, lon = float(value[0]), float(value[1])
    if not (-90 <= lat <= 90 and -180 <= lon <= 180):
        raise ConfigError(where, [lat, lon], "latitude or longitude out of range [deg]")
    return lat, lon


# --- writing ---------------------------------------------------------------------------------


def plan_text(route: RouteToWrite, fence: tuple[LatLon, ...] = ()) -> tuple[str, list[str]]:
    """The ``.plan`` of ``route`` (module docstring), with ``fence`` as its inclusion
    polygon when given; and the warnings of :func:`route_items`."""
    items, warnings = route_items(route, leading_speed=False)
    o = route.origin
    plan = {
        "fileType": "Plan",
        "geoFence": {
            "circles": [],
            "polygons": (
                [{"inclusion": True, "polygon": [[lat, lon] for lat, lon in fence], "version": 1}]
                if fence
                else []
            ),
            "version": 2,
        },
        "groundStation": "QGroundControl",
        "mission": {
            "cruiseSpeed": 15,
            "firmwareType": 12,
            "globalPlanAltitudeMode": 1,
            "hoverSpeed": route.speed,
            "items": [_item_json(item, k + 1) for k, item in enumerate(items)],
            "plannedHomePosition": [o.lat, o.lon, o.alt],
            "vehicleType": 2,
            "version": 2,
        },
        "rallyPoints": {"points": [], "version": 2},
        "version": 1,
    }
    return json.dumps(_whole(plan), indent=4, sort_keys=True) + "\n", warnings


def _item_json(item: MissionItem, jump_id: int) -> dict[str, Any]:
    out: dict[str, Any] = {
        "autoContinue": item.autocontinue,
        "command": item.command,
        "doJumpId": jump_id,
        "frame": item.frame,
        "params": list(item.params),
        "type": "SimpleItem",
    }
    if item.frame != FRAME_MISSION:  # QGroundControl adds these to items with an altitude
        out["AMSLAltAboveTerrain"] = None
        out["Altitude"] = item.params[6]
        out["AltitudeMode"] = 1
    return out


def _whole(value: Any) -> Any:
    """Floats that are whole numbers as integers (QGroundControl writes ``15``, not
    ``15.0``), recursively."""
    if isinstance(value, float) and value.is_integer() and abs(value) < 1e15:
        return int(value)
    if isinstance(value, dict):
        return {k: _whole(v) for k, v in value.items()}
    if isinstance(value, list):
        return [_whole(v) for v in value]
    return value


def _is_number(value: Any) -> bool:
    return isinstance(value, int | float) and not isinstance(value, bool)


def _short(value: Any) -> Any:
    text = repr(value)
    return value if len(text) <= 80 else text[:77] + "..."
