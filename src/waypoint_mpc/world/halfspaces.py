"""Half-space sets ``{ x : A x <= b }`` in 3-D: the one type for every H-form in the package.

An obstacle's faces (``Polytope.halfspaces``: ``Theta r <= theta`` of docs/method.md §1,
eq. 3.4), a route leg's corridor (``Corridor.halfspaces``, docs/method.md §11.2), an
obstacle's support planes in the planner (``geometry.inflation_planes``) and a scenario
file's ``{Theta, theta}`` are all a :class:`HalfSpaces`. Its rows are unit normals, so
``A x - b`` is each face's signed Euclidean distance [m] (positive outside that face).

Only the compiled kernels take the raw arrays (``A``, ``b``, or many sets stacked row on row
with start indices, as :class:`~waypoint_mpc.world.obstacle_set.ObstacleSet` keeps them):
numba wants plain arrays, and a stack of thousands of obstacles is one array, not thousands
of objects.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numpy.typing import ArrayLike, NDArray

from waypoint_mpc.errors import GeometryError

FloatArray = NDArray[np.float64]

UNIT_TOLERANCE = 1e-9
"""A row of ``A`` counts as a unit normal when its length is within this of 1."""


def _read_only(array: FloatArray) -> FloatArray:
    """``array`` itself when already read-only (slices of a frozen stack), else a frozen
    copy, so no caller's array changes under the set."""
    if array.flags.writeable:
        array = array.copy()
        array.setflags(write=False)
    return array


def _checked(
    A_raw: object, b_raw: object, name: str, labels: tuple[str, str], normalise: bool
) -> tuple[FloatArray, FloatArray]:
    """``(A, b)`` as float arrays, refused with a GeometryError naming ``name.label`` when
    malformed; rows scaled to unit length when ``normalise``, else required to be unit."""
    a_label, b_label = labels
    try:
        A = np.array(A_raw, dtype=float)
        b = np.array(b_raw, dtype=float)
    except (TypeError, ValueError):
        raise GeometryError(
            name, (A_raw, b_raw), f"{a_label} and {b_label} must be arrays of numbers"
        ) from None
    if A.ndim != 2 or A.shape[1] != 3:
        raise GeometryError(
            f"{name}.{a_label}", A.shape, "must have shape (n_faces, 3): one normal per face"
        )
    if b.shape != (A.shape[0],):
        raise GeometryError(
            f"{name}.{b_label}",
            b.shape,
            f"must have one offset per face row of {a_label}, shape ({A.shape[0]},)",
        )
    if not (np.all(np.isfinite(A)) and np.all(np.isfinite(b))):
        raise GeometryError(name, "non-finite", f"{a_label} and {b_label} must be finite numbers")
    norms = np.linalg.norm(A, axis=1)
    if np.any(norms <= 1e-12):
        bad = int(np.argmin(norms))
        raise GeometryError(f"{name}.{a_label}[{bad}]", A[bad].tolist(), "face normal is zero")
    if normalise:
        return A / norms[:, None], b / norms
    off = np.abs(norms - 1.0)
    if np.any(off > UNIT_TOLERANCE):
        bad = int(np.argmax(off))
        raise GeometryError(
            f"{name}.{a_label}[{bad}]",
            A[bad].tolist(),
            f"must be a unit normal (its length is {float(norms[bad])!r}): build the set with "
            "HalfSpaces.normalised(A, b), which scales each row and its offset together",
        )
    return A, b


@dataclass(frozen=True, slots=True, eq=False)
class HalfSpaces:
    """The convex set ``{ x : A x <= b }`` [m]: ``m`` half-spaces, one row each.

    ``HalfSpaces(A, b)`` takes rows that are already unit normals (within
    :data:`UNIT_TOLERANCE`) and keeps them bit for bit; :meth:`normalised` scales any nonzero
    rows (and their offsets) to unit length. Both refuse, with a
    :class:`~waypoint_mpc.errors.GeometryError` naming the part, arrays of the wrong shape,
    non-finite numbers and zero rows. The set may be empty or unbounded: :class:`Polytope`
    and the corridor checks decide what their sets must be.

    Attributes:
        A: unit outward normals (m, 3), read-only.
        b: offsets [m] (m,), read-only: row ``i``'s plane is ``A_i x = b_i``.
    """

    A: FloatArray
    b: FloatArray

    def __post_init__(self) -> None:
        A, b = _checked(self.A, self.b, "halfspaces", ("A", "b"), normalise=False)
        A.setflags(write=False)  # _checked's arrays are its own copies
        b.setflags(write=False)
        object.__setattr__(self, "A", A)
        object.__setattr__(self, "b", b)

    @classmethod
    def normalised(
        cls,
        A: ArrayLike,
        b: ArrayLike,
        *,
        name: str = "halfspaces",
        labels: tuple[str, str] = ("A", "b"),
    ) -> HalfSpaces:
        """``{ x : A x <= b }`` with each row and its offset divided by the row's length.

        ``name`` and ``labels`` name the set and its two arrays in error messages (a
        scenario's obstacle says ``("Theta", "theta")``)."""
        A_unit, b_unit = _checked(A, b, name, labels, normalise=True)
        return cls._trusted(A_unit, b_unit)

    @classmethod
    def _trusted(cls, A: FloatArray, b: FloatArray) -> HalfSpaces:
        """A set from arrays already checked (unit rows, matching shapes), without checking
        again: obstacle sets hand out thousands of slices of their checked stack."""
        out = object.__new__(cls)
        object.__setattr__(out, "A", _read_only(np.asarray(A, dtype=float)))
        object.__setattr__(out, "b", _read_only(np.asarray(b, dtype=float)))
        return out

    # --- queries ----------------------------------------------------------------------

    @property
    def n_faces(self) -> int:
        """``m``, the number of half-spaces."""
        return int(self.b.shape[0])

    def signed_distances(self, point: ArrayLike) -> FloatArray:
        """``A x - b`` [m] of ``point`` (3,): each face plane's signed distance (m,), > 0
        outside that face."""
        return self.A @ np.asarray(point, dtype=float) - self.b

    def contains(self, point: ArrayLike, tolerance: float = 0.0) -> bool:
        """True if ``point`` (3,) satisfies every row within ``tolerance`` [m] (boundary
        included)."""
        return bool(np.max(self.signed_distances(point), initial=-np.inf) <= tolerance)

    def slack(self, points: ArrayLike) -> FloatArray:
        """Smallest ``b - A x`` [m] of each point (n, 3) -> (n,): > 0 strictly inside, the
        distance to the nearest face plane."""
        pts = np.atleast_2d(np.asarray(points, dtype=float))
        return np.asarray((self.b[None, :] - pts @ self.A.T).min(axis=1, initial=np.inf))

    def contains_points(self, points: ArrayLike, tolerance: float = 0.0) -> NDArray[np.bool_]:
        """Which of ``points`` (n, 3) lie in the set within ``tolerance`` [m], (n,)."""
        return self.slack(points) >= -tolerance

    # --- new sets ---------------------------------------------------------------------

    def grown(self, distance: float) -> HalfSpaces:
        """Every face moved ``distance`` [m] outward (inward when negative): ``A x <= b +
        distance``, e.g. an obstacle's support planes inflated by a clearance."""
        return HalfSpaces._trusted(self.A, self.b + distance)

    def intersection(self, other: HalfSpaces) -> HalfSpaces:
        """Both sets' rows, this set's first: the points in both."""
        return HalfSpaces._trusted(np.vstack([self.A, other.A]), np.concatenate([self.b, other.b]))

    def vertices(self, interior: ArrayLike | None = None) -> FloatArray | None:
        """Vertices (n, 3) [m] of the set (bounded), or None if it has no interior; see
        :func:`halfspace_vertices` (``interior``: a point tried first as the strictly
        interior point Qhull needs)."""
        point = None if interior is None else np.asarray(interior, dtype=float)
        return halfspace_vertices(self.A, self.b, point)


def halfspace_vertices(
    A: FloatArray, b: FloatArray, interior: FloatArray | None = None
) -> FloatArray | None:
    """Vertices (n, 3) of ``{x : A x <= b}`` (unit rows, bounded), or None if it has no
    interior. ``interior`` is a point tried first as the strictly interior point Qhull needs;
    otherwise the Chebyshev centre is found by a linear programme."""
    from scipy.optimize import linprog
    from scipy.spatial import HalfspaceIntersection, QhullError

    point: FloatArray | None = None
    if interior is not None and float(np.max(A @ interior - b)) < -1e-9:
        point = interior
    else:
        n = A.shape[0]
        res = linprog(
            np.array([0.0, 0.0, 0.0, -1.0]),
            A_ub=np.hstack([A, np.ones((n, 1))]),
            b_ub=b,
            bounds=[(None, None)] * 3 + [(0.0, None)],
            method="highs",
        )
        if res.status != 0 or res.x[3] <= 1e-9:
            return None
        point = np.asarray(res.x[:3], dtype=float)
    try:
        hs = HalfspaceIntersection(np.hstack([A, -b[:, None]]), point)
    except QhullError:
        return None
    vertices = np.asarray(hs.intersections, dtype=float)
    vertices = vertices[np.all(np.isfinite(vertices), axis=1)]
    return np.unique(np.round(vertices, 12), axis=0)
