"""``waypoint-mpc inspect``: a roof-inspection mission over GeoJSON buildings.

- **Roof points**: each footprint (a ``MultiPolygon`` has several) gets one point
  ``standoff`` metres above its roof, at its pole of inaccessibility (the interior point
  farthest from the outline, ``shapely.ops.polylabel``; unlike the centroid it is on the
  roof of an L-shaped or ring-shaped building). A roof whose bounding box does not fit in a
  ``ROOF_CELL_M`` square (25 m) is cut into the fewest equal grid cells no larger than
  that, and each cell's part of the roof that covers at least ``MIN_CELL_FRACTION`` of the
  cell gets its own point (at that part's pole of inaccessibility).
- **Start and end**: ``START_HEIGHT_M`` (1 m) over the home position, the ENU origin: the
  ``--origin`` given (the launch point), else the point ``ENVIRONMENT_MARGIN_M / 2`` south
  and west of the buildings' south-west corner (a street corner outside every building).
- **Tour**: the shortest closed tour found by nearest neighbour from home, then 2-opt
  (reverse any stretch that shortens the tour, until none does), on straight-line 3-D
  distances. Ties go to the lower index, so the same file gives the same tour.
- **Environment**: the buildings' and home's bounding box grown by ``ENVIRONMENT_MARGIN_M``
  (10 m) horizontally, from the ground (0) to that margin above the highest roof point.
- Planning is on, so the planner routes between roofs; ``--hold S`` makes the vehicle hold
  ``S`` seconds over each roof point.
"""

from __future__ import annotations

import math
import re
from dataclasses import dataclass
from typing import Any

import numpy as np
from numpy.typing import NDArray
from shapely.geometry import Point, Polygon, box
from shapely.ops import polylabel

from waypoint_mpc.errors import ConfigError
from waypoint_mpc.missions.geodetic import GeodeticOrigin, enu_to_geodetic
from waypoint_mpc.missions.geojson_buildings import (
    Building,
    buildings_from_geojson,
    footprint_bounds,
    read_geojson,
)
from waypoint_mpc.missions.input_files import input_stem
from waypoint_mpc.missions.interchange_limits import MAX_ROOF_POINTS
from waypoint_mpc.missions.mavlink_mission import START_HEIGHT_M
from waypoint_mpc.scenarios.loading import scenario_from_dict
from waypoint_mpc.scenarios.problems import ScenarioError
from waypoint_mpc.scenarios.schema import Scenario
from waypoint_mpc.scenarios.timing import time_limit
from waypoint_mpc.world.polytope import Polytope

FloatArray = NDArray[np.float64]

ROOF_CELL_M = 25.0
"""Roofs larger than this square [m] get one point per square of a grid."""
MIN_CELL_FRACTION = 0.2
"""A grid cell's part of a roof gets a point when it covers this fraction of the cell."""
ENVIRONMENT_MARGIN_M = 10.0
"""Room [m] around the buildings and above the highest roof point."""
POLYLABEL_TOLERANCE_M = 0.05
"""Precision [m] of the pole of inaccessibility."""


@dataclass(frozen=True, slots=True)
class RoofPoint:
    """A point over a roof: ``position`` [m] ENU, ``building`` its name."""

    building: str
    position: tuple[float, float, float]


@dataclass(frozen=True, slots=True)
class InspectionResult:
    scenario: Scenario
    roof_points: tuple[RoofPoint, ...]
    tour_length_m: float
    warnings: tuple[str, ...]


def roof_points(buildings: tuple[Building, ...], standoff: float) -> list[RoofPoint]:
    """The points ``standoff`` [m] over every roof (module docstring), in file order."""
    out: list[RoofPoint] = []
    for building in buildings:
        z = building.top + standoff
        for polygon in building.footprints:
            for k, xy in enumerate(_roof_spots(polygon)):
                name = building.name if k == 0 else f"{building.name} ({k + 1})"
                out.append(RoofPoint(name, (xy[0], xy[1], z)))
    return out


def _roof_spots(polygon: Polygon) -> list[tuple[float, float]]:
    lo_x, lo_y, hi_x, hi_y = polygon.bounds
    if hi_x - lo_x <= ROOF_CELL_M and hi_y - lo_y <= ROOF_CELL_M:
        return [_pole(polygon)]
    nx = math.ceil((hi_x - lo_x) / ROOF_CELL_M)
    ny = math.ceil((hi_y - lo_y) / ROOF_CELL_M)
    if nx * ny > MAX_ROOF_POINTS:  # before the cells are cut: a roof kilometres wide
        raise ConfigError(
            "--standoff",
            f"{nx * ny} roof cells",
            f"a roof {hi_x - lo_x:.0f} m x {hi_y - lo_y:.0f} m needs {nx * ny} cells of "
            f"{ROOF_CELL_M:g} m; a tour may have at most {MAX_ROOF_POINTS} roof points",
        )
    width, height = (hi_x - lo_x) / nx, (hi_y - lo_y) / ny
    spots = []
    for j in range(ny):
        for i in range(nx):
            x0, y0 = lo_x + i * width, lo_y + j * height
            part = polygon.intersection(box(x0, y0, x0 + width, y0 + height))
            parts = list(part.geoms) if hasattr(part, "geoms") else [part]
            polygons = [p for p in parts if isinstance(p, Polygon) and not p.is_empty]
            if not polygons:
                continue
            largest = max(polygons, key=lambda p: p.area)
            if largest.area >= MIN_CELL_FRACTION * width * height:
                spots.append(_pole(largest))
    return spots or [_pole(polygon)]


def _pole(polygon: Polygon) -> tuple[float, float]:
    point = polylabel(polygon, tolerance=POLYLABEL_TOLERANCE_M)
    return float(point.x), float(point.y)


def tour_order(home: FloatArray, points: FloatArray) -> list[int]:
    """The visiting order of ``points`` (n, 3) on a closed tour from and back to ``home``
    (3,): nearest neighbour, then 2-opt (module docstring)."""
    n = points.shape[0]
    if n <= 1:
        return list(range(n))
    nodes = np.vstack([home, points])
    d = np.linalg.norm(nodes[:, None, :] - nodes[None, :, :], axis=2)
    tour = [0]
    left = list(range(1, n + 1))
    while left:
        here = tour[-1]
        nearest = min(left, key=lambda k: (d[here, k], k))
        tour.append(nearest)
        left.remove(nearest)
    tour.append(0)
    improved = True
    while improved:
        improved = False
        for i in range(1, len(tour) - 2):
            for j in range(i + 1, len(tour) - 1):
                a, b, c, e = tour[i - 1], tour[i], tour[j], tour[j + 1]
                if d[a, c] + d[b, e] < d[a, b] + d[c, e] - 1e-9:
                    tour[i : j + 1] = tour[i : j + 1][::-1]
                    improved = True
    return [k - 1 for k in tour[1:-1]]


def inspection_scenario(
    buildings_file: str,
    standoff: float,
    speed: float = 3.0,
    origin: GeodeticOrigin | None = None,
    buffer_m: float = 0.0,
    hold_s: float = 0.0,
) -> InspectionResult:
    """The inspection scenario of a GeoJSON file (module docstring).

    Raises:
        ScenarioError: unreadable input or bad options, naming them.
    """
    data, source = read_geojson(buildings_file, "BUILDINGS")
    try:
        for name, value, lower in (("--standoff", standoff, 0.0), ("--speed", speed, 0.0)):
            if not (math.isfinite(value) and value > lower):
                raise ConfigError(name, value, "must be > 0")
        if not (math.isfinite(hold_s) and hold_s >= 0.0):
            raise ConfigError("--hold", hold_s, "must be a time >= 0 [s]")
        if origin is None:
            origin = _default_origin(footprint_bounds(data, source))
        found = buildings_from_geojson(data, origin, buffer_m, source)
        spots = roof_points(found.buildings, standoff)
        home = np.array([0.0, 0.0, START_HEIGHT_M])
        for building in found.buildings:
            for polygon in building.footprints:
                if polygon.buffer(buffer_m).intersects(Point(0.0, 0.0)):
                    raise ConfigError(
                        "--origin",
                        origin.as_dict(),
                        f"the home position is inside {building.where} ({building.name}): "
                        "start from a street or a pad outside every building",
                    )
        if len(spots) > MAX_ROOF_POINTS:
            raise ConfigError(
                "BUILDINGS",
                f"{len(spots)} roof points",
                f"a tour may have at most {MAX_ROOF_POINTS} roof points; inspect fewer "
                "buildings at a time",
            )
        points = np.array([p.position for p in spots], dtype=float)
        _check_clear(spots, found.obstacle_dicts())
        order = tour_order(home, points)
        waypoints = [home, *points[order], home]
        length = float(sum(np.linalg.norm(np.diff(np.array(waypoints), axis=0), axis=1)))
        corners = np.vstack(
            [home[None, :2], *[np.array(o["vertices"])[:, :2] for o in found.obstacle_dicts()]]
        )
        lo = corners.min(axis=0) - ENVIRONMENT_MARGIN_M
        hi = corners.max(axis=0) + ENVIRONMENT_MARGIN_M
        ceiling = float(points[:, 2].max()) + ENVIRONMENT_MARGIN_M
        stem = re.sub(r"[^A-Za-z0-9_.-]+", "-", input_stem(buildings_file)) or "buildings"
        data_out = {
            "name": f"inspect-{stem}",
            "description": (
                f"Roof inspection of {len(found.buildings)} building(s) from {buildings_file}: "
                f"{len(spots)} point(s) {standoff:g} m over the roofs, a {length:.0f} m tour "
                f"from and back to 1 m over home ({origin.lat:.7f}, {origin.lon:.7f})."
            ),
            "geodetic_origin": origin.as_dict(),
            "mission": {
                "waypoints": [[float(c) for c in w] for w in waypoints],
                "speed": float(speed),
                "detection_radius": 1.0,
                "holds_s": ([0.0, *([float(hold_s)] * len(spots)), 0.0] if hold_s > 0.0 else None),
            },
            "environment": {
                "min": [float(lo[0]), float(lo[1]), 0.0],
                "max": [float(hi[0]), float(hi[1]), ceiling],
            },
            "obstacles": found.obstacle_dicts(),
            "simulation": {
                "max_time": time_limit(
                    waypoints, speed, None, [hold_s] * len(waypoints) if hold_s > 0 else None
                )
            },
            "planning": {"enabled": True},
        }
    except ConfigError as exc:
        if isinstance(exc, ScenarioError):
            raise
        raise ScenarioError([(exc.field, exc.value, exc.reason)], source) from None
    ordered = tuple(spots[i] for i in order)
    scenario = scenario_from_dict(data_out, source)
    return InspectionResult(scenario, ordered, length, found.warnings)


def _check_clear(spots: list[RoofPoint], obstacles: list[dict[str, Any]]) -> None:
    """No roof point inside another (taller) building."""
    solids = [Polytope.from_vertices(o["vertices"], name=o["name"]) for o in obstacles]
    for spot in spots:
        for solid in solids:
            if solid.contains(spot.position):
                raise ConfigError(
                    "--standoff",
                    [round(c, 3) for c in spot.position],
                    f"the point over {spot.building} is inside {solid.name}: raise the standoff",
                )


def _default_origin(bounds: tuple[float, ...]) -> GeodeticOrigin:
    """``ENVIRONMENT_MARGIN_M / 2`` south and west of the south-west corner, altitude 0."""
    lon0, lat0 = bounds[0], bounds[1]
    corner = GeodeticOrigin(lat0, lon0, 0.0)
    step = ENVIRONMENT_MARGIN_M / 2.0
    lat, lon, _ = enu_to_geodetic(corner, [[-step, -step, 0.0]])[0]
    return GeodeticOrigin(float(lat), float(lon), 0.0)
