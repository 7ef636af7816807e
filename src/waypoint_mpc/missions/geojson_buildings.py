"""Buildings from GeoJSON: footprints in longitude/latitude with heights, to convex prisms.

The input is a GeoJSON ``FeatureCollection`` (RFC 7946; a single ``Feature`` is accepted
too). Each feature whose geometry is a ``Polygon`` or ``MultiPolygon`` is one building:

- coordinates are ``[longitude, latitude]`` in degrees (WGS-84), a third number is
  ignored; every ring must be closed (first position repeated last) and the outline must
  not intersect itself;
- ``properties.height`` [m] is the top above the ground; without it,
  ``properties["building:levels"]`` times ``STOREY_HEIGHT_M`` (3 m); a number or a numeric
  string such as ``"12"`` or ``"12 m"``; neither is an error (a building without a height
  cannot be avoided safely);
- ``properties.min_height`` [m] is the bottom (default 0, the ground; or
  ``building:min_level`` storeys), for parts that float above the ground (a bridge, an
  overhang);
- ``properties.name`` (else the feature's ``id``) names the building in reports.

Features without geometry or with another geometry (points, lines) are skipped with a
warning: they are not footprints. The footprint is projected onto the local tangent plane
about the scenario's geodetic origin (:func:`waypoint_mpc.missions.geodetic.ground_to_enu`;
the ground is ``z = 0``), optionally grown by a buffer [m] (mitred corners, so every side
moves out by the buffer; corners sharper than ~11.5 deg are bevelled), and cut into convex
pieces (:mod:`waypoint_mpc.missions.footprints`); each piece becomes one prism from
``min_height`` to ``height``, written as its vertices.
"""

from __future__ import annotations

import json
import math
import re
from dataclasses import dataclass, field
from typing import Any

import numpy as np
from numpy.typing import NDArray
from shapely.geometry import Polygon

from waypoint_mpc.errors import ConfigError
from waypoint_mpc.missions.footprints import checked_polygon, convex_pieces
from waypoint_mpc.missions.geodetic import GeodeticOrigin, ground_to_enu
from waypoint_mpc.missions.input_files import read_input
from waypoint_mpc.missions.interchange_limits import (
    MAX_BUFFER_M,
    MAX_FOOTPRINT_CORNERS,
    MAX_FOOTPRINTS,
    MAX_GEOJSON_FILE_BYTES,
    check_range,
)
from waypoint_mpc.scenarios.problems import ScenarioError

FloatArray = NDArray[np.float64]

STOREY_HEIGHT_M = 3.0
"""Height of one storey [m], for ``building:levels`` and ``building:min_level``."""
BUFFER_MITRE_LIMIT = 10.0
"""GEOS mitre limit of the buffer: a corner's mitre may reach this many buffer widths."""

_NUMBER = re.compile(r"^\s*([-+]?(\d+(\.\d*)?|\.\d+)([eE][-+]?\d+)?)\s*(m)?\s*$")


@dataclass(frozen=True, slots=True)
class Building:
    """One building.

    Attributes:
        name: its label (``properties.name``, else the feature's ``id``, else its index).
        where: the feature's place in the file, e.g. ``features.3``.
        footprints: its outline(s) on the tangent plane [m], as given (not buffered).
        base: bottom [m] above the ground.
        top: top [m] above the ground.
        pieces: the convex pieces of the (buffered) outline(s), each (k, 2) [m].
    """

    name: str
    where: str
    footprints: tuple[Polygon, ...]
    base: float
    top: float
    pieces: tuple[FloatArray, ...]

    def prisms(self) -> list[FloatArray]:
        """One vertex array (2k, 3) [m] per piece: the piece at ``base`` and at ``top``."""
        out = []
        for piece in self.pieces:
            k = piece.shape[0]
            low = np.column_stack([piece, np.full(k, self.base)])
            high = np.column_stack([piece, np.full(k, self.top)])
            out.append(np.vstack([low, high]))
        return out


@dataclass(frozen=True, slots=True)
class BuildingSet:
    """The buildings of a file and the warnings reading it gave."""

    buildings: tuple[Building, ...]
    warnings: tuple[str, ...] = field(default_factory=tuple)

    def obstacle_dicts(self) -> list[dict[str, Any]]:
        """Scenario ``obstacles`` entries: one ``{name, vertices}`` per prism."""
        out: list[dict[str, Any]] = []
        for building in self.buildings:
            prisms = building.prisms()
            for k, prism in enumerate(prisms):
                name = building.name if len(prisms) == 1 else f"{building.name}-{k + 1}"
                out.append({"name": name, "vertices": [[float(v) for v in p] for p in prism]})
        return out


def read_geojson(name: str, what: str = "--buildings") -> tuple[dict[str, Any], str]:
    """The parsed GeoJSON of a path or ``example:NAME`` and its label; a ``ScenarioError``
    when it cannot be read or is not JSON."""
    text, source = read_input(name, what, MAX_GEOJSON_FILE_BYTES, "a GeoJSON file")
    try:
        data = json.loads(text)
    except json.JSONDecodeError as exc:
        raise ScenarioError(
            [("(file)", source, f"not valid JSON (line {exc.lineno}, column {exc.colno})")],
            source,
        ) from None
    if not isinstance(data, dict):
        raise ScenarioError([("(top level)", type(data).__name__, "not a GeoJSON object")], source)
    return data, source


def load_buildings(name: str, origin: GeodeticOrigin, buffer_m: float = 0.0) -> BuildingSet:
    """The buildings of a GeoJSON file (a path or ``example:NAME``; module docstring)
    about ``origin``."""
    data, source = read_geojson(name)
    return buildings_from_geojson(data, origin, buffer_m, source)


def buildings_from_geojson(
    data: dict[str, Any], origin: GeodeticOrigin, buffer_m: float = 0.0, source: str = "geojson"
) -> BuildingSet:
    """As :func:`load_buildings`, from parsed GeoJSON."""
    try:
        check_range("--buffer", buffer_m, 0.0, MAX_BUFFER_M, "m")
    except ConfigError as exc:
        raise ScenarioError([(exc.field, exc.value, exc.reason)], source) from None
    features = _features(data, source)
    # The file's size in footprints, counted before any is projected or decomposed.
    count = sum(_footprint_count(feature) for feature in features)
    if count > MAX_FOOTPRINTS:
        raise ScenarioError(
            [
                (
                    "features",
                    count,
                    f"{count} footprints; a file may hold at most {MAX_FOOTPRINTS} "
                    "(split it, or keep the buildings near the mission)",
                )
            ],
            source,
        )
    buildings: list[Building] = []
    warnings: list[str] = []
    for index, feature in enumerate(features):
        where = f"features.{index}"
        try:
            building = _building(feature, where, index, origin, buffer_m, warnings)
        except ConfigError as exc:
            if isinstance(exc, ScenarioError):
                raise
            raise ScenarioError([(exc.field, exc.value, exc.reason)], source) from None
        if building is not None:
            buildings.append(building)
    if not buildings:
        raise ScenarioError(
            [("features", len(features), "no building footprint (Polygon or MultiPolygon)")],
            source,
        )
    return BuildingSet(tuple(buildings), tuple(warnings))


def footprint_bounds(data: dict[str, Any], source: str = "geojson") -> tuple[float, ...]:
    """``(min_lon, min_lat, max_lon, max_lat)`` [deg] over every footprint corner."""
    lons: list[float] = []
    lats: list[float] = []
    for index, feature in enumerate(_features(data, source)):
        geometry = feature.get("geometry") if isinstance(feature, dict) else None
        if not isinstance(geometry, dict) or geometry.get("type") not in _FOOTPRINTS:
            continue
        for rings in _polygons(geometry, f"features.{index}"):
            for ring in rings:
                for position in ring:
                    lons.append(position[0])
                    lats.append(position[1])
    if not lons:
        raise ScenarioError(
            [("features", 0, "no building footprint (Polygon or MultiPolygon)")], source
        )
    return (min(lons), min(lats), max(lons), max(lats))


_FOOTPRINTS = ("Polygon", "MultiPolygon")


def _footprint_count(feature: Any) -> int:
    """The polygons of a feature (a MultiPolygon's each), 0 for anything else."""
    geometry = feature.get("geometry") if isinstance(feature, dict) else None
    if not isinstance(geometry, dict):
        return 0
    coordinates = geometry.get("coordinates")
    if geometry.get("type") == "Polygon":
        return 1
    if geometry.get("type") == "MultiPolygon" and isinstance(coordinates, list):
        return len(coordinates)
    return 0


def _features(data: dict[str, Any], source: str) -> list[Any]:
    kind = data.get("type")
    if kind == "Feature":
        return [data]
    if kind != "FeatureCollection":
        raise ScenarioError(
            [("type", kind, "expected a GeoJSON FeatureCollection of building footprints")],
            source,
        )
    features = data.get("features")
    if not isinstance(features, list):
        raise ScenarioError([("features", features, "must be a list of features")], source)
    return features


def _building(
    feature: Any,
    where: str,
    index: int,
    origin: GeodeticOrigin,
    buffer_m: float,
    warnings: list[str],
) -> Building | None:
    if not isinstance(feature, dict) or feature.get("type") != "Feature":
        raise ConfigError(where, _short(feature), "not a GeoJSON Feature")
    geometry = feature.get("geometry")
    properties = feature.get("properties") or {}
    if not isinstance(properties, dict):
        raise ConfigError(f"{where}.properties", _short(properties), "must be an object")
    name = str(properties.get("name") or feature.get("id") or f"building-{index}")
    label = f"{where} ({name})"
    if geometry is None:
        warnings.append(f"{label}: no geometry; skipped")
        return None
    if not isinstance(geometry, dict) or geometry.get("type") not in _FOOTPRINTS:
        kind = geometry.get("type") if isinstance(geometry, dict) else type(geometry).__name__
        warnings.append(f"{label}: a {kind}, not a footprint (Polygon or MultiPolygon); skipped")
        return None
    top, base = _heights(properties, label)
    footprints: list[Polygon] = []
    for k, rings in enumerate(_polygons(geometry, where)):
        part = where if geometry["type"] == "Polygon" else f"{where}.geometry.coordinates.{k}"
        enu = [ground_to_enu(origin, [p[1] for p in ring], [p[0] for p in ring]) for ring in rings]
        footprints.append(checked_polygon(enu[0], enu[1:], f"{part} ({name})"))
    pieces: list[FloatArray] = []
    for polygon in footprints:
        # Buffered parts of one building may overlap; overlapping prisms are harmless.
        pieces.extend(convex_pieces(buffered(polygon, buffer_m, label)))
    return Building(name, where, tuple(footprints), base, top, tuple(pieces))


def buffered(polygon: Polygon, buffer_m: float, where: str) -> Polygon:
    """``polygon`` grown by ``buffer_m`` [m] with mitred corners (module docstring)."""
    if buffer_m <= 0.0:
        return polygon
    grown = polygon.buffer(buffer_m, join_style="mitre", mitre_limit=BUFFER_MITRE_LIMIT)
    if not isinstance(grown, Polygon):  # a positive buffer of a polygon is one polygon
        raise ConfigError(where, buffer_m, "the buffered footprint is not one polygon")
    return checked_polygon(grown.exterior.coords, [h.coords for h in grown.interiors], where)


def _polygons(geometry: dict[str, Any], where: str) -> list[list[list[list[float]]]]:
    """The rings of each polygon, checked: lists of closed rings of finite positions."""
    coordinates = geometry.get("coordinates")
    polygons = [coordinates] if geometry["type"] == "Polygon" else coordinates
    if not isinstance(polygons, list):
        raise ConfigError(f"{where}.geometry.coordinates", _short(coordinates), "must be a list")
    out = []
    for k, rings in enumerate(polygons):
        path = (
            f"{where}.geometry.coordinates"
            if geometry["type"] == "Polygon"
            else f"{where}.geometry.coordinates.{k}"
        )
        if not isinstance(rings, list) or not rings:
            raise ConfigError(path, _short(rings), "a polygon is a list of rings (outline first)")
        corners = sum(len(ring) - 1 for ring in rings if isinstance(ring, list))
        if corners > MAX_FOOTPRINT_CORNERS:
            raise ConfigError(
                path,
                f"{corners} corners",
                f"a footprint may have at most {MAX_FOOTPRINT_CORNERS} corners (outline and "
                "holes together); simplify it",
            )
        checked = []
        for r, ring in enumerate(rings):
            checked.append(_ring(ring, f"{path}.{r}"))
        out.append(checked)
    return out


def _ring(ring: Any, where: str) -> list[list[float]]:
    if not isinstance(ring, list) or len(ring) < 4:
        raise ConfigError(
            where, _short(ring), "a ring needs at least 4 positions (3 corners and the first again)"
        )
    positions = []
    for position in ring:
        if (
            not isinstance(position, list)
            or len(position) < 2
            or not all(isinstance(c, int | float) and not isinstance(c, bool) for c in position)
            or not all(math.isfinite(c) for c in position)
        ):
            raise ConfigError(
                where, _short(position), "positions are [longitude, latitude] numbers"
            )
        lon, lat = float(position[0]), float(position[1])
        if not (-180.0 <= lon <= 180.0 and -90.0 <= lat <= 90.0):
            raise ConfigError(
                where, [lon, lat], "not [longitude, latitude] in degrees (GeoJSON order)"
            )
        positions.append([lon, lat])
    if positions[0] != positions[-1]:
        raise ConfigError(
            where,
            [positions[0], positions[-1]],
            "the ring is not closed: GeoJSON repeats the first position last",
        )
    return positions


def _heights(properties: dict[str, Any], label: str) -> tuple[float, float]:
    """(top, base) [m] from height / building:levels and min_height / building:min_level."""
    top = _metres(properties.get("height"), f"{label}.height")
    if top is None:
        levels = _metres(properties.get("building:levels"), f"{label}.building:levels")
        if levels is None:
            raise ConfigError(
                label,
                None,
                "no height: give properties.height [m] or properties['building:levels'] "
                f"(x {STOREY_HEIGHT_M:g} m a storey)",
            )
        top = levels * STOREY_HEIGHT_M
    base = _metres(properties.get("min_height"), f"{label}.min_height")
    if base is None:
        min_level = _metres(properties.get("building:min_level"), f"{label}.building:min_level")
        base = 0.0 if min_level is None else min_level * STOREY_HEIGHT_M
    if base < 0.0:
        raise ConfigError(f"{label}.min_height", base, "must be >= 0 [m] (0 is the ground)")
    if not top > base:
        raise ConfigError(
            f"{label}.height", top, f"must be above the building's bottom ({base:g} m)"
        )
    return top, base


def _metres(value: Any, where: str) -> float | None:
    if value is None:
        return None
    if isinstance(value, bool):
        raise ConfigError(where, value, "must be a number [m]")
    if isinstance(value, int | float):
        number = float(value)
    elif isinstance(value, str):
        match = _NUMBER.match(value)
        if match is None:
            raise ConfigError(where, value, "must be a number in metres, e.g. 12 or '12 m'")
        number = float(match.group(1))
    else:
        raise ConfigError(where, _short(value), "must be a number [m]")
    if not math.isfinite(number):
        raise ConfigError(where, value, "must be finite")
    return number


def _short(value: Any) -> Any:
    text = repr(value)
    return value if len(text) <= 80 else text[:77] + "..."
