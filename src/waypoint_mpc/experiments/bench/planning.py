"""Benchmarks of the route planner (figures, never assertions).

Run: ``python -c "from waypoint_mpc.experiments.bench.planning import planning_benchmarks
as b; print(b())"``. Timings include nothing but :func:`plan_route` (the worlds are built
beforehand); the compiled kernels are loaded by one untimed warm-up call first.

- ``plan_s_15_obstacles``: median planning time [s] over random worlds of 15 obstacles
  (:func:`~waypoint_mpc.world.random_worlds.random_world`, 60 x 60 x 30 m, boxes, rotated
  boxes and hulls, 3-7 waypoints with at least one leg crossing an obstacle, c = 1 m).
- ``plan_s_1000_buildings``: planning time [s] of a 5-waypoint mission across a synthetic
  city (:func:`city`): 1,000 box buildings, 10 x 10 blocks of 10 on a 100 m grid
  (1 km x 1 km, 20 m streets, 2 m gaps between buildings), heights uniform 10-50 m, cruise
  altitude 30 m, so legs must pass around and over buildings; c = 1.5 m.
- ``plan_s_openings``: median of 3 planning times [s] of a wall across the whole flight
  volume with one 4 m x 4 m window framed by four boxes, off the line between the two
  waypoints (the second tier of nodes, ``planning.openings``), c = 1.13 m (3 m/s).
- ``openings_completeness``: the share of the ``OPENING_FAMILY`` (``opening_flights``) missions of
  :func:`~waypoint_mpc.world.opening_worlds.opening_mission` (windows, doors and slots from
  ``2c + 1 cm`` to ``5c`` wide, walls of 2 to 6 boxes, turned or not, one or two deep; a
  route keeping c exists in each by construction) that the planner finds a route for
  keeping c; ``openings_plan_s_max`` the slowest of them.
- ``openings_flown_*``: the same missions planned and flown on both plants
  (:mod:`~waypoint_mpc.experiments.bench.opening_flights`).
- ``path_length_ratio_vs_grid``: the largest ratio, over a few small worlds, of the
  planner's length to a grid-search optimum (26-connected Dijkstra on a 0.5 m grid of the
  points at exact distance >= c from every obstacle, then string-pulled with the same exact
  test); the goal is <= 1.05.
"""

from __future__ import annotations

import time
from typing import Any

import numpy as np
from numpy.typing import NDArray

from waypoint_mpc.experiments.bench.opening_flights import OPENING_FAMILY, opening_flight_benchmarks
from waypoint_mpc.planning import plan_route, segment_polytope_distance
from waypoint_mpc.world.environment import EnvironmentBox
from waypoint_mpc.world.polytope import Polytope
from waypoint_mpc.world.random_worlds import random_world

FloatArray = NDArray[np.float64]

CITY_WAYPOINTS = np.array(
    [[0.0, 0.0, 30.0], [400.0, 1000.0, 30.0], [700.0, 0.0, 30.0], [1000.0, 600.0, 30.0],
     [500.0, 500.0, 30.0]]
)  # fmt: skip
"""Street crossings at cruise altitude; every leg crosses several blocks."""


def city(seed: int = 0) -> tuple[list[Polytope], EnvironmentBox]:
    """The synthetic city of the module docstring: (buildings, environment)."""
    rng = np.random.Generator(np.random.PCG64(seed))
    buildings: list[Polytope] = []
    for bx in range(10):
        for by in range(10):
            x0, y0 = 100.0 * bx + 10.0, 100.0 * by + 10.0  # block [x0, x0 + 80]
            for i in range(5):
                for j in range(2):
                    lo = np.array([x0 + 16.0 * i + 1.0, y0 + 40.0 * j + 1.0, 0.0])
                    hi = np.array([lo[0] + 14.0, lo[1] + 38.0, rng.uniform(10.0, 50.0)])
                    buildings.append(Polytope.from_box(lo, hi, name=f"b{bx}-{by}-{i}{j}"))
    return buildings, EnvironmentBox(
        np.array([-30.0, -30.0, 0.0]), np.array([1030.0, 1030.0, 120.0])
    )


def _free_mask(
    points: FloatArray, obstacles: list[Polytope], clearance: float
) -> NDArray[np.bool_]:
    """Points at exact distance >= ``clearance`` from every obstacle. The largest face
    distance bounds the distance from below, so only points in the shell need the QP."""
    free = np.ones(points.shape[0], dtype=bool)
    for p in obstacles:
        bound = (points @ p.normals.T - p.offsets).max(axis=1)
        shell = np.nonzero(free & (bound < clearance))[0]
        free[shell] = p.distances(points[shell]) >= clearance
    return free


def grid_length(
    start: FloatArray,
    goal: FloatArray,
    obstacles: list[Polytope],
    environment: EnvironmentBox,
    clearance: float,
    step: float = 0.5,
) -> float:
    """Length [m] of a 26-connected grid search between ``start`` and ``goal`` (both on the
    grid's lattice) over the points at exact distance >= ``clearance`` from every obstacle
    and inside the environment shrunk by it, string-pulled with the exact segment test
    (``inf`` if the grid finds no path)."""
    from scipy.sparse import coo_matrix
    from scipy.sparse.csgraph import dijkstra

    lo = np.asarray(environment.lower) + clearance
    hi = np.asarray(environment.upper) - clearance
    origin = start - np.floor((start - lo) / step + 1e-9) * step
    shape = tuple(int(n) for n in np.floor((hi - origin) / step + 1e-9).astype(int) + 1)
    axes = [origin[i] + step * np.arange(shape[i]) for i in range(3)]
    grid = np.stack(np.meshgrid(*axes, indexing="ij"), axis=-1).reshape(-1, 3)
    free = _free_mask(grid, obstacles, clearance).reshape(shape)
    ids = np.arange(grid.shape[0]).reshape(shape)
    rows, cols, weights = [], [], []
    for off in [(dx, dy, dz) for dx in (0, 1) for dy in (-1, 0, 1) for dz in (-1, 0, 1)]:
        if off <= (0, 0, 0):
            continue  # each neighbour pair once
        src = tuple(slice(max(0, -d), shape[i] - max(0, d)) for i, d in enumerate(off))
        dst = tuple(slice(max(0, d), shape[i] - max(0, -d)) for i, d in enumerate(off))
        ok = free[src] & free[dst]
        rows.append(ids[src][ok])
        cols.append(ids[dst][ok])
        weights.append(np.full(int(ok.sum()), step * float(np.linalg.norm(off))))
    graph = coo_matrix(
        (np.concatenate(weights), (np.concatenate(rows), np.concatenate(cols))),
        shape=(grid.shape[0], grid.shape[0]),
    ).tocsr()

    def index(p: FloatArray) -> int:
        return int(ids[tuple(np.rint((p - origin) / step).astype(int))])

    s, g = index(start), index(goal)
    dist, pred = dijkstra(graph, directed=False, indices=s, return_predecessors=True)
    if not np.isfinite(dist[g]):
        return float("inf")
    path = [g]
    while path[-1] != s:
        path.append(int(pred[path[-1]]))
    pts = grid[path[::-1]]

    def clear(a: FloatArray, b: FloatArray) -> bool:
        return all(segment_polytope_distance(a, b, p).distance >= clearance for p in obstacles)

    pulled = [pts[0]]
    i = 0
    while i < len(pts) - 1:
        j = len(pts) - 1
        while j > i + 1 and not clear(pts[i], pts[j]):
            j -= 1
        pulled.append(pts[j])
        i = j
    return float(np.linalg.norm(np.diff(np.array(pulled), axis=0), axis=1).sum())


def window_wall_mission() -> tuple[FloatArray, list[Polytope], EnvironmentBox]:
    """The ``plan_s_openings`` mission: waypoints (2, 3), the wall's 4 boxes, the box."""
    environment = EnvironmentBox(np.array([-20.0, -20.0, 0.0]), np.array([20.0, 20.0, 20.0]))
    lo, hi = environment.lower, environment.upper
    x0, x1, z0, z1 = 3.0, 7.0, 2.0, 6.0  # the window
    wall = [
        Polytope.from_box([lo[0] - 1, -0.25, -1], [x0, 0.25, hi[2] + 1], name="left"),
        Polytope.from_box([x1, -0.25, -1], [hi[0] + 1, 0.25, hi[2] + 1], name="right"),
        Polytope.from_box([x0, -0.25, -1], [x1, 0.25, z0], name="below"),
        Polytope.from_box([x0, -0.25, z1], [x1, 0.25, hi[2] + 1], name="above"),
    ]
    return np.array([[-2.0, -8.0, 7.0], [9.0, 8.0, 3.0]]), wall, environment


def opening_benchmarks() -> dict[str, float]:
    """``plan_s_openings``, ``openings_completeness``, ``openings_plan_s_max``."""
    from waypoint_mpc.planning import NoRouteError
    from waypoint_mpc.world.opening_worlds import opening_mission

    waypoints, wall, environment = window_wall_mission()
    plan_route(waypoints, wall, environment, 1.13)  # warm-up
    times = []
    for _ in range(3):
        t0 = time.perf_counter()
        plan_route(waypoints, wall, environment, 1.13)
        times.append(time.perf_counter() - t0)
    found = 0
    slowest = 0.0
    for seed in range(OPENING_FAMILY):
        mission = opening_mission(seed)
        t0 = time.perf_counter()
        try:
            route = plan_route(
                mission.waypoints, mission.obstacles, mission.environment, mission.clearance,
                corridors=False,
            )  # fmt: skip
        except NoRouteError:
            continue
        finally:
            slowest = max(slowest, time.perf_counter() - t0)
        found += bool(float(route.leg_distance_m.min()) >= mission.clearance - 1e-9)
    return {
        "plan_s_openings": float(np.median(times)),
        "openings_completeness": found / OPENING_FAMILY,
        "openings_plan_s_max": slowest,
    }


def planning_benchmarks() -> dict[str, Any]:
    """The figures of the module docstring."""
    warm = random_world(0, n_obstacles=(15, 15))
    plan_route(warm.waypoints, warm.obstacles, warm.environment, 1.0)
    times = []
    for seed in range(1, 8):
        mission = random_world(seed, n_obstacles=(15, 15))
        t0 = time.perf_counter()
        plan_route(mission.waypoints, mission.obstacles, mission.environment, 1.0)
        times.append(time.perf_counter() - t0)
    buildings, environment = city()
    t0 = time.perf_counter()
    city_route = plan_route(CITY_WAYPOINTS, buildings, environment, 1.5)
    city_s = time.perf_counter() - t0
    ratios = []
    for seed in range(3):
        mission = random_world(
            100 + seed, size=(16.0, 16.0, 8.0), n_obstacles=(2, 4), n_waypoints=(2, 2),
            kinds=("box", "rotated_box"), margin=1.0, min_leg=10.0,
        )  # fmt: skip
        a = np.round(mission.waypoints[0] * 2.0) / 2.0
        b = np.round(mission.waypoints[1] * 2.0) / 2.0
        planned = plan_route(np.vstack([a, b]), mission.obstacles, mission.environment, 0.5)
        grid = grid_length(a, b, list(mission.obstacles), mission.environment, 0.5)
        ratios.append(planned.length_m / grid)
    return {
        "plan_s_15_obstacles": float(np.median(times)),
        "plan_s_1000_buildings": city_s,
        "city_route_length_m": city_route.length_m,
        "city_straight_length_m": float(
            np.linalg.norm(np.diff(CITY_WAYPOINTS, axis=0), axis=1).sum()
        ),
        "path_length_ratio_vs_grid": float(max(ratios)),
        **opening_benchmarks(),
        **opening_flight_benchmarks(),
    }
