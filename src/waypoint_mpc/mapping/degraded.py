"""A wrong map made from the true world (``map.missing_fraction``, ``map.displaced_fraction``,
docs/unknown.md §4): what a year-old building map looks like for a sweep, without writing
``map.known_obstacles`` by hand.

From the true obstacles, a seeded draw removes ``missing`` of them (rounded to the nearest
count) and moves another ``displaced`` of them ``displacement_m`` horizontally in a random
direction; the rest are shown as they are. The vehicle flies the result as its map before
take-off (``map.mode: partial``) while the true world stays ``obstacles``.
"""

from __future__ import annotations

import math

import numpy as np

from waypoint_mpc.world.obstacle_set import ObstacleSet
from waypoint_mpc.world.polytope import Polytope


def degraded_map(
    world: ObstacleSet,
    missing: float,
    displaced: float,
    displacement_m: float,
    seed: int,
) -> ObstacleSet:
    """``world`` with ``missing n`` obstacles left out and ``displaced n`` (rounded half up)
    others moved ``displacement_m`` [m] horizontally (module docstring), in index order."""
    n = len(world)
    rng = np.random.default_rng(seed)
    order = rng.permutation(n)
    n_missing = math.floor(missing * n + 0.5)  # half up: 10 % of 5 is 1
    n_displaced = min(math.floor(displaced * n + 0.5), n - n_missing)
    gone = set(order[:n_missing].tolist())
    moved = set(order[n_missing : n_missing + n_displaced].tolist())
    headings = rng.uniform(0.0, 2.0 * math.pi, n)
    out: list[Polytope] = []
    for k in range(n):
        if k in gone:
            continue
        p = world[k]
        if k in moved:
            shift = displacement_m * np.array([math.cos(headings[k]), math.sin(headings[k]), 0.0])
            p = Polytope.from_halfspaces(p.normals, p.offsets + p.normals @ shift, name=p.name)
        out.append(p)
    return ObstacleSet.from_polytopes(out)
