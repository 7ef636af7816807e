"""Exact rays against the true convex obstacles, found through the world's grid
(docs/unknown.md §2).

A range sensor's beam is the ray ``o + t d`` (``d`` a unit vector, ``0 <= t <= t_max``). Its
return is the first obstacle it enters: for a convex polytope ``N r <= b`` that is the
Cyrus-Beck clip of the ray by every face (``t_in`` the largest entering-face parameter,
``t_out`` the smallest leaving one; a hit when ``t_in <= t_out``), exact up to rounding for
boxes, rotated boxes and general hulls alike.

Candidates come from the world's grid (:class:`~waypoint_mpc.world.spatial_index.
ObstacleGrid`, horizontal cells): the ray's horizontal trace walks the cells it crosses in
order (Amanatides and Woo's traversal, in 2-D), testing each cell's obstacles once (a stamp
per obstacle), and stops at the first cell whose far edge lies beyond the nearest hit found
so far: an obstacle entered before that edge would be listed in a cell already walked. A
beam in a city therefore costs the obstacles near its path, not the city.

Everything here is compiled (``waypoint_mpc.compilation``); :func:`cast_rays` casts a whole
scan in one call.
"""

from __future__ import annotations

import math

import numpy as np
from numpy.typing import NDArray

from waypoint_mpc.compilation import compiled, inlined
from waypoint_mpc.world.obstacle_set import ObstacleSet

FloatArray = NDArray[np.float64]
IntArray = NDArray[np.int64]


@inlined
def polytope_ray_entry(
    normals: np.ndarray,
    offsets: np.ndarray,
    start: int,
    stop: int,
    origin: np.ndarray,
    direction: np.ndarray,
    reach: float,
) -> float:
    """Where the ray ``origin + t direction``, ``0 <= t <= reach``, enters the polytope of
    faces ``start:stop`` (Cyrus-Beck): 0 if ``origin`` is inside, inf if it misses."""
    lo, hi = 0.0, reach
    for k in range(start, stop):
        room = offsets[k] - (
            normals[k, 0] * origin[0] + normals[k, 1] * origin[1] + normals[k, 2] * origin[2]
        )
        rate = normals[k, 0] * direction[0] + normals[k, 1] * direction[1]
        rate += normals[k, 2] * direction[2]
        if rate > 0.0:
            hi = min(hi, room / rate)
        elif rate < 0.0:
            lo = max(lo, room / rate)
        elif room < 0.0:
            return math.inf  # parallel to a face, outside it
        if lo > hi:
            return math.inf
    return lo


@inlined
def _slab(o: float, d: float, lo: float, hi: float, t0: float, t1: float) -> tuple[float, float]:
    """The ray's parameter interval ``[t0, t1]`` cut to the slab ``lo <= o + t d <= hi``."""
    if d == 0.0:
        if o < lo or o > hi:
            return 1.0, 0.0  # empty
        return t0, t1
    a = (lo - o) / d
    b = (hi - o) / d
    if a > b:
        a, b = b, a
    return max(t0, a), min(t1, b)


@inlined
def _box_meets(
    lower: np.ndarray, upper: np.ndarray, k: int, o: np.ndarray, d: np.ndarray, reach: float
) -> bool:
    t0, t1 = 0.0, reach
    for axis in range(3):
        t0, t1 = _slab(o[axis], d[axis], lower[k, axis], upper[k, axis], t0, t1)
        if t0 > t1:
            return False
    return True


@compiled
def first_hit(
    origin: np.ndarray,
    direction: np.ndarray,
    reach: float,
    normals: np.ndarray,
    offsets: np.ndarray,
    face_starts: np.ndarray,
    params: np.ndarray,
    starts: np.ndarray,
    items: np.ndarray,
    lower: np.ndarray,
    upper: np.ndarray,
    stamps: np.ndarray,
) -> tuple[float, int]:
    """The first obstacle the ray meets within ``reach`` [m] and where: ``(t, k)``, or
    ``(inf, -1)``. ``params, starts, items, lower, upper`` are the grid's
    (:class:`ObstacleGrid`), ``stamps`` its scratch (n + 1,)."""
    n = lower.shape[0]
    if n == 0:
        return math.inf, -1
    x0, y0, cx, cy = params[0], params[1], params[2], params[3]
    nx, ny = int(params[4]), int(params[5])
    # The part of the ray over the grid's rectangle.
    t_in, t_out = _slab(origin[0], direction[0], x0, x0 + nx * cx, 0.0, reach)
    t_in, t_out = _slab(origin[1], direction[1], y0, y0 + ny * cy, t_in, t_out)
    if t_in > t_out:
        return math.inf, -1
    px = origin[0] + t_in * direction[0]
    py = origin[1] + t_in * direction[1]
    ix = min(max((math.floor((px - x0) / cx)), 0), nx - 1)
    iy = min(max((math.floor((py - y0) / cy)), 0), ny - 1)
    # Amanatides-Woo: the parameter of the next cell edge on each axis, and its increment.
    step_x, step_y = 0, 0
    next_x, next_y = math.inf, math.inf
    delta_x, delta_y = math.inf, math.inf
    if direction[0] > 0.0:
        step_x, delta_x = 1, cx / direction[0]
        next_x = (x0 + (ix + 1) * cx - origin[0]) / direction[0]
    elif direction[0] < 0.0:
        step_x, delta_x = -1, -cx / direction[0]
        next_x = (x0 + ix * cx - origin[0]) / direction[0]
    if direction[1] > 0.0:
        step_y, delta_y = 1, cy / direction[1]
        next_y = (y0 + (iy + 1) * cy - origin[1]) / direction[1]
    elif direction[1] < 0.0:
        step_y, delta_y = -1, -cy / direction[1]
        next_y = (y0 + iy * cy - origin[1]) / direction[1]
    stamps[n] += 1
    mark = stamps[n]
    best, best_k = math.inf, -1
    while True:
        c = ix * ny + iy
        for e in range(starts[c], starts[c + 1]):
            k = items[e]
            if stamps[k] == mark:
                continue
            stamps[k] = mark
            if not _box_meets(lower, upper, k, origin, direction, min(reach, best)):
                continue
            t = polytope_ray_entry(
                normals, offsets, face_starts[k], face_starts[k + 1], origin, direction, reach
            )
            if t < best:
                best, best_k = t, k
        cell_end = min(next_x, next_y)
        if best <= cell_end or cell_end >= t_out:
            break
        if next_x < next_y:
            ix += step_x
            next_x += delta_x
            if ix < 0 or ix >= nx:
                break
        else:
            iy += step_y
            next_y += delta_y
            if iy < 0 or iy >= ny:
                break
    return best, best_k


@compiled
def cast_rays(
    origin: np.ndarray,
    directions: np.ndarray,
    reach: float,
    normals: np.ndarray,
    offsets: np.ndarray,
    face_starts: np.ndarray,
    params: np.ndarray,
    starts: np.ndarray,
    items: np.ndarray,
    lower: np.ndarray,
    upper: np.ndarray,
    stamps: np.ndarray,
    ranges: np.ndarray,
    obstacles: np.ndarray,
) -> int:
    """:func:`first_hit` for every unit row of ``directions`` (m, 3) from ``origin``: the
    ranges [m] into ``ranges`` (inf: no return within ``reach``) and the obstacle hit into
    ``obstacles`` (-1: none); returns the number of returns."""
    hits = 0
    for i in range(directions.shape[0]):
        t, k = first_hit(
            origin,
            directions[i],
            reach,
            normals,
            offsets,
            face_starts,
            params,
            starts,
            items,
            lower,
            upper,
            stamps,
        )
        ranges[i] = t
        obstacles[i] = k
        if k >= 0:
            hits += 1
    return hits


class RayCaster:
    """Cast rays against ``obstacles`` (the true world) through their grid.

    One caster per flight: it owns the grid's stamp scratch (not shared between threads).
    """

    def __init__(self, obstacles: ObstacleSet) -> None:
        self.obstacles = obstacles
        grid = obstacles.grid
        self._arrays = (
            np.ascontiguousarray(obstacles.normals),
            np.ascontiguousarray(obstacles.offsets),
            np.ascontiguousarray(obstacles.face_starts),
            np.ascontiguousarray(grid.params),
            np.ascontiguousarray(grid.starts),
            np.ascontiguousarray(grid.items),
            np.ascontiguousarray(grid.lower),
            np.ascontiguousarray(grid.upper),
        )
        self._stamps = np.zeros(len(obstacles) + 1, dtype=np.int64)

    def cast(
        self, origin: FloatArray, directions: FloatArray, reach: float
    ) -> tuple[FloatArray, IntArray]:
        """Ranges [m] (m,) (inf: no return within ``reach``) and obstacle indices (m,) (-1:
        none) of the unit ``directions`` (m, 3) from ``origin`` (3,)."""
        d = np.ascontiguousarray(directions, dtype=np.float64)
        ranges = np.empty(d.shape[0])
        hit = np.empty(d.shape[0], dtype=np.int64)
        normals, offsets, face_starts, params, starts, items, lower, upper = self._arrays
        cast_rays(
            np.ascontiguousarray(origin, dtype=np.float64),
            d,
            float(reach),
            normals,
            offsets,
            face_starts,
            params,
            starts,
            items,
            lower,
            upper,
            self._stamps,
            ranges,
            hit,
        )
        return ranges, hit
