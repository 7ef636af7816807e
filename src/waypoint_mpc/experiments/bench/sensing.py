"""Benchmarks of sensing (figures, never assertions; docs/method.md §13): what the
estimator costs against the controller step in the same run, and the steady error of a
hover in a constant force with and without the disturbance model.

- ``estimator_step_ratio``: roof-inspection on the point mass (perception 1.5 m) with
  px4-defaults sensors, the Kalman filter and the disturbance model, after one warm-up
  run: the median of the estimator's work per period (prediction over the period's IMU
  samples, the fixes that arrived, reading the estimate) over the median controller step
  of the same run (goal: at most 0.1). The smallest ratio of ``repeats`` runs.
- ``hover_bias_m``, ``hover_rms_m``, ``hover_held_bias_m``: a 40 s hover at (10, 10, 5) m
  in a constant 0.5 N force along x on 1 kg, over the last 30 s, per plant, for the exact
  state (``exact``, the disturbance observer with ``estimated``) and px4-defaults with the
  Kalman filter, each with ``none`` and ``estimated`` (goal: a steady error of at most
  0.05 m with ``estimated``): the distance of the true mean position from the waypoint
  (the bias); the RMS distance of the true position from it; the distance of the mean
  estimate (what the controller holds) from it. With sensors the true figures carry the
  estimate's own error (GNSS noise, averaged over the 30 s): the held bias is the offset
  the MPC leaves.
"""

from __future__ import annotations

from typing import Any

import numpy as np

from waypoint_mpc.evaluation.runs import run_scenario
from waypoint_mpc.scenarios.loading import load_scenario, scenario_from_dict

SENSED = ("sensors.preset=px4-defaults", "controller.estimator=kalman")
ESTIMATED = "controller.disturbance_model=estimated"
HOVER_WAYPOINT = (10.0, 10.0, 5.0)


def hover_scenario(plant: str, sensed: bool, estimated: bool) -> Any:
    """The hover of ``hover_steady_error_m``."""
    data: dict[str, Any] = {
        "name": "hover-in-force",
        "plant": plant,
        "mission": {"speed": 1.0, "waypoints": [list(HOVER_WAYPOINT), [10.0, 10.0, 5.0001]]},
        "environment": {"min": [0, 0, 0], "max": [20, 20, 20]},
        "disturbance": {"force": [0.5, 0.0, 0.0]},
        "planning": {"enabled": False},
        "simulation": {"max_time": 40, "settle_time": 1000},
        "controller": {
            "estimator": "kalman" if sensed else "exact",
            "disturbance_model": "estimated" if estimated else "none",
        },
    }
    if sensed:
        data["sensors"] = {"preset": "px4-defaults"}
    return scenario_from_dict(data)


def hover_steady_error(plant: str, sensed: bool, estimated: bool) -> dict[str, float]:
    """``bias_m``, ``rms_m``, ``held_bias_m`` [m]: see the module docstring."""
    result = run_scenario(hover_scenario(plant, sensed, estimated)).result
    K = result.n_steps
    tail = result.times[:K] >= 10.0 - 1e-9
    offsets = result.positions[:K][tail] - np.array(HOVER_WAYPOINT)
    e = result.estimation
    held = offsets if e is None else e.positions[:K][tail] - np.array(HOVER_WAYPOINT)
    return {
        "bias_m": float(np.linalg.norm(offsets.mean(axis=0))),
        "rms_m": float(np.sqrt(np.mean(np.sum(offsets * offsets, axis=1)))),
        "held_bias_m": float(np.linalg.norm(held.mean(axis=0))),
    }


def sensing_benchmarks(repeats: int = 3) -> dict[str, Any]:
    """Keys: ``estimator_us_median``, ``sensed_step_us_median`` [us],
    ``estimator_step_ratio``, ``hover_bias_m``, ``hover_rms_m``, ``hover_held_bias_m``
    (dicts by plant, sensors and model)."""
    scenario = load_scenario("roof-inspection", ["plant=point-mass", *SENSED, ESTIMATED])
    run_scenario(scenario)  # warm-up: compile or load the kernels
    best: tuple[float, float, float] | None = None
    for _ in range(repeats):
        summary = run_scenario(scenario).summary
        estimator = float(summary.estimator_us_median or 0.0)
        ratio = estimator / summary.step_us_median
        if best is None or ratio < best[0]:
            best = (ratio, estimator, summary.step_us_median)
    assert best is not None
    hover: dict[str, dict[str, float]] = {"bias_m": {}, "rms_m": {}, "held_bias_m": {}}
    for plant in ("point-mass", "quadrotor"):
        for sensed in (False, True):
            for estimated in (False, True):
                name = (
                    f"{plant}, {'px4-defaults kalman' if sensed else 'exact'}, "
                    f"{'estimated' if estimated else 'none'}"
                )
                for figure, value in hover_steady_error(plant, sensed, estimated).items():
                    hover[figure][name] = value
    return {
        "estimator_us_median": best[1],
        "sensed_step_us_median": best[2],
        "estimator_step_ratio": best[0],
        **{f"hover_{figure}": values for figure, values in hover.items()},
    }
