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

BLOCK_VOXELS = 32
"""The box merge works block by block, this many voxels a side (16 m at 0.5 m): an update
re-merges the blocks it touched; a wall longer than a block is one box a block."""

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
def _end_voxel(
    origin: np.ndarray,
    d: np.ndarray,
    length: float,
    lower: np.ndarray,
    resolution: float,
    dims: np.ndarray,
) -> int:
    """The voxel where the segment ``origin + t d``, ``0 <= t < length``, ends inside the
    grid (its last voxel, the grid's edge for one that leaves it), -1 if it misses the grid."""
    upper = np.empty(3)
    for a in range(3):
        upper[a] = lower[a] + dims[a] * resolution
    t0, t1 = _enter_box(origin, d, lower, upper, length)
    if t0 >= t1:
        return -1
    t = max(t0, t1 - 0.5 * PIECE_TOLERANCE_M)
    flat = 0
    for a in range(3):
        i = math.floor((origin[a] + t * d[a] - lower[a]) / resolution)
        flat = flat * dims[a] + min(max(i, 0), dims[a] - 1)
    return flat


@compiled
def _free_walk(
    origin: np.ndarray,
    d: np.ndarray,
    t0: float,
    t1: float,
    lower: np.ndarray,
    resolution: float,
    dims: np.ndarray,
    cap: int,
    hit_voxel: int,
    state: np.ndarray,
) -> int:
    """Mark free the unknown voxels the segment ``origin + t d``, ``t0 <= t < t1`` (the
    grid's part of it, :func:`_enter_box`), passes through, in order, up to the voxel
    ``hit_voxel`` (excluded) and at most ``cap`` voxels; returns how many became free.

    The walk of :func:`trace_ray` with the same arithmetic in the same order (so the same
    voxels, bit for bit), on scalars: no array is allocated per beam."""
    nx, ny, nz = dims[0], dims[1], dims[2]
    ix = min(max(math.floor((origin[0] + t0 * d[0] - lower[0]) / resolution), 0), nx - 1)
    iy = min(max(math.floor((origin[1] + t0 * d[1] - lower[1]) / resolution), 0), ny - 1)
    iz = min(max(math.floor((origin[2] + t0 * d[2] - lower[2]) / resolution), 0), nz - 1)
    sx, dtx, tx = _walk_axis(origin[0], d[0], lower[0], resolution, ix)
    sy, dty, ty = _walk_axis(origin[1], d[1], lower[1], resolution, iy)
    sz, dtz, tz = _walk_axis(origin[2], d[2], lower[2], resolution, iz)
    new_free = 0
    count = 0
    while count < cap:
        c = (ix * ny + iy) * nz + iz
        count += 1
        if c == hit_voxel:
            break
        if state[c] == UNKNOWN:
            state[c] = FREE
            new_free += 1
        a, t_min = 0, tx
        if ty < t_min:
            a, t_min = 1, ty
        if tz < t_min:
            a, t_min = 2, tz
        if t_min >= t1 - PIECE_TOLERANCE_M:  # a return on a voxel plane ends there
            break
        if a == 0:
            ix += sx
            if ix < 0 or ix >= nx:
                break
            tx += dtx
        elif a == 1:
            iy += sy
            if iy < 0 or iy >= ny:
                break
            ty += dty
        else:
            iz += sz
            if iz < 0 or iz >= nz:
                break
            tz += dtz
    return new_free


@compiled
def _walk_axis(
    origin: float, d: float, lower: float, resolution: float, index: int
) -> tuple[int, float, float]:
    """One axis of the voxel walk from voxel ``index``: its step, the parameter per voxel
    and the parameter of the next voxel plane (as :func:`trace_ray`)."""
    if d > 0.0:
        return 1, resolution / d, (lower + (index + 1) * resolution - origin) / d
    if d < 0.0:
        return -1, -resolution / d, (lower + index * resolution - origin) / d
    return 0, np.inf, np.inf


@compiled
def integrate_beams(
    origin: np.ndarray,
    directions: np.ndarray,
    ranges: np.ndarray,
    free_to: np.ndarray,
    lower: np.ndarray,
    resolution: float,
    dims: np.ndarray,
    state: np.ndarray,
    marks: np.ndarray,
    scratch: np.ndarray,
    ends: np.ndarray,
    occupied_out: np.ndarray,
) -> tuple[int, int]:
    """Mark each beam's return's voxel occupied and trace free space along one beam per
    voxel where beams end, the first in beam order (``marks``: one byte a voxel, zero on
    entry and on exit; ``ends`` scratch of one slot a beam; a walk is at most ``scratch``'s
    size long). The voxels newly occupied go to ``occupied_out`` (one slot a beam); returns
    (voxels newly occupied, newly free)."""
    new_occupied = 0
    new_free = 0
    n_ends = 0
    upper = np.empty(3)
    for a in range(3):
        upper[a] = lower[a] + dims[a] * resolution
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
        if free_to[b] > 0.0:
            t0, t1 = _enter_box(origin, d, lower, upper, free_to[b])
            if t0 < t1:  # the end voxel (as _end_voxel), then the walk (as trace_ray)
                t = max(t0, t1 - 0.5 * PIECE_TOLERANCE_M)
                end = 0
                for a in range(3):
                    i = math.floor((origin[a] + t * d[a] - lower[a]) / resolution)
                    end = end * dims[a] + min(max(i, 0), dims[a] - 1)
                if marks[end] == 0:
                    marks[end] = 1
                    ends[n_ends] = end
                    n_ends += 1
                    new_free += _free_walk(
                        origin,
                        d,
                        t0,
                        t1,
                        lower,
                        resolution,
                        dims,
                        scratch.shape[0],
                        hit_voxel,
                        state,
                    )
        if hit_voxel >= 0 and state[hit_voxel] != OCCUPIED:
            if state[hit_voxel] == FREE:
                new_free -= 1
            state[hit_voxel] = OCCUPIED
            occupied_out[new_occupied] = hit_voxel
            new_occupied += 1
    for e in range(n_ends):
        marks[ends[e]] = 0
    return new_occupied, new_free


@compiled
def merge_occupied(state: np.ndarray, dims: np.ndarray) -> np.ndarray:
    """Greedy boxes covering exactly the occupied voxels of the whole grid
    (:func:`merge_region`)."""
    return merge_region(state, dims, 0, dims[0], 0, dims[1], 0, dims[2])


@compiled
def merge_region(
    state: np.ndarray, dims: np.ndarray, i0: int, i1: int, j0: int, j1: int, k0: int, k1: int
) -> np.ndarray:
    """Greedy boxes covering exactly the occupied voxels of the region ``[i0, i1) x [j0, j1)
    x [k0, k1)``: from each uncovered occupied voxel (in index order) grow along z, then y,
    then x while the whole face stays occupied, uncovered and in the region. Returns (m, 6)
    ``[i, j, k, i_last, j_last, k_last]`` (inclusive voxel ranges, grid indices)."""
    nx, ny, nz = dims[0], dims[1], dims[2]
    grid = state.reshape((nx, ny, nz))
    used = np.zeros((i1 - i0, j1 - j0, k1 - k0), dtype=np.bool_)
    boxes = np.empty((16, 6), dtype=np.int64)
    m = 0
    for i in range(i0, i1):
        for j in range(j0, j1):
            for k in range(k0, k1):
                if grid[i, j, k] != OCCUPIED or used[i - i0, j - j0, k - k0]:
                    continue
                ke = k
                while (
                    ke + 1 < k1
                    and grid[i, j, ke + 1] == OCCUPIED
                    and not used[i - i0, j - j0, ke + 1 - k0]
                ):
                    ke += 1
                je = j
                while je + 1 < j1:
                    ok = True
                    for kk in range(k, ke + 1):
                        if grid[i, je + 1, kk] != OCCUPIED or used[i - i0, je + 1 - j0, kk - k0]:
                            ok = False
                            break
                    if not ok:
                        break
                    je += 1
                ie = i
                while ie + 1 < i1:
                    ok = True
                    for jj in range(j, je + 1):
                        for kk in range(k, ke + 1):
                            if (
                                grid[ie + 1, jj, kk] != OCCUPIED
                                or used[ie + 1 - i0, jj - j0, kk - k0]
                            ):
                                ok = False
                                break
                        if not ok:
                            break
                    if not ok:
                        break
                    ie += 1
                used[i - i0 : ie + 1 - i0, j - j0 : je + 1 - j0, k - k0 : ke + 1 - k0] = True
                if m == boxes.shape[0]:
                    grown = np.empty((2 * m, 6), dtype=np.int64)
                    grown[:m] = boxes
                    boxes = grown
                boxes[m, 0], boxes[m, 1], boxes[m, 2] = i, j, k
                boxes[m, 3], boxes[m, 4], boxes[m, 5] = ie, je, ke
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
    :data:`MAX_VOXELS`); see the module docstring.

    The boxes are merged block by block (:data:`BLOCK_VOXELS` voxels a side): a scan
    re-merges only the blocks where voxels became occupied, so an update costs the region
    it touched, not the grid (a box never crosses a block's side)."""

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
        self._marks = np.zeros(self.state.size, dtype=np.int8)
        self.scratch = np.empty(int(dims.sum()) + 8, dtype=np.int64)
        self._beam_buffers = (np.empty(0, dtype=np.int64), np.empty(0, dtype=np.int64))
        self._blocks = -(-self.dims // BLOCK_VOXELS)
        self._block_boxes: dict[int, IntArray] = {}
        self._dirty: set[int] = set()
        self._merged: tuple[FloatArray, FloatArray] | None = (np.zeros((0, 3)), np.zeros((0, 3)))
        self._obstacle_sets: dict[str, tuple[FloatArray, ObstacleSet]] = {}
        self._names: dict[str, list[str]] = {}  # "map.0", "map.1", ... made once each
        self.n_occupied = 0
        self.n_free = 0
        self.last_changed: FloatArray = np.zeros((0, 3))
        """The centres [m] of the voxels the last scan made occupied."""

    def integrate(
        self, origin: FloatArray, directions: FloatArray, ranges: FloatArray, free_to: FloatArray
    ) -> int:
        """Add one scan's beams; returns how many voxels became occupied.

        Every return marks its voxel occupied; free space is traced along one beam per
        voxel where beams end (the first in beam order; a beam that leaves the grid ends
        where it leaves): beams that end in the same voxel cross nearly the same voxels
        from the same origin, and a dense scan has many (a VLP-16's 0.2 deg azimuths are
        3.5 cm apart at 10 m). A voxel only the others crossed stays unknown, so free space
        is never overstated."""
        o = np.ascontiguousarray(origin, dtype=float)
        n = directions.shape[0]
        if self._beam_buffers[0].shape[0] < n:
            self._beam_buffers = (np.empty(n, dtype=np.int64), np.empty(n, dtype=np.int64))
        ends, occupied_out = self._beam_buffers
        occupied, free = integrate_beams(
            o,
            np.ascontiguousarray(directions, dtype=float),
            np.ascontiguousarray(ranges, dtype=float),
            np.ascontiguousarray(free_to, dtype=float),
            self.lower,
            self.resolution,
            self.dims,
            self.state,
            self._marks,
            self.scratch,
            ends,
            occupied_out,
        )
        self.n_occupied += int(occupied)
        self.n_free += int(free)
        self.last_changed = np.zeros((0, 3))
        if occupied:
            self._touch(occupied_out[:occupied])
            self.last_changed = self.centres(occupied_out[:occupied])
        return int(occupied)

    def centres(self, voxels: IntArray) -> FloatArray:
        """The centres [m] (m, 3) of the voxels ``voxels`` (flat indices)."""
        ny, nz = int(self.dims[1]), int(self.dims[2])
        i, rest = np.divmod(np.asarray(voxels, dtype=np.int64), ny * nz)
        j, k = np.divmod(rest, nz)
        return self.lower + (np.stack([i, j, k], axis=1) + 0.5) * self.resolution

    def _touch(self, voxels: IntArray) -> None:
        """The blocks holding ``voxels`` (flat) need merging again."""
        ny, nz = int(self.dims[1]), int(self.dims[2])
        i, rest = np.divmod(voxels, ny * nz)
        j, k = np.divmod(rest, nz)
        _, by, bz = (int(b) for b in self._blocks)
        block = ((i // BLOCK_VOXELS) * by + j // BLOCK_VOXELS) * bz + k // BLOCK_VOXELS
        self._dirty.update(np.unique(block).tolist())
        self._merged = None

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
        """The occupied voxels merged into boxes: corners [m] (m, 3) each, block by block
        in block order."""
        if self._merged is None:
            _, by, bz = (int(b) for b in self._blocks)
            for block in sorted(self._dirty):
                bi, rest = divmod(block, by * bz)
                bj, bk = divmod(rest, bz)
                lo = np.array([bi, bj, bk]) * BLOCK_VOXELS
                hi = np.minimum(lo + BLOCK_VOXELS, self.dims)
                ranges = merge_region(
                    self.state, self.dims, lo[0], hi[0], lo[1], hi[1], lo[2], hi[2]
                )
                if ranges.shape[0]:
                    self._block_boxes[block] = ranges
            self._dirty.clear()
            parts = [self._block_boxes[b] for b in sorted(self._block_boxes)]
            ranges = np.vstack(parts) if parts else np.zeros((0, 6), dtype=np.int64)
            lo_m = self.lower + ranges[:, :3] * self.resolution
            hi_m = self.lower + (ranges[:, 3:] + 1) * self.resolution
            self._merged = (lo_m, hi_m)
        return self._merged

    def obstacle_set(self, name_prefix: str = "map") -> ObstacleSet:
        """The boxes (:meth:`boxes`) as obstacles named ``name_prefix.k``: built once per
        change of the map (a hand-over and the replans that follow it share it)."""
        lo, hi = self.boxes()
        cached = self._obstacle_sets.get(name_prefix)
        if cached is None or cached[0] is not lo:
            names = self._names.setdefault(name_prefix, [])
            names.extend(f"{name_prefix}.{k}" for k in range(len(names), lo.shape[0]))
            boxes = ObstacleSet.from_boxes(lo, hi, names=names[: lo.shape[0]])
            cached = (lo, boxes)
            self._obstacle_sets[name_prefix] = cached
        return cached[1]
