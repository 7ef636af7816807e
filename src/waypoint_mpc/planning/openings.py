"""Graph nodes inside openings framed by several obstacles (docs/planning.md, "Openings").

The nodes of :meth:`Scene.nodes_of <waypoint_mpc.planning.scene.Scene.nodes_of>` lie on
the node polytope ``Q_k = I_{c+delta}(P_k) ∩ E_{c+delta}`` of one obstacle at a time: its
vertices, the points where its edges enter another inflation, and a few samples. Inside a
window framed by four boxes no such node need lie in the window's free core: the frame's
edges run across the wall outside the neighbours' inflations, so they are not cut there,
and their samples (spacing ``max(2c, 2 m)``) miss a core narrower than that.

**The rule.** For every pair of obstacles ``j < k`` whose node polytopes meet, the pair
polytope ``Q_j ∩ Q_k`` contributes its vertices and the points where its edges enter or
leave a third inflation (with the samples of ``Scene.edge_nodes``, compiled), keeping only
the points outside the interior of every inflation ``I_c``. A corner of a free passage's
cross-section lies where two inflated boundaries meet (two obstacles, or one obstacle and
the shrunk environment box, which ``Q`` already includes): on an edge of a pair polytope
lying on both boundaries, which runs through the passage, so its ends (the corner at the
front and at the back of the wall) are nodes, and the segment between them lies on the
edge, at distance ``c + delta`` from both obstacles. A passage bent by a third obstacle
is cut on that edge where the third inflation begins. Two boxes meet in a box (closed
form); general polytopes in a small convex hull.

These nodes are a second tier: the planner adds them when the graph of the first tier
(all obstacles, every node) has no path, and to look for a shortcut on a leg whose
first-tier route is longer than ``1 / (1 - SHORTCUT_GAIN)`` times its straight line
(``planner.SHORTCUT_GAIN``), taking it only when it is shorter by more than that share;
so a pair polytope is computed only for a leg that fails or detours, and every other
route is unchanged bit for bit.
"""

from __future__ import annotations

import numpy as np
from numpy.typing import NDArray

from waypoint_mpc.planning.geometry import inflation_planes, polytope_edges
from waypoint_mpc.planning.scene import NODE_OFFSET, Scene
from waypoint_mpc.world.halfspaces import halfspace_vertices

FloatArray = NDArray[np.float64]
IntArray = NDArray[np.int64]

_BOX_EDGES = np.array(
    [[0, 1], [2, 3], [4, 5], [6, 7], [0, 2], [1, 3], [4, 6], [5, 7], [0, 4], [1, 5], [2, 6],
     [3, 7]],
    dtype=np.int64,
)  # fmt: skip
"""The 12 edges of a box as pairs of corner indices ``4 i_z + 2 i_y + i_x``."""

_CORNER_BITS = np.array([[k & 1, k & 2, k & 4] for k in range(8)], dtype=bool)


def _node_halfspaces(scene: Scene, k: int) -> tuple[FloatArray, FloatArray]:
    """``Q_k`` as ``{x : A x <= b}`` (unit rows): obstacle ``k``'s support planes offset by
    ``c + delta``, and the environment box shrunk by as much."""
    r = scene.clearance + NODE_OFFSET
    planes = inflation_planes(scene.obstacles[k], scene.clearance)
    A, h = planes.A, planes.b
    eye = np.eye(3)
    return (
        np.vstack([A, eye, -eye]),
        np.concatenate([h + r, scene.env_upper - r, -(scene.env_lower + r)]),
    )


def _box_q(scene: Scene, k: int) -> tuple[FloatArray, FloatArray]:
    """``Q_k`` of a box obstacle as its lower and upper corners [m] (3,), (3,)."""
    r = scene.clearance + NODE_OFFSET
    lower = np.maximum(scene.obstacles.lower[k] - r, scene.env_lower + r)
    upper = np.minimum(scene.obstacles.upper[k] + r, scene.env_upper - r)
    return lower, upper


def pair_polytope(scene: Scene, j: int, k: int) -> tuple[FloatArray, IntArray] | None:
    """``Q_j ∩ Q_k``: its vertices [m] (n, 3) and edges (vertex index pairs, (m, 2)), or
    None when it has no interior (the two inflations do not overlap there)."""
    if scene.obstacles.is_box[j] and scene.obstacles.is_box[k]:
        lo_j, hi_j = _box_q(scene, j)
        lo_k, hi_k = _box_q(scene, k)
        lower, upper = np.maximum(lo_j, lo_k), np.minimum(hi_j, hi_k)
        if np.any(upper <= lower):
            return None
        return np.where(_CORNER_BITS, upper, lower), _BOX_EDGES.copy()
    A_j, b_j = _node_halfspaces(scene, j)
    A_k, b_k = _node_halfspaces(scene, k)
    A = np.vstack([A_j, A_k])
    b = np.concatenate([b_j, b_k])
    vertices = halfspace_vertices(A, b)
    if vertices is None:
        return None
    return vertices, polytope_edges(vertices, A, b)


def opening_nodes(scene: Scene, candidates: IntArray) -> FloatArray:
    """The second-tier nodes (module docstring) of the obstacles ``candidates`` [m] (n, 3):
    the kept vertices and edge points of every pair polytope among them, in a fixed order
    (pairs by ascending ``j``, then ``k``), without duplicates."""
    chunks: list[FloatArray] = []
    candidate_set = {int(k) for k in candidates.tolist()}
    for j in sorted(candidate_set):
        q = scene.node_polytope(j)
        if q is None:
            continue
        vertices_j = q[0]
        near = scene.near_box(vertices_j.min(axis=0), vertices_j.max(axis=0))
        for k in near.tolist():
            if k <= j or k not in candidate_set:
                continue
            pair = pair_polytope(scene, j, k)
            if pair is None:
                continue
            vertices, edge_ends = pair
            neighbours = scene.near_box(vertices.min(axis=0), vertices.max(axis=0))
            boxes = bool(scene.obstacles.is_box[j] and scene.obstacles.is_box[k])
            along, _ = scene.edge_nodes(vertices, edge_ends, neighbours, axis_aligned=boxes)
            points = np.vstack([vertices, along]) if along.shape[0] else vertices
            inside = scene.blocked_points(points, neighbours)
            env_ok = np.all(points >= scene.env_lower + scene.clearance, axis=1) & np.all(
                points <= scene.env_upper - scene.clearance, axis=1
            )
            kept = points[~inside & env_ok]
            if kept.shape[0]:
                chunks.append(kept)
    if not chunks:
        return np.zeros((0, 3))
    every = np.vstack(chunks)
    _, first = np.unique(every, axis=0, return_index=True)
    return np.ascontiguousarray(every[np.sort(first)])
