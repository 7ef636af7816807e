"""Routes through openings framed by several obstacles (docs/planning.md, "Openings"):
windows of four boxes, doors on the ground, the gap under a bridge, a slot between walls
whose inflations overlap, turned walls, two openings one behind the other; checked against
the construction (every opening's free core is at least 1 cm wide) and against a grid
search over the exact free space written apart from the planner."""

from __future__ import annotations

import math
from typing import Any

import numpy as np
import pytest
from numpy.typing import NDArray
from scipy import ndimage

from waypoint_mpc import EnvironmentBox, Polytope
from waypoint_mpc.planning import NoRouteError, default_clearance, plan_route
from waypoint_mpc.world.opening_worlds import OPENING_ENVIRONMENT, opening_mission

FloatArray = NDArray[np.float64]
C = default_clearance(3.0)  # 1.13 m, the default at 3 m/s
ENV = EnvironmentBox(np.array([-20.0, -20.0, 0.0]), np.array([20.0, 20.0, 20.0]))


def window_wall(
    x0: float, x1: float, z0: float, z1: float, y0: float = -0.25, y1: float = 0.25
) -> list[Polytope]:
    """A wall across the whole of ENV, with the window [x0, x1] x [z0, z1], of four boxes."""
    lo, hi = ENV.lower, ENV.upper
    return [
        Polytope.from_box([lo[0] - 1, y0, lo[2] - 1], [x0, y1, hi[2] + 1], name="left"),
        Polytope.from_box([x1, y0, lo[2] - 1], [hi[0] + 1, y1, hi[2] + 1], name="right"),
        Polytope.from_box([x0, y0, lo[2] - 1], [x1, y1, z0], name="below"),
        Polytope.from_box([x0, y0, z1], [x1, y1, hi[2] + 1], name="above"),
    ]


def assert_route_keeps(route: Any, clearance: float) -> None:
    assert float(route.leg_distance_m.min()) >= clearance - 1e-9


START, GOAL = np.array([6.0, -10.0, 3.0]), np.array([-5.0, 10.0, 14.0])


@pytest.mark.parametrize("width", [4.0, 3.0, 2.5, 2.0 * C + 0.01])
def test_a_window_of_four_boxes_is_found_down_to_a_core_of_one_centimetre(width: float) -> None:
    # The case: refused before with "with c = 0.563 m a route ... exists".
    for centre_x, centre_z in ((0.0, 8.0), (5.0, 4.0), (-7.0, 12.0)):
        walls = window_wall(
            centre_x - width / 2, centre_x + width / 2, centre_z - width / 2, centre_z + width / 2
        )
        route = plan_route([START, GOAL], walls, ENV, C)
        assert_route_keeps(route, C)
        # The route crosses the wall's plane inside the window's free core.
        crossing = [
            a + (0.0 - a[1]) / (b[1] - a[1]) * (b - a)
            for a, b in zip(route.waypoints[:-1], route.waypoints[1:], strict=True)
            if (a[1] - 0.0) * (b[1] - 0.0) <= 0.0 and a[1] != b[1]
        ]
        assert len(crossing) == 1
        assert abs(crossing[0][0] - centre_x) <= width / 2 - C + 1e-6
        assert abs(crossing[0][2] - centre_z) <= width / 2 - C + 1e-6


def test_a_door_on_the_ground_is_found() -> None:
    route = plan_route([START, GOAL], door_case(), ENV, C)
    assert_route_keeps(route, C)


def test_the_gap_under_a_bridge_between_two_buildings_is_found() -> None:
    # Two buildings along the street, joined by a bridge that closes the street from
    # 2c + 2 cm above the ground upwards: the gap under it is the only way.
    route = plan_route([[1.0, -12.0, 5.0], [1.0, 12.0, 5.0]], bridge_case(), ENV, C)
    assert_route_keeps(route, C)


def test_a_slot_between_walls_whose_inflations_overlap_is_found() -> None:
    # Two thin walls 0.4 m apart (their inflations overlap between them), each with a
    # window; the windows overlap in 2.3 m x 2.3 m, a core of 4 cm.
    front = window_wall(-2.0, 1.0, 5.0, 8.0, -0.5, -0.3)
    back = window_wall(-1.3, 2.0, 5.7, 9.0, 0.1, 0.3)
    route = plan_route([START, GOAL], front + back, ENV, C)
    assert_route_keeps(route, C)


def test_two_turned_walls_one_behind_the_other_with_offset_openings_are_passed() -> None:
    found = [opening_mission(seed, walls=2, turned=True) for seed in range(4)]
    for mission in found:
        route = plan_route(
            mission.waypoints, mission.obstacles, mission.environment, mission.clearance,
            corridors=False,
        )  # fmt: skip
        assert_route_keeps(route, mission.clearance)


@pytest.mark.parametrize(("walls", "turned"), [(1, False), (1, True), (2, False), (2, True)])
def test_the_opening_family_always_has_a_route_that_keeps_c(walls: int, turned: bool) -> None:
    for seed in range(5):
        mission = opening_mission(100 + seed, walls=walls, turned=turned)
        assert mission.core_m >= 0.01 - 1e-9
        route = plan_route(
            mission.waypoints, mission.obstacles, mission.environment, mission.clearance,
            corridors=False,
        )  # fmt: skip
        assert_route_keeps(route, mission.clearance)


# --- the independent answer: a grid search over the exact free space ------------------


def _exact_distances(points: FloatArray, obstacle: Polytope) -> FloatArray:
    """Exact distances (n,) of ``points`` to a box or a turned box, from its three pairs of
    opposite faces (a box's distance is the norm of its per-axis excesses)."""
    normals = np.asarray(obstacle.normals)
    offsets = np.asarray(obstacle.offsets)
    assert normals.shape[0] == 6, "the oracle knows boxes and turned boxes only"
    excess = np.zeros((points.shape[0], 3))
    used: set[int] = set()
    axis = 0
    for i in range(6):
        if i in used:
            continue
        j = next(
            k for k in range(6) if k not in used and k != i and normals[k] @ normals[i] < -0.999
        )
        used |= {i, j}
        assert all(abs(float(normals[i] @ normals[m])) < 1e-9 for m in range(6) if m not in (i, j))
        excess[:, axis] = np.maximum(
            np.maximum(points @ normals[i] - offsets[i], points @ normals[j] - offsets[j]), 0.0
        )
        axis += 1
    return np.asarray(np.linalg.norm(excess, axis=1))


def grid_finds_a_path(
    start: FloatArray,
    goal: FloatArray,
    obstacles: tuple[Polytope, ...],
    environment: EnvironmentBox,
    clearance: float,
    step: float,
) -> bool:
    """Are the grid points nearest ``start`` and ``goal`` joined through 26-neighbour grid
    moves over points at exact distance >= clearance + step from every obstacle and from
    the box's faces? Such a chain is a path keeping > clearance: every point of a move
    (at most step sqrt(3) long) lies within step sqrt(3) / 2 of a grid point."""
    lower, upper = np.asarray(environment.lower), np.asarray(environment.upper)
    axes = [np.arange(lower[d], upper[d] + 0.5 * step, step) for d in range(3)]
    mesh = np.stack(np.meshgrid(*axes, indexing="ij"), axis=-1)
    points = mesh.reshape(-1, 3)
    need = clearance + step
    free = np.all(points >= lower + need, axis=1) & np.all(points <= upper - need, axis=1)
    for obstacle in obstacles:
        free &= _exact_distances(points, obstacle) >= need
    labels, _ = ndimage.label(free.reshape(mesh.shape[:3]), structure=np.ones((3, 3, 3)))

    def cell(p: FloatArray) -> tuple[int, ...]:
        return tuple(round((p[d] - lower[d]) / step) for d in range(3))

    a, b = labels[cell(start)], labels[cell(goal)]
    return bool(a != 0 and a == b)


@pytest.mark.parametrize("seed", range(8))
def test_where_the_grid_finds_a_path_with_c_plus_its_step_the_planner_finds_one(seed: int) -> None:
    # Wider openings (up to 5c) leave the 0.25 m grid room; narrow ones it cannot see, and
    # the construction answers for them (the family test above).
    mission = opening_mission(200 + seed)
    step = 0.25
    for w in mission.waypoints:
        snapped = OPENING_ENVIRONMENT.lower + step * np.round(
            (w - OPENING_ENVIRONMENT.lower) / step
        )
        assert np.linalg.norm(snapped - w) <= step * math.sqrt(3.0) / 2 + 1e-12
    grid = grid_finds_a_path(
        mission.waypoints[0], mission.waypoints[1], mission.obstacles, mission.environment,
        mission.clearance, step,
    )  # fmt: skip
    try:
        route = plan_route(
            mission.waypoints, mission.obstacles, mission.environment, mission.clearance,
            corridors=False,
        )  # fmt: skip
    except NoRouteError:
        assert not grid, "the grid found a path the planner missed"
        return
    assert_route_keeps(route, mission.clearance)


def test_the_grid_oracle_sees_a_wide_window_and_no_way_through_a_narrow_one() -> None:
    # The oracle itself, against the construction: a 4 m window leaves a 1.74 m core (the
    # 0.25 m grid needs 2 (c + step) = 2.76 m); a 2.2 m window has none.
    step = 0.25
    wide = tuple(window_wall(-2.0, 2.0, 6.0, 10.0))
    narrow = tuple(window_wall(-1.1, 1.1, 6.9, 9.1))
    assert grid_finds_a_path(START, GOAL, wide, ENV, C, step)
    assert not grid_finds_a_path(START, GOAL, narrow, ENV, C, step)


# --- refusals: the largest clearance that works ----------------------------------------


def test_a_refusal_suggests_the_largest_clearance_that_works_to_one_centimetre() -> None:
    width = 1.99  # a window too narrow for c = 1.13: works up to c = 0.995 m
    walls = window_wall(-1.0, 0.99, 7.0, 9.5)
    with pytest.raises(NoRouteError) as caught:
        plan_route([START, GOAL], walls, ENV, C)
    error = caught.value
    assert error.reason == "clearance-too-large" and error.item == "leg 0->1"
    suggested = error.suggested_clearance
    assert suggested is not None
    assert f"the largest clearance that works is c = {suggested:.4g} m" in error.detail
    assert suggested == pytest.approx(0.99)  # 2c <= 1.99 m, on the centimetre lattice
    assert_route_keeps(plan_route([START, GOAL], walls, ENV, suggested), suggested)
    with pytest.raises(NoRouteError):
        plan_route([START, GOAL], walls, ENV, suggested + 0.01)
    assert width - 2 * suggested > 0.0


# --- flights -------------------------------------------------------------------------


def door_case() -> list[Polytope]:
    lo, hi = ENV.lower, ENV.upper
    width = 2.0 * C + 0.05
    return [
        Polytope.from_box([lo[0] - 1, -0.4, -1], [3.0, 0.4, hi[2] + 1], name="left"),
        Polytope.from_box([3.0 + width, -0.4, -1], [hi[0] + 1, 0.4, hi[2] + 1], name="right"),
        Polytope.from_box([3.0, -0.4, 2.0 * C + 0.05], [3.0 + width, 0.4, hi[2] + 1], name="top"),
    ]


def bridge_case() -> list[Polytope]:
    lo, hi = ENV.lower, ENV.upper
    gap = 2.0 * C + 0.02
    return [
        Polytope.from_box([lo[0] - 1, -3, -1], [0.0, 3, hi[2] + 1], name="west"),
        Polytope.from_box([gap, -3, -1], [hi[0] + 1, 3, hi[2] + 1], name="east"),
        Polytope.from_box([-1.0, -1, 2.0 * C + 0.02], [gap + 1.0, 1, hi[2] + 1], name="bridge"),
    ]


def flight_case(kind: str) -> tuple[FloatArray, list[Polytope], EnvironmentBox]:
    """One case of each kind the tests above plan: waypoints, obstacles, box."""
    ends = np.vstack([START, GOAL])
    if kind == "window":  # the issue's 4 m x 4 m window, off the waypoints' line
        return np.array([[-2.0, -8.0, 7.0], [9.0, 8.0, 3.0]]), window_wall(3, 7, 2, 6), ENV
    if kind == "window-2c+1cm":
        w = 2.0 * C + 0.01
        return ends, window_wall(-w / 2, w / 2, 8.0 - w / 2, 8.0 + w / 2), ENV
    if kind == "door":
        return ends, door_case(), ENV
    if kind == "bridge-gap":
        return np.array([[1.0, -12.0, 5.0], [1.0, 12.0, 5.0]]), bridge_case(), ENV
    if kind == "overlapping-slot":
        front = window_wall(-2.0, 1.0, 5.0, 8.0, -0.5, -0.3)
        return ends, front + window_wall(-1.3, 2.0, 5.7, 9.0, 0.1, 0.3), ENV
    # "turned-wall": one turned wall; "two-walls-offset": two walls, openings offset.
    turned = kind == "turned-wall"
    mission = opening_mission(0, walls=1 if turned else 2, turned=turned)
    return mission.waypoints, list(mission.obstacles), mission.environment


FLIGHT_KINDS = (
    "window", "window-2c+1cm", "door", "bridge-gap", "overlapping-slot", "turned-wall",
    "two-walls-offset",
)  # fmt: skip


def fly(kind: str, plant: str) -> None:
    from waypoint_mpc.evaluation.runs import run_scenario
    from waypoint_mpc.experiments.bench.opening_flights import opening_scenario

    waypoints, obstacles, environment = flight_case(kind)
    outcome = run_scenario(opening_scenario(kind, plant, waypoints, obstacles, environment, C))
    s = outcome.summary
    assert s.planning is not None and s.planning.via_points >= 1
    assert s.passed, s.verdict_message
    assert not s.collided and s.min_clearance_m is not None and s.min_clearance_m > 0.0


@pytest.mark.parametrize("kind", FLIGHT_KINDS)
def test_the_point_mass_flies_each_kind_of_opening_clean(kind: str) -> None:
    fly(kind, "point-mass")


@pytest.mark.slow
@pytest.mark.parametrize("kind", FLIGHT_KINDS)
def test_the_quadrotor_flies_each_kind_of_opening_clean(kind: str) -> None:
    fly(kind, "quadrotor")


def test_a_box_thinner_than_2c_suggests_the_largest_clearance_that_works() -> None:
    # A box 3 m tall refuses c = 1.6 m outright (2c > 3 m); a slot 2.15 m wide through a
    # wall across it narrows the way further: 2c < 2.15 m holds up to c = 1.07 m.
    box = EnvironmentBox(np.array([-20.0, -20.0, 0.0]), np.array([20.0, 20.0, 3.0]))
    wall = [
        Polytope.from_box([-21.0, -0.3, -1.0], [0.0, 0.3, 4.0], name="left"),
        Polytope.from_box([2.15, -0.3, -1.0], [21.0, 0.3, 4.0], name="right"),
    ]
    ends = [[5.0, -10.0, 1.5], [-4.0, 10.0, 1.5]]
    with pytest.raises(NoRouteError) as caught:
        plan_route(ends, wall, box, 1.6)
    error = caught.value
    assert error.item == "environment" and error.reason == "clearance-too-large"
    assert error.suggested_clearance == pytest.approx(1.07)
    assert "3 m across on z" in error.detail
    assert "the largest clearance that works is c = 1.07 m (to 1 cm)" in error.detail
    assert_route_keeps(plan_route(ends, wall, box, 1.07), 1.07)
    with pytest.raises(NoRouteError):
        plan_route(ends, wall, box, 1.08)
    # Without the wall only the box limits: c < 1.5 m, so 1.49 m on the lattice.
    with pytest.raises(NoRouteError) as caught:
        plan_route(ends, [], box, 1.6)
    assert caught.value.suggested_clearance == pytest.approx(1.49)
    plan_route(ends, [], box, 1.49)
    with pytest.raises(NoRouteError, match="3 m across on z"):
        plan_route(ends, [], box, 1.5)
    # A wall with no way through: no clearance works, and the message says so.
    closed = [Polytope.from_box([-21.0, -0.3, -1.0], [21.0, 0.3, 4.0], name="closed")]
    with pytest.raises(NoRouteError) as caught:
        plan_route(ends, closed, box, 1.6)
    assert caught.value.suggested_clearance is None
    assert "no clearance of 1 cm or more works; use one below 1.5 m" in caught.value.detail
    assert "even c = 1 cm fails at mission.waypoints.0: waypoint-enclosed" in caught.value.detail
    # Another cause than the clearance: the refusal names it (here a waypoint outside).
    outside = [[5.0, -10.0, 1.5], [-4.0, 30.0, 1.5]]
    with pytest.raises(NoRouteError) as caught:
        plan_route(outside, [], box, 1.6)
    assert caught.value.suggested_clearance is None
    assert "even c = 1 cm fails at mission.waypoints.1: waypoint-outside-environment: " in (
        caught.value.detail
    )


def test_a_window_that_is_a_shortcut_past_a_way_round_is_taken() -> None:
    # The wall leaves a way round at x > 16 m (free core 17.13 to 18.87 m); the first tier
    # finds it, and the opening nodes give the shorter route through the 4 m window.
    lo, hi = ENV.lower, ENV.upper
    walls = [
        Polytope.from_box([lo[0] - 1, -0.25, -1], [-2, 0.25, hi[2] + 1], name="left"),
        Polytope.from_box([2, -0.25, -1], [16, 0.25, hi[2] + 1], name="right"),
        Polytope.from_box([-2, -0.25, -1], [2, 0.25, 6], name="below"),
        Polytope.from_box([-2, -0.25, 10], [2, 0.25, hi[2] + 1], name="above"),
    ]
    start, goal = np.array([8.0, -10.0, 3.0]), np.array([4.0, 10.0, 14.0])
    route = plan_route([start, goal], walls, ENV, C)
    assert_route_keeps(route, C)
    # Any way round passes the wall's plane at x >= 16 m: no shorter than the best such
    # broken line (closed form per z, minimised over a fine z grid).
    z = np.linspace(0.0, 20.0, 20001)
    round_m = np.min(np.hypot(np.hypot(16 - start[0], start[1]), z - start[2]) + np.hypot(
        np.hypot(16 - goal[0], goal[1]), z - goal[2]
    ))  # fmt: skip
    assert route.length_m < round_m
    crossing = [
        a + (0.0 - a[1]) / (b[1] - a[1]) * (b - a)
        for a, b in zip(route.waypoints[:-1], route.waypoints[1:], strict=True)
        if a[1] * b[1] <= 0.0 and a[1] != b[1]
    ]
    assert len(crossing) == 1 and abs(crossing[0][0]) <= 2.0 - C + 1e-6
