"""Convex polytopes in H-form, ``P = { r : Theta r <= theta }`` (docs/method.md §1, eq. 3.4).

The H-form is a :class:`~waypoint_mpc.world.halfspaces.HalfSpaces` (``A = Theta``, ``b =
theta``), whose rows are unit normals, so every face quantity below is a true Euclidean
distance [m]: the signed distance of a point to face ``s`` is ``Theta_s r - theta_s``
(positive on the exterior side of that face).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Any

import numpy as np
from numpy.typing import ArrayLike, NDArray

from waypoint_mpc.errors import GeometryError
from waypoint_mpc.world import polytope_kernels
from waypoint_mpc.world.halfspaces import HalfSpaces

FloatArray = NDArray[np.float64]

_PLANE_MERGE_DECIMALS = 9
"""Facets of a convex hull closer than this (in normal and offset) are one face."""

HULL_TOLERANCE = 1e-6
"""[m] :meth:`Polytope.from_vertices` refuses a hull whose faces may place a corner
farther than this from its points (a thin wedge: see :func:`_refuse_too_thin`)."""

_NOWHERE_NEAR_PARALLEL = 1.0 - 1e-6
"""Faces that meet with ``|cos| <`` this (an angle above 1.4e-3 rad) satisfy the limit of
:func:`_refuse_too_thin` wherever that limit is below 1e-3 rad (coordinates up to 4.5e6
m; scenario files allow 1e6 m): no cross products for them."""

HULL_MIN_WIDTH_FACTOR = float(np.finfo(float).eps) / HULL_TOLERANCE
"""A wedge (two faces meeting at a sharp edge) must be at least this x its
size [m] x (1 + its largest coordinate [m]) wide: e.g. 3.4e-8 m for 14 m at 10 m from the
origin, 3.1e-6 m at 1 km (docs/bad-input.md)."""

BOX_MIN_EXTENT = 2e-9
"""[m] a box must be thicker than this on every axis: thinner, its largest inscribed ball
(radius under 1e-9 m) counts as no interior, as for any other polytope."""

_BOX_NORMALS = np.array(
    [[1.0, 0, 0], [-1.0, 0, 0], [0, 1.0, 0], [0, -1.0, 0], [0, 0, 1.0], [0, 0, -1.0]]
)
"""A box's faces: +x, -x, +y, -y, +z, -z (the order of its offsets)."""


def box_halfspaces(
    lower: FloatArray, upper: FloatArray
) -> tuple[FloatArray, FloatArray, FloatArray]:
    """H-form and vertices of many boxes ``lower <= r <= upper`` (n, 3), vectorised:
    normals (n, 6, 3), offsets (n, 6) and the 8 vertices (n, 8, 3) in lexicographic order
    (x, then y, then z), rounded to 1e-12 m as general polytopes' vertices are."""
    n = lower.shape[0]
    normals: FloatArray = np.broadcast_to(_BOX_NORMALS, (n, 6, 3)).copy()
    offsets = np.empty((n, 6))
    offsets[:, 0::2] = upper
    offsets[:, 1::2] = -lower
    bits = np.array([[i >> 2 & 1, i >> 1 & 1, i & 1] for i in range(8)], dtype=bool)
    vertices = np.where(bits[None], upper[:, None, :], lower[:, None, :])
    return normals, offsets, np.round(vertices.astype(float), 12)


def _read_only(array: ArrayLike) -> FloatArray:
    out = np.array(array, dtype=float)
    out.setflags(write=False)
    return out


@dataclass(frozen=True, slots=True, eq=False)
class Polytope:
    """A bounded convex polytope with an interior, in H-form.

    Build it with :meth:`from_halfspaces`, :meth:`from_box` or :meth:`from_vertices`;
    construction refuses non-finite data, mismatched shapes, empty sets, sets without an
    interior (flat) and unbounded sets, each with a message saying which.

    Attributes:
        halfspaces: the faces, ``{ r : Theta r <= theta }`` with unit rows.
        vertices: the polytope's vertices [m] (n_vertices, 3), for plots and checks.
        box_bounds: ``(lower, upper)`` corners when the polytope is an axis-aligned box
            (distance then has a closed form), else ``None``.
        name: a label for reports.

    :attr:`normals` and :attr:`offsets` are the face arrays ``halfspaces.A`` and
    ``halfspaces.b`` under the names the method and the kernels' callers use (``Theta``,
    ``theta``): the same read-only arrays, not copies.
    """

    halfspaces: HalfSpaces
    vertices: FloatArray
    box_bounds: tuple[FloatArray, FloatArray] | None
    name: str
    _centre: FloatArray | None = field(default=None, repr=False, compare=False)

    def __post_init__(self) -> None:
        if not isinstance(self.halfspaces, HalfSpaces):  # e.g. the old (normals, offsets, ...)
            raise GeometryError(
                f"{self.name}.halfspaces",
                type(self.halfspaces).__name__,
                "must be a HalfSpaces: build the polytope with Polytope.from_halfspaces",
            )

    @property
    def normals(self) -> FloatArray:
        """Unit outward face normals ``Theta`` (n_faces, 3): ``halfspaces.A``."""
        return self.halfspaces.A

    @property
    def offsets(self) -> FloatArray:
        """Face offsets ``theta`` [m] (n_faces,): ``halfspaces.b``."""
        return self.halfspaces.b

    @property
    def centre(self) -> FloatArray:
        """A point strictly inside [m] (3,): the vertices' mean (cached)."""
        if self._centre is None:
            object.__setattr__(self, "_centre", _read_only(self.vertices.mean(axis=0)))
        assert self._centre is not None
        return self._centre

    # --- constructors -------------------------------------------------------------------

    @classmethod
    def from_halfspaces(
        cls,
        normals: HalfSpaces | ArrayLike,
        offsets: ArrayLike | None = None,
        name: str = "obstacle",
    ) -> Polytope:
        """Polytope ``{ r : Theta r <= theta }``: a :class:`HalfSpaces` (kept as it is), or
        the arrays ``normals`` (``Theta``, (n_faces, 3); rows need not be unit length, they
        are normalised) and ``offsets`` (``theta`` [m], (n_faces,))."""
        if isinstance(normals, HalfSpaces):
            if offsets is not None:
                raise GeometryError(
                    f"{name}.theta", "given twice", "a HalfSpaces holds its offsets: pass it alone"
                )
            faces = normals
        else:
            if offsets is None:
                raise GeometryError(
                    f"{name}.theta", None, "give the offsets with the normals, or a HalfSpaces"
                )
            faces = HalfSpaces.normalised(normals, offsets, name=name, labels=("Theta", "theta"))
        vertices = _vertices_of(faces.A, faces.b, name)
        return cls(
            halfspaces=faces,
            vertices=_read_only(vertices),
            box_bounds=_as_box(faces.A, faces.b),
            name=name,
        )

    @classmethod
    def from_box(cls, lower: ArrayLike, upper: ArrayLike, name: str = "box") -> Polytope:
        """Axis-aligned box ``lower <= r <= upper`` [m], each shape (3,)."""
        lo = np.asarray(lower, dtype=float)
        hi = np.asarray(upper, dtype=float)
        if lo.shape != (3,) or hi.shape != (3,):
            raise GeometryError(
                f"{name}.min/max", (lo.shape, hi.shape), "corners must be 3-vectors"
            )
        if not (np.all(np.isfinite(lo)) and np.all(np.isfinite(hi))):
            raise GeometryError(f"{name}.min/max", (lo.tolist(), hi.tolist()), "must be finite")
        if np.any(hi <= lo):
            axis = "xyz"[int(np.argmax(hi <= lo))]
            raise GeometryError(
                f"{name}.max",
                hi.tolist(),
                f"must exceed min {lo.tolist()} on every axis (not on {axis}): "
                "a box needs an interior",
            )
        if np.any(hi - lo <= BOX_MIN_EXTENT):
            raise GeometryError(
                f"{name}.max",
                hi.tolist(),
                f"the box from min {lo.tolist()} to max {hi.tolist()} cannot be built: "
                "the polytope is flat or a single point: no interior",
            )
        # Closed form: no linear programs (a box is bounded and has an interior by now).
        Theta, theta, vertices = box_halfspaces(lo[None], hi[None])
        return cls(
            halfspaces=HalfSpaces._trusted(Theta[0], theta[0]),
            vertices=_read_only(vertices[0]),
            box_bounds=(_read_only(lo), _read_only(hi)),
            name=name,
        )

    @classmethod
    def from_vertices(cls, points: ArrayLike, name: str = "hull") -> Polytope:
        """Convex hull of ``points`` [m] (n >= 4, 3); the points need not all be vertices."""
        from scipy.spatial import ConvexHull, QhullError

        pts = np.asarray(points, dtype=float)
        if pts.ndim != 2 or pts.shape[1] != 3 or pts.shape[0] < 4:
            raise GeometryError(
                f"{name}.vertices", pts.shape, "need at least 4 points, shape (n, 3)"
            )
        if not np.all(np.isfinite(pts)):
            raise GeometryError(f"{name}.vertices", "non-finite", "points must be finite")
        try:
            hull = ConvexHull(pts)
        except QhullError as exc:
            raise GeometryError(
                f"{name}.vertices",
                pts.tolist(),
                "points are coplanar or degenerate: the hull has no interior",
            ) from exc
        # Qhull returns triangulated facets: merge those lying on one plane into one face.
        # Rounding only groups them; each face keeps an unrounded plane, so the hull still
        # passes through its points to machine precision.
        planes, face_of_facet = _merged_planes(hull.equations)
        Theta, theta = planes[:, :3], -planes[:, 3]
        norms = np.linalg.norm(Theta, axis=1)
        _refuse_too_thin(Theta / norms[:, None], face_of_facet, hull.neighbors, pts, name)
        # A non-degenerate hull is bounded, has an interior, and its vertices are the
        # points Qhull names: no linear programs (rounded as _vertices_of rounds them).
        return cls(
            halfspaces=HalfSpaces._trusted(Theta / norms[:, None], theta / norms),
            vertices=_read_only(np.unique(np.round(pts[hull.vertices], 12), axis=0)),
            box_bounds=_as_box(Theta / norms[:, None], theta / norms),
            name=name,
        )

    # --- queries ------------------------------------------------------------------------

    @property
    def n_faces(self) -> int:
        return self.halfspaces.n_faces

    def face_signed_distances(self, point: ArrayLike) -> FloatArray:
        """Signed distance [m] of ``point`` (3,) to each face plane (n_faces,), > 0 outside it."""
        return self.halfspaces.signed_distances(point)

    def contains(self, point: ArrayLike, tolerance: float = 0.0) -> bool:
        """True if ``point`` lies in the polytope (boundary included, within ``tolerance`` [m])."""
        return self.halfspaces.contains(point, tolerance)

    def penetration(self, point: ArrayLike) -> float:
        """Depth [m] of ``point`` inside: distance to the boundary if inside, else 0.

        For a convex polytope with unit normals, that is ``max(0, -max_s sd_s)``.
        """
        return max(0.0, -float(np.max(self.face_signed_distances(point))))

    def distance(self, point: ArrayLike) -> float:
        """Exact Euclidean distance [m] from ``point`` (3,) to the polytope; 0 inside.

        docs/method.md §4 eq. 4.20: ``min ||r - y||`` over ``Theta r <= theta``. Closed form for
        boxes; otherwise the exact projection (``polytope_kernels``, compiled).
        """
        p = np.asarray(point, dtype=float)
        if self.box_bounds is not None:
            # Scalar arithmetic: perception calls this every controller step.
            lo, hi = self.box_bounds
            total = 0.0
            for i in range(3):
                excess = max(float(lo[i]) - float(p[i]), float(p[i]) - float(hi[i]), 0.0)
                total += excess * excess
            return math.sqrt(total)
        # A writable copy: a read-only point (a vertex) would compile a second kernel.
        return float(
            polytope_kernels.point_distance(
                self.normals, self.offsets, 0, self.n_faces, self.centre, np.array(p, order="C")
            )
        )

    def closest_point(self, point: ArrayLike) -> FloatArray:
        """The point of the polytope nearest to ``point`` [m], (3,): the exact projection
        (``polytope_kernels.closest_point``; the clamp for a box)."""
        p = np.asarray(point, dtype=float)
        if self.box_bounds is not None:
            return np.clip(p, *self.box_bounds)
        out = np.empty(3)
        if not polytope_kernels.closest_point(
            self.normals, self.offsets, 0, self.n_faces, self.centre, np.ascontiguousarray(p), out
        ):  # pragma: no cover - the iteration limit guards against cycling only
            raise GeometryError(self.name, p.tolist(), "projection did not converge")
        return out

    def distances(self, points: ArrayLike) -> FloatArray:
        """Exact distances [m] of many points (n, 3) to the polytope, (n,)."""
        pts = np.atleast_2d(np.asarray(points, dtype=float))
        if self.box_bounds is not None:
            lo, hi = self.box_bounds
            return np.linalg.norm(np.maximum(np.maximum(lo - pts, pts - hi), 0.0), axis=1)
        out = np.maximum((pts @ self.normals.T - self.offsets).max(axis=1), 0.0)
        # The largest face distance is a lower bound, exact when one face is closest.
        outside = np.nonzero(out > 0.0)[0]
        for i in outside:
            out[i] = self.distance(pts[i])
        return out

    def penetrations(self, points: ArrayLike) -> FloatArray:
        """:meth:`penetration` of many points (n, 3) [m], (n,)."""
        pts = np.atleast_2d(np.asarray(points, dtype=float))
        return np.maximum(-(pts @ self.normals.T - self.offsets).max(axis=1), 0.0)

    def min_distance(self, points: ArrayLike) -> tuple[float, int]:
        """Smallest exact distance [m] from any of ``points`` (n, 3) and the index of that point.

        The largest face distance is a lower bound of the distance: a point whose bound is
        no better than the best so far gets no projection (compiled, one pass).
        """
        pts = np.atleast_2d(np.asarray(points, dtype=float))
        if self.box_bounds is not None:
            d = self.distances(pts)
            i = int(np.argmin(d))
            return float(d[i]), i
        best, index = polytope_kernels.min_point_distance(
            self.normals, self.offsets, 0, self.n_faces, self.centre,
            np.ascontiguousarray(pts), math.inf,
        )  # fmt: skip
        return float(best), max(int(index), 0)

    def segment_overlap(self, starts: ArrayLike, ends: ArrayLike) -> FloatArray:
        """Fraction of each straight segment inside the polytope (Cyrus–Beck clipping), (n,).

        ``starts`` and ``ends`` are (n, 3) [m]. Exact for straight segments, so a path
        sampled densely is checked between its samples, not only at them.
        """
        p0 = np.atleast_2d(np.asarray(starts, dtype=float))
        d = np.atleast_2d(np.asarray(ends, dtype=float)) - p0
        num = self.offsets[None, :] - p0 @ self.normals.T  # slack of each face at t = 0
        den = d @ self.normals.T  # rate of change of Theta r along the segment
        with np.errstate(divide="ignore", invalid="ignore"):
            ratio = num / den
        t_enter = np.where(den < 0.0, ratio, -np.inf).max(axis=1)
        t_exit = np.where(den > 0.0, ratio, np.inf).min(axis=1)
        parallel_outside = np.any((den == 0.0) & (num < 0.0), axis=1)
        lo = np.maximum(t_enter, 0.0)
        hi = np.minimum(t_exit, 1.0)
        return np.where(parallel_outside, 0.0, np.clip(hi - lo, 0.0, 1.0))

    def faces(self) -> list[FloatArray]:
        """Each face as its vertices in order around the face [m], for drawing."""
        out: list[FloatArray] = []
        for n, c in zip(self.normals, self.offsets, strict=True):
            on_face = self.vertices[np.abs(self.vertices @ n - c) < 1e-7]
            if on_face.shape[0] < 3:
                continue
            centre = on_face.mean(axis=0)
            u = on_face[0] - centre
            u /= np.linalg.norm(u)
            w = np.cross(n, u)
            angles = np.arctan2((on_face - centre) @ w, (on_face - centre) @ u)
            out.append(on_face[np.argsort(angles)])
        return out


def _merged_planes(equations: FloatArray) -> tuple[FloatArray, NDArray[np.intp]]:
    """Qhull's facet planes ``[n, -theta]`` (n_facets, 4), one per face: facets that round
    alike (:data:`_PLANE_MERGE_DECIMALS`) are one face. Returns the planes and each facet's
    face (n_facets,). Nearly coplanar facets of a flat face differ by rounding only; a thin
    wedge whose two sides fuse here is refused by :func:`_refuse_too_thin`, as its fused
    side then meets the opposite one at a sharp edge."""
    _, first, group = np.unique(
        np.round(equations, _PLANE_MERGE_DECIMALS),
        axis=0,
        return_index=True,
        return_inverse=True,
    )
    return equations[first], group.reshape(-1)


def _refuse_too_thin(
    Theta: FloatArray,
    face_of_facet: NDArray[np.intp],
    neighbours: NDArray[np.int32],
    points: FloatArray,
    name: str,
) -> None:
    """Refuse a hull whose faces cannot place its corners within :data:`HULL_TOLERANCE`.

    A corner is where faces meet; two faces at an angle ``a`` between their normals place
    it to about ``eps (1 + R) / sin a`` [m] (``eps`` machine epsilon, ``R`` the largest
    coordinate): a thin wedge (a corner a hair off the line of its neighbours) makes ``a``
    tiny and its faces run past its corners. Only faces that meet (Qhull's neighbouring
    facets) count: a thin slab's opposite faces never meet."""
    mine = np.repeat(face_of_facet, neighbours.shape[1])
    theirs = face_of_facet[neighbours.reshape(-1)]
    meet = mine != theirs
    size = 1.0 + float(np.abs(points).max())
    # Only sharp edges (normals more than 90 degrees apart) can run past a corner: at a
    # nearly flat edge both faces hold the corner's neighbourhood (nearly coplanar facets
    # of one face, e.g. a footprint's nearly collinear corners, are fine).
    signed = (Theta @ Theta.T)[mine[meet], theirs[meet]]
    sharp = signed < 0.0
    cosines = np.abs(signed[sharp])
    if not cosines.size:
        return
    limit = np.finfo(float).eps * size / HULL_TOLERANCE  # [rad] the least angle allowed
    if limit < 1e-3 and float(cosines.max()) < _NOWHERE_NEAR_PARALLEL:
        return  # every edge's angle is above 1.4e-3 rad, the limit below 1e-3 rad
    sines = np.linalg.norm(np.cross(Theta[mine[meet][sharp]], Theta[theirs[meet][sharp]]), axis=1)
    sine = float(sines.min())
    error = np.finfo(float).eps * size / sine if sine > 0.0 else math.inf
    if error <= HULL_TOLERANCE:
        return
    extent = float((points.max(axis=0) - points.min(axis=0)).max())
    raise GeometryError(
        f"{name}.vertices",
        f"{points.shape[0]} points",
        f"obstacle {name!r} is thinner than the minimum width for its faces: two faces meet at "
        f"{sine:.2g} rad, so they could place a corner {error:.2g} m from its points (more "
        f"than {HULL_TOLERANCE:g} m); a wedge this size ({extent:.3g} m across, coordinates "
        f"up to {size - 1.0:.3g} m) must be at least "
        f"{HULL_MIN_WIDTH_FACTOR * size * extent:.2g} m wide "
        f"({HULL_MIN_WIDTH_FACTOR:g} x its size x (1 + its largest coordinate [m]))",
    )


def _as_box(Theta: FloatArray, theta: FloatArray) -> tuple[FloatArray, FloatArray] | None:
    """Corners if the (unit-row) H-form is exactly an axis-aligned box, else None."""
    if Theta.shape[0] != 6:
        return None
    lo = np.full(3, np.nan)
    hi = np.full(3, np.nan)
    for row, c in zip(Theta, theta, strict=True):
        axis = int(np.argmax(np.abs(row)))
        if abs(abs(row[axis]) - 1.0) > 1e-12:
            return None
        if row[axis] > 0:
            hi[axis] = c
        else:
            lo[axis] = -c
    if np.any(np.isnan(lo)) or np.any(np.isnan(hi)):
        return None
    return _read_only(lo), _read_only(hi)


def _plain_reason(reason: str) -> str:
    """A reason of :func:`_vertices_of` for a shape given by points (a box, a hull): no
    advice about faces, which the user did not write."""
    if "unbounded" in reason or "interior point" in reason:
        return (
            "its coordinates are too large or too far apart for the geometry to be computed "
            "in floating point; keep them moderate (scenario files allow |x| <= 1e6 m)"
        )
    return reason


_BOUNDED_MARGIN = 1e-6
"""The origin must lie this far inside the convex hull of the unit normals for the fast
path of :func:`_vertices_of` to call a set bounded without linear programs."""

_FAST_VERTEX_LIMIT = 1e12
"""[m] vertices beyond this send :func:`_vertices_of` down its linear-program path."""


def _vertices_of(Theta: FloatArray, theta: FloatArray, name: str) -> FloatArray:
    """Vertices of a bounded H-polytope with an interior; refuse empty, flat or unbounded.

    Fast path: one linear program (the Chebyshev centre), a cheap boundedness test (the
    set ``{r : Theta r <= theta}`` with an interior is bounded iff the origin lies strictly
    inside the convex hull of its unit normals) and Qhull's half-space intersection. Only
    when that path meets a problem does :func:`_checked_vertices_of` decide, with its
    linear programs and messages; both give the same vertices for the same set.
    """
    from scipy.spatial import ConvexHull, HalfspaceIntersection, QhullError

    cheb = _chebyshev_centre(Theta, theta)
    if cheb.status != 0 or cheb.x[3] <= 1e-9:
        return _checked_vertices_of(Theta, theta, name, cheb)
    try:
        dual = ConvexHull(Theta)
        bounded = bool(np.all(dual.equations[:, 3] < -_BOUNDED_MARGIN))
    except QhullError:  # normals on one plane or fewer than four: unbounded
        bounded = False
    if not bounded:
        return _checked_vertices_of(Theta, theta, name, cheb)
    try:
        hs = HalfspaceIntersection(np.hstack([Theta, -theta[:, None]]), cheb.x[:3])
    except QhullError:
        return _checked_vertices_of(Theta, theta, name, cheb)
    points = hs.intersections
    if not np.all(np.abs(points) <= _FAST_VERTEX_LIMIT):
        return _checked_vertices_of(Theta, theta, name, cheb)
    return np.unique(np.round(points, 12), axis=0)


def _chebyshev_centre(Theta: FloatArray, theta: FloatArray) -> Any:
    """The largest ball inside ``Theta r <= theta``: ``x[:3]`` its centre, ``x[3]`` its
    radius (``linprog``'s result; radius <= 0 means empty or flat)."""
    from scipy.optimize import linprog

    n_faces = Theta.shape[0]
    c = np.zeros(4)
    c[3] = -1.0
    A_ub = np.hstack([Theta, np.ones((n_faces, 1))])
    return linprog(c, A_ub=A_ub, b_ub=theta, bounds=[(None, None)] * 3 + [(0, None)])


def _checked_vertices_of(Theta: FloatArray, theta: FloatArray, name: str, cheb: Any) -> FloatArray:
    """:func:`_vertices_of` by linear programs (``cheb``: its Chebyshev centre), each
    problem with its message: empty, flat, unbounded (and towards where)."""
    from scipy.optimize import linprog
    from scipy.spatial import HalfspaceIntersection

    if cheb.status == 2:
        raise GeometryError(
            name, theta.tolist(), "the half-spaces have no common point: empty polytope"
        )
    if cheb.status == 0 and cheb.x[3] <= 1e-9:
        raise GeometryError(
            name, theta.tolist(), "the polytope is flat or a single point: no interior"
        )
    # Bounded iff every coordinate is bounded both ways.
    for axis in range(3):
        for sign in (1.0, -1.0):
            obj = np.zeros(3)
            obj[axis] = -sign
            res = linprog(obj, A_ub=Theta, b_ub=theta, bounds=[(None, None)] * 3)
            if res.status == 3:
                direction = ("+" if sign > 0 else "-") + "xyz"[axis]
                raise GeometryError(
                    name,
                    theta.tolist(),
                    f"the polytope is unbounded (towards {direction}): add faces",
                )
    if cheb.status != 0:  # unbounded Chebyshev LP only if the set is unbounded: caught above
        raise GeometryError(name, theta.tolist(), "could not find an interior point")
    halfspaces = np.hstack([Theta, -theta[:, None]])
    hs = HalfspaceIntersection(halfspaces, cheb.x[:3])
    return np.unique(np.round(hs.intersections, 12), axis=0)
