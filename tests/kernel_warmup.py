"""Fill numba's disk cache before the tests start, in two processes at once, when it is empty
(a fresh clone, as CI has): otherwise each pytest-xdist worker and each worker of the
session's Dask cluster compiles the same kernels at the same time on first use (about 80 s
of CPU each on a 2-core machine). Each part compiles a disjoint share of the kernels.

``python tests/kernel_warmup.py PART`` compiles one part; conftest.py starts both.
``python tests/kernel_warmup.py`` starts both on an empty cache and waits for them: CI
(``.ci/run``) runs it while ruff and mypy run, so the tests find the kernels compiled.
"""

from __future__ import annotations

import dataclasses
import os
import subprocess
import sys
from pathlib import Path

import numpy as np

PARTS = ("face-corridor-quadrotor", "separating-and-planner")


def cache_is_empty() -> bool:
    """No numba cache index for any of the package's functions where numba keeps them
    (``NUMBA_CACHE_DIR``, or ``__pycache__`` beside the sources)."""
    import waypoint_mpc

    root = os.environ.get("NUMBA_CACHE_DIR")
    where = Path(root) if root else Path(waypoint_mpc.__file__).parent
    return next(where.rglob("*.nbi"), None) is None


def _fly_one_period(name: str, plant: str, overrides: tuple[str, ...] = ()) -> None:
    from waypoint_mpc.evaluation.runs import warm_up
    from waypoint_mpc.scenarios.loading import load_scenario
    from waypoint_mpc.scenarios.routes import flight_plan

    scenario = load_scenario(name, [f"plant={plant}", *overrides])
    warm_up(scenario, flight_plan(scenario))


WINDY = ("wind.mean=[2.0, 0.0, 0.0]", "wind.turbulence.intensity=light")
"""A mean wind and Dryden turbulence: the plants' air loops (drag on the relative air
velocity) and the turbulence kernels, which the wind, aerodynamics and sensing tests fly."""

SENSED = (
    "sensors.preset=px4-defaults",
    "controller.estimator=kalman",
    "controller.disturbance_model=estimated",
)
"""Simulated sensors, the Kalman filter and the estimated disturbance: the estimator's
kernels, which the estimation, sensing and offset-free tests fly."""


def warm_face_corridor_quadrotor() -> None:
    """The face rule's step kernel (the study's scenarios), the corridor rule's, the
    quadrotor's flight loops in still and in moving air, its compiled closed loop, and the
    lean step."""
    from waypoint_mpc.experiments.bench.avoidance import leg_corridors
    from waypoint_mpc.guidance.avoidance import AvoidanceMode
    from waypoint_mpc.guidance.controller import GuidanceController
    from waypoint_mpc.scenarios.loading import load_scenario

    _fly_one_period("thesis-a2", "quadrotor")
    _fly_one_period("thesis-a2", "point-mass")
    _fly_one_period("thesis-a2", "quadrotor", WINDY)
    roof = load_scenario("roof-inspection", ["plant=point-mass"])
    mission, obstacles = roof.build_mission(), roof.build_obstacles()
    config = dataclasses.replace(roof.build_controller_config(), avoidance=AvoidanceMode.CORRIDOR)
    controller = GuidanceController(
        config, mission, obstacles, corridors=leg_corridors(mission, obstacles)
    )
    controller.step(mission.waypoints[0], np.zeros(3))
    # The compiled closed loop: _fly_one_period's quadrotor flights above (simulate); the
    # general loop's plant.fly (one compiled call a period) here.
    from waypoint_mpc.simulation import SimulationConfig, simulate

    quadrotor = load_scenario("roof-inspection", ["plant=quadrotor"])
    general = SimulationConfig(max_time=0.1, compiled_loop=False)
    simulate(quadrotor.build_controller(), quadrotor.build_plant(), general)
    lean = quadrotor.build_controller()  # the lean step (step_into's packing)
    lean.step_into(np.array(mission.waypoints[0], dtype=float), np.zeros(3), np.zeros(21))


def warm_separating_and_planner() -> None:
    """The planner's search and grid kernels, the separating rule's step kernel (the
    default), the path kernels of the pre-flight check and of a run's analysis, the point
    mass's air loop and the estimator."""
    from waypoint_mpc.evaluation.preflight import check_scenario
    from waypoint_mpc.evaluation.runs import run_scenario
    from waypoint_mpc.scenarios.loading import load_scenario

    _fly_one_period("city-inspection", "point-mass")
    _fly_one_period("thesis-a2", "point-mass", WINDY)
    _fly_one_period("thesis-a2", "point-mass", SENSED)
    _fly_one_period("thesis-a2", "quadrotor", SENSED)
    check_scenario(load_scenario("city-inspection", ["plant=point-mass"]))
    run_scenario(load_scenario("thesis-a1", ["plant=point-mass", "simulation.max_time=2"]))


def start_all() -> list[subprocess.Popen[bytes]]:
    """Both parts, each in a process of its own (they run while the caller goes on)."""
    return [
        subprocess.Popen([sys.executable, __file__, part], stdout=subprocess.DEVNULL)
        for part in PARTS
    ]


def warm_all() -> int:
    """Both parts at once on an empty cache (nothing otherwise); the exit status: 0, or 1
    if a part failed (its kernels then compile in the tests that use them)."""
    if not cache_is_empty():
        return 0
    codes = [process.wait() for process in start_all()]  # both, even if one fails
    return int(any(codes))


if __name__ == "__main__":
    if len(sys.argv) == 1:
        sys.exit(warm_all())
    {
        "face-corridor-quadrotor": warm_face_corridor_quadrotor,
        "separating-and-planner": warm_separating_and_planner,
    }[sys.argv[1]]()
