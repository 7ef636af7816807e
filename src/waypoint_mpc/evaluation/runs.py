"""Flying a scenario and analysing the flight: :func:`run_scenario` -> :class:`RunOutcome`.

Writing the outcome to a results folder is :mod:`waypoint_mpc.reports.run_folder`.
"""

from __future__ import annotations

import dataclasses
import time
from dataclasses import dataclass

from waypoint_mpc.evaluation.analysis import RunSummary, summarize
from waypoint_mpc.guidance.constraints import AccelerationBox
from waypoint_mpc.guidance.mission import Mission
from waypoint_mpc.scenarios.files import Scenario
from waypoint_mpc.simulation import SimulationResult, simulate
from waypoint_mpc.world.polytope import Polytope


@dataclass(frozen=True, slots=True, eq=False)
class RunOutcome:
    """A finished run: what was flown, what happened, and its figures."""

    scenario: Scenario
    mission: Mission
    obstacles: list[Polytope]
    acceleration_box: AccelerationBox
    result: SimulationResult
    summary: RunSummary
    wall_time_s: float


def run_scenario(scenario: Scenario) -> RunOutcome:
    """Fly ``scenario`` to completion and analyse it."""
    controller = scenario.build_controller()
    plant = scenario.build_plant()
    started = time.perf_counter()
    result = simulate(controller, plant, scenario.build_simulation_config())
    wall = time.perf_counter() - started
    cfg = controller.config
    summary = summarize(
        result,
        controller.mission,
        controller.obstacles.obstacles,
        cfg.environment,
        controller.acceleration_box,
        cfg.period,
        scenario=scenario.name,
    )
    return RunOutcome(
        scenario=scenario,
        mission=controller.mission,
        obstacles=list(controller.obstacles.obstacles),
        acceleration_box=controller.acceleration_box,
        result=result,
        summary=summary,
        wall_time_s=wall,
    )


def warm_up(scenario: Scenario) -> None:
    """Fly ``scenario`` for one controller period and throw the result away, so that the
    compiled kernels (controller step, plant loop) are loaded, or compiled on first use,
    before anything is timed or interrupted mid-flight."""
    controller = scenario.build_controller()
    config = dataclasses.replace(
        scenario.build_simulation_config(), max_time=controller.config.period
    )
    simulate(controller, scenario.build_plant(), config)
