"""Near-optimality against a second method: a fine 3-D grid search.

The grid method shares no code with the planner: the free space is the set of grid points
at exact distance >= c from every (axis-aligned box) obstacle, in closed form, inside the
environment shrunk by c; a 26-connected Dijkstra (scipy's csgraph) finds the grid path, which
is then string-pulled: a point is skipped when the straight segment past it keeps distance
>= c at samples every 2 cm. The grid's answer is therefore a slightly optimistic estimate of
the true optimum in the exact free space (rounded corners), which the planner's polyhedral
inflation can only approach from above.
"""

from __future__ import annotations

import numpy as np
import pytest
from scipy.sparse import coo_matrix
from scipy.sparse.csgraph import dijkstra

from waypoint_mpc.planning import plan_route
from waypoint_mpc.world.environment import EnvironmentBox
from waypoint_mpc.world.polytope import Polytope
from waypoint_mpc.world.random_worlds import random_world

STEP = 0.5
CLEARANCE = 0.5


def _box_distances(points: np.ndarray, boxes: list[Polytope]) -> np.ndarray:
    out = np.full(points.shape[0], np.inf)
    for box in boxes:
        assert box.box_bounds is not None
        lo, hi = box.box_bounds
        gap = np.maximum(np.maximum(lo - points, points - hi), 0.0)
        out = np.minimum(out, np.linalg.norm(gap, axis=1))
    return out


def grid_length(
    start: np.ndarray, goal: np.ndarray, boxes: list[Polytope], env: EnvironmentBox, c: float
) -> float:
    lo = env.lower + c
    hi = env.upper - c
    origin = start - np.floor((start - lo) / STEP + 1e-9) * STEP
    shape = np.floor((hi - origin) / STEP + 1e-9).astype(int) + 1
    axes = [origin[i] + STEP * np.arange(shape[i]) for i in range(3)]
    grid = np.stack(np.meshgrid(*axes, indexing="ij"), axis=-1).reshape(-1, 3)
    free = (_box_distances(grid, boxes) >= c).reshape(tuple(shape))
    ids = np.arange(grid.shape[0]).reshape(tuple(shape))
    rows, cols, weights = [], [], []
    for dx in (0, 1):
        for dy in (-1, 0, 1):
            for dz in (-1, 0, 1):
                if (dx, dy, dz) <= (0, 0, 0):
                    continue  # each undirected neighbour pair once
                src = [slice(max(0, -d), shape[i] - max(0, d)) for i, d in enumerate((dx, dy, dz))]
                dst = [
                    slice(max(0, d), shape[i] - max(0, -d) if d < 0 else shape[i])
                    for i, d in enumerate((dx, dy, dz))
                ]
                a = ids[tuple(src)]
                b = ids[tuple(dst)]
                ok = free[tuple(src)] & free[tuple(dst)]
                rows.append(a[ok])
                cols.append(b[ok])
                weights.append(np.full(int(ok.sum()), STEP * np.sqrt(dx * dx + dy * dy + dz * dz)))
    r = np.concatenate(rows)
    q = np.concatenate(cols)
    w = np.concatenate(weights)
    graph = coo_matrix((w, (r, q)), shape=(grid.shape[0],) * 2).tocsr()
    index = lambda p: int(ids[tuple(np.rint((p - origin) / STEP).astype(int))])  # noqa: E731
    s, g = index(start), index(goal)
    dist, pred = dijkstra(graph, directed=False, indices=s, return_predecessors=True)
    assert np.isfinite(dist[g]), "the grid finds no path"
    path = [g]
    while path[-1] != s:
        path.append(int(pred[path[-1]]))
    pts = grid[path[::-1]]

    def clear(a: np.ndarray, b: np.ndarray) -> bool:
        n = max(2, int(np.linalg.norm(b - a) / 0.02) + 1)
        samples = a + np.linspace(0.0, 1.0, n)[:, None] * (b - a)
        return bool(_box_distances(samples, boxes).min() >= c)

    pulled = [pts[0]]
    i = 0
    while i < len(pts) - 1:
        j = len(pts) - 1
        while j > i + 1 and not clear(pts[i], pts[j]):
            j -= 1
        pulled.append(pts[j])
        i = j
    return float(np.linalg.norm(np.diff(np.array(pulled), axis=0), axis=1).sum())


@pytest.mark.parametrize("seed", [11, 12, 13, 14, 15])
def test_planner_is_within_5_percent_of_a_fine_grid_search(seed: int) -> None:
    mission = random_world(
        seed, size=(16.0, 16.0, 8.0), n_obstacles=(2, 5), kinds=("box",), n_waypoints=(2, 2),
        margin=1.0, min_leg=10.0,
    )  # fmt: skip
    # Both ends on the grid's lattice (the world's corner is a lattice point).
    a = np.round(mission.waypoints[0] / STEP) * STEP
    b = np.round(mission.waypoints[1] / STEP) * STEP
    boxes = list(mission.obstacles)
    assert _box_distances(np.vstack([a, b]), boxes).min() >= CLEARANCE
    route = plan_route(np.vstack([a, b]), boxes, mission.environment, CLEARANCE)
    grid = grid_length(a, b, boxes, mission.environment, CLEARANCE)
    print(f"seed {seed}: planner {route.length_m:.3f} m, grid {grid:.3f} m, "
          f"ratio {route.length_m / grid:.4f}")  # fmt: skip
    assert route.length_m <= 1.05 * grid
