"""Benchmarks: the openings family flown on both plants (figures, never assertions).

Every mission of :data:`OPENING_FAMILY` (seeds
0..199 of :func:`~waypoint_mpc.world.opening_worlds.opening_mission`: windows, doors and
slots from ``2c + 1 cm`` to ``5c`` wide in walls of 2 to 6 boxes, turned or not, one or two
deep, ``c = 1.13 m``) is planned with its own clearance and flown at 3 m/s with every other
setting default (separating avoidance, beta = lambda = 1 m, no wind) on the point mass and
on the quadrotor:

- ``openings_flown_clean_point_mass``, ``openings_flown_clean_quadrotor``: the share of
  missions planned and flown clean (every waypoint reached, no collision, inside the box,
  no divergence: ``RunSummary.passed``);
- ``openings_flown_min_clearance_m_point_mass``, ``..._quadrotor`` [m]: the smallest
  distance any of those flights came to an obstacle;
- ``openings_flown_failed_point_mass``, ``..._quadrotor``: the seeds that were refused or
  not flown clean, each with its reason (empty when all were);
- ``openings_flown_wall_s`` [s]: the wall time of all the flights.
"""

from __future__ import annotations

import time
from collections.abc import Sequence
from typing import Any

import numpy as np
from numpy.typing import NDArray

from waypoint_mpc.planning import NoRouteError
from waypoint_mpc.scenarios.loading import scenario_from_dict
from waypoint_mpc.scenarios.schema import Scenario
from waypoint_mpc.world.environment import EnvironmentBox
from waypoint_mpc.world.polytope import Polytope

FloatArray = NDArray[np.float64]

PLANTS = ("point-mass", "quadrotor")

OPENING_FAMILY = 200
"""Missions (seeds 0..199) of the openings family the completeness rate is taken over
(planned by the planning bench, flown here)."""


def opening_scenario(
    name: str,
    plant: str,
    waypoints: FloatArray,
    obstacles: Sequence[Polytope],
    environment: EnvironmentBox,
    clearance: float,
    speed: float = 3.0,
) -> Scenario:
    """A mission through openings as a scenario: the obstacles in H-form exactly as built,
    route planning with ``clearance`` [m], ``speed`` [m/s], every other setting default."""
    data: dict[str, Any] = {
        "name": name,
        "plant": plant,
        "mission": {"speed": speed, "waypoints": np.asarray(waypoints).tolist()},
        "environment": {"min": environment.lower.tolist(), "max": environment.upper.tolist()},
        "obstacles": [
            {
                "name": o.name,
                "halfspaces": {"Theta": o.normals.tolist(), "theta": o.offsets.tolist()},
            }
            for o in obstacles
        ],
        "planning": {"enabled": True, "clearance": clearance},
    }
    return scenario_from_dict(data, name)


def fly_clean(scenario: Scenario) -> tuple[bool, float | None, str]:
    """Plan and fly ``scenario``: (flown clean, its smallest obstacle clearance [m], what
    went wrong or the verdict's headline)."""
    from waypoint_mpc.evaluation.runs import run_scenario

    try:
        summary = run_scenario(scenario).summary
    except NoRouteError as exc:
        return False, None, f"refused: {exc}"
    return summary.passed, summary.min_clearance_m, summary.verdict_message


def opening_flight_benchmarks(missions: int | None = None) -> dict[str, Any]:
    """The figures of the module docstring (``missions`` seeds, default the whole family)."""
    from waypoint_mpc.world.opening_worlds import opening_mission

    count = OPENING_FAMILY if missions is None else int(missions)
    worlds = [opening_mission(seed) for seed in range(count)]
    out: dict[str, Any] = {}
    started = time.perf_counter()
    for plant in PLANTS:
        key = plant.replace("-", "_")
        clean = 0
        nearest = float("inf")
        failed: list[str] = []
        for m in worlds:
            ok, clearance, why = fly_clean(
                opening_scenario(
                    f"opening-{m.seed}", plant, m.waypoints, m.obstacles, m.environment,
                    m.clearance,
                )
            )  # fmt: skip
            clean += ok
            if clearance is not None:
                nearest = min(nearest, clearance)
            if not ok:
                failed.append(f"{m.seed}: {why}")
        out[f"openings_flown_clean_{key}"] = clean / count
        out[f"openings_flown_min_clearance_m_{key}"] = nearest
        out[f"openings_flown_failed_{key}"] = failed
    out["openings_flown_wall_s"] = time.perf_counter() - started
    return out
