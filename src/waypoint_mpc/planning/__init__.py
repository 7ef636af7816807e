"""Route planning: via-points and safe flight corridors that keep a clearance from obstacles.

A layer between ``world`` and ``guidance``: it imports only :mod:`waypoint_mpc.errors`,
:mod:`waypoint_mpc.compilation`, :mod:`waypoint_mpc.world`, numpy and scipy. Modules, bottom to top:

- ``geometry``: exact segment-to-polytope distance, the inflated obstacles' support planes;
- ``kernels``: compiled segment and point tests against many inflated obstacles (through
  the scene's grid);
- ``scene``: the obstacles inflated, indexed, and their visibility-graph nodes;
- ``openings``: graph nodes inside openings framed by several obstacles;
- ``search``: lazy A* on a complete visibility graph (the readable loop and the compiled
  one);
- ``corridors``: one convex free region per route leg (a ``world.Corridor``), and its
  independent check;
- ``clearance``: the default clearance from the vehicle's speed and agility;
- ``planner``: :func:`plan_route`, the algorithm and its guarantees (module docstring).

``docs/planning.md`` is the user's guide.
"""

from __future__ import annotations

from waypoint_mpc.planning.clearance import default_clearance
from waypoint_mpc.planning.corridors import (
    CorridorCheck,
    build_corridor,
    check_corridor,
    polytope_distance,
)
from waypoint_mpc.planning.errors import NoRouteError, NoRouteReason
from waypoint_mpc.planning.geometry import SegmentDistance, segment_polytope_distance
from waypoint_mpc.planning.planner import LegInfo, Route, plan_route
from waypoint_mpc.world.corridor import Corridor  # the planner builds them; defined in world

__all__ = [
    "Corridor",
    "CorridorCheck",
    "LegInfo",
    "NoRouteError",
    "NoRouteReason",
    "Route",
    "SegmentDistance",
    "build_corridor",
    "check_corridor",
    "default_clearance",
    "plan_route",
    "polytope_distance",
    "segment_polytope_distance",
]
