"""Cross-check of the quadrotor dynamics against RotorPy, an independent simulator.

RotorPy conventions checked in its source (rotorpy/vehicles/multirotor.py, v3):
quaternion ``[i, j, k, w]`` body-to-world (scipy ``Rotation.from_quat``), like ours; motor
model ``w' = (clip(w_cmd) - w) / tau_m``, first order on speed, like ours; weight
``[0, 0, -m g]`` with g = 9.81; thrust ``k_eta w^2`` along body z; yaw moment
``rotor_directions * k_m w^2`` about body z, so ``rotor_directions = -spin_directions``
(our +1 spin is counter-clockwise, whose drag torque on the airframe is negative);
``aero=False`` removes parasitic drag, rotor drag, flapping and translational lift, and
``enable_ground=False`` the ground contact. RotorPy integrates each step with
``scipy.integrate.solve_ivp``; we ask DOP853 at rtol 1e-11 so it serves as the exact
solution, and the differences left are our RK4 truncation error at 1 ms.
"""

from __future__ import annotations

import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from waypoint_mpc.vehicles.quadrotor import QuadrotorParams
from waypoint_mpc.vehicles.quadrotor.dynamics import (
    hover_state_vector,
    integrate,
    pack_model,
    state_derivative,
)

multirotor = pytest.importorskip("rotorpy.vehicles.multirotor")

P = QuadrotorParams.table_v()
RATE = 500.0  # command rate [Hz], the inner loop's


def _rotorpy_params(params: QuadrotorParams) -> dict[str, object]:
    J = params.inertia
    return {
        "mass": params.mass,
        "Ixx": J[0, 0],
        "Iyy": J[1, 1],
        "Izz": J[2, 2],
        "Ixy": J[0, 1],
        "Ixz": J[0, 2],
        "Iyz": J[1, 2],
        "num_rotors": 4,
        "rotor_pos": {f"r{i + 1}": np.array(p) for i, p in enumerate(params.rotor_positions)},
        "rotor_directions": -np.array(params.spin_directions),
        "c_Dx": 0.0,
        "c_Dy": 0.0,
        "c_Dz": 0.0,
        "k_eta": params.k_f,
        "k_m": params.k_t,
        "k_d": 0.0,
        "k_z": 0.0,
        "k_h": 0.0,
        "k_flap": 0.0,
        "tau_m": params.motor_time_constant,
        "rotor_speed_min": 0.0,
        "rotor_speed_max": params.max_rotor_speed,
        "motor_noise_std": 0.0,
    }


def _vehicle() -> object:
    return multirotor.Multirotor(
        _rotorpy_params(P),
        control_abstraction="cmd_motor_speeds",
        aero=False,
        enable_ground=False,
        integrator_kwargs={"method": "DOP853", "rtol": 1e-11, "atol": 1e-12},
    )


def _as_rotorpy(x: np.ndarray) -> dict[str, np.ndarray]:
    return {
        "x": x[0:3].copy(),
        "v": x[3:6].copy(),
        "q": x[6:10].copy(),
        "w": x[10:13].copy(),
        "wind": np.zeros(3),
        "rotor_speeds": x[13:17].copy(),
    }


def _manoeuvre(seconds: float) -> np.ndarray:
    """Rotor commands (n, 4) at 500 Hz: hover plus roll, pitch and yaw differentials."""
    t = np.arange(round(seconds * RATE)) / RATE
    hover = P.hover_rotor_speed
    roll = 4.0 * np.sin(2 * np.pi * 1.0 * t)  # left rotors (1, 2) vs right (3, 4)
    pitch = 2.0 * np.sin(2 * np.pi * 0.7 * t + 0.3)  # rear (2, 3) vs front (1, 4)
    yaw = np.where(t < 1.0, 30.0, -20.0)  # clockwise rotors (2, 4) vs counter-clockwise
    climb = 3.0 * (t > 0.5)
    cmd = np.empty((t.size, 4))
    cmd[:, 0] = hover + climb + roll - pitch - yaw
    cmd[:, 1] = hover + climb + roll + pitch + yaw
    cmd[:, 2] = hover + climb - roll + pitch - yaw
    cmd[:, 3] = hover + climb - roll - pitch + yaw
    return cmd


def test_state_derivative_matches_rotorpy() -> None:
    vehicle = _vehicle()
    rng = np.random.default_rng(11)
    model = pack_model(P)
    for _ in range(10):
        x = hover_state_vector(P, rng.normal(size=3), rng.normal(size=3))
        x[6:10] = Rotation.random(random_state=rng).as_quat()
        x[10:13] = rng.normal(size=3)
        x[13:17] = rng.uniform(100.0, 900.0, size=4)
        w_cmd = rng.uniform(0.0, P.max_rotor_speed, size=4)
        ours = state_derivative(x, w_cmd, model, np.zeros(3))
        theirs = vehicle.statedot(_as_rotorpy(x), {"cmd_motor_speeds": w_cmd}, 1e-3)
        np.testing.assert_allclose(ours[3:6], theirs["vdot"], rtol=1e-12, atol=1e-12)
        np.testing.assert_allclose(ours[10:13], theirs["wdot"], rtol=1e-12, atol=1e-12)


@pytest.mark.slow
def test_two_second_manoeuvre_matches_rotorpy_trajectory() -> None:
    commands = _manoeuvre(2.0)
    x0 = hover_state_vector(P, np.zeros(3), np.zeros(3))
    ours = integrate(x0, commands, pack_model(P), np.zeros(3), 1e-3, 2)

    vehicle = _vehicle()
    state = _as_rotorpy(x0)
    theirs = [np.concatenate([state["x"], state["q"]])]
    for cmd in commands:
        state = vehicle.step(state, {"cmd_motor_speeds": cmd}, 1.0 / RATE)
        theirs.append(np.concatenate([state["x"], state["q"]]))
    ref = np.array(theirs)

    # The manoeuvre is not trivial: ~120 deg of rotation (26 deg roll), ~4.5 m travelled.
    final = Rotation.from_quat(ref[-1, 3:7])
    assert np.degrees(final.magnitude()) > 90.0
    assert np.linalg.norm(ref[-1, 0:3]) > 3.0

    position_error = np.max(np.linalg.norm(ours[:, 0:3] - ref[:, 0:3], axis=1))
    attitude_error = max(
        (Rotation.from_quat(a).inv() * Rotation.from_quat(b)).magnitude()
        for a, b in zip(ours[:, 6:10], ref[:, 3:7], strict=True)
    )
    # Only our RK4 truncation remains (motor lag h/tau = 0.1: ~1e-7 of each speed change
    # per step, integrated twice into position). Measured 7e-9 m and 5e-10 rad; the bounds
    # leave ~15x margin for other platforms' rounding while still catching any model slip
    # (a 1 % error in k_f alone moves the vehicle by ~0.2 m here).
    assert position_error < 1e-7
    assert attitude_error < 1e-8
