"""A safe flight corridor: one convex free region around one route leg.

The planner builds them (:func:`waypoint_mpc.planning.corridors.build_corridor`, which says
what a corridor guarantees) and the controller's ``corridor`` mode flies inside them
(docs/method.md §11.2). The type lives here, below both, so that each imports it from the
layer they share.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numpy.typing import ArrayLike, NDArray

from waypoint_mpc.errors import GeometryError
from waypoint_mpc.world.halfspaces import HalfSpaces

FloatArray = NDArray[np.float64]


def _point(value: ArrayLike, field: str) -> FloatArray:
    out = np.array(value, dtype=float)
    if out.shape != (3,) or not np.all(np.isfinite(out)):
        raise GeometryError(field, out.tolist(), "must be a finite point (x, y, z) [m]")
    out.setflags(write=False)
    return out


@dataclass(frozen=True, slots=True, eq=False)
class Corridor:
    """The free region of one route leg ``start -> end``: a :class:`HalfSpaces` holding the
    leg, and the distance it keeps from every obstacle.

    Attributes:
        halfspaces: the region ``{ x : A x <= b }`` (unit rows).
        start: the leg's first point [m] (3,), read-only.
        end: the leg's last point [m] (3,), read-only.
        clearance: the distance [m] the region keeps from every obstacle at least (for the
            planner's corridors ``min`` over obstacles of ``min(c, d_P - mu)``, see
            :mod:`waypoint_mpc.planning.corridors`).
    """

    halfspaces: HalfSpaces
    start: FloatArray
    end: FloatArray
    clearance: float

    def __post_init__(self) -> None:
        if not isinstance(self.halfspaces, HalfSpaces):
            raise GeometryError(
                "corridor.halfspaces",
                type(self.halfspaces).__name__,
                "must be a HalfSpaces (HalfSpaces.normalised(A, b) builds one from arrays)",
            )
        object.__setattr__(self, "start", _point(self.start, "corridor.start"))
        object.__setattr__(self, "end", _point(self.end, "corridor.end"))
        clearance = float(self.clearance)
        if not clearance >= 0.0 or not np.isfinite(clearance):
            raise GeometryError("corridor.clearance", self.clearance, "must be a distance >= 0 [m]")
        object.__setattr__(self, "clearance", clearance)

    def slack(self, points: ArrayLike) -> FloatArray:
        """:meth:`HalfSpaces.slack`: smallest ``b - A x`` [m] of each point (n, 3) -> (n,)."""
        return self.halfspaces.slack(points)

    def contains_points(self, points: ArrayLike, tolerance: float = 0.0) -> NDArray[np.bool_]:
        """Which points (n, 3) lie in the corridor (boundary included, within ``tolerance``)."""
        return self.halfspaces.contains_points(points, tolerance)

    def vertices(self) -> FloatArray:
        """The corridor's vertices [m] (n, 3); GeometryError if it has no interior."""
        found = self.halfspaces.vertices(interior=0.5 * (self.start + self.end))
        if found is None:
            raise GeometryError(
                "corridor", self.halfspaces.b.tolist(), "the corridor has no interior"
            )
        return found
