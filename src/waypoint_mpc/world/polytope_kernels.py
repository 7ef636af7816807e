"""Exact distances to convex polytopes, compiled (numba): the projection onto a polytope
and what perception, the per-stage constraints and the analysis build on it.

Every function takes obstacles as one stacked H-form (``world.obstacle_set``): faces
``start:stop`` of ``normals`` (unit rows) and ``offsets``. Arithmetic is plain IEEE (no
fastmath). The projection replaces a QP solver call (DAQP) per distance: ``tests`` check it
against DAQP's projection and against the closed form for boxes.

The controller's compiled step (``guidance.step_kernel``) inlines :func:`project_polytope`
(the compile cache follows this module: ``waypoint_mpc.compilation``).
"""

from __future__ import annotations

import math

import numpy as np

from waypoint_mpc.compilation import compiled, inlined

PROJECTION_ITERATIONS = 64
"""Iteration limit of :func:`project_polytope` (a few suffice in 3-D; the limit only guards
against cycling at degenerate vertices, after which the nearest face is used instead)."""


ILL_CONDITIONED_GRAM = 1e-8
"""Below this Gram determinant of the active faces' normals (two of them within about
1e-4 rad of parallel, as at a thin wedge's edges) :func:`project_polytope` solves its
active planes by cross products: ``1 - g^2`` loses every digit there (it is 0 at 1.4e-8
rad), and the normal equations' error grows as 1/angle^2 (24 m at a 1e-5 m wedge)."""


_DROP_BLAND_AFTER = 24
"""Iterations after which :func:`project_polytope` drops the lowest-index negative
multiplier instead of the most negative one (Bland's rule: no cycling)."""


@inlined
def _edge_by_dual_basis(
    normals: np.ndarray, i: int, j: int, q0: float, q1: float, q2: float, r0: float, r1: float
) -> tuple[bool, float, float, float, float, float]:
    """The minimiser ``s`` of ``||y - q||`` on faces ``i`` and ``j``'s planes and the
    multipliers, when ``1 - g^2`` cancels: the dual basis u = n_j x d, v = d x n_i
    (d = n_i x n_j) has no cancellation: s - q = -(r0 u + r1 v) / |d|^2,
    lam = -(s - q) . (u, v) / |d|^2. ``(ok, s0, s1, s2, lam0, lam1)``, ok False when the
    planes are exactly parallel."""
    d0 = normals[i, 1] * normals[j, 2] - normals[i, 2] * normals[j, 1]
    d1 = normals[i, 2] * normals[j, 0] - normals[i, 0] * normals[j, 2]
    d2 = normals[i, 0] * normals[j, 1] - normals[i, 1] * normals[j, 0]
    dd = d0 * d0 + d1 * d1 + d2 * d2
    if dd == 0.0:
        return False, 0.0, 0.0, 0.0, 0.0, 0.0
    u0 = normals[j, 1] * d2 - normals[j, 2] * d1
    u1 = normals[j, 2] * d0 - normals[j, 0] * d2
    u2 = normals[j, 0] * d1 - normals[j, 1] * d0
    v0 = d1 * normals[i, 2] - d2 * normals[i, 1]
    v1 = d2 * normals[i, 0] - d0 * normals[i, 2]
    v2 = d0 * normals[i, 1] - d1 * normals[i, 0]
    y0 = -(r0 * u0 + r1 * v0) / dd
    y1 = -(r0 * u1 + r1 * v1) / dd
    y2 = -(r0 * u2 + r1 * v2) / dd
    lam0 = -(y0 * u0 + y1 * u1 + y2 * u2) / dd
    lam1 = -(y0 * v0 + y1 * v1 + y2 * v2) / dd
    return True, q0 + y0, q1 + y1, q2 + y2, lam0, lam1


@inlined
def _vertex_by_dual_basis(
    normals: np.ndarray,
    i: int,
    j: int,
    k: int,
    q0: float,
    q1: float,
    q2: float,
    r0: float,
    r1: float,
    r2: float,
) -> tuple[bool, float, float, float, float, float, float]:
    """The vertex ``s`` of faces ``i, j, k``'s planes and the multipliers, when the Gram
    determinant cancels: by the dual basis w_i = n_j x n_k, ... (no cancellation),
    s - q = -(r0 w_i + r1 w_j + r2 w_k) / T with T = n_i . w_i; lam_m = -(s - q) . w_m / T.
    ``(ok, s0, s1, s2, lam0, lam1, lam2)``, ok False when the planes share a direction."""
    a0 = normals[j, 1] * normals[k, 2] - normals[j, 2] * normals[k, 1]
    a1 = normals[j, 2] * normals[k, 0] - normals[j, 0] * normals[k, 2]
    a2 = normals[j, 0] * normals[k, 1] - normals[j, 1] * normals[k, 0]
    b0 = normals[k, 1] * normals[i, 2] - normals[k, 2] * normals[i, 1]
    b1 = normals[k, 2] * normals[i, 0] - normals[k, 0] * normals[i, 2]
    b2 = normals[k, 0] * normals[i, 1] - normals[k, 1] * normals[i, 0]
    e0 = normals[i, 1] * normals[j, 2] - normals[i, 2] * normals[j, 1]
    e1 = normals[i, 2] * normals[j, 0] - normals[i, 0] * normals[j, 2]
    e2 = normals[i, 0] * normals[j, 1] - normals[i, 1] * normals[j, 0]
    t = normals[i, 0] * a0 + normals[i, 1] * a1 + normals[i, 2] * a2
    if t == 0.0:
        return False, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0
    y0 = -(r0 * a0 + r1 * b0 + r2 * e0) / t
    y1 = -(r0 * a1 + r1 * b1 + r2 * e1) / t
    y2 = -(r0 * a2 + r1 * b2 + r2 * e2) / t
    lam0 = -(y0 * a0 + y1 * a1 + y2 * a2) / t
    lam1 = -(y0 * b0 + y1 * b1 + y2 * b2) / t
    lam2 = -(y0 * e0 + y1 * e1 + y2 * e2) / t
    return True, q0 + y0, q1 + y1, q2 + y2, lam0, lam1, lam2


@compiled
def project_polytope(
    normals: np.ndarray,
    offsets: np.ndarray,
    start: int,
    stop: int,
    point: np.ndarray,
    x: np.ndarray,
    active: np.ndarray,
    n_active: int,
) -> int:
    """Exact Euclidean projection of ``point`` onto ``{y : normals[k] . y <= offsets[k]}``,
    ``start <= k < stop`` (unit normals), by a primal active-set method.

    In 3-D at most three faces are active at the answer (a face, an edge, a vertex). From a
    feasible ``x`` the method minimises ``||y - point||`` on the intersection of the active
    face planes (a 1-3 unknown Gram system, which also gives the multipliers), steps towards
    that minimiser until a face blocks (it joins the active set: it cannot depend on the
    active ones, since the step is parallel to their planes), and drops a face whose
    multiplier is negative once the minimiser is reached. Every iterate stays feasible.

    Args:
        x: (3,) in: a feasible start, either strictly inside (``n_active = 0``) or a
            previous answer whose active faces are ``active[:n_active]``; out: the answer.
        active: (3,) int, in/out: the active faces (stacked indices).

    Returns:
        The number of active faces at the answer (0 if ``point`` is inside), or -1 if the
        iteration limit was reached (``x`` is then feasible but maybe not the closest).
    """
    q0, q1, q2 = point[0], point[1], point[2]
    n_w = n_active
    lam0 = lam1 = lam2 = 0.0
    for iteration in range(PROJECTION_ITERATIONS):
        # The minimiser xs of ||y - q|| on the active planes, and the multipliers lam.
        if n_w == 0:
            s0, s1, s2 = q0, q1, q2
        elif n_w == 1:
            i = active[0]
            lam0 = normals[i, 0] * q0 + normals[i, 1] * q1 + normals[i, 2] * q2 - offsets[i]
            s0 = q0 - lam0 * normals[i, 0]
            s1 = q1 - lam0 * normals[i, 1]
            s2 = q2 - lam0 * normals[i, 2]
        elif n_w == 2:
            i, j = active[0], active[1]
            g = normals[i, 0] * normals[j, 0] + normals[i, 1] * normals[j, 1]
            g += normals[i, 2] * normals[j, 2]
            r0 = normals[i, 0] * q0 + normals[i, 1] * q1 + normals[i, 2] * q2 - offsets[i]
            r1 = normals[j, 0] * q0 + normals[j, 1] * q1 + normals[j, 2] * q2 - offsets[j]
            det = 1.0 - g * g
            if det >= ILL_CONDITIONED_GRAM:
                lam0 = (r0 - g * r1) / det
                lam1 = (r1 - g * r0) / det
                s0 = q0 - lam0 * normals[i, 0] - lam1 * normals[j, 0]
                s1 = q1 - lam0 * normals[i, 1] - lam1 * normals[j, 1]
                s2 = q2 - lam0 * normals[i, 2] - lam1 * normals[j, 2]
            else:
                # Nearly parallel planes (a thin wedge's sharp edge or flat crease).
                ok, s0, s1, s2, lam0, lam1 = _edge_by_dual_basis(normals, i, j, q0, q1, q2, r0, r1)
                if not ok:  # exactly parallel active faces: no edge to project onto
                    return -1
        else:
            i, j, k = active[0], active[1], active[2]
            gij = normals[i, 0] * normals[j, 0] + normals[i, 1] * normals[j, 1]
            gij += normals[i, 2] * normals[j, 2]
            gik = normals[i, 0] * normals[k, 0] + normals[i, 1] * normals[k, 1]
            gik += normals[i, 2] * normals[k, 2]
            gjk = normals[j, 0] * normals[k, 0] + normals[j, 1] * normals[k, 1]
            gjk += normals[j, 2] * normals[k, 2]
            r0 = normals[i, 0] * q0 + normals[i, 1] * q1 + normals[i, 2] * q2 - offsets[i]
            r1 = normals[j, 0] * q0 + normals[j, 1] * q1 + normals[j, 2] * q2 - offsets[j]
            r2 = normals[k, 0] * q0 + normals[k, 1] * q1 + normals[k, 2] * q2 - offsets[k]
            # Cramer's rule on the symmetric Gram matrix [[1, gij, gik], [gij, 1, gjk], ...].
            c00 = 1.0 - gjk * gjk
            c01 = gik * gjk - gij
            c02 = gij * gjk - gik
            c11 = 1.0 - gik * gik
            c12 = gij * gik - gjk
            c22 = 1.0 - gij * gij
            det = c00 + gij * c01 + gik * c02
            if det >= ILL_CONDITIONED_GRAM:
                lam0 = (c00 * r0 + c01 * r1 + c02 * r2) / det
                lam1 = (c01 * r0 + c11 * r1 + c12 * r2) / det
                lam2 = (c02 * r0 + c12 * r1 + c22 * r2) / det
                s0 = q0 - lam0 * normals[i, 0] - lam1 * normals[j, 0] - lam2 * normals[k, 0]
                s1 = q1 - lam0 * normals[i, 1] - lam1 * normals[j, 1] - lam2 * normals[k, 1]
                s2 = q2 - lam0 * normals[i, 2] - lam1 * normals[j, 2] - lam2 * normals[k, 2]
            else:
                # Two of the planes nearly parallel: the Gram determinant cancels.
                ok, s0, s1, s2, lam0, lam1, lam2 = _vertex_by_dual_basis(
                    normals, i, j, k, q0, q1, q2, r0, r1, r2
                )
                if not ok:  # the three planes share a direction: no vertex
                    return -1
        p0, p1, p2 = s0 - x[0], s1 - x[1], s2 - x[2]
        if n_w == 3 or max(abs(p0), abs(p1), abs(p2)) <= 1e-12:
            # x is (or, at a vertex, moves to) the minimiser on the active planes.
            x[0], x[1], x[2] = s0, s1, s2
            drop = -1
            worst = -1e-12
            for m in range(n_w):
                lam = lam0 if m == 0 else (lam1 if m == 1 else lam2)
                if lam < worst:
                    drop = m
                    if iteration >= _DROP_BLAND_AFTER:
                        break  # Bland: the first negative one
                    worst = lam
            if drop < 0:
                return n_w
            for m in range(drop, n_w - 1):
                active[m] = active[m + 1]
            n_w -= 1
            continue
        alpha = 1.0
        block = -1
        for k in range(start, stop):
            skip = False
            for m in range(n_w):
                if active[m] == k:
                    skip = True
            if skip:
                continue
            ap = normals[k, 0] * p0 + normals[k, 1] * p1 + normals[k, 2] * p2
            if ap > 1e-15:
                room = offsets[k] - (
                    normals[k, 0] * x[0] + normals[k, 1] * x[1] + normals[k, 2] * x[2]
                )
                ratio = max(room, 0.0) / ap
                if ratio < alpha:
                    alpha, block = ratio, k
        x[0] += alpha * p0
        x[1] += alpha * p1
        x[2] += alpha * p2
        if block >= 0:
            active[n_w] = block
            n_w += 1
    return -1


@compiled
def point_distance(
    normals: np.ndarray,
    offsets: np.ndarray,
    start: int,
    stop: int,
    centre: np.ndarray,
    point: np.ndarray,
) -> float:
    """Exact distance [m] from ``point`` (3,) to the polytope of faces ``start:stop``; 0
    inside or on it. ``centre`` is a point strictly inside (the projection's start)."""
    bound = -math.inf
    for k in range(start, stop):
        sd = normals[k, 0] * point[0] + normals[k, 1] * point[1] + normals[k, 2] * point[2]
        bound = max(bound, sd - offsets[k])
    if bound <= 0.0:
        return 0.0
    x = centre.copy()
    active = np.zeros(3, dtype=np.int64)
    if project_polytope(normals, offsets, start, stop, point, x, active, 0) < 0:
        return bound  # the iteration limit (never seen): the face bound, a lower bound
    dx, dy, dz = point[0] - x[0], point[1] - x[1], point[2] - x[2]
    return math.sqrt(dx * dx + dy * dy + dz * dz)


@compiled
def closest_point(
    normals: np.ndarray,
    offsets: np.ndarray,
    start: int,
    stop: int,
    centre: np.ndarray,
    point: np.ndarray,
    out: np.ndarray,
) -> bool:
    """Write into ``out`` (3,) the polytope's point nearest to ``point``; False only if the
    iteration limit was reached (``out`` is then a feasible point, maybe not the nearest)."""
    inside = True
    for k in range(start, stop):
        sd = normals[k, 0] * point[0] + normals[k, 1] * point[1] + normals[k, 2] * point[2]
        if sd - offsets[k] > 0.0:
            inside = False
            break
    if inside:
        out[0], out[1], out[2] = point[0], point[1], point[2]
        return True
    out[0], out[1], out[2] = centre[0], centre[1], centre[2]
    active = np.zeros(3, dtype=np.int64)
    return project_polytope(normals, offsets, start, stop, point, out, active, 0) >= 0


@compiled
def min_point_distance(
    normals: np.ndarray,
    offsets: np.ndarray,
    start: int,
    stop: int,
    centre: np.ndarray,
    points: np.ndarray,
    limit: float,
) -> tuple[float, int]:
    """Smallest exact distance [m] from any of ``points`` (n, 3) to the polytope, and the
    index of that point; points whose face bound exceeds both the best so far and ``limit``
    are skipped, so the answer is exact whenever it is at most ``limit`` (else it is
    ``inf``, or exact anyway). Returns ``(inf, -1)`` for no points."""
    best, best_index = math.inf, -1
    x = np.empty(3)
    active = np.zeros(3, dtype=np.int64)
    n_w = 0
    fresh = True
    for i in range(points.shape[0]):
        bound = -math.inf
        for k in range(start, stop):
            sd = normals[k, 0] * points[i, 0] + normals[k, 1] * points[i, 1]
            sd += normals[k, 2] * points[i, 2]
            bound = max(bound, sd - offsets[k])
        if bound >= best or bound > limit:
            continue
        if bound <= 0.0:
            return 0.0, i
        if fresh:  # warm start from the last answer: consecutive points are close
            x[0], x[1], x[2] = centre[0], centre[1], centre[2]
            n_w = 0
        n_w = project_polytope(normals, offsets, start, stop, points[i], x, active, n_w)
        fresh = n_w <= 0
        if n_w > 0:
            dx, dy, dz = points[i, 0] - x[0], points[i, 1] - x[1], points[i, 2] - x[2]
            d = math.sqrt(dx * dx + dy * dy + dz * dz)
        else:
            d = bound
        if d < best:
            best, best_index = d, i
    return best, best_index
