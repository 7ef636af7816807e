"""Clearance, environment and corridor properties of routes over many random worlds."""

from __future__ import annotations

import itertools

import numpy as np
import pytest

from waypoint_mpc.planning import (
    NoRouteError,
    Route,
    check_corridor,
    plan_route,
    segment_polytope_distance,
)
from waypoint_mpc.world.random_worlds import RandomMission, random_world

pytestmark = pytest.mark.xdist_group("test_planning_properties")
"""One pytest-xdist worker runs the whole module (``--dist loadgroup``): the 24 routes
(module fixture) are planned once."""

SEEDS = range(24)
CLEARANCES = (0.5, 1.0, 1.5)


@pytest.fixture(scope="module")
def planned() -> list[tuple[RandomMission, float, Route]]:
    out = []
    for seed in SEEDS:
        mission = random_world(seed, n_obstacles=(3, 12))
        c = CLEARANCES[seed % len(CLEARANCES)]
        out.append(
            (mission, c, plan_route(mission.waypoints, mission.obstacles, mission.environment, c))
        )
    return out


@pytest.mark.slow
def test_every_leg_keeps_the_exact_clearance_from_every_obstacle(
    planned: list[tuple[RandomMission, float, Route]],
) -> None:
    legs = 0
    for mission, c, route in planned:
        # The generator keeps waypoints 1.5 m >= c from obstacles: no relaxation applies.
        assert np.all(route.waypoint_clearance_m >= c)
        for a, b in zip(route.waypoints[:-1], route.waypoints[1:], strict=True):
            for obstacle in mission.obstacles:
                d = segment_polytope_distance(a, b, obstacle).distance
                assert d >= c - 1e-9, (mission.seed, obstacle.name, d)
            legs += 1
    assert legs > 100


def test_every_route_stays_in_the_environment_shrunk_by_the_clearance(
    planned: list[tuple[RandomMission, float, Route]],
) -> None:
    for mission, c, route in planned:
        env = mission.environment
        assert np.all(route.waypoints >= env.lower + c - 1e-9)
        assert np.all(route.waypoints <= env.upper - c + 1e-9)


def test_the_user_waypoints_are_kept_in_order(
    planned: list[tuple[RandomMission, float, Route]],
) -> None:
    for mission, _, route in planned:
        assert np.array_equal(route.waypoints[route.user_index], mission.waypoints)
        assert np.all(np.diff(route.user_index) >= 1)
        straight = np.linalg.norm(np.diff(mission.waypoints, axis=0), axis=1)
        for leg, length in zip(route.legs, straight, strict=True):
            assert leg.length_m >= length - 1e-9
            assert leg.direct == (leg.last_row - leg.first_row == 1 and leg.graph_nodes == 0)


def test_legs_that_cross_an_obstacle_get_via_points(
    planned: list[tuple[RandomMission, float, Route]],
) -> None:
    for mission, _, route in planned:
        for i in mission.crossing_legs:
            assert not route.legs[i].direct


def test_corridors_contain_their_legs_and_no_sample_lies_in_an_obstacle(
    planned: list[tuple[RandomMission, float, Route]],
) -> None:
    rng = np.random.default_rng(0)
    for mission, c, route in planned:
        assert len(route.corridors) == route.waypoints.shape[0] - 1
        for corridor in route.corridors:
            assert float(corridor.slack(np.vstack([corridor.start, corridor.end])).min()) > 0.0
            assert corridor.clearance >= c - 1e-3 - 1e-12
            vertices = corridor.vertices()
            samples = rng.uniform(vertices.min(axis=0), vertices.max(axis=0), size=(600, 3))
            samples = samples[corridor.contains_points(samples)]
            for obstacle in mission.obstacles:
                depth = (samples @ obstacle.normals.T - obstacle.offsets).max(axis=1)
                assert np.all(depth > 0.0), (mission.seed, obstacle.name)


def test_corridors_keep_their_clearance_by_exact_polytope_distance(
    planned: list[tuple[RandomMission, float, Route]],
) -> None:
    for mission, c, route in planned[:4]:
        for corridor in route.corridors:
            report = check_corridor(
                corridor, mission.obstacles, mission.environment, min_distance=c - 1e-3
            )
            assert report.ok, (mission.seed, report.problems)


def _part(a: np.ndarray, b: np.ndarray, t0: float, t1: float) -> tuple[np.ndarray, np.ndarray]:
    return a + t0 * (b - a), a + t1 * (b - a)


def test_waypoints_near_obstacles_follow_the_documented_rule() -> None:
    """Waypoints may lie 0.3 m from obstacles (c = 1): within c of such a waypoint, a leg
    from or to it keeps min(c, c_w); everywhere else c."""
    c = 1.0
    relaxed = planned_count = 0
    for seed in range(10):
        mission = random_world(seed, n_obstacles=(6, 12), margin=0.3)
        try:
            route = plan_route(mission.waypoints, mission.obstacles, mission.environment, c)
        except NoRouteError as error:
            assert error.reason == "waypoint-enclosed"
            continue
        planned_count += 1
        own = {
            int(r): float(w)
            for r, w in zip(route.user_index, route.waypoint_clearance_m, strict=True)
        }
        relaxed += sum(1 for w in own.values() if w < c)
        env = mission.environment
        for j in range(route.waypoints.shape[0] - 1):
            a, b = route.waypoints[j], route.waypoints[j + 1]
            length = float(np.linalg.norm(b - a))
            ta = min(1.0, c / length) if j in own else 0.0
            tb = max(0.0, 1.0 - c / length) if j + 1 in own else 1.0
            cuts = sorted({0.0, 1.0, ta, tb})
            for t0, t1 in itertools.pairwise(cuts):
                mid = 0.5 * (t0 + t1)
                need = c
                if j in own and mid <= ta:
                    need = min(need, own[j])
                if j + 1 in own and mid >= tb:
                    need = min(need, own[j + 1])
                p, q = _part(a, b, t0, t1)
                for obstacle in mission.obstacles:
                    d = segment_polytope_distance(p, q, obstacle).distance
                    assert d >= need - 1e-9, (seed, j, obstacle.name, d, need)
                for x in (p, q):
                    assert np.all(x >= env.lower + need - 1e-9)
                    assert np.all(x <= env.upper - need + 1e-9)
    assert planned_count >= 7 and relaxed >= 3
