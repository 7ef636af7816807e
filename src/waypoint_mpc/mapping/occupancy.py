"""The online map: a voxel grid of unknown, free and occupied cells over the environment box,
whose occupied voxels are merged into axis-aligned boxes for the planner and the controller
(docs/unknown.md §3).

A beam from ``o`` along ``d`` that returns at range ``r`` crossed free space up to ``r``:
every voxel its segment ``[0, r)`` passes through before the voxel holding the return is
marked free, and that voxel occupied. A beam without a return marks free the voxels up to
the sensor's range. The voxels are walked exactly in the order the ray meets them
(Amanatides and Woo's traversal, compiled).

The world is static, so the rule is one-sided: a voxel that holds a return stays occupied
(a later beam that grazes it does not clear it); a free voxel that later holds a return
becomes occupied. So every return lies in an occupied voxel, and a free voxel is one that
some beam crossed before its return and none ended in.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from waypoint_mpc.compilation import compiled
from waypoint_mpc.world.environment import EnvironmentBox
from waypoint_mpc.world.obstacle_set import ObstacleSet

FloatArray = NDArray[np.float64]
IntArray = NDArray[np.int64]

UNKNOWN, FREE, OCCUPIED = 0, 1, 2
"""Voxel states."""

DEFAULT_RESOLUTION_M = 0.5
"""[m] the default voxel edge (docs/unknown.md §3: the trade-off)."""

PIECE_TOLERANCE_M = 1e-9
"""[m] a beam's last piece shorter than this (it ends on a voxel plane) enters no voxel."""

MAX_VOXELS = 1 << 25
"""The map's voxels are at most this many (32 Mi, one byte each): a larger environment box
doubles the voxel edge until it fits (the summary reports the edge used)."""


@compiled
def _enter_box(
    origin: np.ndarray, direction: np.ndarray, lower: np.ndarray, upper: np.ndarray, t1: float
) -> tuple[float, float]:
    """The parameter interval of the ray inside the box (empty: t0 > t1)."""
    t0 = 0.0
    for a in range(3):
        if direction[a] == 0.0:
            if origin[a] < lower[a] or origin[a] > upper[a]:
                return 1.0, 0.0
            continue
        p = (lower[a] - origin[a]) / direction[a]
        q = (upper[a] - origin[a]) / direction[a]
        if p > q:
            p, q = q, p
        t0 = max(t0, p)
        t1 = min(t1, q)
    return t0, t1


@compiled
def trace_ray(
    origin: np.ndarray,
    direction: np.ndarray,
    length: float,
    lower: np.ndarray,
    resolution: float,
    dims: np.ndarray,
    out: np.ndarray,
) -> int:
    """The voxels (flat indices ``(i * ny + j) * nz + k``) the segment ``origin + t
    direction``, ``0 <= t < length``, passes through inside the grid, in order, written into
    ``out``; returns how many (at most ``out``'s size)."""
    ny, nz = dims[1], dims[2]
    upper = np.empty(3)
    for a in range(3):
        upper[a] = lower[a] + dims[a] * resolution
    t0, t1 = _enter_box(origin, direction, lower, upper, length)
    if t0 >= t1:
        return 0
    index = np.empty(3, dtype=np.int64)
    step = np.zeros(3, dtype=np.int64)
    t_next = np.full(3, np.inf)
    t_delta = np.full(3, np.inf)
    for a in range(3):
        x = origin[a] + t0 * direction[a]
        i = math.floor((x - lower[a]) / resolution)
        index[a] = min(max(i, 0), dims[a] - 1)
        if direction[a] > 0.0:
            step[a] = 1
            t_delta[a] = resolution / direction[a]
            t_next[a] = (lower[a] + (index[a] + 1) * resolution - origin[a]) / direction[a]
        elif direction[a] < 0.0:
            step[a] = -1
            t_delta[a] = -resolution / direction[a]
            t_next[a] = (lower[a] + index[a] * resolution - origin[a]) / direction[a]
    count = 0
    while count < out.shape[0]:
        out[count] = (index[0] * ny + index[1]) * nz + index[2]
        count += 1
        a = 0
        if t_next[1] < t_next[a]:
            a = 1
        if t_next[2] < t_next[a]:
            a = 2
        if t_next[a] >= t1 - PIECE_TOLERANCE_M:  # a return on a voxel plane ends there
            break
        index[a] += step[a]
        if index[a] < 0 or index[a] >= dims[a]:
            break
        t_next[a] += t_delta[a]
    return count


@compiled
def integrate_beams(
    origin: np.ndarray,
    directions: np.ndarray,
    ranges: np.ndarray,
    free_to: np.ndarray,
    lower: np.ndarray,
    resolution: float,
    dims: np.ndarray,
    traced: np.ndarray,
    state: np.ndarray,
    scratch: np.ndarray,
) -> tuple[int, int]:
    """Mark each beam's return's voxel occupied and, for the beams ``traced``, its crossed
    voxels free (module docstring); returns (voxels newly occupied, voxels newly free)."""
    new_occupied = 0
    new_free = 0
    for b in range(directions.shape[0]):
        d = directions[b]
        hit_voxel = -1
        r = ranges[b]
        if math.isfinite(r):
            inside = True
            flat = 0
            for a in range(3):
                i = math.floor((origin[a] + r * d[a] - lower[a]) / resolution)
                if i < 0 or i >= dims[a]:
                    inside = False
                flat = flat * dims[a] + i
            if inside:
                hit_voxel = flat
        count = 0
        if traced[b]:
            count = trace_ray(origin, d, free_to[b], lower, resolution, dims, scratch)
        for e in range(count):
            c = scratch[e]
            if c == hit_voxel:
                break
            if state[c] == UNKNOWN:
                state[c] = FREE
                new_free += 1
        if hit_voxel >= 0 and state[hit_voxel] != OCCUPIED:
            if state[hit_voxel] == FREE:
                new_free -= 1
            state[hit_voxel] = OCCUPIED
            new_occupied += 1
    return new_occupied, new_free


@compiled
def merge_occupied(state: np.ndarray, dims: np.ndarray) -> np.ndarray:
    """Greedy boxes covering exactly the occupied voxels: from each uncovered occupied voxel
    (in index order) grow along z, then y, then x while the whole face stays occupied and
    uncovered. Returns (m, 6) ``[i0, j0, k0, i1, j1, k1]`` (inclusive voxel ranges)."""
    nx, ny, nz = dims[0], dims[1], dims[2]
    grid = state.reshape((nx, ny, nz))
    used = np.zeros((nx, ny, nz), dtype=np.bool_)
    boxes = np.empty((16, 6), dtype=np.int64)
    m = 0
    for i in range(nx):
        for j in range(ny):
            for k in range(nz):
                if grid[i, j, k] != OCCUPIED or used[i, j, k]:
                    continue
                k1 = k
                while k1 + 1 < nz and grid[i, j, k1 + 1] == OCCUPIED and not used[i, j, k1 + 1]:
                    k1 += 1
                j1 = j
                while j1 + 1 < ny:
                    ok = True
                    for kk in range(k, k1 + 1):
                        if grid[i, j1 + 1, kk] != OCCUPIED or used[i, j1 + 1, kk]:
                            ok = False
                            break
                    if not ok:
                        break
                    j1 += 1
                i1 = i
                while i1 + 1 < nx:
                    ok = True
                    for jj in range(j, j1 + 1):
                        for kk in range(k, k1 + 1):
                            if grid[i1 + 1, jj, kk] != OCCUPIED or used[i1 + 1, jj, kk]:
                                ok = False
                                break
                        if not ok:
                            break
                    if not ok:
                        break
                    i1 += 1
                used[i : i1 + 1, j : j1 + 1, k : k1 + 1] = True
                if m == boxes.shape[0]:
                    grown = np.empty((2 * m, 6), dtype=np.int64)
                    grown[:m] = boxes
                    boxes = grown
                boxes[m, 0], boxes[m, 1], boxes[m, 2] = i, j, k
                boxes[m, 3], boxes[m, 4], boxes[m, 5] = i1, j1, k1
                m += 1
    return boxes[:m].copy()


@dataclass(frozen=True, slots=True)
class MapCounts:
    """The map's voxel counts."""

    occupied: int
    free: int
    unknown: int


class VoxelMap:
    """The voxel map over ``environment`` at ``resolution`` [m] (coarsened to fit
    :data:`MAX_VOXELS`); see the module docstring."""

    def __init__(self, environment: EnvironmentBox, resolution: float = DEFAULT_RESOLUTION_M):
        self.lower = np.ascontiguousarray(environment.lower, dtype=float)
        size = np.asarray(environment.upper, dtype=float) - self.lower
        res = float(resolution)
        while True:
            dims = np.maximum(np.ceil(size / res - 1e-9), 1).astype(np.int64)
            if int(np.prod(dims)) <= MAX_VOXELS:
                break
            res *= 2.0
        self.resolution = res
        self.dims = np.ascontiguousarray(dims)
        self.state = np.zeros(int(np.prod(dims)), dtype=np.int8)
        self._scratch = np.empty(int(dims.sum()) + 8, dtype=np.int64)
        self.n_occupied = 0
        self.n_free = 0

    def integrate(
        self, origin: FloatArray, directions: FloatArray, ranges: FloatArray, free_to: FloatArray
    ) -> int:
        """Add one scan's beams; returns how many voxels became occupied.

        Every return marks its voxel occupied; free space is traced along one beam per
        voxel where beams end (the first in beam order): beams that end in the same voxel
        cross nearly the same voxels from the same origin, and a dense scan has many (a
        VLP-16's 0.2 deg azimuths are 3.5 cm apart at 10 m). A voxel only the others
        crossed stays unknown, so free space is never overstated."""
        o = np.ascontiguousarray(origin, dtype=float)
        ends = self.voxel_of(o + free_to[:, None] * directions)
        traced = np.zeros(ends.shape[0], dtype=np.bool_)
        traced[np.unique(ends, return_index=True)[1]] = True
        occupied, free = integrate_beams(
            o,
            directions,
            ranges,
            free_to,
            self.lower,
            self.resolution,
            self.dims,
            traced,
            self.state,
            self._scratch,
        )
        self.n_occupied += int(occupied)
        self.n_free += int(free)
        return int(occupied)

    @property
    def counts(self) -> MapCounts:
        return MapCounts(
            self.n_occupied, self.n_free, self.state.size - self.n_occupied - self.n_free
        )

    def voxel_of(self, points: FloatArray) -> IntArray:
        """Flat voxel indices of ``points`` (m, 3) (-1 outside the grid)."""
        ijk = np.floor((np.atleast_2d(points) - self.lower) / self.resolution).astype(np.int64)
        inside = np.all((ijk >= 0) & (ijk < self.dims), axis=1)
        flat = (ijk[:, 0] * self.dims[1] + ijk[:, 1]) * self.dims[2] + ijk[:, 2]
        return np.where(inside, flat, -1)

    def boxes(self) -> tuple[FloatArray, FloatArray]:
        """The occupied voxels merged into boxes: corners [m] (m, 3) each."""
        ranges = merge_occupied(self.state, self.dims)
        lo = self.lower + ranges[:, :3] * self.resolution
        hi = self.lower + (ranges[:, 3:] + 1) * self.resolution
        return lo, hi

    def obstacle_set(self, name_prefix: str = "map") -> ObstacleSet:
        lo, hi = self.boxes()
        return ObstacleSet.from_boxes(lo, hi, name_prefix=name_prefix)
