"""The route planner on hand-made worlds: closed-form lengths, direct legs, determinism,
the near-waypoint rule, corridors, the default clearance and every "no route" reason."""

from __future__ import annotations

import math

import numpy as np
import pytest

from waypoint_mpc.errors import ConfigError, WaypointMPCError
from waypoint_mpc.planning import (
    NoRouteError,
    check_corridor,
    default_clearance,
    plan_route,
    segment_polytope_distance,
)
from waypoint_mpc.world.environment import EnvironmentBox
from waypoint_mpc.world.polytope import Polytope

ENV = EnvironmentBox([0.0, 0.0, 0.0], [20.0, 20.0, 10.0])
WALL = Polytope.from_box([8.0, 4.0, 0.0], [12.0, 16.0, 10.0], name="wall")
"""Floor to ceiling: the route must go round it in the plane z = 5."""


def _rounded_corner_length(start: np.ndarray, corner: np.ndarray, c: float, run: float) -> float:
    """Shortest planar path from ``start`` round a disc of radius ``c`` at ``corner`` and then
    ``run`` metres along the tangent y = corner_y - c, mirrored on the other side (closed
    form: tangent, arc, straight, arc, tangent)."""
    D = float(np.linalg.norm(corner - start))
    tangent = math.sqrt(D**2 - c**2)
    towards = math.atan2(corner[1] - start[1], corner[0] - start[0])
    heading = towards - math.asin(c / D)  # the disc on the left of the path
    return 2.0 * tangent + 2.0 * c * abs(heading) + run


def test_route_round_a_wall_has_the_closed_form_length() -> None:
    c = 1.0
    route = plan_route([[2.0, 10.0, 5.0], [18.0, 10.0, 5.0]], [WALL], ENV, c)
    # The inflated wall is [7, 13] x [3, 17]: via (7, 3) and (13, 3), or mirrored at y = 17.
    polyhedral = 2.0 * math.hypot(5.0, 7.0) + 6.0
    assert route.length_m == pytest.approx(polyhedral, abs=1e-5)
    via = route.via_points
    assert via.shape == (2, 3)
    assert np.allclose(sorted(via[:, 0]), [7.0, 13.0], atol=1e-5)
    assert (np.allclose(via[:, 1], via[0, 1]) and via[0, 1] == pytest.approx(3.0, abs=1e-5)) or (
        via[0, 1] == pytest.approx(17.0, abs=1e-5)
    )
    # The true optimum hugs the rounded inflation: a lower bound, and we are within 3 %.
    rounded = _rounded_corner_length(np.array([2.0, 10.0]), np.array([8.0, 4.0]), c, 4.0)
    assert rounded <= route.length_m <= 1.03 * rounded
    assert route.user_index.tolist() == [0, 3]
    assert route.legs[0].direct is False
    assert float(route.leg_distance_m.min()) >= c - 1e-9


def test_a_clear_leg_gets_no_via_point() -> None:
    waypoints = np.array([[2.0, 2.0, 5.0], [18.0, 2.5, 5.0], [18.0, 18.0, 5.0]])
    route = plan_route(waypoints, [WALL], ENV, 1.0)
    assert np.array_equal(route.waypoints, waypoints)
    assert all(leg.direct for leg in route.legs)
    assert route.length_m == pytest.approx(
        float(np.linalg.norm(np.diff(waypoints, axis=0), axis=1).sum())
    )


def test_a_leg_that_keeps_the_exact_clearance_past_a_corner_stays_direct() -> None:
    # Passes the wall's corner (8, 4) diagonally at 1.2 m: inside the square-cornered
    # inflation, but exactly 1.2 m > c from the box, so no via-point is needed.
    corner = np.array([8.0, 4.0, 5.0])
    n = np.array([-1.0, -1.0, 0.0]) / math.sqrt(2.0)
    t = np.array([1.0, -1.0, 0.0]) / math.sqrt(2.0)
    a, b = corner + 1.2 * n - 3.0 * t, corner + 1.2 * n + 3.0 * t
    route = plan_route(np.vstack([a, b]), [WALL], ENV, 1.0)
    assert route.legs[0].direct
    assert segment_polytope_distance(a, b, WALL).distance == pytest.approx(1.2)


def test_same_input_gives_the_bit_identical_route() -> None:
    obstacles = [WALL, Polytope.from_vertices(
        [[3, 12, 0], [6, 12, 0], [4, 15, 0], [4.5, 13, 6], [3.5, 14, 4], [5, 14, 3]], name="rock"
    )]  # fmt: skip
    waypoints = [[2.0, 10.0, 5.0], [18.0, 10.0, 5.0], [4.5, 18.0, 2.0]]
    first = plan_route(waypoints, obstacles, ENV, 0.8)
    second = plan_route(waypoints, obstacles, ENV, 0.8)
    assert first.waypoints.tobytes() == second.waypoints.tobytes()
    assert first.user_index.tolist() == second.user_index.tolist()
    for x, y in zip(first.corridors, second.corridors, strict=True):
        assert x.halfspaces.A.tobytes() == y.halfspaces.A.tobytes()
        assert x.halfspaces.b.tobytes() == y.halfspaces.b.tobytes()


def test_route_goes_over_a_low_obstacle_when_that_is_shorter() -> None:
    low = Polytope.from_box([8.0, 0.0, 0.0], [12.0, 20.0, 3.0], name="low wall")
    route = plan_route([[2.0, 10.0, 2.0], [18.0, 10.0, 2.0]], [low], ENV, 1.0)
    assert float(route.waypoints[:, 2].max()) == pytest.approx(4.0, abs=1e-5)  # top + c
    # Over the top: up to the inflated edge x = 7, z = 4, along it, down: closed form.
    assert route.length_m == pytest.approx(2.0 * math.hypot(5.0, 2.0) + 6.0, abs=1e-5)


def test_every_leg_stays_in_the_environment_shrunk_by_the_clearance() -> None:
    low = Polytope.from_box([8.0, 0.0, 0.0], [12.0, 20.0, 8.5], name="nearly to the ceiling")
    c = 0.6
    route = plan_route([[2.0, 10.0, 5.0], [18.0, 10.0, 5.0]], [low], ENV, c)
    assert np.all(route.waypoints >= ENV.lower + c - 1e-9)
    assert np.all(route.waypoints <= ENV.upper - c + 1e-9)  # squeezes under the ceiling
    assert float(route.waypoints[:, 2].max()) == pytest.approx(9.1, abs=1e-5)  # top + c
    # With c = 0.8 the top + c = 9.3 is above the ceiling - c = 9.2: no way over.
    with pytest.raises(NoRouteError) as info:
        plan_route([[2.0, 10.0, 5.0], [18.0, 10.0, 5.0]], [low], ENV, 0.8)
    assert info.value.reason == "clearance-too-large"


# --- the near-waypoint rule ------------------------------------------------------------


def _distance_of_part(
    a: np.ndarray, b: np.ndarray, t0: float, t1: float, obstacle: Polytope
) -> float:
    return segment_polytope_distance(a + t0 * (b - a), a + t1 * (b - a), obstacle).distance


def test_an_inspection_point_just_above_a_roof_keeps_its_own_clearance_near_it() -> None:
    roof = Polytope.from_box([4.0, 4.0, 0.0], [12.0, 12.0, 6.0], name="building")
    c = 1.0
    inspect = np.array([8.0, 8.0, 6.1])  # 0.1 m above the roof, the roof's middle
    waypoints = np.array([[1.0, 1.0, 3.0], inspect, [18.0, 18.0, 3.0]])
    route = plan_route(waypoints, [roof], ENV, c)
    assert route.waypoint_clearance_m[1] == pytest.approx(0.1)
    w = route.user_index[1]
    for j in range(route.waypoints.shape[0] - 1):
        a, b = route.waypoints[j], route.waypoints[j + 1]
        length = float(np.linalg.norm(b - a))
        if j + 1 == w:  # ends at the inspection point: the last c metres may come nearer
            split = max(0.0, 1.0 - c / length)
            assert _distance_of_part(a, b, 0.0, split, roof) >= c - 1e-9
            assert _distance_of_part(a, b, split, 1.0, roof) >= 0.1 - 1e-9
        elif j == w:
            split = min(1.0, c / length)
            assert _distance_of_part(a, b, 0.0, split, roof) >= 0.1 - 1e-9
            assert _distance_of_part(a, b, split, 1.0, roof) >= c - 1e-9
        else:
            assert segment_polytope_distance(a, b, roof).distance >= c - 1e-9
    for corridor in route.corridors:
        assert check_corridor(corridor, [roof], ENV).ok


def test_a_landing_spot_near_the_ground_is_reached() -> None:
    c = 1.0
    route = plan_route([[2.0, 2.0, 5.0], [18.0, 18.0, 0.2]], [WALL], ENV, c)
    assert route.waypoints[-1, 2] == pytest.approx(0.2)
    assert route.waypoint_clearance_m[1] == pytest.approx(0.2)


# --- corridors ---------------------------------------------------------------------------


def test_corridors_contain_their_legs_and_keep_the_clearance_from_obstacles() -> None:
    c = 1.0
    route = plan_route([[2.0, 10.0, 5.0], [18.0, 10.0, 5.0]], [WALL], ENV, c)
    assert len(route.corridors) == route.waypoints.shape[0] - 1
    for corridor in route.corridors:
        report = check_corridor(corridor, [WALL], ENV, min_distance=c - 1e-3)
        assert report.ok, report.problems
        assert report.leg_slack_m >= 1e-3 - 1e-9
        # The leg and a dense sample of the corridor lie outside the wall.
        rng = np.random.default_rng(0)
        lo, hi = corridor.vertices().min(axis=0), corridor.vertices().max(axis=0)
        samples = rng.uniform(lo, hi, size=(4000, 3))
        samples = samples[corridor.contains_points(samples)]
        assert samples.shape[0] > 100
        assert float(WALL.distances(samples).min()) >= c - 1e-3 - 1e-9


def test_check_corridor_reports_a_corridor_that_cuts_an_obstacle() -> None:
    from waypoint_mpc.planning import Corridor
    from waypoint_mpc.world import HalfSpaces

    eye = np.eye(3)
    A = np.vstack([eye, -eye])
    b = np.array([19.0, 19.0, 9.0, -1.0, -1.0, -1.0])  # the box [1, 19]^2 x [1, 9]: the wall is in
    box = HalfSpaces(A, b)
    corridor = Corridor(box, np.array([2.0, 2.0, 5.0]), np.array([18.0, 2.0, 5.0]), 0.0)
    report = check_corridor(corridor, [WALL], ENV)
    assert not report.ok
    assert "obstacles.0 (wall)" in report.problems[0]


# --- default clearance -------------------------------------------------------------------


def test_default_clearance_follows_its_formula() -> None:
    c = default_clearance(3.0, 1.0, 0.1)
    expected = 0.3 + 3.0 * 0.1 + (3.0 * math.sin(math.radians(20.0))) ** 2 / 2.0
    assert c == pytest.approx(expected)
    assert 0.5 <= c <= 1.5
    assert default_clearance(6.0, 1.0, 0.1) > c  # faster: more room
    assert default_clearance(3.0, 4.0, 0.1) < c  # more agile: less
    with pytest.raises(ConfigError, match="speed"):
        default_clearance(0.0)


# --- no route ------------------------------------------------------------------------------


def _no_route(waypoints: list[list[float]], obstacles: list[Polytope], c: float) -> NoRouteError:
    with pytest.raises(NoRouteError) as info:
        plan_route(waypoints, obstacles, ENV, c)
    assert isinstance(info.value, WaypointMPCError)
    return info.value


def test_a_waypoint_inside_an_obstacle_is_named() -> None:
    error = _no_route([[2.0, 10.0, 5.0], [10.0, 10.0, 5.0]], [WALL], 1.0)
    assert error.item == "mission.waypoints.1"
    assert error.reason == "waypoint-in-obstacle"
    assert "wall" in str(error) and "move it outside" in str(error)


def test_a_waypoint_outside_the_environment_is_named() -> None:
    error = _no_route([[2.0, 10.0, 5.0], [18.0, 10.0, 12.0]], [WALL], 1.0)
    assert error.item == "mission.waypoints.1"
    assert error.reason == "waypoint-outside-environment"


def test_a_waypoint_in_a_closed_room_is_enclosed() -> None:
    # Six slabs close off the cube [7, 13]^3; the first waypoint is inside, the second out.
    slabs = []
    for axis in range(3):
        for side in (6.0, 13.0):
            lo, hi = np.full(3, 6.0), np.full(3, 14.0)
            lo[axis], hi[axis] = side, side + 1.0
            hi[2] = min(hi[2], 9.5)
            if axis == 2 and side == 13.0:
                lo[2], hi[2] = 8.5, 9.5
            slabs.append(Polytope.from_box(lo, hi, name=f"slab{axis}{int(side)}"))
    env = EnvironmentBox([0.0, 0.0, 0.0], [20.0, 20.0, 12.0])
    with pytest.raises(NoRouteError) as info:
        plan_route([[10.0, 10.0, 7.5], [2.0, 2.0, 5.0]], slabs, env, 0.3)
    assert info.value.item == "mission.waypoints.0"
    assert info.value.reason == "waypoint-enclosed"


def test_a_waypoint_in_a_narrow_slot_has_no_exit() -> None:
    # 0.3 m above the ground between two walls 1.2 m apart: every exit is within c = 1 m.
    walls = [
        Polytope.from_box([5.0, 0.0, 0.0], [9.4, 20.0, 10.0], name="west"),
        Polytope.from_box([10.6, 0.0, 0.0], [15.0, 20.0, 10.0], name="east"),
    ]
    error = _no_route([[10.0, 10.0, 0.3], [2.0, 10.0, 5.0]], walls, 1.0)
    assert error.item == "mission.waypoints.0"
    assert error.reason == "waypoint-enclosed"
    assert "lower the clearance" in error.detail


def test_a_clearance_larger_than_the_only_gap_says_which_clearance_works() -> None:
    # A wall across the world with one door 1.5 m wide: c = 1 needs 2 m.
    walls = [
        Polytope.from_box([9.0, 0.0, 0.0], [11.0, 9.0, 10.0], name="left"),
        Polytope.from_box([9.0, 10.5, 0.0], [11.0, 20.0, 10.0], name="right"),
    ]
    error = _no_route([[2.0, 10.0, 5.0], [18.0, 10.0, 5.0]], walls, 1.0)
    assert error.item == "leg 0->1"
    assert error.reason == "clearance-too-large"
    # The largest clearance that works, to 1 cm: 2c < 1.5 m.
    assert error.suggested_clearance == pytest.approx(0.74)
    route = plan_route([[2.0, 10.0, 5.0], [18.0, 10.0, 5.0]], walls, ENV, 0.74)
    assert float(route.leg_distance_m.min()) >= 0.74 - 1e-9
    with pytest.raises(NoRouteError):
        plan_route([[2.0, 10.0, 5.0], [18.0, 10.0, 5.0]], walls, ENV, 0.75)


def test_a_wall_across_the_whole_environment_is_no_route_not_a_recursion() -> None:
    """No clearance, however small, gets past a wall from floor to ceiling and side to side:
    the failure's own probes with smaller clearances must end too."""
    env = EnvironmentBox(np.array([0.0, 0, 0]), np.array([20.0, 10, 10]))
    wall = Polytope.from_box([8, -1, -1], [9, 11, 11], name="wall")
    with pytest.raises(NoRouteError) as caught:
        plan_route(np.array([[2.0, 5, 5], [15, 5, 5]]), [wall], env, 1.0)
    assert caught.value.reason == "waypoint-enclosed"
    assert caught.value.item in ("mission.waypoints.0", "mission.waypoints.1")


def test_an_environment_thinner_than_twice_the_clearance_is_refused() -> None:
    error = _no_route([[2.0, 10.0, 5.0], [18.0, 10.0, 5.0]], [], 5.0)
    assert error.item == "environment"
    assert error.reason == "clearance-too-large"


def test_malformed_input_is_a_config_error() -> None:
    with pytest.raises(ConfigError, match="clearance"):
        plan_route([[1.0, 1.0, 1.0], [2.0, 2.0, 2.0]], [], ENV, 0.0)
    with pytest.raises(ConfigError, match="at least 2 waypoints"):
        plan_route([[1.0, 1.0, 1.0]], [], ENV, 1.0)
