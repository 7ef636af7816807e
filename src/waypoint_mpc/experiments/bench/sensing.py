"""Benchmarks of sensing (figures, never assertions; docs/method.md §13): what the
estimator costs against the controller step in the same run, and the steady error of a
hover in a constant force with and without the disturbance model.

- ``estimator_step_ratio``: roof-inspection on the point mass (perception 1.5 m) with
  px4-defaults sensors, the Kalman filter and the disturbance model, after one warm-up
  run: per run, the median of the estimator's work per period (its compiled call over the
  period's IMU samples and the fixes that arrived, and handing the estimate over) over the
  median controller step of the same run (goal: at most 0.1). Both are timed in every
  period of the same loop, one after the other, so the machine's load weighs on both
  alike; the figure is the median over ``repeats`` runs in one process, with the smallest
  and largest (``estimator_step_ratio_min`` / ``_max``). The per-period intervals (~6 and
  ~80 us) are far shorter than a scheduler slice, so their medians are CPU time; a
  per-period CPU clock would cost more than the estimator (``clock_gettime`` of the
  thread's CPU time is a system call of ~1.2 us on the development machine), so
  ``estimator_cpu_share`` gives each run's process CPU time over its wall time instead
  (the smallest over the runs: below 1 when other processes shared the cores, which the
  medians of the short intervals ride out).
- ``hover_*``: a hover at (10, 10, 5.0001) m in a constant 0.5 N force along x on 1 kg, per
  plant, ``none`` and ``estimated``. What "steady error" means: the expected offset of
  the true position from the waypoint once settled, estimated as the mean over
  ``hover_seeds`` sensor seeds of each flight's mean offset over its last
  ``hover_window_s`` (one flight's mean is a noisy sample: the estimate's error wanders
  over tens of seconds, so a 30 s mean holds few independent samples). Keys, by case:
  ``hover_offset_m`` the distance of that expected position from the waypoint;
  ``hover_offset_along_force_m`` its x component, with the half-width of its 95 %
  confidence interval ``hover_offset_along_force_ci95_m`` (Student t over the seeds);
  ``hover_offset_bound_m`` a 95 % upper bound on ``hover_offset_m`` (the per-axis
  intervals at 98.3 %, Bonferroni, added to the means' sizes); ``hover_flight_sd_m`` the
  spread of one flight's mean offset along the force (how far one flight may sit);
  ``hover_held_offset_m`` the distance of the mean estimate (what the controller holds)
  from the waypoint. ``hover_exact_offset_m``: the same hover on the exact state (no
  noise: one flight each).
"""

from __future__ import annotations

import math
import time
from typing import Any

import numpy as np
from scipy import stats

from waypoint_mpc.evaluation.runs import run_scenario
from waypoint_mpc.scenarios.loading import load_scenario, scenario_from_dict

SENSED = ("sensors.preset=px4-defaults", "controller.estimator=kalman")
ESTIMATED = "controller.disturbance_model=estimated"
HOVER_WAYPOINT = (10.0, 10.0, 5.0)
HOVER_TARGET = (10.0, 10.0, 5.0001)
"""The mission's last waypoint, which the hover holds (offsets are measured from it)."""
HOVER_SETTLE_S = 20.0
"""[s] the part of each hover left out of its mean: the estimate's error from the start
decays over ~10-20 s with ``estimated`` (40 seeds: the mean offset along the force fell
from ~0.02-0.03 m over 10-25 s to ~0 over 40-70 s, within the intervals)."""


def hover_scenario(
    plant: str, sensed: bool, estimated: bool, seed: int = 0, window_s: float = 30.0
) -> Any:
    """A hover at ``HOVER_WAYPOINT`` in 0.5 N along x, ``HOVER_SETTLE_S + window_s`` long,
    with px4-defaults sensors of ``seed`` and the Kalman filter when ``sensed``."""
    data: dict[str, Any] = {
        "name": "hover-in-force",
        "plant": plant,
        "mission": {"speed": 1.0, "waypoints": [list(HOVER_WAYPOINT), list(HOVER_TARGET)]},
        "environment": {"min": [0, 0, 0], "max": [20, 20, 20]},
        "disturbance": {"force": [0.5, 0.0, 0.0]},
        "planning": {"enabled": False},
        "simulation": {"max_time": HOVER_SETTLE_S + window_s, "settle_time": 10000},
        "controller": {
            "estimator": "kalman" if sensed else "exact",
            "disturbance_model": "estimated" if estimated else "none",
        },
    }
    if sensed:
        data["sensors"] = {"preset": "px4-defaults", "seed": seed}
    return scenario_from_dict(data)


def hover_offsets(
    plant: str, sensed: bool, estimated: bool, seed: int = 0, window_s: float = 30.0
) -> tuple[np.ndarray, np.ndarray]:
    """One hover's mean offset from its target over its window, of the true position
    and of the estimate the controller held, each (3,) [m]."""
    result = run_scenario(hover_scenario(plant, sensed, estimated, seed, window_s)).result
    K = result.n_steps
    tail = result.times[:K] >= HOVER_SETTLE_S - 1e-9
    waypoint = np.array(HOVER_TARGET)
    true = result.positions[:K][tail].mean(axis=0) - waypoint
    e = result.estimation
    held = true if e is None else e.positions[:K][tail].mean(axis=0) - waypoint
    return true, held


def hover_steady_error(
    plant: str, estimated: bool, seeds: int, window_s: float
) -> dict[str, float]:
    """The expected offset of a px4-defaults hover over ``seeds`` sensor seeds: the keys
    of the module docstring, without the ``hover_`` prefix."""
    flights = [hover_offsets(plant, True, estimated, seed, window_s) for seed in range(seeds)]
    true = np.array([t for t, _ in flights])
    held = np.array([h for _, h in flights])
    mean = true.mean(axis=0)
    sd = true.std(axis=0, ddof=1)
    half = stats.t.ppf(0.975, seeds - 1) * sd / math.sqrt(seeds)
    joint = stats.t.ppf(1.0 - 0.05 / 6.0, seeds - 1) * sd / math.sqrt(seeds)
    return {
        "offset_m": float(np.linalg.norm(mean)),
        "offset_along_force_m": float(mean[0]),
        "offset_along_force_ci95_m": float(half[0]),
        "offset_bound_m": float(np.linalg.norm(np.abs(mean) + joint)),
        "flight_sd_m": float(sd[0]),
        "held_offset_m": float(np.linalg.norm(held.mean(axis=0))),
    }


def estimator_cost(repeats: int) -> dict[str, Any]:
    """The ``estimator_*`` keys of the module docstring."""
    scenario = load_scenario("roof-inspection", ["plant=point-mass", *SENSED, ESTIMATED])
    run_scenario(scenario)  # warm-up: compile or load the kernels
    ratios, estimator, step, share = [], [], [], []
    for _ in range(repeats):
        wall, cpu = time.perf_counter(), time.process_time()
        summary = run_scenario(scenario).summary
        share.append((time.process_time() - cpu) / (time.perf_counter() - wall))
        estimator.append(float(summary.estimator_us_median or 0.0))
        step.append(summary.step_us_median)
        ratios.append(estimator[-1] / step[-1])
    return {
        "estimator_us_median": float(np.median(estimator)),
        "sensed_step_us_median": float(np.median(step)),
        "estimator_step_ratio": float(np.median(ratios)),
        "estimator_step_ratio_min": float(np.min(ratios)),
        "estimator_step_ratio_max": float(np.max(ratios)),
        "estimator_step_ratio_runs": repeats,
        "estimator_cpu_share": float(np.min(share)),
    }


def sensing_benchmarks(repeats: int = 7, seeds: int = 80, window_s: float = 30.0) -> dict[str, Any]:
    """The keys of the module docstring: ``repeats`` runs for the estimator's cost,
    ``seeds`` hovers of ``HOVER_SETTLE_S + window_s`` per sensed case. Seeds and window
    from the spread of one flight's mean along the force on the quadrotor with
    ``estimated``: ~0.085 m over 30 s and still ~0.07-0.08 m over 60 s or 300 s (the
    estimate's error wanders slowly, method.md §13.4), so more flights shrink the
    interval where longer ones barely do; 80 give ~0.02 m."""
    figures = estimator_cost(repeats)
    hover: dict[str, dict[str, float]] = {}
    exact: dict[str, float] = {}
    for plant in ("point-mass", "quadrotor"):
        for estimated in (False, True):
            case = f"{plant}, {'estimated' if estimated else 'none'}"
            for key, value in hover_steady_error(plant, estimated, seeds, window_s).items():
                hover.setdefault(f"hover_{key}", {})[case] = value
            true, _ = hover_offsets(plant, False, estimated, window_s=window_s)
            exact[case] = float(np.linalg.norm(true))
    return {
        **figures,
        **hover,
        "hover_exact_offset_m": exact,
        "hover_seeds": seeds,
        "hover_window_s": window_s,
    }
