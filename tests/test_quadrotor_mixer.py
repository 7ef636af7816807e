"""Mixer: hand-derived allocation matrix, exact round trip, and the saturation policy."""

from __future__ import annotations

import math

import numpy as np
import pytest

from waypoint_mpc.vehicles.quadrotor import Mixer, QuadrotorParams, RotorLayout
from waypoint_mpc.vehicles.quadrotor.dynamics import (
    hover_state_vector,
    pack_model,
    state_derivative,
)

P = QuadrotorParams.table_v()
MIXER = Mixer(P)
A_ARM = 0.2 / math.sqrt(2)  # moment arm of each X rotor about x and y [m]
C_YAW = 7.5e-7 / 3.13e-5  # k_t / k_f [m]
WEIGHT = 9.81


def test_allocation_matrix_of_the_x_layout_by_hand() -> None:
    a, c = A_ARM, C_YAW
    expected = [[1, 1, 1, 1], [a, a, -a, -a], [-a, a, a, -a], [-c, c, -c, c]]
    np.testing.assert_allclose(MIXER.allocation, expected, rtol=1e-15, atol=1e-17)
    np.testing.assert_allclose(MIXER.allocation @ MIXER.inverse, np.eye(4), atol=1e-14)


def test_allocation_matrix_agrees_with_the_dynamics_wrench() -> None:
    rng = np.random.default_rng(3)
    w = 200 + 300 * rng.random(4)
    x = hover_state_vector(P, np.zeros(3), np.zeros(3))
    x[13:17] = w
    dx = state_derivative(x, w, pack_model(P), np.zeros(3))
    wrench = MIXER.wrench(w)
    np.testing.assert_allclose(dx[10:13] * [0.02, 0.02, 0.03], wrench[1:], rtol=1e-12)
    assert dx[5] + 9.81 == pytest.approx(wrench[0] / P.mass, rel=1e-13)


@pytest.mark.parametrize("layout", [RotorLayout.X, RotorLayout.PLUS])
def test_feasible_wrench_round_trips_exactly(layout: RotorLayout) -> None:
    mixer = Mixer(QuadrotorParams(**{**_table_v_kwargs(), "layout": layout}))
    rng = np.random.default_rng(7)
    for _ in range(50):
        thrust = rng.uniform(5.0, 20.0)
        torque = rng.uniform(-0.2, 0.2, size=3) * [1, 1, 0.2]
        speeds, saturated = mixer.rotor_speeds(thrust, torque)
        assert not saturated
        np.testing.assert_allclose(mixer.wrench(speeds), [thrust, *torque], rtol=1e-12, atol=1e-14)


def test_hover_wrench_gives_hover_speeds() -> None:
    speeds, saturated = MIXER.rotor_speeds(WEIGHT, np.zeros(3))
    np.testing.assert_allclose(speeds, P.hover_rotor_speed, rtol=1e-15)
    assert not saturated


def test_yaw_is_sacrificed_first_keeping_thrust_and_roll() -> None:
    tau_x = 0.5
    speeds, saturated = MIXER.rotor_speeds(WEIGHT, np.array([tau_x, 0.0, 1.0]))
    thrust, tx, ty, tz = MIXER.wrench(speeds)
    assert saturated
    assert thrust == pytest.approx(WEIGHT, rel=1e-12)
    assert tx == pytest.approx(tau_x, rel=1e-12)
    assert ty == pytest.approx(0.0, abs=1e-12)
    # Rotor 3 (rear right, spin +1) runs out first: T/4 - tau_x/(4a) - tau_z/(4c) = 0.
    assert tz == pytest.approx(C_YAW * (WEIGHT - tau_x / A_ARM), rel=1e-10)
    assert speeds[2] == pytest.approx(0.0, abs=1e-6)


def test_roll_pitch_is_scaled_when_thrust_and_roll_do_not_fit() -> None:
    speeds, saturated = MIXER.rotor_speeds(WEIGHT, np.array([3.0, 1.0, 0.5]))
    thrust, tx, ty, tz = MIXER.wrench(speeds)
    assert saturated
    assert thrust == pytest.approx(WEIGHT, rel=1e-12)
    assert tz == pytest.approx(0.0, abs=1e-12)  # yaw dropped
    assert ty / tx == pytest.approx(1.0 / 3.0, rel=1e-12)  # direction kept
    # Rotor 4 (front right) empties first: T/4 - s (tau_x + tau_y)/(4a) = 0 (its row of A^-1).
    s = WEIGHT * A_ARM / (3.0 + 1.0)
    assert tx == pytest.approx(3.0 * s, rel=1e-12)


def test_thrust_beyond_the_envelope_is_clipped() -> None:
    speeds, saturated = MIXER.rotor_speeds(1000.0, np.array([0.1, 0.0, 0.0]))
    np.testing.assert_allclose(speeds, P.max_rotor_speed, rtol=1e-15)
    assert saturated
    speeds, saturated = MIXER.rotor_speeds(-5.0, np.array([0.1, 0.0, 0.0]))
    np.testing.assert_array_equal(speeds, 0.0)
    assert saturated


def _table_v_kwargs() -> dict[str, object]:
    p = QuadrotorParams.table_v()
    return {
        "mass": p.mass,
        "inertia": p.inertia,
        "arm_length": p.arm_length,
        "motor_time_constant": p.motor_time_constant,
        "max_rotor_speed": p.max_rotor_speed,
        "k_f": p.k_f,
        "k_t": p.k_t,
    }
