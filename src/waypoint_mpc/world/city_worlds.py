"""Seeded synthetic cities: thousands of buildings for benchmarks and scale tests.

:func:`city_world` draws, from ``numpy.random.Generator(PCG64(seed))`` and in this order:

1. **Boxes** (``n_boxes``): footprint sides uniform in ``[4, 12]`` m, height uniform in
   ``[5, 0.9 Z]``, standing on the ground, the footprint's centre uniform over the ground.
2. **General polytopes** (``n_polytopes``): boxes of the same size distribution turned by a
   yaw uniform in ``[0, pi)`` about their vertical axis (the convex hull of the 8 turned
   corners, so not axis-aligned: general H-form faces), standing on the ground.
3. Every building whose footprint comes within :data:`WAYPOINT_CLEARANCE` of a waypoint's
   horizontal position is removed (so waypoints are free and every building stays put
   whatever the others are); boxes keep their order, then polytopes.

The environment is ``[0, X] x [0, Y] x [0, Z]`` (default 1,000 x 1,000 x 50 m) and the mission
:data:`CITY_WAYPOINTS` crosses it at 20 m (about 1.2 km in three legs). Same arguments, same
world, bit for bit.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from waypoint_mpc.world.environment import EnvironmentBox
from waypoint_mpc.world.obstacle_set import ObstacleSet
from waypoint_mpc.world.polytope import Polytope

FloatArray = NDArray[np.float64]

CITY_WAYPOINTS = np.array(
    [[100.0, 100.0, 20.0], [500.0, 400.0, 20.0], [900.0, 300.0, 20.0], [800.0, 600.0, 20.0]]
)
"""The mission across the default 1 km city, at 20 m (legs of 500, 412 and 316 m)."""

WAYPOINT_CLEARANCE = 15.0
"""[m] no building's footprint comes this close (horizontally) to a waypoint."""


@dataclass(frozen=True, slots=True, eq=False)
class CityWorld:
    """A synthetic city: its buildings, flight volume and a mission across it."""

    obstacles: ObstacleSet
    environment: EnvironmentBox
    waypoints: FloatArray


def _footprints(
    rng: np.random.Generator, n: int, size: FloatArray
) -> tuple[FloatArray, FloatArray, FloatArray]:
    """Centres (n, 2), half sides (n, 2) and heights (n,) of ``n`` buildings."""
    half = rng.uniform(2.0, 6.0, size=(n, 2))
    centre = rng.uniform(0.0, 1.0, size=(n, 2)) * size[:2]
    height = rng.uniform(5.0, 0.9 * size[2], size=n)
    return centre, half, height


def _far_from(
    centre: FloatArray, radius: FloatArray, waypoints: FloatArray, clearance: float
) -> NDArray[np.bool_]:
    """Which footprints (centre, bounding radius) keep ``clearance`` from every waypoint."""
    gaps = np.linalg.norm(centre[:, None, :] - waypoints[None, :, :2], axis=2)
    return np.all(gaps - radius[:, None] >= clearance, axis=1)


def city_world(
    n_boxes: int,
    n_polytopes: int = 0,
    seed: int = 0,
    size: tuple[float, float, float] = (1000.0, 1000.0, 50.0),
    waypoints: FloatArray = CITY_WAYPOINTS,
) -> CityWorld:
    """A city of up to ``n_boxes`` axis-aligned and ``n_polytopes`` turned buildings (fewer
    by those removed near the waypoints); see the module docstring."""
    rng = np.random.Generator(np.random.PCG64(seed))
    extent = np.asarray(size, dtype=float)
    wp = np.asarray(waypoints, dtype=float)
    centre, half, height = _footprints(rng, n_boxes, extent)
    keep = _far_from(centre, np.linalg.norm(half, axis=1), wp, WAYPOINT_CLEARANCE)
    centre, half, height = centre[keep], half[keep], height[keep]
    lower = np.column_stack([centre - half, np.zeros(len(height))])
    upper = np.column_stack([centre + half, height])
    boxes = ObstacleSet.from_boxes(
        lower, upper, names=[f"building-{k}" for k in range(len(height))]
    )
    centre, half, height = _footprints(rng, n_polytopes, extent)
    yaw = rng.uniform(0.0, np.pi, size=n_polytopes)
    keep = _far_from(centre, np.linalg.norm(half, axis=1), wp, WAYPOINT_CLEARANCE)
    turned: list[Polytope] = []
    signs = np.array([[sx, sy] for sx in (-1.0, 1.0) for sy in (-1.0, 1.0)])
    for k in np.flatnonzero(keep).tolist():
        c, s = np.cos(yaw[k]), np.sin(yaw[k])
        corners = (signs * half[k]) @ np.array([[c, s], [-s, c]]) + centre[k]
        points = np.vstack(
            [
                np.column_stack([corners, np.zeros(4)]),
                np.column_stack([corners, np.full(4, height[k])]),
            ]
        )
        turned.append(Polytope.from_vertices(points, name=f"tower-{len(turned)}"))
    obstacles = ObstacleSet.concatenate([boxes, ObstacleSet.from_polytopes(turned)])
    return CityWorld(obstacles, EnvironmentBox(np.zeros(3), extent), wp.copy())
