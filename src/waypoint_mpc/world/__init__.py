"""The world the vehicle flies in: convex polytopic obstacles and the flight volume.

Nothing here knows about guidance, vehicles or simulation; every other layer builds on it.
Every H-form is one type, :class:`~waypoint_mpc.world.halfspaces.HalfSpaces` (``A x <=
b``): an obstacle's faces (:class:`~waypoint_mpc.world.polytope.Polytope`), a route leg's
free region (:class:`~waypoint_mpc.world.corridor.Corridor`).
"""

from __future__ import annotations

from waypoint_mpc.world.corridor import Corridor
from waypoint_mpc.world.halfspaces import HalfSpaces

__all__ = ["Corridor", "HalfSpaces"]
