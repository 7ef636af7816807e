"""Exact distances between segments and polytopes, and the obstacles inflated by a clearance.

Everything here is plain numpy and scipy on single objects; the many-object fast paths are
in :mod:`waypoint_mpc.planning.kernels`.

**Exact segment-to-polytope distance** (:func:`segment_polytope_distance`). For a segment
``S = [a, b]`` and a convex polytope ``P`` (boundary included), ``dist(S, P)`` is 0 when
clipping finds a common point, else the smallest of: the distances of ``a`` and ``b`` to
``P`` (projection QPs, closed form for boxes) and the segment-to-segment distances between
``S`` and every edge of ``P`` (closed form). That list is complete: at a closest pair
``(s*, y*)``, either ``s*`` is an end of ``S``, or ``y*`` lies on an edge or vertex of
``P``, or ``y*`` is inside a face and ``s*`` inside ``S``; in the last case ``s* - y*`` is
normal to the face and to ``S``, so ``S`` is parallel to the face and the distance stays
the same when sliding along ``S`` until an end of ``S`` or an edge of the face is reached.

**Inflation** (:func:`inflation_planes`). ``P`` inflated by ``r`` is the polytope
``I_r(P) = {x : A x <= h + r}`` where every row ``(A_i, h_i)`` is a *support plane* of ``P``
(unit ``A_i``, ``h_i = max_{y in P} A_i y``): the face planes of ``P`` and, where offsetting
faces leaves a vertex farther than ``sqrt(3) r`` from ``P`` (sharp edges and vertices of
hulls: a box corner is exactly ``sqrt(3) r`` away and is kept), extra "bevel" planes through
the nearest point of ``P``, normal towards the spike. Every point outside the interior of
``I_r(P)`` has some row with ``A_i x >= h_i + r`` and so lies at least ``r`` from ``P``: the
test "a segment misses the interior of ``I_r``" is a conservative, exact-arithmetic test of
"the segment keeps ``r`` from ``P``". ``I_r`` contains the exact inflation ``P + B_r``
(Minkowski sum with the ball) and exceeds it by at most ``(sqrt(3) - 1) r`` at a corner.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from waypoint_mpc.errors import GeometryError
from waypoint_mpc.world.halfspaces import HalfSpaces, halfspace_vertices
from waypoint_mpc.world.polytope import Polytope

FloatArray = NDArray[np.float64]
IntArray = NDArray[np.int64]

SPIKE_FACTOR = float(np.sqrt(3.0)) * (1.0 + 1e-6)
"""A vertex of the face-offset polytope farther than this times ``r`` from ``P`` is cut."""

_SPIKE_ROUNDS = 4
"""Rounds of spike cutting; each round cuts every spike left by the previous one."""

_ACTIVE_TOLERANCE = 1e-7
"""[m] (times the polytope's scale) a vertex this close to a plane lies on it."""


@dataclass(frozen=True, slots=True)
class SegmentDistance:
    """The closest pair between a segment and a polytope.

    Attributes:
        distance: exact Euclidean distance [m], 0 if they meet (boundary included).
        t: parameter of the closest point on the segment, ``a + t (b - a)``, in [0, 1].
        on_segment: that point [m] (3,).
        on_polytope: the closest point of the polytope [m] (3,) (equal to ``on_segment``
            when they meet).
    """

    distance: float
    t: float
    on_segment: FloatArray
    on_polytope: FloatArray


def segment_segment_closest(
    p0: FloatArray, p1: FloatArray, q0: FloatArray, q1: FloatArray
) -> tuple[FloatArray, FloatArray, FloatArray]:
    """Closest points between segments ``p0 -> p1`` (one) and ``q0 -> q1`` (many, (m, 3)).

    Ericson, *Real-Time Collision Detection* §5.1.9, vectorised over the second argument:
    returns ``(s, t, distance)``, each (m,), with the closest points ``p0 + s (p1 - p0)`` and
    ``q0 + t (q1 - q0)``. Degenerate (zero-length) segments are handled.
    """
    q0 = np.atleast_2d(q0)
    q1 = np.atleast_2d(q1)
    d1 = p1 - p0
    d2 = q1 - q0
    r = p0[None, :] - q0
    a = float(d1 @ d1)
    e = np.einsum("ij,ij->i", d2, d2)
    f = np.einsum("ij,ij->i", d2, r)
    c = r @ d1
    b = d2 @ d1
    m = q0.shape[0]
    s = np.zeros(m)
    t = np.zeros(m)
    tiny = 1e-300
    if a <= tiny:
        # The first segment is a point: project it on each second segment.
        with np.errstate(divide="ignore", invalid="ignore"):
            t = np.where(e > tiny, np.clip(f / e, 0.0, 1.0), 0.0)
    else:
        point_q = e <= tiny
        denom = a * e - b * b
        with np.errstate(divide="ignore", invalid="ignore"):
            s_gen = np.where(denom > 0.0, np.clip((b * f - c * e) / denom, 0.0, 1.0), 0.0)
            t_gen = (b * s_gen + f) / np.where(point_q, 1.0, e)
        s = s_gen.copy()
        t = t_gen.copy()
        low = t_gen < 0.0
        high = t_gen > 1.0
        t[low] = 0.0
        s[low] = np.clip(-c[low] / a, 0.0, 1.0)
        t[high] = 1.0
        s[high] = np.clip((b[high] - c[high]) / a, 0.0, 1.0)
        # A point second segment: the closest point of the first to it.
        t[point_q] = 0.0
        s[point_q] = np.clip(-c[point_q] / a, 0.0, 1.0)
    cp = p0[None, :] + s[:, None] * d1[None, :]
    cq = q0 + t[:, None] * d2
    return s, t, np.linalg.norm(cp - cq, axis=1)


def polytope_edges(vertices: FloatArray, normals: FloatArray, offsets: FloatArray) -> IntArray:
    """Edges of a 3-D polytope as vertex index pairs (n_edges, 2).

    Two planes meet in an edge when at least two vertices lie on both; the edge joins the
    two extreme ones along the planes' common line (so a vertex that merely lies in the
    middle of an edge, as with merged coplanar facets, does not split it).
    """
    scale = max(1.0, float(np.max(np.abs(vertices))))
    active = np.abs(vertices @ normals.T - offsets) <= _ACTIVE_TOLERANCE * scale
    counts = active.T.astype(np.int64) @ active.astype(np.int64)
    pairs: set[tuple[int, int]] = set()
    rows, cols = np.nonzero(np.triu(counts, 1) >= 2)
    # One vectorised cross product for all pairs (elementwise: the same bits as one by one).
    directions = np.cross(normals[rows], normals[cols]).reshape(-1, 3)
    for n, (i, j) in enumerate(zip(rows.tolist(), cols.tolist(), strict=True)):
        direction = directions[n]
        if float(np.linalg.norm(direction)) < 1e-9:
            continue  # parallel planes (cannot share two vertices of a solid anyway)
        on_both = np.nonzero(active[:, i] & active[:, j])[0]
        along = vertices[on_both] @ direction
        lo = int(on_both[int(np.argmin(along))])
        hi = int(on_both[int(np.argmax(along))])
        if lo != hi:
            pairs.add((min(lo, hi), max(lo, hi)))
    return np.array(sorted(pairs), dtype=np.int64).reshape(-1, 2)


def inflation_planes(obstacle: Polytope, radius: float) -> HalfSpaces:
    """Support planes ``{ x : A x <= h }`` of ``obstacle`` (``A`` (m, 3), ``h`` (m,)) whose
    offset ``A x <= h + r`` (:meth:`HalfSpaces.grown`) bounds the inflation of ``obstacle``
    by ``r``; spikes are cut for ``r = radius``.

    See the module docstring. The rows stay valid support planes for every ``r >= 0``, so one
    set serves the clearance, the relaxed clearances near waypoints and the node offset.
    """
    if obstacle.box_bounds is not None or radius <= 0.0:
        return obstacle.halfspaces  # a box's corners are exactly sqrt(3) r away: nothing to cut
    A = np.array(obstacle.normals, dtype=float)
    h = np.array(obstacle.offsets, dtype=float)
    centre = np.asarray(obstacle.vertices, dtype=float).mean(axis=0)
    for _ in range(_SPIKE_ROUNDS):
        vertices = halfspace_vertices(A, h + radius, centre)
        if vertices is None:  # cannot happen for a polytope with an interior
            raise GeometryError(obstacle.name, radius, "inflated polytope has no interior")
        new_rows: list[FloatArray] = []
        new_offsets: list[float] = []
        for x in vertices:
            y = obstacle.closest_point(x)
            gap = float(np.linalg.norm(x - y))
            if gap <= SPIKE_FACTOR * radius:
                continue
            u = (x - y) / gap
            new_rows.append(u)
            new_offsets.append(float(u @ y))
        if not new_rows:
            break
        A = np.vstack([A, np.array(new_rows)])
        h = np.concatenate([h, np.array(new_offsets)])
        _, keep = np.unique(np.round(np.hstack([A, h[:, None]]), 9), axis=0, return_index=True)
        keep.sort()
        A, h = A[keep], h[keep]
    return HalfSpaces(A, h)


def _point_polytope_closest(obstacle: Polytope, point: FloatArray) -> FloatArray:
    if obstacle.box_bounds is not None:
        lo, hi = obstacle.box_bounds
        return np.clip(point, lo, hi)
    if float(np.max(obstacle.normals @ point - obstacle.offsets)) <= 0.0:
        return point.copy()
    return np.asarray(obstacle.closest_point(point), dtype=float)


def obstacle_edges(obstacle: Polytope) -> tuple[FloatArray, FloatArray]:
    """Edge endpoints ``(starts (n_edges, 3), ends (n_edges, 3))`` of ``obstacle`` [m]."""
    if obstacle.box_bounds is not None:
        # The 12 edges of a box, corners indexed 4 i_z + 2 i_y + i_x (bit set: upper).
        lo, hi = obstacle.box_bounds
        corners = np.array(
            [[hi[0] if k & 1 else lo[0], hi[1] if k & 2 else lo[1], hi[2] if k & 4 else lo[2]]
             for k in range(8)]
        )  # fmt: skip
        pairs = np.array([(k, k | bit) for bit in (1, 2, 4) for k in range(8) if not k & bit])
        return corners[pairs[:, 0]], corners[pairs[:, 1]]
    vertices = np.asarray(obstacle.vertices, dtype=float)
    edges = polytope_edges(vertices, obstacle.normals, obstacle.offsets)
    return vertices[edges[:, 0]], vertices[edges[:, 1]]


def segment_polytope_distance(
    a: FloatArray,
    b: FloatArray,
    obstacle: Polytope,
    edges: tuple[FloatArray, FloatArray] | None = None,
) -> SegmentDistance:
    """Exact distance [m] between the segment ``a -> b`` ((3,) each) and ``obstacle``.

    See the module docstring for why the candidate list is complete. ``edges`` may pass
    :func:`obstacle_edges` computed once for many calls.
    """
    a = np.asarray(a, dtype=float)
    b = np.asarray(b, dtype=float)
    d = b - a
    # Clipping (Cyrus-Beck) with the boundary included: a common point means distance 0.
    num = obstacle.offsets - obstacle.normals @ a
    den = obstacle.normals @ d
    t0, t1 = 0.0, 1.0
    meets = True
    for n_i, d_i in zip(num.tolist(), den.tolist(), strict=True):
        if d_i == 0.0:
            if n_i < 0.0:
                meets = False
                break
        elif d_i > 0.0:
            t1 = min(t1, n_i / d_i)
        else:
            t0 = max(t0, n_i / d_i)
        if t0 > t1:
            meets = False
            break
    if meets:
        point = a + t0 * d
        return SegmentDistance(0.0, t0, point, point.copy())
    best: SegmentDistance | None = None
    for t, end in ((0.0, a), (1.0, b)):
        y = _point_polytope_closest(obstacle, end)
        dist = float(np.linalg.norm(end - y))
        if best is None or dist < best.distance:
            best = SegmentDistance(dist, t, end.copy(), y)
    starts, ends = edges if edges is not None else obstacle_edges(obstacle)
    if starts.shape[0]:
        s, u, dist_e = segment_segment_closest(a, b, starts, ends)
        k = int(np.argmin(dist_e))
        assert best is not None
        if float(dist_e[k]) < best.distance:
            y = starts[k] + u[k] * (ends[k] - starts[k])
            best = SegmentDistance(float(dist_e[k]), float(s[k]), a + s[k] * d, y)
    assert best is not None
    return best


def point_environment_slack(point: FloatArray, lower: FloatArray, upper: FloatArray) -> float:
    """Distance [m] from ``point`` to the environment box's boundary, < 0 outside."""
    return float(min(np.min(point - lower), np.min(upper - point)))
