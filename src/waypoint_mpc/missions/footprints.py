"""Footprints (building outlines, geofence zones) as polygons: checks and convex pieces.

Obstacles are convex polytopes, so a footprint that is not convex (an L-shaped building, a
courtyard) is cut into convex pieces whose union is the footprint; each piece becomes one
prism. The decomposition:

1. the polygon (holes included) is checked: at least three distinct corners, a non-zero
   area, no self-intersection (``shapely.is_valid_reason``); repeated and collinear corners
   are dropped;
2. a convex polygon without holes is its own single piece;
3. otherwise it is split into triangles by a constrained Delaunay triangulation
   (``shapely.constrained_delaunay_triangles``: the triangles' edges include every edge of
   the outline and of the holes, so the triangles tile the polygon exactly);
4. neighbouring pieces are merged while their union stays convex (Hertel-Mehlhorn: at most
   four times the fewest possible pieces). A union counts as convex when its convex hull is
   larger by at most ``CONVEX_TOLERANCE`` of its area; the piece is then that hull. Pieces
   are tried in a fixed order, so the same footprint always gives the same pieces.

The pieces' union equals the footprint to within ``DECOMPOSITION_TOLERANCE`` of its area
(symmetric difference), and no piece reaches outside the footprint by more than that.
Slivers under ``MIN_PIECE_AREA_M2`` are dropped (they hold no volume a vehicle could use).
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np
import shapely
from numpy.typing import ArrayLike, NDArray
from shapely.geometry import Polygon
from shapely.geometry.polygon import orient

from waypoint_mpc.errors import ConfigError
from waypoint_mpc.missions.interchange_limits import MIN_FOOTPRINT_AREA_M2, MIN_FOOTPRINT_WIDTH_M

FloatArray = NDArray[np.float64]

CONVEX_TOLERANCE = 1e-9
"""A union of pieces is convex when its hull's area exceeds its own by at most this
fraction (rounding only: a real dent is far larger)."""
DECOMPOSITION_TOLERANCE = 1e-6
"""The convex pieces' union differs from the footprint by at most this fraction of its
area (symmetric difference); tested."""
MIN_PIECE_AREA_M2 = 1e-6
"""Pieces smaller than this [m^2] are dropped."""


def checked_polygon(
    exterior: ArrayLike,
    holes: Sequence[ArrayLike] = (),
    where: str = "polygon",
) -> Polygon:
    """A valid shapely polygon from an outline and holes of ``(x, y)`` corners [m] (closed
    or not), or a ``ConfigError`` naming ``where``: too few corners, no area, a
    self-intersection (with its place) or a hole outside the outline."""
    rings = [exterior, *holes]
    for k, ring in enumerate(rings):
        points = np.asarray(ring, dtype=float).reshape(-1, 2)
        distinct = {tuple(p) for p in points.tolist()}
        if len(distinct) < 3:
            part = "outline" if k == 0 else f"hole {k}"
            raise ConfigError(
                where,
                points.tolist(),
                f"the {part} has {len(distinct)} distinct corner(s): a footprint needs at least 3",
            )
    polygon = Polygon(
        np.asarray(exterior, dtype=float), [np.asarray(h, dtype=float) for h in holes]
    )
    reason = shapely.is_valid_reason(polygon)
    if reason != "Valid Geometry":
        if reason.startswith("Self-intersection") or reason.startswith("Ring Self-intersection"):
            detail = f"its edges cross ({reason}): a footprint must not intersect itself"
        elif reason.startswith("Hole"):
            detail = f"a hole is not inside the outline ({reason})"
        else:
            detail = f"not a valid polygon ({reason})"
        raise ConfigError(where, _corners(polygon), detail)
    cleaned = shapely.simplify(polygon, 0.0)  # drops repeated and collinear corners
    if not isinstance(cleaned, Polygon) or cleaned.is_empty or cleaned.area <= 0.0:
        raise ConfigError(where, _corners(polygon), "the footprint has no area")
    # Degenerate outlines (corners collinear in latitude and longitude, which the projection
    # bends by micrometres; slivers) are refused here, before they become obstacles.
    if cleaned.area < MIN_FOOTPRINT_AREA_M2:
        raise ConfigError(
            where,
            _corners(polygon),
            f"the footprint's area is {cleaned.area:.3g} m^2, less than the minimum "
            f"{MIN_FOOTPRINT_AREA_M2:g} m^2 (corners nearly collinear?)",
        )
    width = inscribed_width(cleaned)
    if width < MIN_FOOTPRINT_WIDTH_M:
        raise ConfigError(
            where,
            _corners(polygon),
            f"the footprint is a sliver: {width:.3g} m wide at its widest (largest inscribed "
            f"circle), less than the minimum width {MIN_FOOTPRINT_WIDTH_M:g} m",
        )
    return orient(cleaned, sign=1.0)


def inscribed_width(polygon: Polygon) -> float:
    """The diameter [m] of the largest circle inside ``polygon`` (to 1 % of it, or 1 mm)."""
    # An upper bound first (4 area / perimeter: the inscribed radius is at most 2 A / P),
    # so the search's tolerance is relative to the answer.
    bound = 4.0 * polygon.area / max(polygon.length, 1e-12)
    tolerance = max(0.005 * bound, 5e-4)
    circle = shapely.maximum_inscribed_circle(polygon, tolerance)
    return 2.0 * float(circle.length)


def is_convex(polygon: Polygon) -> bool:
    """No holes, and the hull adds at most ``CONVEX_TOLERANCE`` of the area."""
    if len(polygon.interiors) > 0:
        return False
    area = polygon.area
    return bool(polygon.convex_hull.area - area <= CONVEX_TOLERANCE * area + 1e-12)


def convex_pieces(polygon: Polygon) -> list[FloatArray]:
    """Convex pieces (module docstring) of a polygon from :func:`checked_polygon`: each an
    array (k, 3 <= k) of its corners [m], counter-clockwise, not closed."""
    if is_convex(polygon):
        return [_corner_array(polygon.convex_hull)]
    triangles = shapely.constrained_delaunay_triangles(polygon)
    pieces: list[Polygon] = [g for g in triangles.geoms if isinstance(g, Polygon) and g.area > 0]
    scale = max(float(np.sqrt(polygon.area)), 1e-9)
    merged_any = True
    while merged_any:
        merged_any = False
        i = 0
        while i < len(pieces):
            j = i + 1
            while j < len(pieces):
                union = _convex_union(pieces[i], pieces[j], scale)
                if union is None:
                    j += 1
                    continue
                pieces[i] = union
                del pieces[j]
                merged_any = True
                j = i + 1  # the grown piece may now merge with an earlier neighbour
            i += 1
    return [_corner_array(p) for p in pieces if p.area >= MIN_PIECE_AREA_M2]


def pieces_union(pieces: Sequence[FloatArray]) -> Polygon:
    """The union of convex pieces, as one shapely geometry (for checks)."""
    return shapely.unary_union([Polygon(p) for p in pieces])


def _convex_union(a: Polygon, b: Polygon, scale: float) -> Polygon | None:
    """The convex hull of ``a`` and ``b`` when they share an edge and their union is
    convex, else None."""
    if not a.envelope.intersects(b.envelope):
        return None
    shared = a.boundary.intersection(b.boundary).length
    if shared <= 1e-9 * scale:
        return None
    union = shapely.unary_union([a, b])
    if not isinstance(union, Polygon) or not is_convex(union):
        return None
    hull = union.convex_hull
    return hull if isinstance(hull, Polygon) else None


def _corner_array(polygon: Polygon) -> FloatArray:
    ring = orient(polygon, sign=1.0).exterior.coords
    return np.array(ring[:-1], dtype=float)


def _corners(polygon: Polygon) -> list[list[float]]:
    return [[round(x, 3), round(y, 3)] for x, y in polygon.exterior.coords[:-1]]
