"""From a scenario to what the controller flies: the route, planned or as given.

:func:`flight_plan` plans a route through the scenario's waypoints when ``planning.enabled``
(the default for files that do not say), takes a route planned earlier from
``planning.route`` (what ``waypoint-mpc plan`` writes), or flies the waypoints as given (the
study's built-ins). :func:`planned_scenario` turns a plan back into a scenario file.

The clearance, when the file leaves it null, is :func:`waypoint_mpc.planning.default_clearance`
at the reference speed with the lateral acceleration the thrust box leaves once the
wind is held: ``a_lat = min(|u_min,x|, u_max,x, |u_min,y|, u_max,y) - |F_d,xy| / m``, at
least a quarter of the box's own, and at the fastest of the reference speed and the
legs' own speeds (docs/planning.md).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from waypoint_mpc.errors import ConfigError
from waypoint_mpc.guidance.avoidance import AvoidanceMode
from waypoint_mpc.guidance.controller import GuidanceController
from waypoint_mpc.guidance.mission import Mission
from waypoint_mpc.planning import Route, default_clearance, plan_route
from waypoint_mpc.scenarios.obstacle_specs import HalfspaceSpec
from waypoint_mpc.scenarios.schema import Scenario
from waypoint_mpc.scenarios.sections import PlannedRouteSpec, PlanningSpec
from waypoint_mpc.world.halfspaces import HalfSpaces

FloatArray = NDArray[np.float64]
IntArray = NDArray[np.int64]


@dataclass(frozen=True, slots=True, eq=False)
class FlightPlan:
    """What the controller flies, and how it came about.

    Attributes:
        waypoints: the waypoints flown [m] (K, 3): the user's, with any via-points.
        user_index: the row of each of the user's waypoints in ``waypoints`` (q,).
        corridors: one convex free region ``A x <= b`` per leg of ``waypoints``,
            or none (planning off, or a plan written without them).
        planned: a route was planned here or earlier (``False``: waypoints as given).
        clearance_m: the clearance the route keeps [m], or ``None`` when not planned.
        planning_time_s: the planner's wall time [s] (0 when not planned here).
        route: the planner's :class:`~waypoint_mpc.planning.Route`, when planned here.
    """

    waypoints: FloatArray
    user_index: IntArray
    corridors: tuple[HalfSpaces, ...]
    planned: bool
    clearance_m: float | None
    planning_time_s: float
    route: Route | None = None

    @property
    def via_points(self) -> int:
        return int(self.waypoints.shape[0] - self.user_index.shape[0])

    def build_controller(self, scenario: Scenario) -> GuidanceController:
        """The scenario's controller, flying these waypoints with these corridors."""
        from waypoint_mpc.scenarios.timing import route_timing

        mission = scenario.build_mission()
        # The user's leg speeds and holds on the waypoints flown: a user leg's speed on every
        # route leg it became, a hold at its user waypoint's row (docs/missions.md).
        speeds, holds = route_timing(
            scenario.mission.leg_speeds,
            scenario.mission.holds_s,
            self.user_index,
            self.waypoints.shape[0],
        )
        flown = Mission(
            self.waypoints,
            mission.speed,
            mission.detection_radius,
            None
            if speeds is None
            else np.array([mission.speed if v is None else v for v in speeds], dtype=float),
            None if holds is None else np.array(holds, dtype=float),
        )
        config = scenario.build_controller_config()
        corridors = self.corridors if config.avoidance is AvoidanceMode.CORRIDOR else None
        if config.avoidance is AvoidanceMode.CORRIDOR and not self.corridors:
            raise ConfigError(
                "controller.avoidance",
                config.avoidance.value,
                "corridor mode flies inside the planner's corridors: enable planning "
                "(planning.enabled: true) or fly a scenario written by `waypoint-mpc plan`",
            )
        # What the vehicle knows before take-off: every obstacle unless the map is unknown
        # or partial (docs/unknown.md §4).
        known = scenario.build_known_obstacles()
        return GuidanceController(config, flown, known, corridors=corridors)


def scenario_clearance(scenario: Scenario) -> float:
    """``planning.clearance``, or the default sized from the vehicle (module docstring)."""
    if scenario.planning.clearance is not None:
        if not scenario.planning.clearance > 0.0:
            raise ConfigError(
                "planning.clearance", scenario.planning.clearance, "must be a distance > 0 [m]"
            )
        return float(scenario.planning.clearance)
    config = scenario.build_controller_config()
    authority = config.acceleration_box.hover_lateral_authority()
    wind = float(np.hypot(*scenario.disturbance.force[:2])) / config.mass
    lateral = max(authority - wind, 0.25 * authority)
    # Sized for the fastest leg: a leg flown faster than the mission speed needs more room.
    fastest = max([scenario.mission.speed, *(v for v in scenario.mission.leg_speeds or () if v)])
    return default_clearance(fastest, lateral, config.period)


def flight_plan(scenario: Scenario) -> FlightPlan:
    """Plan the scenario's route, or take it as given (see the module docstring).

    Raises:
        NoRouteError: planning is enabled and no route keeps the clearance; its ``item``
            names the waypoint, leg or field and its ``reason`` says why.
    """
    user = np.array(scenario.mission.waypoints, dtype=float)
    given = scenario.planning.route
    if given is not None:
        return FlightPlan(
            waypoints=user,
            user_index=np.array(given.user_waypoints, dtype=np.int64),
            corridors=tuple(
                HalfSpaces.normalised(
                    c.Theta,
                    c.theta,
                    name=f"planning.route.corridors.{i}",
                    labels=("Theta", "theta"),
                )
                for i, c in enumerate(given.corridors)
            ),
            planned=True,
            clearance_m=given.clearance,
            planning_time_s=0.0,
        )
    if not scenario.planning.enabled:
        return FlightPlan(
            waypoints=user,
            user_index=np.arange(len(user), dtype=np.int64),
            corridors=(),
            planned=False,
            clearance_m=None,
            planning_time_s=0.0,
        )
    config = scenario.build_controller_config()
    route = plan_route(
        user,
        scenario.build_known_obstacles(),  # a mapped flight plans on what it knows
        config.environment,
        scenario_clearance(scenario),
    )
    return FlightPlan(
        waypoints=np.array(route.waypoints),
        user_index=np.array(route.user_index, dtype=np.int64),
        corridors=tuple(c.halfspaces for c in route.corridors),
        planned=True,
        clearance_m=route.clearance,
        planning_time_s=route.planning_time_s,
        route=route,
    )


def planned_scenario(scenario: Scenario, plan: FlightPlan) -> Scenario:
    """The scenario with its route written in: ``mission.waypoints`` hold the route,
    ``planning.route`` the user's waypoints among them and the corridors, and planning is
    off, so flying it flies exactly this route (``waypoint-mpc plan`` writes this)."""
    route = PlannedRouteSpec(
        user_waypoints=[int(i) for i in plan.user_index],
        corridors=[HalfspaceSpec(Theta=c.A.tolist(), theta=c.b.tolist()) for c in plan.corridors],
        clearance=plan.clearance_m,
    )
    mission = scenario.mission.model_copy(
        update={"waypoints": [tuple(float(x) for x in w) for w in plan.waypoints]}
    )
    planning = PlanningSpec(enabled=False, clearance=plan.clearance_m, route=route)
    return scenario.model_copy(update={"mission": mission, "planning": planning})
