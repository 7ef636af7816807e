"""QuadrotorPlant: hover trim, segment format, purity, closed-loop physics, guards."""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
import pytest

from waypoint_mpc.errors import ConfigError
from waypoint_mpc.guidance.commands import ThrustCommand, command_from_acceleration
from waypoint_mpc.vehicles.base import PlantStatus
from waypoint_mpc.vehicles.disturbances import ConstantForce
from waypoint_mpc.vehicles.quadrotor import Mixer, QuadrotorPlant, QuadrotorState
from waypoint_mpc.vehicles.quadrotor.attitude_control import attitude_torque
from waypoint_mpc.vehicles.quadrotor.dynamics import pack_model, rk4_step
from waypoint_mpc.vehicles.quadrotor.mixer import mix

PLANT = QuadrotorPlant()
HOVER = command_from_acceleration(np.zeros(3), 1.0)
ORIGIN = np.zeros(3)


def _fly(plant: QuadrotorPlant, command: ThrustCommand, seconds: float, state=None):
    state = state if state is not None else plant.initial_state(ORIGIN, ORIGIN)
    segments = []
    for k in range(round(seconds / 0.1)):
        seg = plant.fly(state, command, 0.1 * k, 0.1)
        segments.append(seg)
        state = seg.state
        if seg.status is not PlantStatus.OK:
            break
    return state, segments


def test_initial_state_is_hover_trim() -> None:
    s = PLANT.initial_state(np.array([1.0, 2.0, 3.0]), np.array([0.5, 0.0, 0.0]))
    np.testing.assert_array_equal(s.position, [1, 2, 3])
    np.testing.assert_array_equal(s.velocity, [0.5, 0, 0])
    np.testing.assert_array_equal(s.attitude, [0, 0, 0, 1])
    np.testing.assert_array_equal(s.body_rates, 0.0)
    np.testing.assert_allclose(s.rotor_speeds, math.sqrt(9.81 / (4 * 3.13e-5)), rtol=1e-15)
    assert PLANT.name == "quadrotor"
    assert PLANT.mass == 1.0


def test_hover_command_holds_still_for_five_seconds() -> None:
    state, segments = _fly(PLANT, HOVER, 5.0)
    assert np.max(np.abs(np.concatenate([s.positions for s in segments]))) < 1e-9
    assert max(float(np.max(s.channels["tilt"])) for s in segments) < 1e-9
    np.testing.assert_allclose(state.rotor_speeds, PLANT.params.hover_rotor_speed, rtol=1e-9)


def test_segment_has_log_rate_samples_ending_at_the_duration() -> None:
    seg = PLANT.fly(PLANT.initial_state(ORIGIN, ORIGIN), HOVER, 0.0, 0.1)
    np.testing.assert_allclose(seg.times, 0.01 * np.arange(1, 11), rtol=1e-12)
    assert seg.times[-1] == 0.1
    assert seg.positions.shape == seg.velocities.shape == (10, 3)
    assert seg.channels["tilt"].shape == (10,)
    assert seg.channels["rotor_speeds"].shape == (10, 4)
    assert seg.channels["rotor_saturated"].shape == (10,)
    assert seg.channels["body_rates"].shape == (10, 3)
    assert seg.channels["attitude"].shape == (10, 4)
    assert seg.status is PlantStatus.OK
    np.testing.assert_array_equal(seg.positions[-1], seg.state.position)
    with pytest.raises(ValueError):
        seg.positions[0, 0] = 1.0


def test_final_instant_is_logged_when_off_the_log_grid() -> None:
    seg = PLANT.fly(PLANT.initial_state(ORIGIN, ORIGIN), HOVER, 0.0, 0.102)
    assert seg.times.shape == (11,)
    assert seg.times[-2] == pytest.approx(0.1)
    assert seg.times[-1] == 0.102


def test_duration_off_the_inner_grid_is_refused() -> None:
    with pytest.raises(ConfigError, match=r"fly\.duration"):
        PLANT.fly(PLANT.initial_state(ORIGIN, ORIGIN), HOVER, 0.0, 0.105)


@pytest.mark.parametrize(
    ("kwargs", "field"),
    [
        ({"integration_step": 0.0015}, "quadrotor.integration_step"),
        ({"integration_step": 0.01, "inner_rate": 100.0}, "quadrotor.integration_step"),
        ({"log_rate": 300.0}, "quadrotor.log_rate"),
        ({"inner_rate": -1.0}, "quadrotor.inner_rate"),
        ({"speed_guard": 0.0}, "quadrotor.speed_guard"),
        ({"body_rate_guard": math.nan}, "quadrotor.body_rate_guard"),
    ],
)
def test_bad_plant_settings_are_refused(kwargs: dict[str, float], field: str) -> None:
    with pytest.raises(ConfigError) as info:
        QuadrotorPlant(**kwargs)  # type: ignore[arg-type]
    assert info.value.field == field


def test_fly_does_not_mutate_the_state() -> None:
    s = PLANT.initial_state(ORIGIN, ORIGIN)
    before = s.vector.copy()
    PLANT.fly(s, command_from_acceleration(np.array([1.0, 0, 0]), 1.0), 0.0, 0.1)
    np.testing.assert_array_equal(s.vector, before)


def test_compiled_loop_equals_the_separately_compiled_pieces() -> None:
    # Reference loop in Python over the pieces; also catches a stale numba cache.
    command = command_from_acceleration(np.array([0.8, -0.5, 0.3]), 1.0, heading=0.2)
    force = np.array([0.1, 0.0, 0.0])
    plant = QuadrotorPlant(disturbance=ConstantForce(force))
    x = np.array(plant.initial_state(ORIGIN, ORIGIN).vector)
    model = pack_model(plant.params)
    inverse = np.array(Mixer(plant.params).inverse)
    gains = plant.resolved_gains.packed
    f_max = plant.params.max_rotor_thrust
    for _ in range(50):
        torque = attitude_torque(x, np.array(command.attitude), gains, model)
        w_cmd, _ = mix(command.thrust, torque, inverse, plant.params.k_f, f_max)
        for _ in range(2):
            x = rk4_step(x, w_cmd, model, force, 1e-3)
    seg = plant.fly(plant.initial_state(ORIGIN, ORIGIN), command, 0.0, 0.1)
    np.testing.assert_allclose(seg.state.vector, x, rtol=1e-13, atol=1e-15)


def test_held_command_reaches_the_commanded_acceleration() -> None:
    u = np.array([0.6, -0.3, 0.2])  # well inside the envelope
    command = command_from_acceleration(u, 1.0, heading=0.3)
    _, segments = _fly(PLANT, command, 2.0)
    v = np.concatenate([s.velocities for s in segments])
    t = np.concatenate([s.times + 0.1 * k for k, s in enumerate(segments)])
    late = t > 1.0  # attitude transient (0.17 s) long gone
    slope = np.polyfit(t[late], v[late], 1)[0]
    # The applied thrust vector equals the command once the attitude has settled (A2).
    np.testing.assert_allclose(slope, u, atol=1e-6)
    assert segments[-1].channels["tilt"][-1] == pytest.approx(command.tilt, abs=1e-7)


def test_constant_disturbance_drifts_a_hovering_vehicle_as_force_over_mass() -> None:
    force = np.array([0.1, -0.05, 0.0])
    plant = QuadrotorPlant(disturbance=ConstantForce(force))
    state, _ = _fly(plant, HOVER, 2.0)
    np.testing.assert_allclose(state.position, 0.5 * force * 2.0**2, atol=1e-9)
    assert state.tilt < 1e-9  # a force at the centre of mass does not tilt


@dataclass(frozen=True)
class _Ramp:
    """A time-varying force a t along x [N] (not constant: takes the slow path)."""

    slope: float

    def force(self, time: float, position: np.ndarray) -> np.ndarray:
        return np.array([self.slope * time, 0.0, 0.0])

    @property
    def is_constant(self) -> bool:
        return False


def test_time_varying_disturbance_is_sampled_at_the_inner_rate() -> None:
    plant = QuadrotorPlant(disturbance=_Ramp(0.3))
    state, segments = _fly(plant, HOVER, 1.0)
    assert segments[0].times.shape == (10,)
    # Double integral of the held samples a h floor(t/h), h = 2 ms, at t = k h:
    # x = a (t^3/6 - h t^2/4 + h^2 t/12) / m.
    t, h = 1.0, 0.002
    expected = 0.3 * (t**3 / 6 - h * t**2 / 4 + h**2 * t / 12)
    assert state.position[0] == pytest.approx(expected, rel=1e-9)


def test_zero_time_varying_disturbance_matches_the_fast_path() -> None:
    command = command_from_acceleration(np.array([0.5, 0.2, 0.0]), 1.0)
    slow = QuadrotorPlant(disturbance=_Ramp(0.0))
    s = PLANT.initial_state(ORIGIN, ORIGIN)
    a, b = PLANT.fly(s, command, 0.0, 0.1), slow.fly(s, command, 0.0, 0.1)
    np.testing.assert_allclose(a.state.vector, b.state.vector, rtol=0, atol=1e-15)
    np.testing.assert_allclose(a.times, b.times, rtol=1e-12)


def test_halving_the_integration_step_changes_a_manoeuvre_negligibly() -> None:
    command = command_from_acceleration(np.array([1.0, -1.0, 0.5]), 1.0, heading=0.5)
    coarse, _ = _fly(PLANT, command, 2.0)
    fine, _ = _fly(QuadrotorPlant(integration_step=5e-4), command, 2.0)
    # ~2 m flown; RK4 at 1 ms is within 4e-7 m of 0.5 ms (and that one within 2e-8 of 0.25 ms).
    assert np.max(np.abs(coarse.position - fine.position)) < 1e-6
    assert np.max(np.abs(coarse.attitude - fine.attitude)) < 1e-7


def test_huge_disturbance_stops_with_over_speed() -> None:
    plant = QuadrotorPlant(disturbance=ConstantForce(np.array([0.0, 0.0, 2e4])))
    seg = plant.fly(plant.initial_state(ORIGIN, ORIGIN), HOVER, 0.0, 0.1)
    assert seg.status is PlantStatus.OVER_SPEED
    # 2e4 N on 1 kg passes 50 m/s after 2.5 ms: stopped at the 3rd 1 ms step.
    assert seg.times[-1] == pytest.approx(0.003)
    assert np.linalg.norm(seg.state.velocity) > 50.0


def test_body_rates_beyond_the_guard_stop_with_over_spin_at_once() -> None:
    s0 = PLANT.initial_state(ORIGIN, ORIGIN)
    v = np.array(s0.vector)
    v[10:13] = [60.0, 0.0, 0.0]
    seg = PLANT.fly(QuadrotorState(v), HOVER, 0.0, 0.1)
    assert seg.status is PlantStatus.OVER_SPIN
    np.testing.assert_array_equal(seg.times, [0.0])


def test_nan_in_the_state_stops_with_non_finite() -> None:
    v = np.array(PLANT.initial_state(ORIGIN, ORIGIN).vector)
    v[0] = math.nan
    seg = PLANT.fly(QuadrotorState(v), HOVER, 0.0, 0.1)
    assert seg.status is PlantStatus.NON_FINITE
    assert seg.times.shape == (1,)


def test_state_attitude_matrix_is_the_transpose_of_the_rotation() -> None:
    command = command_from_acceleration(np.array([2.0, 1.0, 0.0]), 1.0, heading=0.4)
    state, _ = _fly(PLANT, command, 2.0)  # yaw authority is small: heading takes > 1 s
    R = state.rotation_matrix()
    np.testing.assert_allclose(state.attitude_matrix(), R.T, rtol=0, atol=0)
    np.testing.assert_allclose(R @ R.T, np.eye(3), atol=1e-15)
    # settled on the command: D matches command.attitude, third row = thrust direction
    np.testing.assert_allclose(state.attitude_matrix(), command.attitude, atol=1e-7)
    assert state.tilt == pytest.approx(command.tilt, abs=1e-7)


def test_state_refuses_bad_shapes_and_non_unit_quaternions() -> None:
    with pytest.raises(ConfigError, match=r"quadrotor_state\.vector"):
        QuadrotorState(np.zeros(16))
    with pytest.raises(ConfigError, match=r"quadrotor_state\.attitude"):
        QuadrotorState.from_parts(ORIGIN, ORIGIN, np.array([0, 0, 0, 2.0]), ORIGIN, np.zeros(4))
    with pytest.raises(ConfigError, match=r"quadrotor_state\.rotor_speeds"):
        QuadrotorState.from_parts(ORIGIN, ORIGIN, np.array([0, 0, 0, 1.0]), ORIGIN, np.zeros(3))


def test_states_compare_by_value() -> None:
    a = PLANT.initial_state(ORIGIN, ORIGIN)
    b = PLANT.initial_state(ORIGIN, ORIGIN)
    assert a == b
    assert hash(a) == hash(b)
    assert a != PLANT.initial_state(np.ones(3), ORIGIN)
