"""Inspection missions: roof points over every roof, a short deterministic tour from and
back to home, an environment round the buildings, planning on; the tour flies."""

from __future__ import annotations

import itertools
import json
import math
from pathlib import Path

import numpy as np
import pytest
from shapely.geometry import LineString, Point

from waypoint_mpc.missions.geodetic import GeodeticOrigin, ground_to_geodetic
from waypoint_mpc.missions.geojson_buildings import load_buildings
from waypoint_mpc.missions.inspection import (
    ENVIRONMENT_MARGIN_M,
    ROOF_CELL_M,
    inspection_scenario,
    tour_order,
)
from waypoint_mpc.scenarios.problems import ScenarioError


def tour_length(home: np.ndarray, points: np.ndarray, order: list[int]) -> float:
    path = np.vstack([home, points[order], home])
    return float(np.linalg.norm(np.diff(path, axis=0), axis=1).sum())


def test_every_roof_gets_a_point_over_it_at_the_standoff() -> None:
    result = inspection_scenario("example:block.geojson", standoff=3.0)
    s = result.scenario
    assert s.geodetic_origin is not None
    origin = GeodeticOrigin(s.geodetic_origin.lat, s.geodetic_origin.lon, s.geodetic_origin.alt)
    buildings = {b.name: b for b in load_buildings("example:block.geojson", origin).buildings}
    names = {p.building.split(" (")[0] for p in result.roof_points}
    assert names == set(buildings)
    for point in result.roof_points:
        building = buildings[point.building.split(" (")[0]]
        x, y, z = point.position
        roof = building.footprints[0]
        assert roof.contains(Point(x, y))  # on the roof, never over the courtyard's hole
        assert z == pytest.approx(building.top + 3.0)
    # Small roofs one point; larger than a 25 m square, one per grid cell.
    counts = {n: sum(p.building.startswith(n) for p in result.roof_points) for n in buildings}
    assert counts["tower"] == counts["kiosk"] == counts["canopy"] == 1
    assert counts["courtyard"] == 4 and counts["l-block"] == 3
    assert (
        max(b.footprints[0].bounds[2] - b.footprints[0].bounds[0] for b in buildings.values())
        > ROOF_CELL_M
    )


def test_the_tour_starts_and_ends_over_home_and_is_short() -> None:
    result = inspection_scenario("example:block.geojson", standoff=3.0)
    w = np.array(result.scenario.mission.waypoints)
    assert np.allclose(w[0], [0, 0, 1]) and np.allclose(w[-1], [0, 0, 1])
    points = w[1:-1]
    assert len(points) == len(result.roof_points)
    assert result.tour_length_m == pytest.approx(
        tour_length(w[0], points, list(range(len(points))))
    )
    # 2-opt leaves no two legs crossing (in plan view).
    legs = [LineString([a[:2], b[:2]]) for a, b in itertools.pairwise(w)]
    for i, j in itertools.combinations(range(len(legs)), 2):
        if j > i + 1 and not (i == 0 and j == len(legs) - 1):
            assert not legs[i].crosses(legs[j]), (i, j)


def test_tour_order_is_deterministic_and_no_worse_than_nearest_neighbour() -> None:
    rng = np.random.default_rng(3)
    home = np.zeros(3)
    points = rng.uniform(-50, 50, (12, 3))
    order = tour_order(home, points)
    assert order == tour_order(home, points.copy())
    assert sorted(order) == list(range(12))
    # A square's corners: the tour is the perimeter.
    square = np.array([[10, 0, 0], [0, 10, 0], [10, 10, 0], [0, 0.5, 0]], dtype=float)
    best = min(tour_length(home, square, list(p)) for p in itertools.permutations(range(4)))
    assert tour_length(home, square, tour_order(home, square)) == pytest.approx(best)


def test_the_environment_holds_the_buildings_with_a_margin_and_planning_is_on() -> None:
    s = inspection_scenario("example:block.geojson", standoff=3.0, speed=2.5).scenario
    corners = np.vstack([np.array(o.vertices) for o in s.obstacles])
    low = np.minimum(corners[:, :2].min(axis=0), 0.0) - ENVIRONMENT_MARGIN_M  # home at 0, 0
    assert np.allclose(s.environment.min, [*low, 0.0])
    assert np.allclose(s.environment.max[:2], corners[:, :2].max(axis=0) + ENVIRONMENT_MARGIN_M)
    assert s.environment.max[2] == pytest.approx(24 + 3 + ENVIRONMENT_MARGIN_M)
    assert s.planning.enabled and s.mission.speed == 2.5 and s.mission.holds_s is None


def test_the_default_home_is_just_south_west_of_the_buildings() -> None:
    s = inspection_scenario("example:block.geojson", standoff=3.0).scenario
    corners = np.vstack([np.array(o.vertices) for o in s.obstacles])
    assert np.allclose(corners[:, :2].min(axis=0), [ENVIRONMENT_MARGIN_M / 2] * 2, atol=1e-3)


def test_holds_go_to_every_roof_point_and_the_time_limit_allows_for_them() -> None:
    s = inspection_scenario("example:block.geojson", standoff=3.0, hold_s=2.0).scenario
    holds = s.mission.holds_s
    assert holds is not None and holds[0] == holds[-1] == 0.0 and set(holds[1:-1]) == {2.0}
    assert s.simulation.max_time is not None and s.simulation.max_time > 2.0 * (len(holds) - 2)


def test_a_home_inside_a_building_is_refused() -> None:
    origin = GeodeticOrigin(47.3977419, 8.545594, 488.0)
    lat, lon = ground_to_geodetic(origin, [(27.5, 17.5)])[0]  # the tower's middle
    with pytest.raises(ScenarioError) as info:
        inspection_scenario("example:block.geojson", 3.0, origin=GeodeticOrigin(lat, lon, 488.0))
    assert info.value.field == "--origin" and "tower" in str(info.value)


@pytest.mark.parametrize(
    ("standoff", "speed", "hold"),
    [(0.0, 3.0, 0.0), (3.0, -1.0, 0.0), (3.0, 3.0, -2.0), (math.nan, 3.0, 0.0)],
)
def test_bad_options_are_refused(standoff: float, speed: float, hold: float) -> None:
    with pytest.raises(ScenarioError):
        inspection_scenario("example:block.geojson", standoff, speed, hold_s=hold)


def test_a_roof_point_inside_a_taller_building_is_refused(tmp_path: Path) -> None:
    data = json.loads(
        (Path(__file__).parents[1] / "src/waypoint_mpc/missions/examples/block.geojson").read_text()
    )
    # The canopy (3-5 m) sits against the kiosk; make it an overhang under a 20 m tower.
    data["features"][3]["properties"]["height"] = 20
    data["features"][3]["geometry"] = data["features"][4]["geometry"]
    data["features"][4]["properties"]["height"] = 5
    path = tmp_path / "b.geojson"
    path.write_text(json.dumps(data))
    with pytest.raises(ScenarioError) as info:
        inspection_scenario(str(path), 3.0)
    assert info.value.field == "--standoff"


def test_the_inspection_tour_flies_on_the_point_mass() -> None:
    from waypoint_mpc.evaluation.runs import run_scenario

    s = inspection_scenario("example:block.geojson", standoff=3.0, hold_s=1.0).scenario
    s = s.model_copy(update={"plant": type(s.plant)("point-mass")})
    outcome = run_scenario(s)
    assert outcome.summary.passed, outcome.summary.verdict_message
