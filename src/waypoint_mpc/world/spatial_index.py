"""A uniform grid over the obstacles' bounding boxes, so that "what is near here?" costs
the obstacles near here, not the size of the world (docs/method.md §12).

Why a grid, and why in the horizontal plane only. The worlds this tool flies are cities
and cluttered volumes a few tens of metres high and up to kilometres wide: obstacles spread
over x and y, and a column of cells already holds few of them. A grid's query is a handful of
integer operations and array reads, so it runs inside the compiled controller step (no
Python call per step, which a library index such as rtree or scipy's cKDTree would need),
gives the same answer on every machine, and is built in a few vectorised numpy passes (a
100,000-box city in tens of milliseconds). Its weakness, very uneven obstacle sizes, is
bounded when it is built: the cell size doubles until the cell entries number at most
:data:`MAX_ENTRIES_PER_OBSTACLE` per obstacle (plus one per cell), so memory stays linear
in the obstacles whatever their sizes.

Layout (compressed sparse rows): cell ``(ix, iy)`` is ``c = ix * ny + iy``; its obstacles are
``items[starts[c]:starts[c + 1]]``, ascending. Obstacle ``k``'s box is ``lower[k], upper[k]``,
padded outwards by a hair (:data:`BOX_PAD`), so that rounding never drops a true contact:
every query returns a superset of the obstacles whose box meets the query box, and the
callers' exact tests do the rest.

:func:`grid_query` is compiled (numba) and is also called from the controller's compiled
step (``guidance.step_kernel``; the compile cache follows this module:
``waypoint_mpc.compilation``).
"""

from __future__ import annotations

import math

import numpy as np
from numpy.typing import NDArray

from waypoint_mpc.compilation import compiled, inlined

FloatArray = NDArray[np.float64]
IntArray = NDArray[np.int64]

BOX_PAD = 1e-9
"""[m] boxes are padded by this plus 1e-15 of their coordinates' size."""

MAX_ENTRIES_PER_OBSTACLE = 8
"""The grid is coarsened until its entries number at most this per obstacle (plus one per
cell), so obstacles much larger than the typical one cannot blow up its memory."""

MAX_CELLS_PER_AXIS = 4096
"""At most this many cells along x or along y."""


def padded_bounds(lower: FloatArray, upper: FloatArray) -> tuple[FloatArray, FloatArray]:
    """Boxes ``lower, upper`` (n, 3) padded outwards by :data:`BOX_PAD` (and 1e-15 of their
    size), as contiguous float arrays."""
    lo = np.asarray(lower, dtype=float)
    hi = np.asarray(upper, dtype=float)
    lo = np.ascontiguousarray(lo - (BOX_PAD + 1e-15 * np.abs(lo)))
    hi = np.ascontiguousarray(hi + (BOX_PAD + 1e-15 * np.abs(hi)))
    return lo, hi


class ObstacleGrid:
    """The grid over boxes ``lower, upper`` (n, 3) [m]; see the module docstring.

    Attributes:
        lower, upper: the padded boxes (n, 3).
        params: ``[x0, y0, cell_x, cell_y, nx, ny]``: the grid's origin [m], cell size [m]
            and cell counts (floats, for the compiled query).
        starts: (nx * ny + 1,) int offsets into ``items``.
        items: obstacle indices, cell by cell, ascending within a cell.
        stamps: (n + 1,) int scratch of :func:`grid_query` (its last entry the counter),
            for a caller that owns the grid in one thread (a planner's scene); the methods
            below take a fresh one per call, so that one grid (an obstacle set shared by the
            runs of a multi-threaded worker) can be queried from several threads at once.
    """

    def __init__(self, lower: FloatArray, upper: FloatArray) -> None:
        self.lower, self.upper = padded_bounds(lower, upper)
        n = self.lower.shape[0]
        self.stamps = np.zeros(n + 1, dtype=np.int64)
        if n == 0:
            self.params = np.array([0.0, 0.0, 1.0, 1.0, 1.0, 1.0])
            self.starts = np.zeros(2, dtype=np.int64)
            self.items = np.zeros(0, dtype=np.int64)
            return
        x0, y0 = float(self.lower[:, 0].min()), float(self.lower[:, 1].min())
        x1, y1 = float(self.upper[:, 0].max()), float(self.upper[:, 1].max())
        width, depth = max(x1 - x0, 1e-6), max(y1 - y0, 1e-6)
        sizes = np.maximum(self.upper[:, :2] - self.lower[:, :2], 1e-6)
        # About one obstacle per cell in a uniform world, and cells no smaller than the
        # typical obstacle (else each would be listed in many cells).
        cell = max(float(np.median(sizes)), math.sqrt(width * depth / n))
        cell = max(cell, width / MAX_CELLS_PER_AXIS, depth / MAX_CELLS_PER_AXIS)
        while True:
            nx = max(1, math.ceil(width / cell))
            ny = max(1, math.ceil(depth / cell))
            ix0, ix1, iy0, iy1 = self._spans(x0, y0, cell, nx, ny)
            counts = (ix1 - ix0 + 1) * (iy1 - iy0 + 1)
            if int(counts.sum()) <= MAX_ENTRIES_PER_OBSTACLE * n + nx * ny or nx == ny == 1:
                break
            cell *= 2.0
        self.params = np.array([x0, y0, cell, cell, float(nx), float(ny)])
        # Every (obstacle, cell) pair, vectorised: obstacle k's pairs run over its span.
        total = int(counts.sum())
        owner = np.repeat(np.arange(n, dtype=np.int64), counts)
        first = np.repeat(np.cumsum(counts) - counts, counts)
        local = np.arange(total, dtype=np.int64) - first
        span_y = np.repeat(iy1 - iy0 + 1, counts)
        cells = (np.repeat(ix0, counts) + local // span_y) * ny + np.repeat(iy0, counts)
        cells += local % span_y
        order = np.argsort(cells, kind="stable")  # stable: ascending obstacles in a cell
        self.items = np.ascontiguousarray(owner[order])
        self.starts = np.zeros(nx * ny + 1, dtype=np.int64)
        np.cumsum(np.bincount(cells, minlength=nx * ny), out=self.starts[1:])

    def _spans(
        self, x0: float, y0: float, cell: float, nx: int, ny: int
    ) -> tuple[IntArray, IntArray, IntArray, IntArray]:
        def index(values: FloatArray, origin: float, count: int) -> IntArray:
            return np.clip(np.floor((values - origin) / cell), 0, count - 1).astype(np.int64)

        return (
            index(self.lower[:, 0], x0, nx),
            index(self.upper[:, 0], x0, nx),
            index(self.lower[:, 1], y0, ny),
            index(self.upper[:, 1], y0, ny),
        )

    def __len__(self) -> int:
        return int(self.lower.shape[0])

    @property
    def n_cells(self) -> int:
        return int(self.starts.shape[0] - 1)

    def near_box(self, lower: FloatArray, upper: FloatArray) -> IntArray:
        """Obstacles whose (padded) box meets ``[lower, upper]`` (3,) [m], ascending."""
        out = np.empty(len(self), dtype=np.int64)
        count = grid_query(
            self.params,
            self.starts,
            self.items,
            self.lower,
            self.upper,
            np.asarray(lower, dtype=float),
            np.asarray(upper, dtype=float),
            np.zeros(len(self) + 1, dtype=np.int64),
            out,
        )
        return out[:count].copy()

    def near_boxes(self, lower: FloatArray, upper: FloatArray) -> tuple[IntArray, IntArray]:
        """Every (query, obstacle) pair whose boxes meet, for many query boxes ``lower,
        upper`` (m, 3): two index arrays, by query then obstacle."""
        lo = np.ascontiguousarray(lower, dtype=float).reshape(-1, 3)
        hi = np.ascontiguousarray(upper, dtype=float).reshape(-1, 3)
        stamps = np.zeros(len(self) + 1, dtype=np.int64)
        return grid_pairs(
            self.params, self.starts, self.items, self.lower, self.upper, lo, hi, stamps
        )


@inlined
def _cell(position: float, count: int) -> int:
    """The cell holding ``position`` (in cells from the origin), clamped to the grid (an
    infinite or NaN position included)."""
    if not position >= 0.0:
        return 0
    if position >= count - 1:
        return count - 1
    return int(position)


@compiled
def grid_query(
    params: np.ndarray,
    starts: np.ndarray,
    items: np.ndarray,
    lower: np.ndarray,
    upper: np.ndarray,
    query_lower: np.ndarray,
    query_upper: np.ndarray,
    stamps: np.ndarray,
    out: np.ndarray,
) -> int:
    """Write into ``out`` the obstacles whose box meets the box ``query_lower,
    query_upper`` (3,), ascending, and return how many (see :class:`ObstacleGrid`)."""
    n = lower.shape[0]
    if n == 0:
        return 0
    x0, y0, cx, cy = params[0], params[1], params[2], params[3]
    nx, ny = int(params[4]), int(params[5])
    ix0 = _cell((query_lower[0] - x0) / cx, nx)
    ix1 = _cell((query_upper[0] - x0) / cx, nx)
    iy0 = _cell((query_lower[1] - y0) / cy, ny)
    iy1 = _cell((query_upper[1] - y0) / cy, ny)
    stamps[n] += 1  # a fresh mark: no clearing of the scratch between queries
    mark = stamps[n]
    count = 0
    for ix in range(ix0, ix1 + 1):
        for iy in range(iy0, iy1 + 1):
            c = ix * ny + iy
            for e in range(starts[c], starts[c + 1]):
                k = items[e]
                if stamps[k] == mark:
                    continue
                stamps[k] = mark
                if (
                    lower[k, 0] <= query_upper[0]
                    and upper[k, 0] >= query_lower[0]
                    and lower[k, 1] <= query_upper[1]
                    and upper[k, 1] >= query_lower[1]
                    and lower[k, 2] <= query_upper[2]
                    and upper[k, 2] >= query_lower[2]
                ):
                    out[count] = k
                    count += 1
    if ix0 != ix1 or iy0 != iy1:  # one cell's items are ascending already
        out[:count] = np.sort(out[:count])
    return count


@compiled
def grid_pairs(
    params: np.ndarray,
    starts: np.ndarray,
    items: np.ndarray,
    lower: np.ndarray,
    upper: np.ndarray,
    query_lower: np.ndarray,
    query_upper: np.ndarray,
    stamps: np.ndarray,
) -> tuple[np.ndarray, np.ndarray]:
    """:func:`grid_query` for each of many query boxes (m, 3): the (query, obstacle) pairs."""
    m = query_lower.shape[0]
    out = np.empty(lower.shape[0], dtype=np.int64)
    capacity = max(16, 2 * m)
    queries = np.empty(capacity, dtype=np.int64)
    obstacles = np.empty(capacity, dtype=np.int64)
    total = 0
    for q in range(m):
        count = grid_query(
            params, starts, items, lower, upper, query_lower[q], query_upper[q], stamps, out
        )
        if total + count > capacity:
            capacity = max(2 * capacity, total + count)
            grown_q = np.empty(capacity, dtype=np.int64)
            grown_o = np.empty(capacity, dtype=np.int64)
            grown_q[:total] = queries[:total]
            grown_o[:total] = obstacles[:total]
            queries, obstacles = grown_q, grown_o
        for j in range(count):
            queries[total + j] = q
            obstacles[total + j] = out[j]
        total += count
    return queries[:total].copy(), obstacles[:total].copy()
