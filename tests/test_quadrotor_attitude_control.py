"""Geometric attitude loop: gain design, the control law by hand, and a tilt step."""

from __future__ import annotations

import math

import numpy as np
import pytest
from scipy import signal
from scipy.spatial.transform import Rotation

from waypoint_mpc.errors import ConfigError
from waypoint_mpc.guidance.commands import ThrustCommand, axis_angle_attitude, heading_rotation
from waypoint_mpc.vehicles.quadrotor import (
    AttitudeController,
    AttitudeGains,
    QuadrotorParams,
    QuadrotorPlant,
)
from waypoint_mpc.vehicles.quadrotor.dynamics import hover_state_vector

P = QuadrotorParams.table_v()
J = np.diag([0.02, 0.02, 0.03])
CONTROLLER = AttitudeController(P)
GAINS = CONTROLLER.resolved_gains


def _command(attitude: np.ndarray, thrust: float = 9.81) -> ThrustCommand:
    n = attitude[2]
    return ThrustCommand(
        acceleration=thrust * n - np.array([0.0, 0.0, 9.81]),
        thrust_vector=thrust * n,
        thrust=thrust,
        tilt=math.acos(n[2]),
        tilt_axis=np.array([1.0, 0.0, 0.0]),
        heading=0.0,
        attitude=attitude,
    )


def _state(quaternion: np.ndarray, rates: np.ndarray | None = None) -> np.ndarray:
    x = hover_state_vector(P, np.zeros(3), np.zeros(3))
    x[6:10] = quaternion
    if rates is not None:
        x[10:13] = rates
    return x


def test_default_gains_place_the_designed_poles() -> None:
    tau, wn, zeta = 0.01, 25.0, 0.8
    poles = np.sort_complex(np.roots([tau, 1.0, GAINS.rate[0], GAINS.attitude[0]]))
    p = 1 / tau - 2 * zeta * wn
    wd = wn * math.sqrt(1 - zeta**2)
    expected = np.sort_complex(np.array([-p, -zeta * wn - 1j * wd, -zeta * wn + 1j * wd]))
    np.testing.assert_allclose(poles, expected, rtol=1e-9)
    assert GAINS.attitude[0] == pytest.approx(375.0)
    assert GAINS.rate[0] == pytest.approx(30.25)


def test_gains_beyond_the_motor_pole_are_refused() -> None:
    with pytest.raises(ConfigError, match=r"attitude\.natural_frequency"):
        AttitudeGains.from_response(0.01, natural_frequency=70.0, damping=0.8)


def test_non_positive_gains_are_refused() -> None:
    with pytest.raises(ConfigError, match=r"attitude_gains\.rate"):
        AttitudeGains(attitude=np.full(3, 100.0), rate=np.array([1.0, 0.0, 1.0]))


def test_no_error_no_rate_gives_no_torque() -> None:
    q = Rotation.from_euler("z", 40, degrees=True).as_quat()
    D = heading_rotation(math.radians(40))
    np.testing.assert_allclose(CONTROLLER.torque(_state(q), _command(D)), 0.0, atol=1e-15)


def test_roll_error_gives_restoring_torque_sin_theta() -> None:
    theta = math.radians(20)
    q = Rotation.from_euler("x", theta).as_quat()
    torque = CONTROLLER.torque(_state(q), _command(np.eye(3)))
    np.testing.assert_allclose(torque, [-0.02 * 375.0 * math.sin(theta), 0, 0], atol=1e-15)


def test_heading_command_gives_positive_yaw_torque() -> None:
    psi = math.radians(30)
    # D3(psi) is the passive heading rotation of commands.py: body x at azimuth +psi.
    torque = CONTROLLER.torque(_state(np.array([0, 0, 0, 1.0])), _command(heading_rotation(psi)))
    np.testing.assert_allclose(torque, [0, 0, 0.03 * 375.0 * math.sin(psi)], atol=1e-15)


def test_rate_term_damps_and_cancels_gyroscopic_coupling() -> None:
    w = np.array([0.5, -1.0, 2.0])
    torque = CONTROLLER.torque(_state(np.array([0, 0, 0, 1.0]), w), _command(np.eye(3)))
    np.testing.assert_allclose(torque, -J @ (30.25 * w) + np.cross(w, J @ w), rtol=1e-14)


def _linear_step_figures() -> tuple[float, float]:
    """Overshoot and 2 % settling time of k_R / (tau s^3 + s^2 + k_w s + k_R)."""
    sys = signal.lti([GAINS.attitude[0]], [0.01, 1.0, GAINS.rate[0], GAINS.attitude[0]])
    t = np.linspace(0.0, 1.0, 20001)
    _, y = signal.step(sys, T=t)
    outside = np.nonzero(np.abs(y - 1.0) > 0.02)[0]
    return float(y.max() - 1.0), float(t[outside[-1] + 1])


@pytest.mark.parametrize("degrees", [10.0, 20.0])
def test_tilt_step_settles_as_the_linear_design_predicts(degrees: float) -> None:
    phi = math.radians(degrees)
    plant = QuadrotorPlant(log_rate=500.0)
    command = _command(axis_angle_attitude(np.array([1.0, 0.0, 0.0]), phi))
    segment = plant.fly(plant.initial_state(np.zeros(3), np.zeros(3)), command, 0.0, 1.0)
    t = segment.times
    y = segment.channels["tilt"] / phi
    overshoot = float(y.max() - 1.0)
    outside = np.nonzero(np.abs(y - 1.0) > 0.02)[0]
    settling = float(t[outside[-1] + 1])
    predicted_overshoot, predicted_settling = _linear_step_figures()
    # Design: 1.3 % overshoot, 0.172 s; the nonlinear plant (thrust ~ w^2, sin e_R, the
    # 2 ms hold, 20 deg touching the rotor limits) stays within 1 % and 15 ms of it.
    assert 0.0 < overshoot < predicted_overshoot + 0.01
    assert abs(settling - predicted_settling) < 0.015
    assert y[-1] == pytest.approx(1.0, abs=1e-6)
