"""Benchmarks of worlds at city scale (figures, never assertions).

Every figure flies the same mission, :data:`~waypoint_mpc.world.city_worlds.CITY_WAYPOINTS`
(about 1.2 km at 20 m), across a synthetic 1 km x 1 km x 50 m city
(:func:`~waypoint_mpc.world.city_worlds.city_world`, seed 1) on the point mass at 3 m/s,
along the route the planner finds (clearance 1.13 m, the default at 3 m/s):

- ``step_us_median_by_obstacles``: the median controller step [us] in cities of 10, 1,000
  and 5,000 boxes and of 1,000 turned (general) buildings, in the default ``separating``
  mode (``face_step_us_median_by_obstacles``: the study's ``face`` mode on the same routes),
  each after a warm-up flight, so that per-step cost is compared at equal machine state;
  ``step_ratio_5000_boxes_to_10`` puts the largest against the smallest.
- ``city_*`` for 5,000 boxes plus 500 turned buildings, written to an obstacles file beside a
  scenario file (:func:`~waypoint_mpc.scenarios.city_files.write_city_scenario`) and run
  through the pipeline a user runs: ``load_s`` (reading the scenario
  and building its obstacles), ``check_s`` (the pre-flight check, which plans the route),
  ``fly_s``, ``summarize_s`` and their total ``city_total_s``; ``city_step_ratio`` is its step
  median over the 10-box city's.
"""

from __future__ import annotations

import tempfile
import time
from pathlib import Path
from typing import Any

import numpy as np

from waypoint_mpc.guidance.avoidance import AvoidanceMode
from waypoint_mpc.guidance.controller import GuidanceController
from waypoint_mpc.guidance.mission import Mission
from waypoint_mpc.planning import plan_route
from waypoint_mpc.scenarios.city_files import city_scenario_text, write_city_scenario
from waypoint_mpc.scenarios.loading import load_scenario
from waypoint_mpc.scenarios.schema import Scenario
from waypoint_mpc.simulation import SimulationResult, simulate
from waypoint_mpc.world.city_worlds import CityWorld, city_world

CITY_SEED = 1
NAME = "city-bench"
SPEED = 3.0
CLEARANCE = 1.13
WORLDS = {
    "10 boxes": (10, 0),
    "1000 boxes": (1000, 0),
    "5000 boxes": (5000, 0),
    "1000 polytopes": (0, 1000),
}
PIPELINE_WORLD = (5000, 500)
"""Boxes and turned buildings of the city run through the user's pipeline."""


def _scenario(city: CityWorld, mode: str) -> Scenario:
    """The bench scenario without obstacles (the controller is given the city's)."""
    with tempfile.TemporaryDirectory() as folder:
        path = Path(folder) / "city.yaml"
        text = city_scenario_text(
            city,
            name=NAME,
            avoidance=AvoidanceMode(mode),
            speed=SPEED,
            clearance=CLEARANCE,
            obstacles_file=None,
        )
        path.write_text(text)
        return load_scenario(str(path))


def _fly(city: CityWorld, route: np.ndarray, mode: str) -> SimulationResult:
    scenario = _scenario(city, mode)
    mission = Mission(route, SPEED, scenario.mission.detection_radius)
    controller = GuidanceController(scenario.build_controller_config(), mission, city.obstacles)
    return simulate(controller, scenario.build_plant(), scenario.build_simulation_config())


def _step_medians(label: str, modes: tuple[str, ...]) -> list[float]:
    """The median step [us] of the city ``WORLDS[label]`` in each of ``modes``, each after
    a warm-up flight (compiled code loaded, caches filled)."""
    city = city_world(*WORLDS[label], seed=CITY_SEED)
    route = np.array(
        plan_route(
            city.waypoints, city.obstacles, city.environment, CLEARANCE, corridors=False
        ).waypoints
    )
    medians = []
    for mode in modes:
        _fly(city, route, mode)
        medians.append(float(np.median(_fly(city, route, mode).step_times) * 1e6))
    return medians


def step_benchmarks() -> dict[str, Any]:
    """``step_us_median_by_obstacles`` (separating), ``face_step_us_median_by_obstacles``
    and ``step_ratio_5000_boxes_to_10``; see the module docstring."""
    by_obstacles: dict[str, float] = {}
    face: dict[str, float] = {}
    for label in WORLDS:
        by_obstacles[label], face[label] = _step_medians(label, ("separating", "face"))
    return {
        "step_us_median_by_obstacles": by_obstacles,
        "face_step_us_median_by_obstacles": face,
        "step_ratio_5000_boxes_to_10": by_obstacles["5000 boxes"] / by_obstacles["10 boxes"],
    }


def pipeline_benchmarks(small_median: float | None = None) -> dict[str, Any]:
    """``city_load_s``, ``city_check_s``, ``city_fly_s``, ``city_summarize_s``,
    ``city_total_s``, ``city_step_us_median``, ``city_step_ratio`` (against
    ``small_median``, the 10-box city's separating step median on the same mission, flown
    here unless given), and the world's size."""
    from waypoint_mpc.evaluation.preflight import check_scenario
    from waypoint_mpc.evaluation.runs import summarize_flight

    if small_median is None:
        (small_median,) = _step_medians("10 boxes", ("separating",))
    with tempfile.TemporaryDirectory() as folder:
        city = city_world(*PIPELINE_WORLD, seed=CITY_SEED)
        path = write_city_scenario(Path(folder), city, name=NAME)
        t0 = time.perf_counter()
        scenario = load_scenario(str(path))
        obstacles = scenario.build_obstacles()
        t1 = time.perf_counter()
        report = check_scenario(scenario)
        t2 = time.perf_counter()
        plan = report.plan
        assert plan is not None, report.to_dict()
        controller = plan.build_controller(scenario)
        result = simulate(controller, scenario.build_plant(), scenario.build_simulation_config())
        t3 = time.perf_counter()
        summary = summarize_flight(scenario, plan, controller, result)
        t4 = time.perf_counter()
    median = float(np.median(result.step_times) * 1e6)
    return {
        "city_obstacles": len(obstacles),
        "city_general_polytopes": int(np.count_nonzero(~obstacles.is_box)),
        "city_dense_samples": int(result.path_positions.shape[0]),
        "city_verdict": summary.verdict.value,
        "city_load_s": t1 - t0,
        "city_check_s": t2 - t1,
        "city_fly_s": t3 - t2,
        "city_summarize_s": t4 - t3,
        "city_total_s": t4 - t0,
        "city_step_us_median": median,
        "city_step_ratio": median / small_median,
        "load_s": t1 - t0,
        "check_s": t2 - t1,
        "summarize_s": t4 - t3,
    }


def city_benchmarks() -> dict[str, Any]:
    """Every figure of this module (see the module docstring)."""
    steps = step_benchmarks()
    small = steps["step_us_median_by_obstacles"]["10 boxes"]  # measured in this process
    return {**steps, **pipeline_benchmarks(small)}
