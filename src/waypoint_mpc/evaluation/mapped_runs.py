"""Flying a scenario whose map is unknown or partial (docs/unknown.md §4, §5).

The route is planned, and the controller built, on what the vehicle knows before take-off
(:meth:`Scenario.build_known_obstacles`, which ``flight_plan`` and ``FlightPlan.
build_controller`` use); the flight senses the true world with the range
sensor and feeds the online map's boxes to the controller
(:class:`~waypoint_mpc.mapping.online.OnlineMapper`); the verdict (collisions, clearance)
is judged against the TRUE world, and ``summary.json`` gains ``map``.
"""

from __future__ import annotations

import dataclasses
import time

import numpy as np

from waypoint_mpc.evaluation.runs import RunOutcome, summarize_flight
from waypoint_mpc.scenarios.routes import FlightPlan, flight_plan
from waypoint_mpc.scenarios.schema import Scenario
from waypoint_mpc.simulation import simulate


def run_mapped_scenario(scenario: Scenario, plan: FlightPlan | None = None) -> RunOutcome:
    """:func:`~waypoint_mpc.evaluation.runs.run_scenario` for a mapped scenario (module
    docstring)."""
    mapper = scenario.build_mapping()
    assert mapper is not None, "run_mapped_scenario needs map.mode unknown or partial"
    # Both plan and controller see only the known obstacles (Scenario.build_known_obstacles).
    plan = flight_plan(scenario) if plan is None else plan
    controller = plan.build_controller(scenario)
    plant = scenario.build_plant()
    started = time.perf_counter()
    config, sensing = scenario.build_simulation_config(), scenario.build_sensing()
    # Moving obstacles are told to the controller as in an unmapped flight (docs/moving.md);
    # the range sensor sees the static world.
    moving = scenario.build_moving_obstacles()
    result = simulate(controller, plant, config, sensing=sensing, moving=moving, mapper=mapper)
    wall = time.perf_counter() - started
    world = scenario.build_obstacles()
    summary = summarize_flight(scenario, plan, controller, result, world)
    report = mapper.report().to_dict()
    controller_s = float(np.sum(result.step_times))
    sensing_mapping_s = mapper.sensing_s + mapper.mapping_s + mapper.rebuild_s
    report["controller_cpu_s_per_flight_s"] = controller_s / max(result.duration, 1e-9)
    # Of the whole closed loop's wall time (controller, plant, logs, sensing, mapping).
    report["sensing_mapping_share"] = sensing_mapping_s / wall if wall > 0 else 0.0
    summary = dataclasses.replace(summary, map=report)
    return RunOutcome(
        scenario=scenario,
        plan=plan,
        mission=controller.mission,
        obstacles=world,
        acceleration_box=controller.acceleration_box,
        result=dataclasses.replace(result, sensed_points=mapper.points()),
        summary=summary,
        wall_time_s=wall,
    )
