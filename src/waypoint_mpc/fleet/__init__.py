"""Many vehicles in one world on one clock (docs/fleet.md).

``exchange``: the plans the vehicles broadcast, every communication period, received after
the communication delay, time-shifted to the current stages. ``split``: the fair split of
the separation between two vehicles' predicted plans, with the right-hand rule against
deadlock, as per-stage translated shapes (``guidance.moving.StageObstacles``).
``stall``: the stall rule, a detour to the right for a vehicle standing next to another in
flight. ``separation``: the fleet's distances measured on the dense paths, independently of the
controllers. ``runner``: :func:`simulate_fleet` steps every vehicle's controller and plant on
one clock, with the single-vehicle simulation's pieces.
"""

from waypoint_mpc.fleet.exchange import CommunicationSettings, PlanExchange
from waypoint_mpc.fleet.runner import FleetResult, FleetVehicle, simulate_fleet
from waypoint_mpc.fleet.separation import SeparationReport, pairwise_separation
from waypoint_mpc.fleet.split import FairSplit

__all__ = [
    "CommunicationSettings",
    "FairSplit",
    "FleetResult",
    "FleetVehicle",
    "PlanExchange",
    "SeparationReport",
    "pairwise_separation",
    "simulate_fleet",
]
