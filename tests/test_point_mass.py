"""The point-mass plant against closed forms and a numerical integrator."""

from __future__ import annotations

import numpy as np
import pytest
from scipy.integrate import solve_ivp

from waypoint_mpc.errors import ConfigError
from waypoint_mpc.guidance.commands import command_from_acceleration
from waypoint_mpc.vehicles.base import PlantStatus
from waypoint_mpc.vehicles.disturbances import ConstantForce
from waypoint_mpc.vehicles.point_mass import PointMassPlant


def test_constant_command_and_wind_give_the_exact_parabola() -> None:
    m = 1.7
    wind = np.array([0.3, -0.2, 0.1])
    plant = PointMassPlant(m, ConstantForce(wind), log_rate=100.0)
    cmd = command_from_acceleration(np.array([0.5, -0.25, 1.0]), m)
    p0, v0 = np.array([1.0, 2.0, 3.0]), np.array([0.5, 0.0, -1.0])
    seg = plant.fly(plant.initial_state(p0, v0), cmd, 0.0, 0.1)
    a = cmd.thrust_vector / m + np.array([0.0, 0.0, -9.81]) + wind / m
    assert np.allclose(seg.times, np.linspace(0.01, 0.1, 10))
    t = seg.times[:, None]
    assert np.allclose(seg.positions, p0 + v0 * t + 0.5 * a * t**2, atol=1e-13)
    assert np.allclose(seg.state.velocity, v0 + a * 0.1)
    assert np.allclose(a, cmd.acceleration + wind / m)  # u includes gravity (docs/method.md §2)


class _Gust:
    """A wind that grows in time (not constant: the plant takes the held-force path)."""

    is_constant = False

    def force(self, time: float, position: np.ndarray) -> np.ndarray:
        return np.array([0.2 * time, 0.0, 0.0])


def test_time_varying_wind_converges_to_the_ode_solution_as_the_log_rate_rises() -> None:
    cmd = command_from_acceleration(np.zeros(3), 1.0)
    reference = solve_ivp(
        lambda t, y: np.concatenate([y[3:], [0.2 * t, 0.0, 0.0]]),
        (0.0, 1.0),
        np.zeros(6),
        rtol=1e-12,
        atol=1e-12,
    ).y[:, -1]
    errors = []
    for rate in (100.0, 1000.0):
        plant = PointMassPlant(1.0, _Gust(), log_rate=rate)
        state = plant.initial_state(np.zeros(3), np.zeros(3))
        for k in range(10):
            state = plant.fly(state, cmd, 0.1 * k, 0.1).state
        errors.append(abs(state.position[0] - reference[0]))
    assert errors[1] < errors[0] / 5  # first order in the hold interval
    assert errors[1] < 1e-4


def test_fly_does_not_mutate_the_state_it_was_given() -> None:
    plant = PointMassPlant(1.0)
    state = plant.initial_state(np.zeros(3), np.ones(3))
    plant.fly(state, command_from_acceleration(np.ones(3), 1.0), 0.0, 0.1)
    assert np.all(state.position == 0.0) and np.all(state.velocity == 1.0)


def test_speed_guard_and_non_finite_states_are_reported() -> None:
    plant = PointMassPlant(1.0, speed_guard=2.0)
    seg = plant.fly(
        plant.initial_state(np.zeros(3), np.array([3.0, 0, 0])),
        command_from_acceleration(np.zeros(3), 1.0),
        0.0,
        0.1,
    )
    assert seg.status is PlantStatus.OVER_SPEED
    seg = PointMassPlant(1.0).fly(
        PointMassPlant(1.0).initial_state(np.zeros(3), np.array([np.nan, 0, 0])),
        command_from_acceleration(np.zeros(3), 1.0),
        0.0,
        0.1,
    )
    assert seg.status is PlantStatus.NON_FINITE


@pytest.mark.parametrize(
    "kwargs, field",
    [({"mass": 0.0}, "vehicle.mass"), ({"mass": 1.0, "log_rate": 0.0}, "simulation.log_rate")],
)
def test_bad_point_mass_parameters_are_refused(kwargs: dict[str, float], field: str) -> None:
    with pytest.raises(ConfigError, match=field.replace(".", r"\.")):
        PointMassPlant(**kwargs)


def test_a_non_finite_disturbance_is_refused() -> None:
    with pytest.raises(ConfigError, match=r"disturbance\.force"):
        ConstantForce(np.array([np.inf, 0.0, 0.0]))
