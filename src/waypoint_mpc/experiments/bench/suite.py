"""Benchmarks (figures, never assertions): controller step against the unconstrained solve.

The unconstrained solve ``dU = H^-1 b`` with the Cholesky factor of ``H`` computed once
(``scipy.linalg.cho_solve``, no finiteness check) is the floor any MPC step of this size
pays; the step is measured against it in the same process, so machine drift cancels.
"""

from __future__ import annotations

import dataclasses
import time
from collections.abc import Callable
from typing import Any

import numpy as np

from waypoint_mpc.scenarios.loading import load_scenario
from waypoint_mpc.simulation import simulate


def _unconstrained_solve_us(H: np.ndarray, repeats: int = 5000) -> float:
    from scipy.linalg import cho_factor, cho_solve

    factor = cho_factor(H)
    rng = np.random.default_rng(0)
    rhs = rng.standard_normal((64, H.shape[0]))
    samples = np.empty(repeats)
    for i in range(repeats):
        b = rhs[i % 64]
        t0 = time.perf_counter()
        cho_solve(factor, b, check_finite=False)
        samples[i] = time.perf_counter() - t0
    return float(np.median(samples) * 1e6)


def point_mass_benchmark(repeats: int = 3) -> dict[str, Any]:
    """Fly roof-inspection (avoidance on, beta = 1.5 m) on the point mass ``repeats`` times,
    after one warm-up run (loading the controller's compiled code, reported separately as
    ``point_mass_startup_s``), so that every timed run is alike."""
    scenario = load_scenario(
        "roof-inspection", ["plant=point-mass", "controller.perception_radius=1.5"]
    )
    t0 = time.perf_counter()
    simulate(
        scenario.build_controller(), scenario.build_plant(), scenario.build_simulation_config()
    )
    startup = time.perf_counter() - t0
    walls, medians, p99s = [], [], []
    steps = 0
    H = None
    for _ in range(repeats):
        controller = scenario.build_controller()
        plant = scenario.build_plant()
        t0 = time.perf_counter()
        result = simulate(controller, plant, scenario.build_simulation_config())
        walls.append(time.perf_counter() - t0)
        # The rich step as simulate's general loop takes it (the compiled loop's own step
        # times leave its Python out): step_us_median keeps its meaning.
        general = dataclasses.replace(scenario.build_simulation_config(), compiled_loop=False)
        us = simulate(scenario.build_controller(), plant, general).step_times * 1e6
        medians.append(float(np.median(us)))
        p99s.append(float(np.percentile(us, 99)))
        steps = result.n_steps
        H = controller.H
    assert H is not None
    floor = _unconstrained_solve_us(np.asarray(H))
    best = int(np.argmin(walls))
    from waypoint_mpc.experiments.bench.thrust import pyramid_step_benchmark

    pyramid = pyramid_step_benchmark()  # the tilt pyramid's rows against the box's step
    from waypoint_mpc.experiments.bench.compiled_loop import compiled_loop_step_us, lean_step_us

    # The same flight's steps called from a compiled loop (no Python between steps).
    loop_us = compiled_loop_step_us(scenario, result.positions[:-1], result.velocities[:-1])
    # ... and through the lean entry point from Python (GuidanceController.step_into).
    lean_us, lean_p99_us, replayed_us = lean_step_us(
        scenario, result.positions[:-1], result.velocities[:-1]
    )
    return {
        "scenario": "roof-inspection",
        "plant": "point-mass",
        "steps": steps,
        "step_us_median": medians[best],
        "step_us_p99": p99s[best],
        "unconstrained_us_median": floor,
        "step_ratio_median": medians[best] / floor,
        "step_ratio_p99": p99s[best] / floor,
        "step_us_compiled_loop": loop_us,
        "step_ratio_compiled_loop": loop_us / floor,
        # Issue 23's goal (median <= 2x the unconstrained solve) is judged on the lean step,
        # the call a vehicle's loop makes; step_ratio_median is the rich step's, with its
        # diagnostics objects (docs/method.md §10.8).
        "lean_step_us_median": lean_us,
        "lean_step_ratio_median": lean_us / floor,
        "lean_step_us_p99": lean_p99_us,
        "lean_step_ratio_p99": lean_p99_us / floor,
        "step_us_replayed": replayed_us,
        "step_ratio_replayed": replayed_us / floor,
        "run_wall_s": walls[best],
        "run_wall_s_all": walls,
        "point_mass_startup_s": startup,
        **pyramid,
    }


def _best_closed_loop_rtf(scenario: Any, plant: Any, repeats: int) -> float:
    """The best real-time factor of ``repeats`` closed-loop flights of ``scenario`` on the
    (warm) ``plant``."""
    rtfs = []
    for _ in range(repeats):
        controller = scenario.build_controller()
        t0 = time.perf_counter()
        result = simulate(controller, plant, scenario.build_simulation_config())
        rtfs.append(result.duration / (time.perf_counter() - t0))
    return float(max(rtfs))


def quadrotor_benchmark(repeats: int = 3) -> dict[str, Any]:
    """Real-time factor of the full closed loop (MPC + attitude loop + rotors) on
    roof-inspection, after one warm-up run (numba's compile or cache load is reported
    separately as ``quadrotor_startup_s``), and RotorPy's own ``simulate`` over the same
    simulated time at the same 500 Hz, measured in the same process."""
    from waypoint_mpc.experiments.bench.quadrotor_rtf import rtf_rotorpy
    from waypoint_mpc.experiments.bench.wind import quadrotor_wind_benchmark

    scenario = load_scenario(
        "roof-inspection", ["plant=quadrotor", "controller.perception_radius=1.5"]
    )
    t0 = time.perf_counter()
    plant = scenario.build_plant()
    warm = simulate(scenario.build_controller(), plant, scenario.build_simulation_config())
    startup = time.perf_counter() - t0
    from waypoint_mpc.experiments.bench.compiled_loop import compiled_closed_loop_rtf

    simulated = _best_closed_loop_rtf(scenario, plant, repeats)
    # The same flight with the step inside the compiled flight loop (plain configuration:
    # vehicles.quadrotor.closed_loop); simulate's loop where the scenario is not plain.
    compiled = compiled_closed_loop_rtf(scenario, plant, repeats)
    out: dict[str, Any] = {
        "quadrotor_sim_s": warm.duration,
        "quadrotor_startup_s": startup,
        "rtf_quadrotor": simulated if compiled is None else compiled,
        "rtf_quadrotor_simulate": simulated,
        "rtf_quadrotor_loop": "simulate" if compiled is None else "compiled",
    }
    out.update(quadrotor_wind_benchmark())
    rotorpy = rtf_rotorpy(min(warm.duration, 10.0), rate_hz=scenario.simulation.inner_rate)
    if rotorpy is not None:
        out["rtf_rotorpy"] = rotorpy
        out["rtf_rotorpy_sim_s"] = min(warm.duration, 10.0)
        out["rtf_ratio"] = out["rtf_quadrotor"] / rotorpy
    return out


BenchProgress = Callable[[int, int, str], None]
"""``progress(step, total, what)``, called before each benchmark starts."""


def run_benchmarks(progress: BenchProgress | None = None) -> dict[str, Any]:
    """Every benchmark figure as one flat JSON-ready dict."""
    from waypoint_mpc.experiments.bench.avoidance import avoidance_benchmarks
    from waypoint_mpc.experiments.bench.city import city_benchmarks
    from waypoint_mpc.experiments.bench.fleet import fleet_benchmarks
    from waypoint_mpc.experiments.bench.mapping import mapping_benchmarks
    from waypoint_mpc.experiments.bench.mavlink import mavlink_benchmarks
    from waypoint_mpc.experiments.bench.moving import moving_benchmarks
    from waypoint_mpc.experiments.bench.planning import planning_benchmarks
    from waypoint_mpc.experiments.bench.reproduce import reproduce_benchmarks
    from waypoint_mpc.experiments.bench.sensing import sensing_benchmarks
    from waypoint_mpc.experiments.bench.sweep import sweep_benchmarks

    stages: list[tuple[str, Callable[[], dict[str, Any]]]] = [
        ("controller step and point-mass run (roof-inspection)", point_mass_benchmark),
        ("full quadrotor closed loop and RotorPy", quadrotor_benchmark),
        ("controller step per avoidance mode (roof-inspection)", avoidance_benchmarks),
        (
            "route planning: 15 obstacles, 1,000 buildings, against a grid search, openings "
            "(planned, and flown on both plants)",
            planning_benchmarks,
        ),
        ("sweep engine: 200 point-mass missions, serial and on 2 Dask workers", sweep_benchmarks),
        (
            "reproduce: the whole command, and a local cluster's start, in fresh processes",
            reproduce_benchmarks,
        ),
        (
            "city scale: step by obstacle count; 5,000 boxes + 500 polytopes loaded, checked, "
            "flown and summarized",
            city_benchmarks,
        ),
        (
            "sensing: the estimator against the step; hover in a 0.5 N force",
            sensing_benchmarks,
        ),
        ("MAVLink serve: pacing at 1x and 20x, a 100-item MAVSDK upload", mavlink_benchmarks),
        ("fleets: swap, crossing flows and random world for 2, 8 and 32 agents", fleet_benchmarks),
        (
            "moving obstacles: step by stage-obstacle count; 20 random worlds with 10 moving "
            "obstacles per plant and thrust limit",
            moving_benchmarks,
        ),
        (
            "range sensing and the online map: rays per second in a city, a mapped flight",
            mapping_benchmarks,
        ),
    ]
    figures: dict[str, Any] = {}
    for i, (what, bench) in enumerate(stages, start=1):
        if progress is not None:
            progress(i, len(stages), what)
        figures.update(bench())
    return figures
