"""From commanded acceleration to thrust and attitude (docs/method.md §7 [4.47-4.52]), with the
passive (Shuster) attitude convention checked against scipy's active rotations."""

from __future__ import annotations

import math

import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from waypoint_mpc.guidance.commands import (
    GRAVITY,
    axis_angle_attitude,
    command_from_acceleration,
    heading_rotation,
)

E3 = np.array([0.0, 0.0, 1.0])


def _random_accelerations(n: int, seed: int) -> np.ndarray:
    """Accelerations [m/s^2] whose thrust points upwards, as the controller's bounds ensure."""
    rng = np.random.default_rng(seed)
    u = rng.normal(scale=4.0, size=(n, 3))
    u[:, 2] = rng.uniform(-GRAVITY + 0.5, 15.0, size=n)
    return u


# --- attitude matrices -----------------------------------------------------------------


def test_axis_angle_attitude_is_the_transpose_of_scipys_active_rotation() -> None:
    rng = np.random.default_rng(0)
    for _ in range(50):
        axis = rng.normal(size=3)
        axis /= np.linalg.norm(axis)
        angle = float(rng.uniform(-math.pi, math.pi))
        active = Rotation.from_rotvec(angle * axis).as_matrix()
        D = axis_angle_attitude(axis, angle)
        np.testing.assert_allclose(D, active.T, atol=1e-14)


def test_axis_angle_attitude_sign_convention_by_hand() -> None:
    # Passive: a frame turned +90 deg about z sees the ground x axis along its -y axis.
    D = axis_angle_attitude(np.array([0.0, 0.0, 1.0]), math.pi / 2)
    np.testing.assert_allclose(D @ [1.0, 0.0, 0.0], [0.0, -1.0, 0.0], atol=1e-15)
    np.testing.assert_allclose(D.T @ [1.0, 0.0, 0.0], [0.0, 1.0, 0.0], atol=1e-15)  # body x
    # Not the active matrix: that one maps x to +y.
    active = Rotation.from_rotvec([0.0, 0.0, math.pi / 2]).as_matrix()
    assert not np.allclose(D, active)


def test_heading_rotation_is_the_passive_rotation_about_z() -> None:
    for psi in (-2.0, -0.3, 0.0, 0.7, 3.0):
        np.testing.assert_allclose(
            heading_rotation(psi), Rotation.from_rotvec([0.0, 0.0, psi]).as_matrix().T, atol=1e-15
        )
        np.testing.assert_allclose(heading_rotation(psi), axis_angle_attitude(E3, psi), atol=1e-15)


# --- hover -----------------------------------------------------------------------------


@pytest.mark.parametrize("psi", [0.0, 0.4, -1.2, math.pi])
def test_hover_commands_m_g_level_at_the_heading(psi: float) -> None:
    mass = 1.5
    cmd = command_from_acceleration(np.zeros(3), mass, heading=psi)
    assert cmd.thrust == pytest.approx(mass * GRAVITY, rel=1e-15)
    np.testing.assert_allclose(cmd.thrust_vector, [0.0, 0.0, mass * GRAVITY], rtol=1e-15)
    assert cmd.tilt == 0.0
    np.testing.assert_allclose(cmd.attitude, heading_rotation(psi), atol=1e-15)
    np.testing.assert_allclose(cmd.thrust_direction, E3, atol=1e-15)
    # Body x points along the heading in the ground frame.
    np.testing.assert_allclose(
        cmd.attitude.T @ [1.0, 0.0, 0.0], [math.cos(psi), math.sin(psi), 0.0], atol=1e-15
    )
    assert cmd.heading == psi


def test_level_thrust_uses_the_x_axis_as_tilt_axis() -> None:
    cmd = command_from_acceleration(np.array([0.0, 0.0, 3.0]), 1.0)
    np.testing.assert_array_equal(cmd.tilt_axis, [1.0, 0.0, 0.0])
    assert cmd.tilt == 0.0
    assert cmd.thrust == pytest.approx(3.0 + GRAVITY)


# --- random commands -------------------------------------------------------------------


def test_thrust_vector_is_m_times_u_minus_g() -> None:
    g_vec = np.array([0.0, 0.0, -GRAVITY])
    for u, mass in zip(_random_accelerations(50, 1), np.linspace(0.3, 5.0, 50), strict=True):
        cmd = command_from_acceleration(u, float(mass))
        np.testing.assert_allclose(cmd.thrust_vector, mass * (u - g_vec), rtol=1e-14, atol=1e-14)
        assert cmd.thrust == pytest.approx(float(np.linalg.norm(mass * (u - g_vec))), rel=1e-14)
        np.testing.assert_array_equal(cmd.acceleration, u)


def test_attitude_is_a_rotation_whose_third_row_is_the_thrust_direction() -> None:
    rng = np.random.default_rng(2)
    for u in _random_accelerations(100, 2):
        psi = float(rng.uniform(-math.pi, math.pi))
        cmd = command_from_acceleration(u, 1.0, heading=psi)
        D = cmd.attitude
        np.testing.assert_allclose(D @ D.T, np.eye(3), atol=1e-14)
        assert np.linalg.det(D) == pytest.approx(1.0, abs=1e-14)
        n = cmd.thrust_vector / cmd.thrust
        np.testing.assert_allclose(D[2], n, atol=1e-14)
        np.testing.assert_allclose(D.T @ E3, n, atol=1e-14)  # body z in ground components
        # v_B = D v_G: the thrust lies along the body z axis.
        np.testing.assert_allclose(D @ cmd.thrust_vector, [0.0, 0.0, cmd.thrust], atol=1e-12)


def test_tilt_is_arccos_of_n_dot_e3_about_the_normalised_e3_cross_n() -> None:
    for u in _random_accelerations(100, 3):
        cmd = command_from_acceleration(u, 2.0)
        n = cmd.thrust_vector / cmd.thrust
        assert cmd.tilt == pytest.approx(math.acos(float(n @ E3)), abs=1e-12)
        axis = np.cross(E3, n)
        np.testing.assert_allclose(cmd.tilt_axis, axis / np.linalg.norm(axis), atol=1e-12)


def test_attitude_matches_scipy_composition_of_heading_and_tilt() -> None:
    """D = D3(psi) D_a(phi) = (R_a R_z)^T with scipy's active rotations R."""
    rng = np.random.default_rng(4)
    for u in _random_accelerations(50, 4):
        psi = float(rng.uniform(-math.pi, math.pi))
        cmd = command_from_acceleration(u, 1.0, heading=psi)
        active = Rotation.from_rotvec(cmd.tilt * cmd.tilt_axis) * Rotation.from_rotvec(psi * E3)
        np.testing.assert_allclose(cmd.attitude, active.as_matrix().T, atol=1e-14)


def test_forty_five_degree_tilt_by_hand() -> None:
    # u = [g, 0, 0]: thrust m [g, 0, g], tilt 45 deg about e3 x [1, 0, 1]/sqrt 2 -> +y.
    cmd = command_from_acceleration(np.array([GRAVITY, 0.0, 0.0]), 1.0)
    assert cmd.thrust == pytest.approx(GRAVITY * math.sqrt(2.0), rel=1e-15)
    assert cmd.tilt == pytest.approx(math.pi / 4, abs=1e-15)
    np.testing.assert_allclose(cmd.tilt_axis, [0.0, 1.0, 0.0], atol=1e-15)
    np.testing.assert_allclose(
        cmd.thrust_direction, [math.sqrt(0.5), 0.0, math.sqrt(0.5)], atol=1e-15
    )


# --- degenerate thrust -----------------------------------------------------------------


def test_zero_thrust_keeps_the_body_axis_vertical() -> None:
    cmd = command_from_acceleration(np.array([0.0, 0.0, -GRAVITY]), 1.0, heading=0.5)
    assert cmd.thrust == 0.0
    assert cmd.tilt == 0.0
    np.testing.assert_allclose(cmd.attitude, heading_rotation(0.5), atol=1e-15)


def test_downward_thrust_is_a_half_turn() -> None:
    cmd = command_from_acceleration(np.array([0.0, 0.0, -2.0 * GRAVITY]), 1.0)
    assert cmd.tilt == pytest.approx(math.pi, abs=1e-15)
    np.testing.assert_allclose(cmd.thrust_direction, [0.0, 0.0, -1.0], atol=1e-15)
    D = cmd.attitude
    np.testing.assert_allclose(D @ D.T, np.eye(3), atol=1e-15)
