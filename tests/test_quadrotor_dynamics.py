"""Rigid-body and motor dynamics against closed forms, conservation laws and scipy."""

from __future__ import annotations

import math

import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from waypoint_mpc.vehicles.quadrotor import QuadrotorParams
from waypoint_mpc.vehicles.quadrotor.dynamics import (
    BODY_RATES,
    POSITION,
    QUATERNION,
    ROTOR_SPEEDS,
    VELOCITY,
    hover_state_vector,
    integrate,
    pack_model,
    rk4_step,
    rotation_matrix,
    state_derivative,
)

P = QuadrotorParams.table_v()
MODEL = pack_model(P)
NO_FORCE = np.zeros(3)


def _state(
    quaternion: np.ndarray | None = None,
    rates: np.ndarray | None = None,
    rotors: np.ndarray | None = None,
    velocity: np.ndarray | None = None,
) -> np.ndarray:
    x = hover_state_vector(P, np.zeros(3), np.zeros(3))
    if quaternion is not None:
        x[QUATERNION] = quaternion
    if rates is not None:
        x[BODY_RATES] = rates
    if rotors is not None:
        x[ROTOR_SPEEDS] = rotors
    if velocity is not None:
        x[VELOCITY] = velocity
    return x


def _hold(x: np.ndarray, command: np.ndarray, seconds: float, model: np.ndarray = MODEL):
    n = round(seconds / 0.002)
    return integrate(x, np.tile(command, (n, 1)), model, NO_FORCE, 1e-3, 2)


def test_rotation_matrix_matches_scipy_for_scalar_last_quaternions() -> None:
    rng = np.random.default_rng(1)
    for _ in range(20):
        q = rng.normal(size=4)
        q /= np.linalg.norm(q)
        np.testing.assert_allclose(
            rotation_matrix(q), Rotation.from_quat(q).as_matrix(), rtol=0, atol=1e-15
        )


def test_hover_state_is_an_equilibrium() -> None:
    x = _state()
    dx = state_derivative(x, x[ROTOR_SPEEDS].copy(), MODEL, NO_FORCE)
    np.testing.assert_allclose(dx, 0.0, atol=1e-14)


@pytest.mark.slow
def test_hover_rotor_speeds_hold_the_vehicle_still_for_five_seconds() -> None:
    x0 = _state()
    path = _hold(x0, np.full(4, P.hover_rotor_speed), 5.0)
    assert np.max(np.abs(path[:, POSITION])) < 1e-10
    assert np.max(np.abs(path[:, QUATERNION] - x0[QUATERNION])) < 1e-12
    assert np.max(np.abs(path[:, BODY_RATES])) < 1e-12


def test_free_fall_with_rotors_off_is_a_parabola() -> None:
    v0 = np.array([1.0, -2.0, 3.0])
    x0 = _state(rotors=np.zeros(4), velocity=v0)
    path = _hold(x0, np.zeros(4), 2.0)
    t = 0.002 * np.arange(path.shape[0])
    g = np.array([0.0, 0.0, -9.81])
    expected = v0 * t[:, None] + 0.5 * g * t[:, None] ** 2
    # RK4 is exact for a quadratic in time: only rounding remains.
    np.testing.assert_allclose(path[:, POSITION], expected, rtol=0, atol=1e-12)
    np.testing.assert_allclose(path[:, VELOCITY], v0 + g * t[:, None], rtol=0, atol=1e-12)


def test_torque_free_rotation_conserves_momentum_energy_and_unit_quaternion() -> None:
    params = QuadrotorParams(
        mass=1.0,
        inertia=np.array([[0.02, 0.001, 0.0], [0.001, 0.03, 0.002], [0.0, 0.002, 0.045]]),
        arm_length=0.2,
        motor_time_constant=0.01,
        max_rotor_speed=1047.2,
        k_f=3.13e-5,
        k_t=7.5e-7,
    )
    model = pack_model(params)
    J = params.inertia
    w0 = np.array([3.0, -1.0, 2.0])  # near the intermediate axis: a tumbling motion
    x0 = _state(rates=w0, rotors=np.zeros(4))
    path = _hold(x0, np.zeros(4), 5.0, model)
    H0 = J @ w0
    E0 = 0.5 * w0 @ J @ w0
    for x in path[::50]:
        R = rotation_matrix(x[QUATERNION])
        w = x[BODY_RATES]
        np.testing.assert_allclose(R @ (J @ w), H0, rtol=0, atol=1e-9 * np.linalg.norm(H0))
        assert 0.5 * w @ J @ w == pytest.approx(E0, rel=1e-9)
        assert np.linalg.norm(x[QUATERNION]) == pytest.approx(1.0, abs=1e-15)
    # the motion is not trivial: the body rates really change
    assert np.max(np.abs(path[:, BODY_RATES] - w0)) > 0.5


def test_tilted_thrust_accelerates_along_body_z() -> None:
    q = Rotation.from_euler("x", 30, degrees=True).as_quat()  # scipy order: [x, y, z, w]
    x = _state(quaternion=q)
    dx = state_derivative(x, x[ROTOR_SPEEDS].copy(), MODEL, NO_FORCE)
    # weight-sized thrust along body z = R e3 = (0, -sin 30, cos 30)
    expected = 9.81 * np.array([0.0, -0.5, math.cos(math.pi / 6)]) - np.array([0, 0, 9.81])
    np.testing.assert_allclose(dx[VELOCITY], expected, rtol=0, atol=1e-13)


def test_disturbance_force_adds_force_over_mass() -> None:
    x = _state()
    force = np.array([0.1, -0.2, 0.3])
    dx = state_derivative(x, x[ROTOR_SPEEDS].copy(), MODEL, force)
    np.testing.assert_allclose(dx[VELOCITY], force / P.mass, rtol=0, atol=1e-14)


def test_faster_front_left_rotor_rolls_right_side_down_and_pitches_nose_down() -> None:
    # Rotor 1 at (a, a): extra thrust df gives tau = (a df, -a df, spin yaw torque).
    a = 0.2 / math.sqrt(2)
    w = np.full(4, P.hover_rotor_speed)
    w[0] += 10.0
    x = _state(rotors=w)
    df = P.k_f * (w[0] ** 2 - P.hover_rotor_speed**2)
    dx = state_derivative(x, w, MODEL, NO_FORCE)
    expected_torque = np.array([a * df, -a * df, -P.k_t * (w[0] ** 2 - P.hover_rotor_speed**2)])
    np.testing.assert_allclose(dx[BODY_RATES], expected_torque / [0.02, 0.02, 0.03], rtol=1e-12)


def test_gyroscopic_term_is_minus_omega_cross_j_omega() -> None:
    w = np.array([1.0, 2.0, 3.0])
    x = _state(rates=w)
    dx = state_derivative(x, x[ROTOR_SPEEDS].copy(), MODEL, NO_FORCE)
    J = np.diag([0.02, 0.02, 0.03])
    np.testing.assert_allclose(dx[BODY_RATES], np.linalg.solve(J, -np.cross(w, J @ w)), rtol=1e-13)


def test_quaternion_rate_is_half_q_times_omega() -> None:
    q = Rotation.from_euler("xyz", [10, -20, 30], degrees=True).as_quat()
    w = np.array([0.3, -0.2, 0.5])
    dx = state_derivative(_state(quaternion=q, rates=w), np.full(4, 280.0), MODEL, NO_FORCE)
    # d/dt R = R [w x]; check against a finite difference of scipy rotations
    h = 1e-6
    R_next = Rotation.from_quat(q) * Rotation.from_rotvec(w * h)
    np.testing.assert_allclose(dx[QUATERNION], (R_next.as_quat() - q) / h, atol=1e-6)


def test_rotor_speeds_follow_a_first_order_lag_with_fourth_order_error() -> None:
    w0 = P.hover_rotor_speed
    target = 600.0
    n = 25  # 0.05 s = 5 time constants, in 2 ms commands
    commands = np.full((n, 4), target)
    t = 0.002 * np.arange(n + 1)
    expected = target + (w0 - target) * np.exp(-t / 0.01)
    coarse = integrate(_state(), commands, MODEL, NO_FORCE, 1e-3, 2)[:, 13]
    fine = integrate(_state(), commands, MODEL, NO_FORCE, 5e-4, 4)[:, 13]
    err_coarse = np.max(np.abs(coarse - expected))
    err_fine = np.max(np.abs(fine - expected))
    # RK4 local error on exp(-h/tau) is (h/tau)^5/120 ~ 8e-8 of the gap per 1 ms step.
    assert err_coarse < 2e-4
    assert err_coarse / err_fine == pytest.approx(16.0, rel=0.1)


def test_rotor_command_is_clipped_to_zero_and_max_speed() -> None:
    x = _state()
    x1 = rk4_step(x, np.array([-100.0, 1e5, 300.0, 300.0]), MODEL, NO_FORCE, 1e-3)
    x2 = rk4_step(x, np.array([0.0, P.max_rotor_speed, 300.0, 300.0]), MODEL, NO_FORCE, 1e-3)
    np.testing.assert_array_equal(x1, x2)
