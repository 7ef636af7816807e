"""Real-time factors (simulated seconds per wall-clock second) of this plant and of RotorPy.

Both numbers come from the same process, so they compare like with like on one machine.
RotorPy is a test-only extra; :func:`rtf_rotorpy` imports it lazily and returns None
without it.
"""

from __future__ import annotations

import math
import time
from collections.abc import Callable

import numpy as np

from waypoint_mpc.errors import ConfigError
from waypoint_mpc.guidance.commands import command_from_acceleration
from waypoint_mpc.vehicles.quadrotor.plant import QuadrotorPlant


def _check_seconds(sim_seconds: float) -> float:
    s = float(sim_seconds)
    if not (math.isfinite(s) and s > 0.0):
        raise ConfigError("benchmark.sim_seconds", sim_seconds, "must be a finite number > 0 [s]")
    return s


def rtf_quadrotor_plant(
    sim_seconds: float,
    plant: QuadrotorPlant | None = None,
    period: float = 0.1,
    clock: Callable[[], float] = time.perf_counter,
) -> float:
    """Real-time factor of ``plant`` alone (default Table V) holding a hover command.

    Flies ``sim_seconds`` [s] as consecutive segments of ``period`` [s] (the MPC period),
    after one untimed segment that loads or compiles the numba code, timed by ``clock``
    [s] (the wall clock; ``time.process_time`` for CPU time).
    """
    seconds = _check_seconds(sim_seconds)
    plant = plant if plant is not None else QuadrotorPlant()
    command = command_from_acceleration(np.zeros(3), plant.mass)
    state = plant.initial_state(np.zeros(3), np.zeros(3))
    plant.fly(state, command, 0.0, period)
    n = max(1, round(seconds / period))
    start = clock()
    for k in range(n):
        state = plant.fly(state, command, k * period, period).state
    return n * period / (clock() - start)


def rtf_rotorpy(sim_seconds: float, rate_hz: float = 500.0) -> float | None:
    """Real-time factor of RotorPy's own ``simulate`` on its own vehicle, or None.

    RotorPy's Hummingbird parameters (aerodynamics on, its default), its SE3 controller
    and a circular trajectory of radius 1 m, stepped at ``rate_hz`` [Hz] (RotorPy
    integrates each step with ``scipy.integrate.solve_ivp``, RK45). Only the ``simulate``
    call is timed. Returns None when RotorPy is not installed.
    """
    seconds = _check_seconds(sim_seconds)
    rate = float(rate_hz)
    if not (math.isfinite(rate) and rate > 0.0):
        raise ConfigError("benchmark.rate_hz", rate_hz, "must be a finite number > 0 [Hz]")
    try:
        from rotorpy.controllers.quadrotor_control import SE3Control
        from rotorpy.estimators.nullestimator import NullEstimator
        from rotorpy.sensors.external_mocap import MotionCapture
        from rotorpy.sensors.imu import Imu
        from rotorpy.simulate import simulate
        from rotorpy.trajectories.circular_traj import ThreeDCircularTraj
        from rotorpy.vehicles.hummingbird_params import quad_params
        from rotorpy.vehicles.multirotor import Multirotor
        from rotorpy.wind.default_winds import NoWind
        from rotorpy.world import World
    except ImportError:
        return None

    vehicle = Multirotor(quad_params)
    controller = SE3Control(quad_params)
    trajectory = ThreeDCircularTraj(
        center=np.zeros(3), radius=np.array([1.0, 1.0, 0.0]), freq=np.array([0.2, 0.2, 0.0])
    )
    start_position = trajectory.update(0.0)["x"]
    hover = math.sqrt(quad_params["mass"] * 9.81 / (4.0 * quad_params["k_eta"]))
    initial_state = {
        "x": np.array(start_position, dtype=float),
        "v": np.zeros(3),
        "q": np.array([0.0, 0.0, 0.0, 1.0]),
        "w": np.zeros(3),
        "wind": np.zeros(3),
        "rotor_speeds": np.full(4, hover),
    }
    mocap_params = {
        "pos_noise_density": np.zeros(3),
        "vel_noise_density": np.zeros(3),
        "att_noise_density": np.zeros(3),
        "rate_noise_density": np.zeros(3),
        "vel_artifact_max": 0.0,
        "vel_artifact_prob": 0.0,
        "rate_artifact_max": 0.0,
        "rate_artifact_prob": 0.0,
    }
    start = time.perf_counter()
    simulate(
        World.empty((-10.0, 10.0, -10.0, 10.0, -10.0, 10.0)),
        initial_state,
        vehicle,
        controller,
        trajectory,
        NoWind(),
        Imu(sampling_rate=rate),
        MotionCapture(sampling_rate=rate, mocap_params=mocap_params, with_artifacts=False),
        NullEstimator(),
        seconds,
        1.0 / rate,
        0.25,
        use_mocap=False,
        terminate=False,
    )
    wall = time.perf_counter() - start
    return seconds / wall
