"""Flying a fleet scenario and judging it: :func:`run_fleet_scenario` -> :class:`FleetOutcome`
(docs/fleet.md §5).

Each vehicle's route is planned in the static world as a single vehicle's is
(``scenarios.routes``); the fleet flies on one clock (``fleet.simulate_fleet``); each vehicle
gets its single-run summary, and the fleet its own: the least separation on the dense paths
(measured independently of the controllers), the collisions between vehicles, whether
every vehicle completed, the mission time and the per-agent step time.
"""

from __future__ import annotations

import dataclasses
import math
import time
from dataclasses import dataclass
from typing import Any

import numpy as np

from waypoint_mpc.evaluation.runs import RunOutcome, summarize_flight
from waypoint_mpc.fleet.exchange import CommunicationSettings
from waypoint_mpc.fleet.right_hand import RightHandRule, right_hand_routes
from waypoint_mpc.fleet.runner import FleetResult, FleetVehicle, simulate_fleet
from waypoint_mpc.fleet.split import FairSplit, delay_margin
from waypoint_mpc.fleet.stall import StallRule
from waypoint_mpc.guidance.controller import GuidanceController
from waypoint_mpc.scenarios.fleet_section import FleetSpec
from waypoint_mpc.scenarios.routes import FlightPlan, flight_plan
from waypoint_mpc.scenarios.schema import Scenario


@dataclass(frozen=True, slots=True, eq=False)
class FleetOutcome:
    """A finished fleet flight: each vehicle's single-run outcome (its scenario, route,
    flight and summary), the fleet's result and its summary (``summary.json``)."""

    scenario: Scenario
    vehicles: tuple[RunOutcome, ...]
    result: FleetResult
    split: FairSplit
    communication: CommunicationSettings
    wall_time_s: float
    planned_via_points: tuple[int, ...] = ()
    """Each vehicle's via-points from the planner, before the right-hand rule's."""

    @property
    def passed(self) -> bool:
        """Every vehicle completed, none collided with another, and each single-run verdict
        (static obstacles, environment) is complete."""
        return (
            self.result.completed
            and self.result.collision_free
            and all(v.summary.passed for v in self.vehicles)
        )

    def summary(self) -> dict[str, Any]:
        """The fleet's ``summary.json`` (docs/fleet.md §5)."""
        r = self.result
        steps = r.agent_step_times * 1e6
        cpu = r.agent_step_cpu_times * 1e6
        period = self.vehicles[0].scenario.controller.period
        fleet: dict[str, Any] = {
            "vehicles": len(r.names),
            "separation_m": r.separation_m,
            "min_separation_m": _finite(r.separation.min_separation_m),
            "collisions": [
                dataclasses.asdict(c) | {"a_name": r.names[c.a], "b_name": r.names[c.b]}
                for c in r.separation.collisions
            ],
            "collision_free": r.collision_free,
            "completed": r.completed,
            "vehicles_completed": sum(t is not None for t in r.completion_times),
            "completion_times_s": list(r.completion_times),
            "mission_time_s": r.mission_time_s,
            "agent_step_us_median": float(np.median(steps)) if steps.size else 0.0,
            "agent_step_us_p99": float(np.percentile(steps, 99)) if steps.size else 0.0,
            "agent_step_cpu_us_median": float(np.median(cpu)) if cpu.size else 0.0,
            "agent_step_cpu_us_p99": float(np.percentile(cpu, 99)) if cpu.size else 0.0,
            "communication_period_s": self.communication.period_steps * period,
            "communication_delay_s": self.communication.delay_steps * period,
            "delay_margin_m": self.split.delay_margin_m,
            "right_hand_via_points": sum(
                v.plan.via_points - p
                for v, p in zip(self.vehicles, self.planned_via_points, strict=True)
            ),
            "stall_detours": len(r.detours),
            "stop_reason": r.stop_reason,
        }
        moving = [v.summary.moving_obstacles for v in self.vehicles]
        if any(m is not None for m in moving):
            fleet["moving_obstacles"] = _moving_totals([m for m in moving if m is not None])
        return {
            "scenario": self.scenario.name,
            "passed": self.passed,
            "fleet": fleet,
            "per_vehicle": [
                {
                    "name": name,
                    "plant": v.result.plant,
                    "passed": v.summary.passed,
                    "verdict_message": v.summary.verdict_message,
                    "mission_time_s": v.summary.mission_time_s,
                    "min_clearance_m": v.summary.min_clearance_m,
                }
                for name, v in zip(r.names, self.vehicles, strict=True)
            ],
            "wall_time_s": self.wall_time_s,
        }


def _moving_totals(each: list[Any]) -> dict[str, Any]:
    """The fleet's figures against the moving obstacles, from each vehicle's
    (``evaluation.moving_report.MovingSummary``): collisions and could-not-escape counted
    over vehicle-obstacle pairs, how many vehicles collided, the least clearance."""
    return {
        "min_clearance_m": _finite(min(m.min_clearance_m for m in each)),
        "collisions": sum(m.collisions for m in each),
        "could_not_escape": sum(m.could_not_escape for m in each),
        "vehicles_collided": sum(m.collisions > 0 for m in each),
    }


def _finite(value: float) -> float | None:
    return value if math.isfinite(value) else None


def fleet_split(
    scenario: Scenario, controllers: list[GuidanceController]
) -> tuple[FairSplit, CommunicationSettings]:
    """The fair split and the communication of ``scenario``'s fleet section (its defaults
    without one): the delay margin by default from the widest acceleration limits (their
    diameter, ``AccelerationBox.diameter``; ``fleet.split.delay_margin``)."""
    spec = scenario.fleet or FleetSpec()
    period = controllers[0].config.period
    communication = CommunicationSettings.from_seconds(
        spec.communication_period_s or period, spec.communication_delay_s, period
    )
    margin = spec.delay_margin_m
    if margin is None:
        span = max(c.acceleration_box.diameter() for c in controllers)
        margin = delay_margin(span, communication.extra_age_steps * period)
    return FairSplit(spec.separation_m, margin), communication


def fleet_controller(scenario: Scenario, plan: FlightPlan, neighbours: int) -> GuidanceController:
    """A vehicle's controller along ``plan``, giving rows to its ``neighbours`` nearest
    other vehicles (``ControllerConfig.max_moving_obstacles``)."""
    base = plan.build_controller(scenario)
    config = dataclasses.replace(base.config, max_moving_obstacles=neighbours)
    corridors = base.corridors or None
    return GuidanceController(config, base.mission, base.obstacles.obstacles, corridors=corridors)


def fleet_plans(scenario: Scenario) -> list[FlightPlan]:
    """Every vehicle's route, planned in the static world (``scenarios.routes``)."""
    return [flight_plan(v) for v in scenario.vehicle_scenarios()]


def with_right_hand(scenario: Scenario, plans: list[FlightPlan]) -> list[FlightPlan]:
    """The planned routes with their right-hand via-points (``fleet.right_hand``), unless
    ``fleet.right_hand_rule`` is off."""
    flown = scenario.vehicle_scenarios()
    spec = scenario.fleet or FleetSpec()
    if len(plans) < 2 or not spec.right_hand_rule:
        return plans
    # The ring is sized for the distance the split keeps: s + 2 e, the cube's width.
    controllers = [p.build_controller(v) for p, v in zip(plans, flown, strict=True)]
    split, _ = fleet_split(scenario, controllers)
    rule = RightHandRule(2.0 * split.half_width, ring_factor=spec.right_hand_ring)
    first = flown[0].build_controller_config()
    obstacles = list(flown[0].build_obstacles())
    clearance = min((p.clearance_m or 0.0) for p in plans)
    routes = right_hand_routes(
        [p.waypoints for p in plans],
        [v.mission.speed for v in flown],
        rule,
        first.environment,
        obstacles,
        clearance,
    )
    out = []
    for plan, (waypoints, inserted) in zip(plans, routes, strict=True):
        if inserted is None:
            out.append(plan)
            continue
        user = np.where(plan.user_index >= inserted, plan.user_index + 1, plan.user_index)
        out.append(dataclasses.replace(plan, waypoints=waypoints, user_index=user, corridors=()))
    return out


def run_fleet_scenario(scenario: Scenario, plans: list[FlightPlan] | None = None) -> FleetOutcome:
    """Plan every vehicle's route (unless ``plans``, the planner's, are given), add the
    right-hand via-points, fly the fleet and judge it.

    Raises:
        NoRouteError: a vehicle has no route (nothing has flown).
    """
    flown = scenario.vehicle_scenarios()
    planned = fleet_plans(scenario) if plans is None else plans
    plans = with_right_hand(scenario, planned)
    spec = scenario.fleet or FleetSpec()
    many = len(flown) > 1
    controllers = [
        fleet_controller(s, p, spec.max_neighbours) if many else p.build_controller(s)
        for s, p in zip(flown, plans, strict=True)
    ]
    split, communication = fleet_split(scenario, controllers)
    vehicles = [
        FleetVehicle(s.name, c, s.build_plant(), s.build_simulation_config())
        for s, c in zip(flown, controllers, strict=True)
    ]
    stall = None
    if many and spec.stall_rule:
        stall = StallRule(
            2.0 * split.half_width,
            controllers[0].config.environment,
            tuple(controllers[0].obstacles.obstacles),
            min((p.clearance_m or 0.0) for p in plans),
            after_s=spec.stall_after_s,
        )
    started = time.perf_counter()
    moving = scenario.build_moving_obstacles()
    result = simulate_fleet(
        vehicles, split, communication, scenario.simulation.max_time, moving, stall
    )
    wall = time.perf_counter() - started
    outcomes = []
    for s, p, c, r in zip(flown, plans, controllers, result.results, strict=True):
        outcomes.append(
            RunOutcome(
                scenario=s,
                plan=p,
                mission=c.mission,
                obstacles=c.obstacles.obstacles,
                acceleration_box=c.acceleration_box,
                result=r,
                summary=summarize_flight(s, p, c, r),
                wall_time_s=wall,
            )
        )
    before = tuple(p.via_points for p in planned)
    return FleetOutcome(scenario, tuple(outcomes), result, split, communication, wall, before)
