"""Compiled kernels of the run analysis (``evaluation.analysis``): a dense path against the
obstacles near it, one (segment or samples, obstacle) pair at a time, so that the work is
the pairs the spatial index hands over, not the path times the world.

Obstacles come stacked (``world.obstacle_set.ObstacleSet``): obstacle ``k`` is ``normals[f]
. r <= offsets[f]`` for ``face_starts[k] <= f < face_starts[k + 1]`` (unit rows). The
arithmetic is plain IEEE (no fastmath) and follows the numpy formulas of
``world.polytope.Polytope`` (``segment_overlap``, ``penetrations``, ``distances``)
operation by operation. For axis-aligned boxes every face product is exact (a coordinate
times 0 or +-1), so the figures equal those formulas' bit for bit; for other polytopes
numpy's matrix products (BLAS, fused multiply-adds) may round a face distance's last bit
differently, and the projection's warm start differs with the samples given, so the
figures agree to rounding (about 1e-14 m).

:func:`near_distances` compiles ``polytope_kernels.min_point_distance`` into itself (the
compile cache follows that module: ``waypoint_mpc.compilation``).
"""

from __future__ import annotations

import math

import numpy as np

from waypoint_mpc.compilation import compiled
from waypoint_mpc.world.polytope_kernels import min_point_distance


@compiled
def segment_contacts(
    normals: np.ndarray,
    offsets: np.ndarray,
    face_starts: np.ndarray,
    starts: np.ndarray,
    ends: np.ndarray,
    segments: np.ndarray,
    obstacles: np.ndarray,
    n_obstacles: int,
) -> tuple[np.ndarray, np.ndarray]:
    """Each pair's overlap, and each obstacle's deepest penetration at the pairs' ends.

    Pair ``i`` is the segment ``starts[q] -> ends[q]`` [m] (``q = segments[i]``; rows of
    (m, 3) arrays) against obstacle ``k = obstacles[i]``.

    Returns:
        overlap: (P,) the fraction of the segment inside the obstacle, Cyrus-Beck clipping
            as ``Polytope.segment_overlap``.
        depth: (n_obstacles,) [m] the largest ``Polytope.penetration`` of the pairs'
            segment ends, per obstacle (0 for an obstacle in no pair).
    """
    n_pairs = segments.shape[0]
    overlap = np.zeros(n_pairs)
    depth = np.zeros(n_obstacles)
    for i in range(n_pairs):
        q = segments[i]
        k = obstacles[i]
        ax, ay, az = starts[q, 0], starts[q, 1], starts[q, 2]
        bx, by, bz = ends[q, 0], ends[q, 1], ends[q, 2]
        dx, dy, dz = bx - ax, by - ay, bz - az
        t_enter = -math.inf
        t_exit = math.inf
        parallel_outside = False
        worst_a = -math.inf
        worst_b = -math.inf
        for f in range(face_starts[k], face_starts[k + 1]):
            nx, ny, nz = normals[f, 0], normals[f, 1], normals[f, 2]
            along_a = ax * nx + ay * ny + az * nz
            sd_b = (bx * nx + by * ny + bz * nz) - offsets[f]
            worst_a = max(worst_a, along_a - offsets[f])
            worst_b = max(worst_b, sd_b)
            num = offsets[f] - along_a  # slack at t = 0
            den = dx * nx + dy * ny + dz * nz
            if den < 0.0:
                t_enter = max(t_enter, num / den)
            elif den > 0.0:
                t_exit = min(t_exit, num / den)
            elif num < 0.0:
                parallel_outside = True
        if not parallel_outside:
            # np.maximum / np.minimum / np.clip as Polytope.segment_overlap applies them.
            lo = t_enter if t_enter > 0.0 else 0.0
            hi = t_exit if t_exit < 1.0 else 1.0
            inside = hi - lo
            overlap[i] = 0.0 if not inside > 0.0 else min(inside, 1.0)
        depth[k] = max(depth[k], -worst_a, -worst_b)
    return overlap, depth


@compiled
def near_distances(
    normals: np.ndarray,
    offsets: np.ndarray,
    face_starts: np.ndarray,
    is_box: np.ndarray,
    lower: np.ndarray,
    upper: np.ndarray,
    centres: np.ndarray,
    points: np.ndarray,
    chunk: int,
    pair_chunks: np.ndarray,
    pair_obstacles: np.ndarray,
    limit: float,
) -> tuple[np.ndarray, np.ndarray]:
    """Exact smallest distance [m] from each obstacle to the samples of its chunks.

    ``points`` (m, 3) are the samples; chunk ``c`` holds samples ``c * chunk`` up to
    ``(c + 1) * chunk`` (exclusive). The pairs ``(pair_chunks[i], pair_obstacles[i])`` come
    sorted by obstacle, then chunk. A box's distance is the closed form of
    ``Polytope.distances``; another polytope's is ``polytope_kernels.min_point_distance``
    over its chunks' samples in path order, exact whenever it is at most ``limit`` (else
    ``inf`` or exact).

    Returns:
        obstacles: (u,) the obstacles of the pairs, ascending.
        distance: (u,) [m] each one's smallest distance.
    """
    n_pairs = pair_chunks.shape[0]
    m = points.shape[0]
    ids = np.empty(n_pairs, dtype=np.int64)
    best = np.empty(n_pairs)
    buffer = np.empty((m, 3))
    u = 0
    i = 0
    while i < n_pairs:
        k = pair_obstacles[i]
        j = i
        while j < n_pairs and pair_obstacles[j] == k:
            j += 1
        d_best = math.inf
        if is_box[k]:
            for e in range(i, j):
                for s in range(pair_chunks[e] * chunk, min((pair_chunks[e] + 1) * chunk, m)):
                    total = 0.0
                    for axis in range(3):
                        # np.maximum(np.maximum(lo - p, p - hi), 0.0), then the norm's sum.
                        below = lower[k, axis] - points[s, axis]
                        above = points[s, axis] - upper[k, axis]
                        excess = below if below > above else above
                        excess = excess if excess > 0.0 else 0.0
                        total += excess * excess
                    d_best = min(d_best, math.sqrt(total))
        else:
            count = 0
            for e in range(i, j):
                for s in range(pair_chunks[e] * chunk, min((pair_chunks[e] + 1) * chunk, m)):
                    buffer[count, 0] = points[s, 0]
                    buffer[count, 1] = points[s, 1]
                    buffer[count, 2] = points[s, 2]
                    count += 1
            d_best, _ = min_point_distance(
                normals,
                offsets,
                face_starts[k],
                face_starts[k + 1],
                centres[k],
                buffer[:count],
                limit,
            )
        ids[u] = k
        best[u] = d_best
        u += 1
        i = j
    return ids[:u].copy(), best[:u].copy()
