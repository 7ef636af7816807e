"""Benchmark of the avoidance modes (figures, never assertions): the controller step of
``face``, ``separating`` and ``corridor`` on roof-inspection, on the point mass.

The study's roof-inspection (perception 1.5 m) is flown in each mode after one warm-up run
per mode (numba's compile or cache load), then ``repeats`` times, interleaved so that
machine drift hits every mode alike; a mode's figure is the smallest of its runs' median
step times. ``corridor`` needs one free region per leg; roof-inspection has none, so
:func:`leg_corridors` builds simple ones (for this benchmark only: a route planner gives
real ones).
"""

from __future__ import annotations

import dataclasses
from collections.abc import Sequence

import numpy as np
from numpy.typing import NDArray

from waypoint_mpc.guidance.avoidance import AvoidanceMode
from waypoint_mpc.guidance.controller import GuidanceController
from waypoint_mpc.guidance.mission import Mission
from waypoint_mpc.scenarios.loading import load_scenario
from waypoint_mpc.simulation import simulate
from waypoint_mpc.world.polytope import Polytope

FloatArray = NDArray[np.float64]


def leg_corridors(
    mission: Mission, obstacles: Sequence[Polytope]
) -> list[tuple[FloatArray, FloatArray]]:
    """One corridor ``(A, b)`` per leg: for each obstacle, the face whose exterior holds both
    ends of the leg with the largest margin (an obstacle no face separates from the leg is
    left out). Free of the obstacles and convex, with the leg inside; crude but enough to
    time the corridor mode."""
    out = []
    w = mission.waypoints
    for j in range(mission.n_waypoints - 1):
        rows, bounds = [], []
        for o in obstacles:
            margin = np.minimum(o.face_signed_distances(w[j]), o.face_signed_distances(w[j + 1]))
            k = int(np.argmax(margin))
            if margin[k] >= 0.0:  # n . y >= c is -n . y <= -c
                rows.append(-o.normals[k])
                bounds.append(-o.offsets[k])
        if not rows:  # nothing to keep out: a face far away
            rows, bounds = [np.array([0.0, 0.0, 1.0])], [1e6]
        out.append((np.array(rows), np.array(bounds)))
    return out


def avoidance_benchmarks(repeats: int = 3) -> dict[str, float]:
    """Median controller step [us] per avoidance mode on roof-inspection (point mass, the
    scenario's perception radius 1.5 m), and the ratio separating / face.

    Keys: ``face_step_us_median``, ``separating_step_us_median``,
    ``corridor_step_us_median``, ``separating_face_ratio``, ``corridor_face_ratio``.
    """
    scenario = load_scenario("roof-inspection", ["plant=point-mass"])
    mission = scenario.build_mission()
    obstacles = scenario.build_obstacles()
    corridors = leg_corridors(mission, obstacles)
    base = scenario.build_controller_config()
    sim = scenario.build_simulation_config()

    def fly(mode: AvoidanceMode) -> float:
        config = dataclasses.replace(base, avoidance=mode)
        controller = GuidanceController(config, mission, obstacles, corridors=corridors)
        result = simulate(controller, scenario.build_plant(), sim)
        return float(np.median(result.step_times) * 1e6)

    modes = tuple(AvoidanceMode)
    for mode in modes:  # warm-up: compiled code loaded, caches filled
        fly(mode)
    runs: dict[AvoidanceMode, list[float]] = {mode: [] for mode in modes}
    for _ in range(max(repeats, 1)):
        for mode in modes:
            runs[mode].append(fly(mode))
    best = {mode: min(values) for mode, values in runs.items()}
    face = best[AvoidanceMode.FACE]
    return {
        "face_step_us_median": face,
        "separating_step_us_median": best[AvoidanceMode.SEPARATING],
        "corridor_step_us_median": best[AvoidanceMode.CORRIDOR],
        "separating_face_ratio": best[AvoidanceMode.SEPARATING] / face,
        "corridor_face_ratio": best[AvoidanceMode.CORRIDOR] / face,
    }
