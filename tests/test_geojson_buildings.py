"""Buildings from GeoJSON: heights, convex decomposition (union equals the footprint),
buffers, and every bad footprint refused naming its feature."""

from __future__ import annotations

import copy
import json
import math
from typing import Any

import numpy as np
import pytest
from shapely.geometry import Polygon

from waypoint_mpc.missions.footprints import (
    DECOMPOSITION_TOLERANCE,
    checked_polygon,
    convex_pieces,
    is_convex,
    pieces_union,
)
from waypoint_mpc.missions.geodetic import GeodeticOrigin, ground_to_geodetic
from waypoint_mpc.missions.geojson_buildings import (
    STOREY_HEIGHT_M,
    buildings_from_geojson,
    load_buildings,
)
from waypoint_mpc.missions.input_files import read_input
from waypoint_mpc.scenarios.problems import ScenarioError
from waypoint_mpc.world.polytope import Polytope

ORIGIN = GeodeticOrigin(47.3977419, 8.545594, 488.0)


def ring(points: list[tuple[float, float]]) -> list[list[float]]:
    """ENU corners (m) to a closed GeoJSON ring of [lon, lat]."""
    lat_lon = ground_to_geodetic(ORIGIN, points)
    out = [[float(lon), float(lat)] for lat, lon in lat_lon]
    return [*out, out[0]]


def feature(rings: list[list[list[float]]], **properties: Any) -> dict[str, Any]:
    return {
        "type": "Feature",
        "properties": {"name": "b", **properties},
        "geometry": {"type": "Polygon", "coordinates": rings},
    }


def collection(*features: dict[str, Any]) -> dict[str, Any]:
    return {"type": "FeatureCollection", "features": list(features)}


SQUARE = [(0.0, 0.0), (10.0, 0.0), (10.0, 10.0), (0.0, 10.0)]


def check_decomposition(polygon: Polygon, pieces: list[np.ndarray]) -> None:
    """Every piece convex, inside the footprint; the union is the footprint."""
    assert pieces
    for piece in pieces:
        shape = Polygon(piece)
        assert is_convex(shape)
        assert shape.difference(polygon).area <= DECOMPOSITION_TOLERANCE * polygon.area
    union = pieces_union(pieces)
    assert abs(union.area - polygon.area) <= DECOMPOSITION_TOLERANCE * polygon.area
    assert polygon.symmetric_difference(union).area <= DECOMPOSITION_TOLERANCE * polygon.area
    assert sum(Polygon(p).area for p in pieces) == pytest.approx(polygon.area, rel=1e-9)


# --- the shipped example --------------------------------------------------------------------


def test_the_shipped_block_has_an_l_shape_and_a_courtyard() -> None:
    found = load_buildings("example:block.geojson", ORIGIN)
    by_name = {b.name: b for b in found.buildings}
    assert set(by_name) == {"tower", "l-block", "courtyard", "kiosk", "canopy"}
    assert not found.warnings
    assert len(by_name["tower"].pieces) == 1
    assert len(by_name["l-block"].pieces) == 2  # an L: two convex pieces
    assert by_name["l-block"].top == 5 * STOREY_HEIGHT_M  # building:levels 5
    assert by_name["courtyard"].top == 12.0  # "12 m"
    assert len(by_name["courtyard"].footprints[0].interiors) == 1
    assert len(by_name["courtyard"].pieces) >= 4  # a ring round the courtyard
    assert (by_name["canopy"].base, by_name["canopy"].top) == (3.0, 5.0)
    for building in found.buildings:
        check_decomposition(building.footprints[0], list(building.pieces))


def test_the_l_block_is_where_its_corners_say_in_enu() -> None:
    (l_block,) = [
        b for b in load_buildings("example:block.geojson", ORIGIN).buildings if b.name == "l-block"
    ]
    polygon = l_block.footprints[0]
    expected = Polygon([(45, 10), (75, 10), (75, 20), (55, 20), (55, 45), (45, 45)])
    assert polygon.symmetric_difference(expected).area < 0.05  # corners rounded to 1e-8 deg
    assert polygon.area == pytest.approx(30 * 10 + 10 * 25, abs=0.05)


def test_prisms_are_valid_obstacles_from_base_to_top() -> None:
    found = load_buildings("example:block.geojson", ORIGIN)
    obstacles = found.obstacle_dicts()
    assert len(obstacles) == sum(len(b.pieces) for b in found.buildings)
    for o in obstacles:
        v = np.array(o["vertices"])
        assert set(np.round(v[:, 2], 9)) in (
            {0.0, 24.0},
            {0.0, 15.0},
            {0.0, 12.0},
            {0.0, 6.0},
            {3.0, 5.0},
        )
        Polytope.from_vertices(v, name=o["name"])  # a 3-D body
    names = [o["name"] for o in obstacles]
    assert "tower" in names and "l-block-1" in names and "l-block-2" in names


# --- decomposition -------------------------------------------------------------------------


def star(n: int, seed: int) -> list[tuple[float, float]]:
    rng = np.random.default_rng(seed)
    angles = np.sort(rng.uniform(0, 2 * math.pi, n))
    radii = rng.uniform(3.0, 20.0, n)
    return [
        (float(r * math.cos(a)), float(r * math.sin(a))) for r, a in zip(radii, angles, strict=True)
    ]


@pytest.mark.parametrize("seed", range(8))
def test_random_star_footprints_decompose_exactly(seed: int) -> None:
    polygon = checked_polygon(star(12 + seed, seed), (), "star")
    check_decomposition(polygon, convex_pieces(polygon))


def test_a_footprint_with_two_holes_decomposes_exactly() -> None:
    outer = [(0, 0), (40, 0), (40, 20), (0, 20)]
    holes = [[(5, 5), (5, 15), (15, 15), (15, 5)], [(25, 5), (25, 15), (35, 15), (35, 5)]]
    polygon = checked_polygon(outer, holes, "two holes")
    pieces = convex_pieces(polygon)
    check_decomposition(polygon, pieces)
    for hole in holes:
        assert all(Polygon(p).intersection(Polygon(hole)).area < 1e-9 for p in pieces)


def test_collinear_corners_do_not_split_a_convex_footprint() -> None:
    polygon = checked_polygon([(0, 0), (5, 0), (10, 0), (10, 10), (0, 10)], (), "square")
    assert len(convex_pieces(polygon)) == 1


def test_a_buffer_moves_every_side_out() -> None:
    data = collection(feature([ring(SQUARE)], height=10))
    plain = buildings_from_geojson(data, ORIGIN).buildings[0]
    grown = buildings_from_geojson(data, ORIGIN, buffer_m=1.0).buildings[0]
    (piece,) = grown.pieces
    assert Polygon(piece).area == pytest.approx(12.0 * 12.0, rel=1e-6)  # mitred: a square
    assert Polygon(piece).contains(plain.footprints[0].buffer(0.999))


def test_an_l_shape_buffered_is_still_covered_exactly() -> None:
    l_shape = [(0, 0), (20, 0), (20, 8), (8, 8), (8, 20), (0, 20)]
    data = collection(feature([ring(l_shape)], height=10))
    building = buildings_from_geojson(data, ORIGIN, buffer_m=2.0).buildings[0]
    grown = building.footprints[0].buffer(2.0, join_style="mitre", mitre_limit=10.0)
    check_decomposition(grown, list(building.pieces))


def test_multipolygon_parts_are_separate_footprints() -> None:
    data = collection(
        {
            "type": "Feature",
            "id": "relation/7",
            "properties": {"height": 9},
            "geometry": {
                "type": "MultiPolygon",
                "coordinates": [[ring(SQUARE)], [ring([(20, 0), (30, 0), (30, 10), (20, 10)])]],
            },
        }
    )
    (building,) = buildings_from_geojson(data, ORIGIN).buildings
    assert building.name == "relation/7" and len(building.footprints) == 2
    assert len(building.pieces) == 2


# --- bad input ---------------------------------------------------------------------------------


def refused(data: Any) -> ScenarioError:
    with pytest.raises(ScenarioError) as info:
        buildings_from_geojson(data, ORIGIN)
    return info.value


def test_a_missing_height_is_refused_naming_the_feature() -> None:
    error = refused(collection(feature([ring(SQUARE)], height=5), feature([ring(SQUARE)])))
    assert error.field == "features.1 (b)" and "no height" in str(error)


@pytest.mark.parametrize(
    ("properties", "field"),
    [
        ({"height": "tall"}, "features.0 (b).height"),
        ({"height": True}, "features.0 (b).height"),
        ({"height": 3, "min_height": 5}, "features.0 (b).height"),
        ({"height": 3, "min_height": -1}, "features.0 (b).min_height"),
        ({"building:levels": "many"}, "features.0 (b).building:levels"),
    ],
)
def test_bad_heights_are_refused(properties: dict[str, Any], field: str) -> None:
    assert refused(collection(feature([ring(SQUARE)], **properties))).field == field


def test_heights_may_be_numeric_strings_and_levels() -> None:
    data = collection(
        feature([ring(SQUARE)], height="12.5 m"),
        feature([ring(SQUARE)], **{"building:levels": "4", "building:min_level": 1}),
    )
    a, b = buildings_from_geojson(data, ORIGIN).buildings
    assert a.top == 12.5 and (b.base, b.top) == (3.0, 12.0)


def test_a_ring_that_is_not_closed_is_refused() -> None:
    open_ring = ring(SQUARE)[:-1]
    error = refused(collection(feature([open_ring], height=5)))
    assert error.field == "features.0.geometry.coordinates.0" and "not closed" in str(error)


def test_a_footprint_that_intersects_itself_is_refused() -> None:
    bow_tie = [(0.0, 0.0), (10.0, 10.0), (10.0, 0.0), (0.0, 10.0)]
    error = refused(collection(feature([ring(bow_tie)], height=5)))
    assert error.field == "features.0 (b)" and "intersect" in str(error)


def test_a_hole_outside_the_outline_is_refused() -> None:
    hole = ring([(20.0, 20.0), (20.0, 25.0), (25.0, 25.0), (25.0, 20.0)])
    error = refused(collection(feature([ring(SQUARE), hole], height=5)))
    assert error.field == "features.0 (b)"


@pytest.mark.parametrize(
    ("data", "field"),
    [
        ({"type": "Topology"}, "type"),
        ({"type": "FeatureCollection", "features": 3}, "features"),
        (collection({"type": "Feature", "properties": {}, "geometry": None}), "features"),
        (
            collection(feature([[[0, 0], [1, 1], [0, 0]]], height=5)),
            "features.0.geometry.coordinates.0",
        ),
        (
            collection(feature([[[0, 0], [1, 0], [1, 100], [0, 0]]], height=5)),
            "features.0.geometry.coordinates.0",
        ),
    ],
)
def test_malformed_geojson_is_refused(data: dict[str, Any], field: str) -> None:
    assert refused(data).field == field


def test_features_that_are_not_footprints_are_skipped_with_a_warning() -> None:
    point = {
        "type": "Feature",
        "properties": {"name": "entrance"},
        "geometry": {"type": "Point", "coordinates": [8.5, 47.4]},
    }
    found = buildings_from_geojson(collection(feature([ring(SQUARE)], height=5), point), ORIGIN)
    assert len(found.buildings) == 1
    assert found.warnings == (
        "features.1 (entrance): a Point, not a footprint (Polygon or MultiPolygon); skipped",
    )


def test_the_shipped_file_is_valid_geojson_in_lon_lat_order() -> None:
    data = json.loads(read_input("example:block.geojson")[0])
    lon, lat = data["features"][0]["geometry"]["coordinates"][0][0]
    assert 8.5 < lon < 8.6 and 47.3 < lat < 47.4
    broken = copy.deepcopy(data)
    broken["features"][1]["properties"].pop("building:levels")
    assert refused(broken).field == "features.1 (l-block)"
