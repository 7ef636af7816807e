"""Benchmarks of moving obstacles (docs/moving.md): what stage obstacles cost a controller
step, and how often random-world missions with 10 moving obstacles at up to half the
reference speed come back clean (issue 21's goal: 99 % where an escape exists), per plant
and thrust box. Figures, never assertions; the full measurement is the shipped sweep spec
``experiments/specs/moving.yaml``."""

from __future__ import annotations

import time
from typing import Any

import numpy as np

from waypoint_mpc.evaluation.runs import run_scenario
from waypoint_mpc.experiments.sweeps.spec import WorldsSpec
from waypoint_mpc.experiments.sweeps.worlds import draw_world, with_world, world_template
from waypoint_mpc.guidance.constraints import ThrustBox
from waypoint_mpc.guidance.controller import ControllerConfig, GuidanceController
from waypoint_mpc.guidance.mission import Mission
from waypoint_mpc.guidance.moving import StageObstacles
from waypoint_mpc.scenarios.loading import scenario_from_dict
from waypoint_mpc.world.environment import EnvironmentBox
from waypoint_mpc.world.polytope import Polytope

SHAPE_COUNTS = (0, 1, 4, 10, 32)
"""Stage obstacles in the step-cost benchmark (at most ``K_m = 4`` of them get rows)."""

BOX_5N = {"min": [-5.0, -5.0, 2.0], "max": [5.0, 5.0, 19.81]}
"""The thrust box of 5 N sideways (the spec's ``box-5n`` part)."""

TABLE_A = {"min": [-1.0, -1.0, 2.0], "max": [1.0, 1.0, 19.81]}
"""The study's Table A box (the spec's ``table-a`` part)."""


def stage_step_us(repeats: int = 300) -> dict[str, float]:
    """Median step [us] with ``n`` boxes of 0.8 m crossing 1.3 m ahead of a vehicle at 2
    m/s (all perceived), each step from the same state after a reset (a cold workspace:
    the rows are new every step, as they are for moving obstacles)."""
    config = ControllerConfig(
        environment=EnvironmentBox(np.array([-5.0, -8, 0]), np.array([25.0, 8, 8])),
        thrust=ThrustBox(np.array([-1.0, -1, 2]), np.array([1.0, 1, 19.81])),
        perception_radius=1.5,
    )
    controller = GuidanceController(config, Mission(np.array([[0.0, 0, 2], [20, 0, 2]]), 3.0, 0.5))
    shape = Polytope.from_box([-0.4, -0.4, -0.4], [0.4, 0.4, 0.4])
    p, v = np.array([5.0, 0, 2]), np.array([2.0, 0, 0])
    out: dict[str, float] = {}
    for n in SHAPE_COUNTS:
        where = np.c_[np.full(n, 6.3), np.linspace(-2.0, 2.0, n), np.full(n, 2.0)]
        velocity = np.c_[np.zeros(n), np.full(n, 0.5), np.zeros(n)]
        stage = (
            StageObstacles.constant_velocity((shape,) * n, where, velocity, 0.1, 20) if n else None
        )
        samples = np.empty(repeats)
        for i in range(repeats):
            controller.reset(p, v)
            t0 = time.perf_counter()
            controller.step(p, v, stage_obstacles=stage)
            samples[i] = time.perf_counter() - t0
        out[f"moving_step_us_{n}"] = float(np.median(samples[repeats // 10 :]) * 1e6)
    return out


def clean_missions(
    plant: str, thrust: dict[str, Any] | None, missions: int, n_moving: int = 10
) -> dict[str, float]:
    """Fly ``missions`` random worlds (seeds 0..) with ``n_moving`` moving obstacles at up
    to 1.5 m/s (half the 3 m/s reference speed): the share clean (no collision at all), the
    collisions with moving obstacles, and those that could not be escaped."""
    clean = moving_hits = trapped = 0
    for seed in range(missions):
        spec = WorldsSpec(n_moving=(n_moving, n_moving), moving_speed=1.5)
        world = draw_world(seed, spec.arguments())
        data = with_world({**world_template(world), "plant": plant}, world)
        if thrust is not None:
            data["controller"] = {**data["controller"], "thrust": thrust}
        summary = run_scenario(scenario_from_dict(data)).summary
        figures = summary.moving_obstacles
        clean += not summary.collided
        moving_hits += figures.collisions
        trapped += figures.could_not_escape
    return {"clean_rate": clean / missions, "collisions": moving_hits, "could_not_escape": trapped}


def moving_benchmarks(missions: int = 20) -> dict[str, Any]:
    """The step cost by stage-obstacle count, and the clean rate of ``missions`` random
    worlds per plant and thrust limit (the default tilt pyramid, Table A, 5 N sideways)."""
    out: dict[str, Any] = dict(stage_step_us())
    out["moving_missions"] = missions
    for plant in ("point-mass", "quadrotor"):
        for box, thrust in (("default", None), ("table_a", TABLE_A), ("box_5n", BOX_5N)):
            key = f"moving_{plant.replace('-', '_')}_{box}"
            for name, value in clean_missions(plant, thrust, missions).items():
                out[f"{key}_{name}"] = value
    return out
