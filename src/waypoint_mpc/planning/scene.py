"""The obstacles as the planner sees them: inflated, stacked, indexed, with graph nodes.

:class:`Scene` holds, for one clearance ``c``:

- every obstacle's support planes (a :class:`~waypoint_mpc.world.halfspaces.HalfSpaces`
  ``A x <= h``, :func:`geometry.inflation_planes`; :meth:`Scene.support_planes`) stacked
  into one H-form for the compiled tests (:mod:`kernels`, which take the stacked arrays
  ``A``, ``support`` and the per-radius right-hand sides ``h + r``), with the bounding box of each
  obstacle inflated by ``c``. A box's planes are its faces and its inflated box its box
  grown by ``c`` (closed forms, vectorised over all boxes); a general polytope's planes
  need a few convex hulls, so they are computed the first time a query may need them
  (a city of thousands of hulls pays for the few near the route);
- a uniform grid over the inflated boxes (:class:`~waypoint_mpc.world.spatial_index.
  ObstacleGrid`, docs/method.md §12), so "which obstacles can this box touch?" costs the
  obstacles near it, not all of them, and answers exactly what a scan of all would, in
  ascending order (routes do not depend on the index);
- the segment tests: conservative (misses the interior of every ``I_c``, compiled) and
  exact (the conservative test first, then the exact segment-to-polytope distance of
  :func:`geometry.segment_polytope_distance` for each obstacle it flags). Each scans its
  candidates, or, given their mask (:meth:`Scene.membership`, built once per leg), visits
  only the candidates in the grid cells the segment passes through (``kernels.grid_*``),
  with the same answer;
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
    inflation_planes,
    obstacle_edges,
    polytope_edges,
    segment_polytope_distance,
)
from waypoint_mpc.world.environment import EnvironmentBox
from waypoint_mpc.world.halfspaces import HalfSpaces
from waypoint_mpc.world.obstacle_set import ObstacleSet, as_obstacle_set
from waypoint_mpc.world.polytope import Polytope
from waypoint_mpc.world.spatial_index import ObstacleGrid, grid_query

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


_MAX_BOUND_SCALE = 1e3
"""A general obstacle whose :func:`_inflation_bound` grows it more than this many times is
prepared at once (its bound would put it near almost every query anyway)."""


def _inflation_bound(
    obstacles: ObstacleSet, indices: IntArray, clearance: float
) -> tuple[FloatArray, FloatArray, NDArray[np.bool_]]:
    """Boxes (m, 3) containing the inflated boxes of obstacles ``indices`` (m,), and which
    of them are usable (False: prepare that obstacle instead), vectorised over obstacles.

    With ``z`` inside ``P = {N x <= h}`` and ``rho = min_i (h_i - N_i z) > 0``, every ``x``
    with ``N x <= h + c`` satisfies ``N (z + (x - z) / f) <= h`` for ``f = 1 + c / rho``, so
    ``I_c`` (whose rows include the faces of ``P``) lies in ``z + f (P - z)``, whose box is
    ``z + f (box(P) - z)``; a margin covers the rounding of the computed vertices.
    """
    m = indices.shape[0]
    if m == 0:
        return np.zeros((0, 3)), np.zeros((0, 3)), np.zeros(0, dtype=bool)
    first = obstacles.face_starts[indices]
    counts = obstacles.face_starts[indices + 1] - first
    offsets = np.cumsum(counts) - counts
    rows = np.repeat(first - offsets, counts) + np.arange(int(counts.sum()))
    z = obstacles.centres[indices]
    slack = obstacles.offsets[rows] - np.einsum(
        "ij,ij->i", obstacles.normals[rows], np.repeat(z, counts, axis=0)
    )
    rho = np.minimum.reduceat(slack, offsets)
    lower, upper = obstacles.lower[indices], obstacles.upper[indices]
    extent = np.max(upper - lower, axis=1)
    with np.errstate(divide="ignore"):
        scale = 1.0 + clearance / rho
    usable = (rho > 1e-6 * (1.0 + extent)) & (scale < _MAX_BOUND_SCALE)
    scale = np.where(usable, scale, 1.0)
    lo = z + scale[:, None] * (lower - z)
    hi = z + scale[:, None] * (upper - z)
    margin = 1e-6 * (1.0 + np.maximum(np.abs(lo), np.abs(hi)).max(axis=1, keepdims=True))
    return lo - margin, hi + margin, usable


_CORNER_BITS = np.array([[k & 1, k & 2, k & 4] for k in range(8)], dtype=bool)


def _box_corners(lo: FloatArray, hi: FloatArray) -> FloatArray:
    """The 8 corners, index ``4 i_z + 2 i_y + i_x`` (bits pick lo/hi per axis)."""
    return np.where(_CORNER_BITS, hi, lo)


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
        obstacles: the obstacles (any number, overlapping allowed); stacked once
            (:func:`~waypoint_mpc.world.obstacle_set.as_obstacle_set`, free for an
            :class:`~waypoint_mpc.world.obstacle_set.ObstacleSet`).
        environment: the flight volume.
        clearance: ``c`` [m] > 0.
        edge_spacing: [m] target spacing of the nodes sampled along edges.
        max_edge_samples: at most this many samples per edge (the route's via-points slide
            along edges afterwards, so a few are enough to find the right corridor).

    Attributes:
        A, support: the stacked support planes, the raw arrays the compiled tests take:
            obstacle ``k``'s are the rows ``start[k]:stop[k]`` (valid once the obstacle is
            prepared, see below; :meth:`support_planes` hands them out as a HalfSpaces).
        lo, hi: each obstacle's box inflated by ``c`` (n, 3) [m], padded by ``_BOX_PAD``
            (for a general polytope not yet prepared: a box containing it).

    A general polytope is *prepared* (its support planes appended to ``A``, its exact
    inflated box written) by :meth:`near_box` when it is near the query, so every index
    a query returns can be handed to the compiled tests.
    """

    def __init__(
        self,
        obstacles: Sequence[Polytope],
        environment: EnvironmentBox,
        clearance: float,
        edge_spacing: float,
        max_edge_samples: int,
    ) -> None:
        stacked = as_obstacle_set(obstacles)
        self.obstacles: ObstacleSet = stacked
        self.clearance = float(clearance)
        self.edge_spacing = float(edge_spacing)
        self.max_edge_samples = int(max_edge_samples)
        self.env_lower = np.asarray(environment.lower, dtype=float)
        self.env_upper = np.asarray(environment.upper, dtype=float)
        c = self.clearance
        n = len(stacked)
        # Every obstacle starts with its own faces: a box's support planes are exactly
        # those (geometry.inflation_planes), and so its inflated box is its box grown by c.
        self._rows = int(stacked.normals.shape[0])
        self.A: FloatArray = np.array(stacked.normals, dtype=float, order="C")
        self.support: FloatArray = np.array(stacked.offsets, dtype=float)
        self.start = np.array(stacked.face_starts[:-1], dtype=np.int64)
        self.stop = np.array(stacked.face_starts[1:], dtype=np.int64)
        boxes = np.asarray(stacked.is_box)
        # Zeros, not np.empty: a general obstacle's rows are set just below, and garbage
        # there made the padding below raise "invalid value" warnings.
        lo = np.zeros((n, 3))
        hi = np.zeros((n, 3))
        lo[boxes] = stacked.lower[boxes] - c
        hi[boxes] = stacked.upper[boxes] + c
        self.lo = lo - _BOX_PAD
        self.hi = hi + _BOX_PAD
        # A general obstacle is prepared (support planes, exact inflated box) the first
        # time a query may need it; until then lo, hi hold a box proven to contain its
        # inflated box (_inflation_bound), and the index is built over those.
        self._ready = boxes.copy()
        general = np.flatnonzero(~boxes)
        bound_lo, bound_hi, bounded = _inflation_bound(stacked, general, c)
        self.lo[general], self.hi[general] = bound_lo, bound_hi
        self._pending = int(general.shape[0])
        self._rhs: dict[float, FloatArray] = {}
        for k in general[~bounded].tolist():
            self._prepare(k)
        self._index = ObstacleGrid(self.lo, self.hi)
        self._found = np.empty(n, dtype=np.int64)
        self._visited = np.empty(n, dtype=np.int64)  # scratch of the kernels' grid traversal
        self._edges: dict[int, tuple[FloatArray, FloatArray]] = {}
        self._nodes: dict[int, ObstacleNodes | None] = {}

    # --- indexing ---------------------------------------------------------------------

    def _prepare(self, k: int) -> None:
        """Obstacle ``k``'s support planes and exact inflated box, appended to the stack."""
        obstacle = self.obstacles[k]
        c = self.clearance
        planes = inflation_planes(obstacle, c)
        vertices = planes.grown(c).vertices(interior=obstacle.vertices.mean(axis=0))
        assert vertices is not None  # an inflated solid has an interior
        A, h = planes.A, planes.b
        self.lo[k] = vertices.min(axis=0) - _BOX_PAD
        self.hi[k] = vertices.max(axis=0) + _BOX_PAD
        rows = A.shape[0]
        if self._rows + rows > self.A.shape[0]:
            capacity = max(2 * self.A.shape[0], self._rows + rows, 64)
            grown_A = np.zeros((capacity, 3))
            grown_h = np.zeros(capacity)
            grown_A[: self._rows] = self.A[: self._rows]
            grown_h[: self._rows] = self.support[: self._rows]
            self.A, self.support = grown_A, grown_h
        self.A[self._rows : self._rows + rows] = A
        self.support[self._rows : self._rows + rows] = h
        self.start[k], self.stop[k] = self._rows, self._rows + rows
        self._rows += rows
        self._ready[k] = True
        self._pending -= 1
        self._rhs.clear()

    def _prepare_all(self, indices: IntArray) -> None:
        pending = indices[~self._ready[indices]]
        for k in pending.tolist():
            self._prepare(k)
        grid = self._index
        if np.any(self.lo[pending] < grid.lower[pending]) or np.any(
            self.hi[pending] > grid.upper[pending]
        ):  # pragma: no cover - _inflation_bound contains them; never trust rounding blindly
            self._index = ObstacleGrid(self.lo, self.hi)

    def support_planes(self, k: int) -> HalfSpaces:
        """Obstacle ``k``'s support planes ``A x <= h`` (prepared first if need be): its
        ``I_r`` is ``support_planes(k).grown(r)``. A copy: the stack may grow later."""
        if not self._ready[k]:
            self._prepare_all(np.array([k], dtype=np.int64))
        start, stop = int(self.start[k]), int(self.stop[k])
        return HalfSpaces(self.A[start:stop], self.support[start:stop])

    def rhs(self, radius: float) -> FloatArray:
        """Stacked right-hand sides ``h + radius`` (cached per radius)."""
        key = float(radius)
        out = self._rhs.get(key)
        if out is None:
            out = np.ascontiguousarray(self.support + key)
            self._rhs[key] = out
        return out

    def near_box(self, lower: FloatArray, upper: FloatArray) -> IntArray:
        """Obstacles whose box inflated by ``c`` overlaps ``[lower, upper]``, ascending.

        The grid's cells give the candidates, its compiled query tests them against
        ``lo, hi`` (as a scan of all obstacles would); a general obstacle not yet prepared
        is tested by its containing box, then prepared and tested by its own."""
        lower = np.asarray(lower, dtype=float)
        upper = np.asarray(upper, dtype=float)
        grid = self._index
        count = grid_query(
            grid.params, grid.starts, grid.items, self.lo, self.hi, lower, upper, grid.stamps,
            self._found,
        )  # fmt: skip
        idx = self._found[:count].copy()
        if self._pending and not self._ready[idx].all():
            self._prepare_all(idx)
            keep = np.all(self.lo[idx] <= upper, axis=1) & np.all(self.hi[idx] >= lower, axis=1)
            idx = idx[keep]
        return idx

    def everything(self) -> IntArray:
        """Every obstacle's index, ascending, all prepared (a search over the whole graph)."""
        every = np.arange(len(self.obstacles), dtype=np.int64)
        self._prepare_all(every)
        return every

    def edges_of(self, k: int) -> tuple[FloatArray, FloatArray]:
        out = self._edges.get(k)
        if out is None:
            out = obstacle_edges(self.obstacles[k])
            self._edges[k] = out
        return out

    # --- segment and point tests ------------------------------------------------------
    #
    # Each scans ``candidates`` or, given ``member`` (their mask; the candidates then
    # ascending), goes through the grid (``kernels.grid_*``): the same answer.

    def membership(self, candidates: IntArray) -> NDArray[np.bool_]:
        """The mask (n,) of ``candidates`` (all prepared), for the tests' ``member``: build it
        once per candidate set that many segments are tested against."""
        member = np.zeros(len(self.obstacles), dtype=bool)
        member[candidates] = True
        return member

    def planes(self, radius: float) -> kernels.ObstaclePlanes:
        """The obstacles' ``I_radius`` as the compiled tests take them. Valid until an
        obstacle is next prepared (which may reallocate the planes)."""
        return kernels.ObstaclePlanes(
            self.A, self.rhs(radius), self.start, self.stop, self.lo, self.hi
        )

    def segment_arrays(
        self, candidates: IntArray, member: NDArray[np.bool_], radius: float
    ) -> kernels.SegmentArrays:
        """What the grid tests take after the segment, for the ``I_radius`` of
        ``candidates`` (ascending; ``member`` their mask). Valid as :meth:`planes`."""
        grid = self._index
        return kernels.SegmentArrays(
            self.planes(radius),
            candidates,
            member,
            kernels.GridArrays(grid.params, grid.starts, grid.items, grid.stamps),
            self._visited,
        )

    def hit(
        self,
        a: FloatArray,
        b: FloatArray,
        candidates: IntArray,
        radius: float,
        member: NDArray[np.bool_] | None = None,
    ) -> int:
        """First obstacle of ``candidates`` whose ``I_radius`` interior ``a -> b`` enters."""
        if member is None:
            return int(kernels.segment_hit(a, b, self.planes(radius), candidates))
        return int(kernels.grid_segment_hit(a, b, self.segment_arrays(candidates, member, radius)))

    def blocked(
        self,
        a: FloatArray,
        b: FloatArray,
        candidates: IntArray,
        radius: float,
        member: NDArray[np.bool_] | None = None,
    ) -> bool:
        """Does ``a -> b`` enter the ``I_radius`` interior of a candidate? (``hit(...) >= 0``;
        through the grid it stops at the first hit it finds.)"""
        if member is None:
            return self.hit(a, b, candidates, radius) >= 0
        arrays = self.segment_arrays(candidates, member, radius)
        return bool(kernels.grid_segment_blocked(a, b, arrays))

    def first_free(
        self,
        origin: FloatArray,
        points: FloatArray,
        rows: IntArray,
        candidates: IntArray,
        member: NDArray[np.bool_],
    ) -> int:
        """Position in ``rows`` of the first of ``points[rows]`` (rows of (m, 3) [m]) that
        ``origin`` sees past the ``I_c`` of every candidate (ascending, ``member`` their
        mask), or -1 (``kernels.grid_first_free``)."""
        arrays = self.segment_arrays(candidates, member, self.clearance)
        return int(kernels.grid_first_free(origin, points, rows, arrays))

    def clear_exact(
        self,
        a: FloatArray,
        b: FloatArray,
        candidates: IntArray,
        radius: float,
        member: NDArray[np.bool_] | None = None,
    ) -> bool:
        """Does ``a -> b`` keep an exact distance >= ``radius`` from every candidate?

        The compiled conservative test picks out the obstacles whose ``I_radius`` the
        segment enters; only those get the exact distance.
        """
        n = candidates.shape[0]
        intervals = np.empty((n, 2))
        hit = np.empty(n, dtype=np.int64)
        if member is None:
            count = kernels.segment_hits_all(a, b, self.planes(radius), candidates, intervals, hit)
        else:
            arrays = self.segment_arrays(candidates, member, radius)
            count = kernels.grid_segment_hits_all(a, b, arrays, intervals, hit)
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

    def blocked_points(
        self,
        points: FloatArray,
        candidates: IntArray,
        member: NDArray[np.bool_] | None = None,
    ) -> NDArray[np.bool_]:
        """Which points lie in the interior of a candidate's ``I_c``."""
        points = np.ascontiguousarray(points)
        if member is None:
            return np.asarray(
                kernels.points_inside(points, self.planes(self.clearance), candidates)
            )
        arrays = self.segment_arrays(candidates, member, self.clearance)
        return np.asarray(kernels.grid_points_inside(points, arrays))

    # --- graph nodes ------------------------------------------------------------------

    def nodes_of(self, k: int) -> ObstacleNodes | None:
        """The nodes obstacle ``k`` contributes (cached), None if ``Q`` has no interior."""
        if k in self._nodes:
            return self._nodes[k]
        out = self._build_nodes(k)
        self._nodes[k] = out
        return out

    def node_polytope(self, k: int) -> tuple[FloatArray, IntArray, FloatArray] | None:
        """``Q`` of obstacle ``k`` (module docstring): its vertices [m] (n_v, 3), its edges as
        vertex index pairs (n_e, 2) and their lengths [m] (n_e,); None without interior."""
        c = self.clearance
        r = c + NODE_OFFSET
        if not self._ready[k]:
            self._prepare_all(np.array([k], dtype=np.int64))
        env_lo = self.env_lower + r
        env_hi = self.env_upper - r
        start, stop = int(self.start[k]), int(self.stop[k])
        if self.obstacles.is_box[k] and stop - start == 6:
            qlo = np.maximum(self.obstacles.lower[k] - r, env_lo)
            qhi = np.minimum(self.obstacles.upper[k] + r, env_hi)
            if np.any(qhi <= qlo):
                return None
            vertices = _box_corners(qlo, qhi)
            # An edge runs along one axis: its length is that coordinate's difference, as
            # np.linalg.norm computes it (the other terms are exact zeros).
            d = vertices[_BOX_EDGES[:, 1]] - vertices[_BOX_EDGES[:, 0]]
            return vertices, _BOX_EDGES.copy(), np.sqrt(np.max(d * d, axis=1))
        eye = np.eye(3)
        environment = HalfSpaces(np.vstack([eye, -eye]), np.concatenate([env_hi, -env_lo]))
        q = self.support_planes(k).grown(r).intersection(environment)
        centre = np.clip(self.obstacles[k].vertices.mean(axis=0), env_lo, env_hi)
        found = q.vertices(interior=centre)
        if found is None:
            return None
        edge_ends = polytope_edges(found, q.A, q.b)
        lengths = np.array(
            [float(np.linalg.norm(found[j] - found[i])) for i, j in edge_ends.tolist()]
        )
        return found, edge_ends, lengths

    def _build_nodes(self, k: int) -> ObstacleNodes | None:
        polytope = self.node_polytope(k)
        if polytope is None:
            return None
        vertices, edge_ends, lengths = polytope
        neighbours = self.near_box(vertices.min(axis=0), vertices.max(axis=0))
        neighbours = neighbours[neighbours != k]
        kept = np.flatnonzero(~self.blocked_points(vertices, neighbours))
        capacity = edge_ends.shape[0] * (neighbours.shape[0] + 1) * (self.max_edge_samples + 2)
        along = np.empty((capacity, 3))
        along_edge = np.empty(capacity, dtype=np.int64)
        count = kernels.edge_nodes(
            vertices, edge_ends, lengths, self.planes(self.clearance), neighbours, NODE_OFFSET,
            self.edge_spacing, self.max_edge_samples, along, along_edge,
        )  # fmt: skip
        return ObstacleNodes(
            points=np.vstack([vertices[kept], along[:count]]),
            edge=np.concatenate([np.full(kept.shape[0], -1, dtype=np.int64), along_edge[:count]]),
            vertex=np.concatenate([kept.astype(np.int64), np.full(count, -1, dtype=np.int64)]),
            vertices=vertices,
            edge_ends=edge_ends,
        )

    def edge_nodes(
        self,
        vertices: FloatArray,
        edge_ends: IntArray,
        neighbours: IntArray,
        axis_aligned: bool = False,
    ) -> tuple[FloatArray, IntArray]:
        """:meth:`edge_nodes_reference` compiled (:func:`kernels.edge_nodes`), bit for bit:
        the edges' lengths as the reference takes them (``np.linalg.norm``; for the
        ``axis_aligned`` edges of a box, whose other coordinates are equal, the one
        coordinate's difference, as :meth:`node_polytope` takes them)."""
        if axis_aligned:
            d = vertices[edge_ends[:, 1]] - vertices[edge_ends[:, 0]]
            lengths = np.sqrt(np.max(d * d, axis=1))
        else:
            lengths = np.array(
                [float(np.linalg.norm(vertices[j] - vertices[i])) for i, j in edge_ends.tolist()]
            )
        capacity = edge_ends.shape[0] * (neighbours.shape[0] + 1) * (self.max_edge_samples + 2)
        along = np.empty((capacity, 3))
        along_edge = np.empty(capacity, dtype=np.int64)
        count = kernels.edge_nodes(
            np.ascontiguousarray(vertices, dtype=float),
            np.ascontiguousarray(edge_ends, dtype=np.int64),
            np.ascontiguousarray(lengths, dtype=float),
            self.planes(self.clearance),
            np.ascontiguousarray(neighbours, dtype=np.int64),
            NODE_OFFSET,
            self.edge_spacing,
            self.max_edge_samples,
            along,
            along_edge,
        )
        return along[:count], along_edge[:count]

    def edge_nodes_reference(
        self, vertices: FloatArray, edge_ends: IntArray, neighbours: IntArray
    ) -> tuple[FloatArray, IntArray]:
        """Readable reference of :func:`kernels.edge_nodes` (the compiled path of
        :meth:`nodes_of`): the nodes along the edges (n, 3) and the edge of each (n,)."""
        points: list[FloatArray] = []
        edge_of: list[int] = []
        n_nb = neighbours.shape[0]
        intervals = np.empty((n_nb, 2))
        hit = np.empty(n_nb, dtype=np.int64)
        planes = self.planes(self.clearance)
        for e, (i, j) in enumerate(edge_ends.tolist()):
            p, q = vertices[i], vertices[j]
            length = float(np.linalg.norm(q - p))
            if length <= 0.0:
                continue
            count = kernels.segment_hits_all(p, q, planes, neighbours, intervals, hit)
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
        pts = np.zeros((0, 3)) if not points else np.array(points)
        return pts, np.array(edge_of, dtype=np.int64)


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
