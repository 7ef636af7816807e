"""Flying a scenario and analysing the flight: :func:`run_scenario` -> :class:`RunOutcome`.

The route is planned first when the scenario asks for it (:mod:`waypoint_mpc.scenarios.
routes`); a planner failure raises before anything flies, so no half route is ever flown.

Writing the outcome to a results folder is :mod:`waypoint_mpc.reports.run_folder`.
"""

from __future__ import annotations

import dataclasses
import time
from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np

from waypoint_mpc.evaluation.analysis import PlanningReport, RunSummary, summarize
from waypoint_mpc.evaluation.moving_report import moving_summary, with_moving
from waypoint_mpc.guidance.constraints import AccelerationBox
from waypoint_mpc.guidance.controller import GuidanceController
from waypoint_mpc.guidance.mission import Mission
from waypoint_mpc.mapping.online import OnlineMapper
from waypoint_mpc.mapping.replanning import RouteReplanner
from waypoint_mpc.scenarios.routes import FlightPlan, flight_plan, scenario_clearance
from waypoint_mpc.scenarios.schema import Scenario
from waypoint_mpc.simulation import SimulationResult, simulate
from waypoint_mpc.world.polytope import Polytope


@dataclass(frozen=True, slots=True, eq=False)
class RunOutcome:
    """A finished run: what was flown (``mission`` is the route, ``plan`` how it came
    about), what happened, and its figures."""

    scenario: Scenario
    plan: FlightPlan
    mission: Mission
    obstacles: Sequence[Polytope]
    acceleration_box: AccelerationBox
    result: SimulationResult
    summary: RunSummary
    wall_time_s: float


def planning_report(plan: FlightPlan) -> PlanningReport | None:
    """The summary's account of a planned route, or ``None`` when none was planned."""
    if not plan.planned:
        return None
    return PlanningReport(
        planned_waypoints=[[float(x) for x in w] for w in plan.waypoints],
        user_waypoints=[int(i) for i in plan.user_index],
        clearance_m=plan.clearance_m,
        via_points=plan.via_points,
        planning_time_s=plan.planning_time_s,
    )


def summarize_flight(
    scenario: Scenario,
    plan: FlightPlan,
    controller: GuidanceController,
    result: SimulationResult,
    world: Sequence[Polytope] | None = None,
) -> RunSummary:
    """The figures of ``result``, flown by ``controller`` along ``plan``: the user's
    waypoints counted, the route described; judged against ``world`` (the true obstacles of
    a mapped flight), by default the controller's obstacles."""
    cfg = controller.config
    summary = summarize(
        result,
        controller.mission,
        controller.obstacles.obstacles if world is None else world,
        cfg.environment,
        controller.acceleration_box,
        cfg.period,
        scenario=scenario.name,
        user_index=plan.user_index,
        planning=planning_report(plan),
    )
    moving = scenario.build_moving_obstacles()
    if not moving:
        return summary
    box = controller.acceleration_box
    figures = moving_summary(
        moving,
        result.path_times,
        result.path_positions,
        result.path_velocities,
        cfg.perception_radius,
        cfg.horizon * cfg.period,
        controller.mission.speed,
        (box.lower, box.upper),
        (cfg.environment.lower, cfg.environment.upper),
    )
    return with_moving(summary, figures)


def run_scenario(scenario: Scenario, plan: FlightPlan | None = None) -> RunOutcome:
    """Plan ``scenario``'s route (unless ``plan`` is given), fly it to completion and
    analyse it.

    Raises:
        NoRouteError: planning is enabled and no route exists (nothing has flown).
    """
    # A mapped flight (map.mode unknown or partial, docs/unknown.md §4, §5) plans and builds
    # its controller on what the vehicle knows (flight_plan and build_controller use
    # Scenario.build_known_obstacles), senses the true world with its range sensor as it
    # flies, and is judged against the true world.
    mapper = scenario.build_mapping()
    plan = flight_plan(scenario) if plan is None else plan
    controller = plan.build_controller(scenario)
    replanner = _replanner(scenario, plan, controller, mapper)
    plant = scenario.build_plant()
    started = time.perf_counter()
    config, sensing = scenario.build_simulation_config(), scenario.build_sensing()
    moving = scenario.build_moving_obstacles()
    result = simulate(controller, plant, config, sensing=sensing, moving=moving, mapper=mapper)
    wall = time.perf_counter() - started
    obstacles: Sequence[Polytope] = controller.obstacles.obstacles  # stacked: no copy each
    if mapper is None:
        summary = summarize_flight(scenario, plan, controller, result)
    else:
        obstacles = scenario.build_obstacles()
        flown = plan
        if replanner is not None and replanner.records():  # the route as finally flown
            flown = dataclasses.replace(
                plan, waypoints=controller.mission.waypoints, user_index=replanner.user_index
            )
        summary = summarize_flight(scenario, flown, controller, result, obstacles)
        summary = dataclasses.replace(summary, map=_map_report(mapper, result, wall))
        returns = mapper.returns_over_time()  # [x, y, z, t]: one thinning for both
        result = dataclasses.replace(
            result,
            sensed_points=returns[:, :3],
            sensed_times=returns[:, 3],
            mapped_voxels=mapper.voxels_over_time(),
        )
    return RunOutcome(
        scenario=scenario,
        plan=plan,
        mission=controller.mission,
        obstacles=obstacles,
        acceleration_box=controller.acceleration_box,
        result=result,
        summary=summary,
        wall_time_s=wall,
    )


def _replanner(
    scenario: Scenario,
    plan: FlightPlan,
    controller: GuidanceController,
    mapper: OnlineMapper | None,
) -> RouteReplanner | None:
    """The route replanner of a mapped flight with ``map.replan`` (docs/unknown.md §4),
    handed to ``mapper``; none for a timed mission (leg speeds or holds)."""
    if mapper is None or scenario.map is None or not scenario.map.replan:
        return None
    if controller.mission.timed:
        return None
    replanner = RouteReplanner(
        np.array(scenario.mission.waypoints, dtype=float),
        plan.user_index,
        controller.config.environment,
        scenario_clearance(scenario),
        mapper.map.resolution,
        scenario.map.replan_interval_s,
        scenario.map.stall_trigger(),
    )
    mapper.replanner = replanner
    return replanner


def _map_report(mapper: OnlineMapper, result: SimulationResult, wall: float) -> dict[str, Any]:
    """``summary.json``'s ``map``: the mapper's report, the controller's CPU per flight
    second, and the share of sensing, mapping and replanning in the closed loop's wall time
    (controller, plant, logs, sensing, mapping, replanning) ``wall`` [s]."""
    mapper.finish(result.duration)
    report = mapper.report().to_dict()
    controller_s = float(np.sum(result.step_times))
    sensing_mapping_s = mapper.sensing_s + mapper.mapping_s + mapper.rebuild_s
    if mapper.replanner is not None:
        sensing_mapping_s += mapper.replanner.replanning_s
    report["controller_cpu_s_per_flight_s"] = controller_s / max(result.duration, 1e-9)
    report["sensing_mapping_share"] = sensing_mapping_s / wall if wall > 0 else 0.0
    return report


def warm_up(scenario: Scenario, plan: FlightPlan) -> None:
    """Fly ``plan`` for one controller period and throw the result away, so that the
    compiled kernels (controller step, plant loop) are loaded, or compiled on first use,
    before anything is timed or interrupted mid-flight."""
    controller = plan.build_controller(scenario)
    config = dataclasses.replace(
        scenario.build_simulation_config(), max_time=controller.config.period
    )
    simulate(
        controller,
        scenario.build_plant(),
        config,
        sensing=scenario.build_sensing(),
        moving=scenario.build_moving_obstacles(),
    )
