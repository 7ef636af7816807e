"""The obstacles as the planner sees them: inflated, stacked, indexed, with graph nodes.

:class:`Scene` holds, for one clearance ``c``:

- every obstacle's support planes ``(A, h)`` (:func:`geometry.inflation_planes`) stacked
  into one H-form for the compiled tests (:mod:`kernels`), with the bounding box of each
  obstacle inflated by ``c``;
- an index of those boxes sorted by their lower x corner, so "which obstacles can this box
  touch?" costs a binary search and one vectorised test over a slice, not a scan of all;
- the segment tests: conservative (misses the interior of every ``I_c``, compiled) and
  exact (the conservative test first, then the exact segment-to-polytope distance of
  :func:`geometry.segment_polytope_distance` for each obstacle it flags);
- the visibility-graph nodes of each obstacle, built on first use (:meth:`Scene.nodes_of`):
  the vertices of ``Q = I_{c+delta} ∩ E_{c+delta}`` (the obstacle inflated by ``c`` plus a
  tiny ``delta``, cut to the environment shrunk by as much, so that vertical edges of
  buildings end where the flyable volume begins), the points where an edge of ``Q`` enters
  or leaves another inflated obstacle, and a few samples along every edge, keeping only the
  points outside every other inflated obstacle. ``delta`` keeps nodes strictly outside
  ``I_c``, so that a segment between two nodes on one face never grazes that face.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from waypoint_mpc.planning import kernels
from waypoint_mpc.planning.geometry import (
    halfspace_vertices,
    inflation_planes,
    obstacle_edges,
    polytope_edges,
    segment_polytope_distance,
)
from waypoint_mpc.world.environment import EnvironmentBox
from waypoint_mpc.world.polytope import Polytope

FloatArray = NDArray[np.float64]
IntArray = NDArray[np.int64]

NODE_OFFSET = 1e-6
"""[m] ``delta``: nodes lie this far outside the inflated obstacles and the shrunk box."""

_BOX_PAD = 1e-9
"""[m] bounding boxes are padded by this, so rounding never rejects a true contact."""

_BOX_EDGES = np.array(
    [[0, 1], [2, 3], [4, 5], [6, 7], [0, 2], [1, 3], [4, 6], [5, 7], [0, 4], [1, 5], [2, 6],
     [3, 7]],
    dtype=np.int64,
)  # fmt: skip
"""The 12 edges of a box as pairs of :func:`_box_corners` indices (x, then y, then z)."""


def _box_corners(lo: FloatArray, hi: FloatArray) -> FloatArray:
    """The 8 corners, index ``4 i_z + 2 i_y + i_x`` (bits pick lo/hi per axis)."""
    out = np.empty((8, 3))
    for k in range(8):
        out[k] = [hi[0] if k & 1 else lo[0], hi[1] if k & 2 else lo[1], hi[2] if k & 4 else lo[2]]
    return out


@dataclass(frozen=True, slots=True)
class ObstacleNodes:
    """The graph nodes one obstacle contributes, and the edges they slide on.

    Attributes:
        points: node positions [m] (n, 3).
        edge: per node, the row of ``edge_ends`` it lies on, -1 for a vertex.
        vertex: per node, the row of ``vertices`` it is, -1 for an edge point.
        vertices: the vertices of ``Q`` [m] (n_v, 3) (kept or not).
        edge_ends: vertex index pairs of the edges of ``Q`` (n_e, 2).
    """

    points: FloatArray
    edge: IntArray
    vertex: IntArray
    vertices: FloatArray
    edge_ends: IntArray


class Scene:
    """Obstacles inflated by ``clearance`` inside ``environment``; see the module docstring.

    Args:
        obstacles: the obstacles (any number, overlapping allowed).
        environment: the flight volume.
        clearance: ``c`` [m] > 0.
        edge_spacing: [m] target spacing of the nodes sampled along edges.
        max_edge_samples: at most this many samples per edge (the route's via-points slide
            along edges afterwards, so a few are enough to find the right corridor).
    """

    def __init__(
        self,
        obstacles: Sequence[Polytope],
        environment: EnvironmentBox,
        clearance: float,
        edge_spacing: float,
        max_edge_samples: int,
    ) -> None:
        self.obstacles = tuple(obstacles)
        self.clearance = float(clearance)
        self.edge_spacing = float(edge_spacing)
        self.max_edge_samples = int(max_edge_samples)
        self.env_lower = np.asarray(environment.lower, dtype=float)
        self.env_upper = np.asarray(environment.upper, dtype=float)
        c = self.clearance
        rows: list[FloatArray] = []
        supports: list[FloatArray] = []
        start = np.zeros(len(self.obstacles), dtype=np.int64)
        stop = np.zeros(len(self.obstacles), dtype=np.int64)
        lo = np.zeros((len(self.obstacles), 3))
        hi = np.zeros((len(self.obstacles), 3))
        count = 0
        for k, obstacle in enumerate(self.obstacles):
            A, h = inflation_planes(obstacle, c)
            rows.append(A)
            supports.append(h)
            start[k], stop[k] = count, count + A.shape[0]
            count += A.shape[0]
            if obstacle.box_bounds is not None:
                lo[k] = obstacle.box_bounds[0] - c
                hi[k] = obstacle.box_bounds[1] + c
            else:
                vertices = halfspace_vertices(A, h + c, obstacle.vertices.mean(axis=0))
                assert vertices is not None  # an inflated solid has an interior
                lo[k], hi[k] = vertices.min(axis=0), vertices.max(axis=0)
        self.A = np.ascontiguousarray(np.vstack(rows)) if rows else np.zeros((0, 3))
        self.support = np.concatenate(supports) if supports else np.zeros(0)
        self.start, self.stop = start, stop
        self.lo = np.ascontiguousarray(lo - _BOX_PAD)
        self.hi = np.ascontiguousarray(hi + _BOX_PAD)
        self.raw_lo = np.array([p.vertices.min(axis=0) for p in self.obstacles]).reshape(-1, 3)
        self.raw_hi = np.array([p.vertices.max(axis=0) for p in self.obstacles]).reshape(-1, 3)
        self.all = np.arange(len(self.obstacles), dtype=np.int64)
        self._order = np.argsort(self.lo[:, 0], kind="stable").astype(np.int64)
        self._sorted_lo_x = self.lo[self._order, 0]
        self._widest_x = float(np.max(self.hi[:, 0] - self.lo[:, 0])) if len(self.all) else 0.0
        self._rhs: dict[float, FloatArray] = {}
        self._edges: dict[int, tuple[FloatArray, FloatArray]] = {}
        self._nodes: dict[int, ObstacleNodes | None] = {}

    # --- indexing ---------------------------------------------------------------------

    def rhs(self, radius: float) -> FloatArray:
        """Stacked right-hand sides ``h + radius`` (cached per radius)."""
        key = float(radius)
        out = self._rhs.get(key)
        if out is None:
            out = np.ascontiguousarray(self.support + key)
            self._rhs[key] = out
        return out

    def near_box(self, lower: FloatArray, upper: FloatArray) -> IntArray:
        """Obstacles whose box inflated by ``c`` overlaps ``[lower, upper]``, ascending."""
        if not len(self.all):
            return self.all
        first = int(np.searchsorted(self._sorted_lo_x, lower[0] - self._widest_x, "left"))
        last = int(np.searchsorted(self._sorted_lo_x, upper[0], "right"))
        idx = self._order[first:last]
        keep = np.all(self.lo[idx] <= upper, axis=1) & np.all(self.hi[idx] >= lower, axis=1)
        return np.sort(idx[keep])

    def edges_of(self, k: int) -> tuple[FloatArray, FloatArray]:
        out = self._edges.get(k)
        if out is None:
            out = obstacle_edges(self.obstacles[k])
            self._edges[k] = out
        return out

    # --- segment and point tests ------------------------------------------------------

    def hit(self, a: FloatArray, b: FloatArray, candidates: IntArray, radius: float) -> int:
        """First obstacle of ``candidates`` whose ``I_radius`` interior ``a -> b`` enters."""
        return int(
            kernels.segment_hit(
                a, b, self.A, self.rhs(radius), self.start, self.stop, self.lo, self.hi,
                candidates,
            )
        )  # fmt: skip

    def clear_exact(
        self, a: FloatArray, b: FloatArray, candidates: IntArray, radius: float
    ) -> bool:
        """Does ``a -> b`` keep an exact distance >= ``radius`` from every candidate?

        The compiled conservative test picks out the obstacles whose ``I_radius`` the
        segment enters; only those get the exact distance.
        """
        n = candidates.shape[0]
        intervals = np.empty((n, 2))
        hit = np.empty(n, dtype=np.int64)
        count = kernels.segment_hits_all(
            a, b, self.A, self.rhs(radius), self.start, self.stop, self.lo, self.hi,
            candidates, intervals, hit,
        )  # fmt: skip
        for k in hit[:count].tolist():
            distance = segment_polytope_distance(a, b, self.obstacles[k], self.edges_of(k))
            if distance.distance < radius:
                return False
        return True

    def inside_env(self, point: FloatArray, margin: float) -> bool:
        """Is ``point`` inside the environment shrunk by ``margin`` (boundary included)?"""
        return bool(
            np.all(point >= self.env_lower + margin) and np.all(point <= self.env_upper - margin)
        )

    def blocked_points(self, points: FloatArray, candidates: IntArray) -> NDArray[np.bool_]:
        """Which points lie in the interior of a candidate's ``I_c``."""
        return np.asarray(
            kernels.points_inside(
                np.ascontiguousarray(points), self.A, self.rhs(self.clearance), self.start,
                self.stop, self.lo, self.hi, candidates,
            )
        )  # fmt: skip

    # --- graph nodes ------------------------------------------------------------------

    def nodes_of(self, k: int) -> ObstacleNodes | None:
        """The nodes obstacle ``k`` contributes (cached), None if ``Q`` has no interior."""
        if k in self._nodes:
            return self._nodes[k]
        out = self._build_nodes(k)
        self._nodes[k] = out
        return out

    def _build_nodes(self, k: int) -> ObstacleNodes | None:
        c = self.clearance
        r = c + NODE_OFFSET
        env_lo = self.env_lower + r
        env_hi = self.env_upper - r
        A = self.A[self.start[k] : self.stop[k]]
        b = self.support[self.start[k] : self.stop[k]] + r
        obstacle = self.obstacles[k]
        if obstacle.box_bounds is not None and A.shape[0] == 6:
            qlo = np.maximum(obstacle.box_bounds[0] - r, env_lo)
            qhi = np.minimum(obstacle.box_bounds[1] + r, env_hi)
            if np.any(qhi <= qlo):
                return None
            vertices = _box_corners(qlo, qhi)
            edge_ends = _BOX_EDGES.copy()
        else:
            eye = np.eye(3)
            Aq = np.vstack([A, eye, -eye])
            bq = np.concatenate([b, env_hi, -env_lo])
            centre = np.clip(obstacle.vertices.mean(axis=0), env_lo, env_hi)
            found = halfspace_vertices(Aq, bq, centre)
            if found is None:
                return None
            vertices = found
            edge_ends = polytope_edges(vertices, Aq, bq)
        qlo_box, qhi_box = vertices.min(axis=0), vertices.max(axis=0)
        neighbours = self.near_box(qlo_box, qhi_box)
        neighbours = neighbours[neighbours != k]
        points: list[FloatArray] = []
        edge_of: list[int] = []
        vertex_of: list[int] = []
        blocked = self.blocked_points(vertices, neighbours)
        for i in np.nonzero(~blocked)[0].tolist():
            points.append(vertices[i])
            edge_of.append(-1)
            vertex_of.append(i)
        n_nb = neighbours.shape[0]
        intervals = np.empty((n_nb, 2))
        hit = np.empty(n_nb, dtype=np.int64)
        rhs_c = self.rhs(c)
        for e, (i, j) in enumerate(edge_ends.tolist()):
            p, q = vertices[i], vertices[j]
            length = float(np.linalg.norm(q - p))
            if length <= 0.0:
                continue
            count = kernels.segment_hits_all(
                p, q, self.A, rhs_c, self.start, self.stop, self.lo, self.hi, neighbours,
                intervals, hit,
            )  # fmt: skip
            for t0, t1 in _free_intervals(intervals[:count], NODE_OFFSET / length):
                ts: list[float] = []
                if t0 > 0.0:
                    ts.append(t0)
                if t1 < 1.0:
                    ts.append(t1)
                n_samples = min(self.max_edge_samples, int((t1 - t0) * length / self.edge_spacing))
                ts.extend((t0 + (t1 - t0) * (m + 1) / (n_samples + 1)) for m in range(n_samples))
                for t in ts:
                    points.append(p + t * (q - p))
                    edge_of.append(e)
                    vertex_of.append(-1)
        pts = np.zeros((0, 3)) if not points else np.array(points)
        return ObstacleNodes(
            points=pts,
            edge=np.array(edge_of, dtype=np.int64),
            vertex=np.array(vertex_of, dtype=np.int64),
            vertices=vertices,
            edge_ends=edge_ends,
        )


def _free_intervals(blocked: FloatArray, pad: float) -> list[tuple[float, float]]:
    """Sub-intervals of [0, 1] outside the union of the open ``blocked`` intervals (n, 2),
    each shrunk by ``pad`` at an end that touches a blocked interval."""
    if blocked.shape[0] == 0:
        return [(0.0, 1.0)]
    spans = sorted((max(0.0, float(t0)), min(1.0, float(t1))) for t0, t1 in blocked)
    out: list[tuple[float, float]] = []
    cursor = 0.0
    touching = False
    for t0, t1 in spans:
        if t0 > cursor:
            lo = cursor + (pad if touching else 0.0)
            hi = t0 - pad
            if hi > lo:
                out.append((lo, hi))
        if t1 > cursor:
            cursor = t1
            touching = True
    if cursor < 1.0:
        lo = cursor + (pad if touching else 0.0)
        if lo < 1.0:
            out.append((lo, 1.0))
    return out
