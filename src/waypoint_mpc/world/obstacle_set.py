"""Many convex obstacles as one stacked H-form, with a spatial index (docs/method.md §12).

A city has thousands of buildings and a cluttered volume hundreds of rocks; one Python
object per obstacle would cost more to build and to walk than the arithmetic they carry.
:class:`ObstacleSet` keeps every obstacle's faces in one array (obstacle ``k`` owns rows
``face_starts[k]:face_starts[k + 1]`` of ``normals`` and ``offsets``, handed out as one
:class:`~waypoint_mpc.world.halfspaces.HalfSpaces` by :meth:`ObstacleSet.halfspaces`; the
compiled kernels take the stacked arrays themselves), its vertices likewise,
its axis-aligned bounding box, and a grid over those boxes (:class:`ObstacleGrid`, built on
first use). It is also a ``Sequence[Polytope]``: indexing or iterating gives each obstacle as
a :class:`Polytope` (made on first access, sharing the stacked arrays), so code written for
a list of polytopes keeps working, and code that must be fast uses the arrays.

Boxes are built without any per-box Python work (:meth:`ObstacleSet.from_boxes`);
general polytopes are built one by one (:class:`Polytope`) and stacked.
"""

from __future__ import annotations

from collections.abc import Iterator, Sequence
from typing import Any, overload

import numpy as np
from numpy.typing import ArrayLike, NDArray

from waypoint_mpc.errors import GeometryError
from waypoint_mpc.world.halfspaces import HalfSpaces
from waypoint_mpc.world.polytope import BOX_MIN_EXTENT, Polytope, box_halfspaces
from waypoint_mpc.world.spatial_index import ObstacleGrid

FloatArray = NDArray[np.float64]
IntArray = NDArray[np.int64]
BoolArray = NDArray[np.bool_]


def _frozen(array: ArrayLike, dtype: type = np.float64) -> NDArray[Any]:
    out: NDArray[Any] = np.ascontiguousarray(array, dtype=dtype)
    if out.flags.writeable and out.base is not None:
        out = out.copy()
    out.setflags(write=False)
    return out


class ObstacleSet(Sequence[Polytope]):
    """Convex obstacles, stacked; see the module docstring. Immutable.

    Attributes:
        normals: every face's unit outward normal (n_faces, 3).
        offsets: every face's offset [m] (n_faces,): obstacle ``k`` is ``normals[s:e] @ r
            <= offsets[s:e]``, ``s, e = face_starts[k], face_starts[k + 1]``.
        face_starts: (n + 1,) int.
        vertices: every obstacle's vertices [m] (n_vertices, 3), by ``vertex_starts``.
        vertex_starts: (n + 1,) int.
        is_box: (n,) whether obstacle ``k`` is an axis-aligned box.
        lower, upper: bounding box corners [m] (n, 3): a box's own corners, else its
            vertices' extremes.
        centres: a point strictly inside each obstacle [m] (n, 3): its vertices' mean.
        names: labels for reports (n,).
    """

    def __init__(
        self,
        normals: FloatArray,
        offsets: FloatArray,
        face_starts: IntArray,
        vertices: FloatArray,
        vertex_starts: IntArray,
        is_box: BoolArray,
        lower: FloatArray,
        upper: FloatArray,
        names: Sequence[str],
        polytopes: Sequence[Polytope | None] | None = None,
    ) -> None:
        """Trusted stacked data (use the ``from_*`` constructors)."""
        self.normals = _frozen(normals)
        self.offsets = _frozen(offsets)
        self.face_starts = _frozen(face_starts, np.int64)
        self.vertices = _frozen(vertices)
        self.vertex_starts = _frozen(vertex_starts, np.int64)
        self.is_box = _frozen(is_box, np.bool_)
        self.lower = _frozen(lower)
        self.upper = _frozen(upper)
        counts = np.diff(self.vertex_starts)
        sums = (
            np.add.reduceat(self.vertices, self.vertex_starts[:-1], axis=0)
            if len(counts)
            else np.zeros((0, 3))
        )
        self.centres = _frozen(sums / np.maximum(counts, 1)[:, None])
        self.names: tuple[str, ...] = tuple(names)
        n = len(self.names)
        if not (
            self.face_starts.shape == (n + 1,)
            and self.vertex_starts.shape == (n + 1,)
            and self.is_box.shape == (n,)
            and self.lower.shape == (n, 3)
            and self.upper.shape == (n, 3)
        ):
            raise ValueError("inconsistent stacked obstacle arrays")
        self._polytopes: list[Polytope | None] = (
            list(polytopes) if polytopes is not None else [None] * n
        )
        self._grid: ObstacleGrid | None = None

    # --- construction -----------------------------------------------------------------

    @classmethod
    def empty(cls) -> ObstacleSet:
        return cls.from_polytopes(())

    @classmethod
    def from_polytopes(cls, polytopes: Sequence[Polytope] | ObstacleSet) -> ObstacleSet:
        """The obstacles ``polytopes``, stacked (an ObstacleSet is returned as it is)."""
        if isinstance(polytopes, ObstacleSet):
            return polytopes
        items = list(polytopes)
        n = len(items)
        face_counts = [p.n_faces for p in items]
        vertex_counts = [p.vertices.shape[0] for p in items]
        lower = np.zeros((n, 3))
        upper = np.zeros((n, 3))
        for k, p in enumerate(items):
            if p.box_bounds is not None:
                lower[k], upper[k] = p.box_bounds
            else:
                lower[k], upper[k] = p.vertices.min(axis=0), p.vertices.max(axis=0)
        return cls(
            normals=np.vstack([p.normals for p in items]) if n else np.zeros((0, 3)),
            offsets=np.concatenate([p.offsets for p in items]) if n else np.zeros(0),
            face_starts=np.concatenate([[0], np.cumsum(face_counts)]),
            vertices=np.vstack([p.vertices for p in items]) if n else np.zeros((0, 3)),
            vertex_starts=np.concatenate([[0], np.cumsum(vertex_counts)]),
            is_box=np.array([p.box_bounds is not None for p in items], dtype=bool),
            lower=lower,
            upper=upper,
            names=[p.name for p in items],
            polytopes=items,
        )

    @classmethod
    def from_boxes(
        cls,
        lower: ArrayLike,
        upper: ArrayLike,
        names: Sequence[str] | None = None,
        name_prefix: str = "box",
    ) -> ObstacleSet:
        """Axis-aligned boxes ``lower[k] <= r <= upper[k]`` (n, 3) [m], vectorised.

        The same checks as :meth:`Polytope.from_box`, over all boxes at once; the first box
        that fails raises its GeometryError (named ``names[k]``, else ``name_prefix.k``).
        """
        lo = np.asarray(lower, dtype=float)
        hi = np.asarray(upper, dtype=float)
        if lo.ndim != 2 or lo.shape[1:] != (3,) or hi.shape != lo.shape:
            raise GeometryError(
                f"{name_prefix}.min/max", (lo.shape, hi.shape), "corners must be (n, 3) arrays"
            )
        n = lo.shape[0]
        if names is not None and len(names) != n:
            raise GeometryError(f"{name_prefix}.names", len(names), f"need one name per box: {n}")

        def name(k: int) -> str:
            return names[k] if names is not None else f"{name_prefix}.{k}"

        finite = np.isfinite(lo).all(axis=1) & np.isfinite(hi).all(axis=1)
        thin = np.any(hi - lo <= BOX_MIN_EXTENT, axis=1)
        bad = np.flatnonzero(~finite | thin)
        if bad.size:
            k = int(bad[0])
            Polytope.from_box(lo[k], hi[k], name=name(k))  # raises the box's own message
            raise AssertionError("unreachable: the box above is invalid")  # pragma: no cover
        normals, offsets, vertices = box_halfspaces(lo, hi)
        return cls(
            normals=normals.reshape(-1, 3),
            offsets=offsets.reshape(-1),
            face_starts=np.arange(0, 6 * n + 1, 6),
            vertices=vertices.reshape(-1, 3),
            vertex_starts=np.arange(0, 8 * n + 1, 8),
            is_box=np.ones(n, dtype=bool),
            lower=lo,
            upper=hi,
            names=[name(k) for k in range(n)] if names is None else names,
        )

    @classmethod
    def concatenate(cls, parts: Sequence[ObstacleSet]) -> ObstacleSet:
        """The obstacles of ``parts``, in order."""
        if len(parts) == 1:
            return parts[0]
        if not parts:
            return cls.empty()
        face_shift = np.cumsum([0] + [p.normals.shape[0] for p in parts[:-1]])
        vertex_shift = np.cumsum([0] + [p.vertices.shape[0] for p in parts[:-1]])
        return cls(
            normals=np.vstack([p.normals for p in parts]),
            offsets=np.concatenate([p.offsets for p in parts]),
            face_starts=np.concatenate(
                [[0]] + [p.face_starts[1:] + s for p, s in zip(parts, face_shift, strict=True)]
            ),
            vertices=np.vstack([p.vertices for p in parts]),
            vertex_starts=np.concatenate(
                [[0]] + [p.vertex_starts[1:] + s for p, s in zip(parts, vertex_shift, strict=True)]
            ),
            is_box=np.concatenate([p.is_box for p in parts]),
            lower=np.vstack([p.lower for p in parts]),
            upper=np.vstack([p.upper for p in parts]),
            names=[name for p in parts for name in p.names],
            polytopes=[q for p in parts for q in p._polytopes],
        )

    # --- the sequence of polytopes ----------------------------------------------------

    def __len__(self) -> int:
        return len(self.names)

    @overload
    def __getitem__(self, index: int | np.integer[Any]) -> Polytope: ...

    @overload
    def __getitem__(self, index: slice) -> list[Polytope]: ...

    def __getitem__(self, index: int | np.integer[Any] | slice) -> Polytope | list[Polytope]:
        if isinstance(index, slice):
            return [self[k] for k in range(*index.indices(len(self)))]
        k = int(index)
        if k < 0:
            k += len(self)
        if not 0 <= k < len(self):
            raise IndexError(f"obstacle index {index} out of range ({len(self)} obstacles)")
        out = self._polytopes[k]
        if out is None:
            vs, ve = int(self.vertex_starts[k]), int(self.vertex_starts[k + 1])
            out = Polytope(
                halfspaces=self.halfspaces(k),
                vertices=self.vertices[vs:ve],
                box_bounds=(self.lower[k], self.upper[k]) if self.is_box[k] else None,
                name=self.names[k],
            )
            self._polytopes[k] = out
        return out

    def __iter__(self) -> Iterator[Polytope]:
        for k in range(len(self)):
            yield self[k]

    def face_count(self, k: int) -> int:
        return int(self.face_starts[k + 1] - self.face_starts[k])

    def halfspaces(self, k: int) -> HalfSpaces:
        """Obstacle ``k``'s faces (``k`` >= 0): views of the stacked rows, not copies."""
        fs, fe = int(self.face_starts[k]), int(self.face_starts[k + 1])
        # The stack was checked when its obstacles were built: slices need no second check.
        return HalfSpaces._trusted(self.normals[fs:fe], self.offsets[fs:fe])

    # --- queries ----------------------------------------------------------------------

    @property
    def grid(self) -> ObstacleGrid:
        """The spatial index over the bounding boxes (built on first use)."""
        if self._grid is None:
            self._grid = ObstacleGrid(self.lower, self.upper)
        return self._grid

    def near_box(self, lower: ArrayLike, upper: ArrayLike) -> IntArray:
        """Obstacles whose bounding box meets ``[lower, upper]`` (3,) [m], ascending."""
        return self.grid.near_box(np.asarray(lower, dtype=float), np.asarray(upper, dtype=float))

    def near_points(self, points: ArrayLike, radius: float) -> IntArray:
        """Obstacles whose bounding box comes within ``radius`` [m] of the box around
        ``points`` (n, 3): a superset of those within ``radius`` of any point."""
        pts = np.atleast_2d(np.asarray(points, dtype=float))
        if pts.shape[0] == 0:
            return np.zeros(0, dtype=np.int64)
        return self.near_box(pts.min(axis=0) - radius, pts.max(axis=0) + radius)


def as_obstacle_set(obstacles: Sequence[Polytope] | ObstacleSet) -> ObstacleSet:
    """``obstacles`` as an :class:`ObstacleSet` (stacked once; a set is returned as is)."""
    return ObstacleSet.from_polytopes(obstacles)
