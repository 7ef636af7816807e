"""``waypoint-mpc import``: a ground-station mission (QGroundControl ``.plan`` or
``QGC WPL 110``), with optional GeoJSON buildings, to a scenario (docs/missions.md).

The scenario's frame is local ENU about the mission's home position (recorded as
``geodetic_origin``); the ground is ``z = 0``. The parts:

- **mission**: the items as :mod:`waypoint_mpc.missions.mavlink_mission` reads them;
  speed: ``--speed``, else the plan's ``hoverSpeed``, else 5 m/s;
- **obstacles**: the buildings (:mod:`waypoint_mpc.missions.geojson_buildings`) and the
  plan's exclusion geofences: polygons (cut into convex pieces) and circles (the
  circumscribed 16-gon), as prisms from the ground to the top of the environment (a
  geofence holds at every altitude);
- **environment**: horizontally the bounding box of the inclusion geofences when the plan
  has any, else of the waypoints and buildings grown by ``ENVIRONMENT_MARGIN_M``; vertically
  from the ground, 0, to ``ENVIRONMENT_MARGIN_M`` above the highest waypoint or building;
- **planning** on, with the default clearance.

Refused (exit 2, naming the item): a waypoint on or below the ground, outside the
inclusion geofence or inside an exclusion zone, and everything
:mod:`~waypoint_mpc.missions.mavlink_mission` refuses.
"""

from __future__ import annotations

import math
import re
from dataclasses import dataclass
from typing import Any

import numpy as np
import shapely
from shapely.geometry import Point, Polygon

from waypoint_mpc.errors import ConfigError
from waypoint_mpc.missions.footprints import checked_polygon, convex_pieces
from waypoint_mpc.missions.geodetic import GeodeticOrigin, ground_to_enu
from waypoint_mpc.missions.geojson_buildings import BuildingSet, load_buildings
from waypoint_mpc.missions.input_files import input_stem, read_input
from waypoint_mpc.missions.mavlink_mission import (
    DEFAULT_SPEED,
    FRAME_GLOBAL_TERRAIN_ALT,
    FRAME_GLOBAL_TERRAIN_ALT_INT,
    TERRAIN_MODELS,
    ImportedMission,
    MissionItem,
    interpret_items,
)
from waypoint_mpc.missions.qgc_plan import FenceZone, parse_plan
from waypoint_mpc.missions.wpl import is_wpl, parse_wpl
from waypoint_mpc.scenarios.loading import scenario_from_dict
from waypoint_mpc.scenarios.problems import ScenarioError
from waypoint_mpc.scenarios.schema import Scenario
from waypoint_mpc.scenarios.timing import time_limit

ENVIRONMENT_MARGIN_M = 10.0
"""Room [m] around the mission (without a geofence) and above its highest point."""
_TERRAIN_FRAMES = (FRAME_GLOBAL_TERRAIN_ALT, FRAME_GLOBAL_TERRAIN_ALT_INT)
CIRCLE_SIDES = 16
"""A circular exclusion zone becomes the prism of this regular polygon around it."""


@dataclass(frozen=True, slots=True)
class ImportResult:
    """The scenario and what was skipped or ignored on the way (one line each)."""

    scenario: Scenario
    warnings: tuple[str, ...]
    kind: str


def import_mission(
    name: str,
    buildings: str | None = None,
    speed: float | None = None,
    buffer_m: float = 0.0,
    terrain: str | None = None,
) -> ImportResult:
    """The scenario of the mission file ``name`` (a path or ``example:NAME``), with the
    buildings of the GeoJSON file ``buildings`` (module docstring); ``terrain`` (None or
    ``"flat"``) reads items given above terrain (docs/missions.md).

    Raises:
        ScenarioError: unreadable input or an item that cannot be flown, naming it.
    """
    if terrain is not None and terrain not in TERRAIN_MODELS:
        raise ScenarioError(
            [
                (
                    "--terrain",
                    terrain,
                    "unknown terrain model; the one there is: flat (the ground at the planned "
                    "home position's altitude)",
                )
            ],
            name,
        )
    text, source = read_input(name)
    try:
        kind, origin, items, hover, fence, warnings = _read(text, name)
        if speed is not None and not (math.isfinite(speed) and speed > 0):
            raise ConfigError("--speed", speed, "must be a speed > 0 [m/s]")
        mission_speed = speed if speed is not None else hover if hover else DEFAULT_SPEED
        mission = interpret_items(items, origin, mission_speed, terrain)
        above = [item.label for item in items if item.frame in _TERRAIN_FRAMES]
        if above and terrain is not None:
            warnings.append(
                f"--terrain {terrain}: {len(above)} item(s) above terrain ({', '.join(above)}) "
                f"read above a flat ground at the home's altitude, {origin.alt:g} m AMSL"
            )
        warnings.extend(mission.warnings)
        building_set: BuildingSet | None = None
        if buildings is not None:
            building_set = load_buildings(buildings, origin, buffer_m)
            warnings.extend(building_set.warnings)
        data = _scenario_data(name, kind, mission, building_set, fence)
    except ConfigError as exc:
        if isinstance(exc, ScenarioError):
            raise
        raise ScenarioError([(exc.field, exc.value, exc.reason)], source) from None
    return ImportResult(scenario_from_dict(data, source), tuple(warnings), kind)


def _read(
    text: str, name: str
) -> tuple[str, GeodeticOrigin, list[MissionItem], float | None, tuple[FenceZone, ...], list[str]]:
    if is_wpl(text):
        origin, items, warnings = parse_wpl(text)
        return "QGC WPL 110", origin, items, None, (), warnings
    stripped = text.lstrip("\ufeff \t\r\n")
    if stripped.startswith("{") or name.endswith(".plan"):
        plan = parse_plan(stripped)
        return (
            "QGroundControl plan",
            plan.origin,
            list(plan.items),
            plan.hover_speed,
            plan.fence,
            list(plan.warnings),
        )
    raise ConfigError(
        "(file)",
        stripped[:30],
        "not a mission file: expected a QGroundControl .plan (JSON) or a QGC WPL 110 text file",
    )


def _scenario_data(
    name: str,
    kind: str,
    mission: ImportedMission,
    buildings: BuildingSet | None,
    fence: tuple[FenceZone, ...],
) -> dict[str, Any]:
    origin = mission.origin
    waypoints = np.array(mission.waypoints, dtype=float)
    for row, point in enumerate(waypoints):
        if not point[2] > 0.0:
            raise ConfigError(
                mission.sources[row],
                [round(float(c), 3) for c in point],
                f"z = {point[2]:.3f} m: on or below the ground (the home position's altitude); "
                "raise it",
            )
    obstacles = buildings.obstacle_dicts() if buildings is not None else []
    tops = [v[2] for o in obstacles for v in o["vertices"]]
    ceiling = max([float(waypoints[:, 2].max()), *tops]) + ENVIRONMENT_MARGIN_M
    inclusion = [_zone_shape(z, origin) for z in fence if z.inclusion]
    exclusion = [(z, _zone_shape(z, origin)) for z in fence if not z.inclusion]
    if inclusion:
        allowed = shapely.unary_union(inclusion)
        for row, point in enumerate(waypoints):
            if not allowed.contains(Point(point[0], point[1])):
                raise ConfigError(
                    mission.sources[row],
                    [round(float(c), 3) for c in point],
                    "outside the inclusion geofence",
                )
        lo_x, lo_y, hi_x, hi_y = allowed.bounds
    else:
        xy = [waypoints[:, :2], *[np.array(o["vertices"])[:, :2] for o in obstacles]]
        stacked = np.vstack(xy)
        lo_x, lo_y = stacked.min(axis=0) - ENVIRONMENT_MARGIN_M
        hi_x, hi_y = stacked.max(axis=0) + ENVIRONMENT_MARGIN_M
    for zone, shape in exclusion:
        for row, point in enumerate(waypoints):
            if shape.intersects(Point(point[0], point[1])):
                raise ConfigError(
                    mission.sources[row],
                    [round(float(c), 3) for c in point],
                    f"inside the exclusion geofence {zone.where}",
                )
        pieces = convex_pieces(shape)
        for k, piece in enumerate(pieces):
            n = piece.shape[0]
            prism = np.vstack(
                [
                    np.column_stack([piece, np.zeros(n)]),
                    np.column_stack([piece, np.full(n, ceiling)]),
                ]
            )
            label = zone.where.replace("geoFence.", "fence-").replace(".", "-")
            obstacles.append(
                {
                    "name": label if len(pieces) == 1 else f"{label}-{k + 1}",
                    "vertices": [[float(c) for c in v] for v in prism],
                }
            )
    stem = re.sub(r"[^A-Za-z0-9_.-]+", "-", input_stem(name)) or "imported"
    holds = sum(1 for h in mission.holds_s if h > 0)
    return {
        "name": stem,
        "description": (
            f"Imported from {name} ({kind}): {mission.items} item(s), "
            f"{len(mission.waypoints)} waypoints (the start 1 m over home included), "
            f"{holds} hold(s), {len(obstacles)} obstacle(s); home {origin.lat:.7f}, "
            f"{origin.lon:.7f}, {origin.alt:.2f} m AMSL."
        ),
        "geodetic_origin": origin.as_dict(),
        "mission": {**mission.mission_dict(), "detection_radius": 1.0},
        "environment": {
            "min": [float(lo_x), float(lo_y), 0.0],
            "max": [float(hi_x), float(hi_y), float(ceiling)],
        },
        "obstacles": obstacles,
        "simulation": {"max_time": _time_limit(mission)},
        "planning": {"enabled": True},
    }


def _time_limit(mission: ImportedMission) -> float | None:
    return time_limit(mission.waypoints, mission.speed, mission.leg_speeds, mission.holds_s)


def _zone_shape(zone: FenceZone, origin: GeodeticOrigin) -> Polygon:
    """A fence zone on the tangent plane: its polygon, or for a circle the regular
    ``CIRCLE_SIDES``-gon around it (exclusion: the whole circle inside) or in it
    (inclusion: the polygon inside the circle)."""
    if zone.center is not None:
        cx, cy = ground_to_enu(origin, [zone.center[0]], [zone.center[1]])[0]
        r = zone.radius / (1.0 if zone.inclusion else math.cos(math.pi / CIRCLE_SIDES))
        angles = np.arange(CIRCLE_SIDES) * (2 * math.pi / CIRCLE_SIDES)
        corners = np.column_stack([cx + r * np.cos(angles), cy + r * np.sin(angles)])
        return checked_polygon(corners, (), zone.where)
    xy = ground_to_enu(origin, [p[0] for p in zone.polygon], [p[1] for p in zone.polygon])
    return checked_polygon(xy, (), f"{zone.where}.polygon")
