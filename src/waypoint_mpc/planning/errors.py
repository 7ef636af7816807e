"""The planner's one error: no route keeps the clearance."""

from __future__ import annotations

from typing import Literal

from waypoint_mpc.errors import WaypointMPCError

NoRouteReason = Literal[
    "waypoint-in-obstacle",
    "waypoint-outside-environment",
    "waypoint-enclosed",
    "clearance-too-large",
]
"""Why no route exists (stable strings):

- ``waypoint-in-obstacle``: a waypoint lies inside an obstacle or on its boundary;
- ``waypoint-outside-environment``: a waypoint lies outside the environment box or on it;
- ``waypoint-enclosed``: a waypoint cannot be left: it lies within ``c`` of obstacles with
  no exit keeping its own clearance, or in a pocket that obstacles close off entirely;
- ``clearance-too-large``: the waypoints are fine but every way between two of them passes
  a gap narrower than ``2 c`` (or the environment is thinner than ``2 c``).
"""


class NoRouteError(WaypointMPCError):
    """No route through the waypoints keeps the clearance.

    Attributes:
        item: what is at fault, as ``check`` names it: ``mission.waypoints.3`` or ``leg 2->3``.
        reason: one of :data:`NoRouteReason`.
        detail: what was found, with numbers, and how to fix it.
        suggested_clearance: [m] a clearance with which a route exists, when one was found.
    """

    def __init__(
        self,
        item: str,
        reason: NoRouteReason,
        detail: str,
        suggested_clearance: float | None = None,
    ) -> None:
        self.item = item
        self.reason: NoRouteReason = reason
        self.detail = detail
        self.suggested_clearance = suggested_clearance
        super().__init__(f"{item}: {reason}: {detail}")
