"""Drag on the relative air velocity (docs/wind.md §5) against hand-derived cases, the
compiled form against its readable twin, and the steady state in a mean wind, where the
drag must equal the lateral part of the thrust holding the vehicle at rest."""

from __future__ import annotations

from typing import Any

import numpy as np
import pytest

from waypoint_mpc.atmosphere.dryden import TurbulenceIntensity, low_altitude_parameters
from waypoint_mpc.atmosphere.field import Turbulence, WindField
from waypoint_mpc.atmosphere.gusts import OneCosineGust, RandomGusts
from waypoint_mpc.atmosphere.mean_wind import MeanWind, ShearLaw
from waypoint_mpc.evaluation.runs import run_scenario
from waypoint_mpc.guidance.commands import (
    ThrustCommand,
    command_from_acceleration,
    heading_rotation,
)
from waypoint_mpc.scenarios.loading import scenario_from_dict
from waypoint_mpc.vehicles.aerodynamics import (
    DragCoefficients,
    aerodynamic_force,
    aerodynamic_forces,
    point_mass_drag,
)
from waypoint_mpc.vehicles.quadrotor import QuadrotorPlant
from waypoint_mpc.vehicles.quadrotor.dynamics import aerodynamic_force_into, pack_model
from waypoint_mpc.vehicles.quadrotor.params import QuadrotorParams

DRAG = DragCoefficients(np.array([0.01, 0.02, 0.03]), 0.045)
YAW_90 = np.array([[0.0, -1.0, 0.0], [1.0, 0.0, 0.0], [0.0, 0.0, 1.0]])  # body x -> ground y


def test_drag_matches_the_hand_derived_case() -> None:
    """Yawed 90 deg, v - w = (3, 0, 4) m/s, T = 9.81 N: v_b = (0, -3, 4), |v_b| = 5;
    body drag -(0.01 * 5 * 0, 0.02 * 5 * -3, 0.03 * 5 * 4) = (0, 0.3, -0.6); rotor drag
    -0.045 * 9.81 * (0, -3) = (0, 1.32435); in ground axes R (0, 1.62435, -0.6)."""
    force = aerodynamic_force(np.array([3.0, 0.0, 4.0]), YAW_90, 9.81, DRAG)
    np.testing.assert_allclose(force, [-1.62435, 0.0, -0.6], atol=1e-12)


def test_the_point_mass_drag_takes_ground_axes_and_the_thrust_plane() -> None:
    """Thrust along z: as a level vehicle,
    (-(0.01 * 5 * 3) - 0.045 * 9.81 * 3, 0, -0.03 * 5 * 4)."""
    force = point_mass_drag(np.array([3.0, 0.0, 4.0]), np.array([0.0, 0.0, 9.81]), DRAG)
    np.testing.assert_allclose(force, [-0.15 - 1.32435, 0.0, -0.6], atol=1e-12)


def test_the_compiled_drag_equals_its_readable_twin() -> None:
    rng = np.random.default_rng(2)
    params = QuadrotorParams.table_v()
    model = pack_model(params)
    for _ in range(20):
        x = np.zeros(17)
        x[3:6] = rng.normal(0.0, 3.0, 3)
        q = rng.normal(size=4)
        x[6:10] = q / np.linalg.norm(q)
        x[13:17] = rng.uniform(200.0, 900.0, 4)
        wind = rng.normal(0.0, 2.0, 3)
        out = np.empty(3)
        aerodynamic_force_into(x, wind, DRAG.packed, model, out)
        thrust = params.k_f * float(np.sum(x[13:17] ** 2))
        twin = aerodynamic_forces((x[3:6] - wind)[None], x[6:10][None], np.array([thrust]), DRAG)
        np.testing.assert_allclose(out, twin[0], rtol=1e-12, atol=1e-12)


def test_the_point_mass_compiled_drag_equals_its_readable_twin() -> None:
    from waypoint_mpc.vehicles.point_mass import _drag_acceleration

    rng = np.random.default_rng(5)
    out = np.empty(3)
    for thrust in (rng.normal(0.0, 3.0, 3) + np.array([0.0, 0.0, 9.81]), np.zeros(3)):
        v, wind = rng.normal(0.0, 3.0, 3), rng.normal(0.0, 2.0, 3)
        _drag_acceleration(v, wind, DRAG.packed, thrust, 1.5, out)
        np.testing.assert_allclose(1.5 * out, point_mass_drag(v - wind, thrust, DRAG), rtol=1e-12)


def _level_command(acceleration: np.ndarray) -> ThrustCommand:
    """A command of thrust ``acceleration + g`` (1 kg) held level at heading 0."""
    thrust_vector = acceleration + np.array([0.0, 0.0, 9.81])
    return ThrustCommand(
        acceleration=acceleration,
        thrust_vector=thrust_vector,
        thrust=float(np.linalg.norm(thrust_vector)),
        tilt=0.0,
        tilt_axis=np.array([1.0, 0.0, 0.0]),
        heading=0.0,
        attitude=heading_rotation(0.0).T,
    )


def test_the_air_kernel_without_drag_flies_the_still_air_kernel_bit_for_bit() -> None:
    """Zero coefficients in zero wind add exactly zero force to every step."""
    command = _level_command(np.array([0.3, -0.2, 0.0]))
    still = QuadrotorPlant()
    air = QuadrotorPlant(drag=DragCoefficients())
    a = still.fly(still.initial_state(np.zeros(3), np.array([1.0, 0, 0])), command, 0.0, 0.5)
    b = air.fly(air.initial_state(np.zeros(3), np.array([1.0, 0, 0])), command, 0.0, 0.5)
    assert np.array_equal(a.state.vector, b.state.vector)
    assert np.array_equal(a.positions, b.positions)
    assert "wind" not in a.channels and np.array_equal(b.channels["wind"], np.zeros((50, 3)))


def _hover_in_wind(plant: str) -> dict[str, Any]:
    return {
        "name": f"hover-{plant}",
        "plant": plant,
        "mission": {"speed": 1.0, "waypoints": [[0, 0, 5], [0.5, 0, 5]]},
        "environment": {"min": [-20, -20, 0], "max": [20, 20, 20]},
        "simulation": {"max_time": 15.0, "settle_time": 1000.0},
        "planning": {"enabled": False},
        "wind": {"mean": [1.5, -1.0, 0.0]},
    }


@pytest.mark.parametrize("plant", ["point-mass", "quadrotor"])
def test_in_a_steady_mean_wind_the_vehicle_settles_where_drag_equals_the_lateral_thrust(
    plant: str,
) -> None:
    """At rest in U = (1.5, -1, 0) m/s the drag is c |U| U + k_r T (U - (U . t) t) by hand
    (T t the thrust holding the vehicle, the published coefficients; body drag in ground
    axes: the 3 deg tilt changes it by < 1e-4 N), and the controller's lateral thrust
    cancels it."""
    outcome = run_scenario(scenario_from_dict(_hover_in_wind(plant)))
    result = outcome.result
    assert np.linalg.norm(result.velocities[-1]) < 0.01
    thrust = result.thrust_vectors[-1]
    U = np.array([1.5, -1.0, 0.0])
    by_hand = DragCoefficients.published().body * np.linalg.norm(U) * U
    axis = thrust / np.linalg.norm(thrust)
    by_hand += 0.045 * np.linalg.norm(thrust) * (U - (U @ axis) * axis)
    aero = result.channels["aero_force"][-1]
    np.testing.assert_allclose(aero, by_hand, atol=2e-3)
    np.testing.assert_allclose(thrust[:2], -aero[:2], atol=2e-3)


def test_a_wind_field_realises_the_mean_wind_at_the_vehicle() -> None:
    plant = QuadrotorPlant(wind=WindField(MeanWind(np.array([2.0, 0.0, 0.0]))))
    command = ThrustCommand(
        acceleration=np.zeros(3),
        thrust_vector=np.array([0.0, 0.0, 9.81]),
        thrust=9.81,
        tilt=0.0,
        tilt_axis=np.array([1.0, 0.0, 0.0]),
        heading=0.0,
        attitude=np.eye(3),
    )
    segment = plant.fly(plant.initial_state(np.zeros(3), np.zeros(3)), command, 0.0, 0.1)
    np.testing.assert_array_equal(segment.channels["wind"], np.tile([2.0, 0.0, 0.0], (10, 1)))
    assert segment.velocities[-1, 0] > 0.0  # blown downwind


class _ZeroForceInTime:
    """A zero force the plant cannot tell is constant: it takes its slow path, which samples
    the wind in Python (``WindStream.sample``) and flies one inner period a call."""

    is_constant = False

    def force(self, time: float, position: np.ndarray) -> np.ndarray:
        return np.zeros(3)


def test_the_flight_call_that_realises_the_wind_flies_the_sampled_wind_bit_for_bit() -> None:
    """The one-call path (wind realised inside the compiled flight call, docs/wind.md §9)
    against the slow path, a second route through the same models: sheared mean wind,
    turbulence, a fixed and random gusts, three controller periods."""
    wind = WindField(
        mean=MeanWind(np.array([2.0, 1.0, 0.0]), shear=ShearLaw.POWER),
        turbulence=Turbulence(low_altitude_parameters(TurbulenceIntensity.MODERATE, 10.0)),
        gusts=(OneCosineGust(0.05, 0.2, np.array([0.0, 2.0, 0.5])),),
        random_gusts=RandomGusts(rate=5.0, amplitude=1.0, duration=0.1),
        seed=3,
    )
    command = _level_command(np.zeros(3))
    fast = QuadrotorPlant(wind=wind)
    slow = QuadrotorPlant(wind=wind, disturbance=_ZeroForceInTime())
    a = fast.initial_state(np.array([0.0, 0.0, 5.0]), np.array([1.0, 0.0, 0.0]))
    b = slow.initial_state(np.array([0.0, 0.0, 5.0]), np.array([1.0, 0.0, 0.0]))
    for k in range(3):
        fa = fast.fly(a, command, 0.1 * k, 0.1)
        fb = slow.fly(b, command, 0.1 * k, 0.1)
        assert np.array_equal(fa.state.vector, fb.state.vector)
        assert np.array_equal(fa.channels["wind"], fb.channels["wind"])
        assert np.array_equal(fa.channels["aero_force"], fb.channels["aero_force"])
        a, b = fa.state, fb.state
    assert np.ptp(fa.channels["wind"][:, 1]) > 0.1  # the air did move


def _every_stage_flight(
    plant: QuadrotorPlant, x0: np.ndarray, command: ThrustCommand, wind: np.ndarray
) -> tuple[np.ndarray, float]:
    """A second implementation of the quadrotor's flight in ``wind`` (n_inner, 3), in
    Python: the same attitude law and mixer each inner period, and RK4 with the drag
    evaluated at every stage (the readable ``aerodynamic_force``), where the plant holds it
    over each step from its start. Returns the positions after each inner period and the
    largest rate of change of the drag within a step [N/s]."""
    from waypoint_mpc.vehicles.quadrotor.attitude_control import attitude_torque_into
    from waypoint_mpc.vehicles.quadrotor.dynamics import state_derivative
    from waypoint_mpc.vehicles.quadrotor.mixer import Mixer, mix_into

    params = plant.params
    model, drag = pack_model(params), DragCoefficients.published()
    inverse, gains = np.array(Mixer(params).inverse), plant.resolved_gains.packed
    f_max = params.k_f * params.max_rotor_speed**2
    h = plant.integration_step
    torque, rotors = np.empty(3), np.empty(4)

    def drag_at(x: np.ndarray, w: np.ndarray) -> np.ndarray:
        thrust = params.k_f * float(np.sum(x[13:17] ** 2))
        return aerodynamic_forces((x[3:6] - w)[None], x[6:10][None], np.array([thrust]), drag)[0]

    x, positions, rate = x0.copy(), [], 0.0
    for w in wind:
        attitude_torque_into(x, command.attitude, gains, model, torque)
        mix_into(command.thrust, torque, inverse, params.k_f, f_max, rotors)
        for _ in range(round(plant.inner_period / h)):
            k1 = state_derivative(x, rotors, model, drag_at(x, w))
            k2 = state_derivative(x + h / 2 * k1, rotors, model, drag_at(x + h / 2 * k1, w))
            k3 = state_derivative(x + h / 2 * k2, rotors, model, drag_at(x + h / 2 * k2, w))
            k4 = state_derivative(x + h * k3, rotors, model, drag_at(x + h * k3, w))
            rate = max(rate, float(np.linalg.norm(drag_at(x + h * k3, w) - drag_at(x, w))) / h)
            x = x + h / 6 * (k1 + 2 * k2 + 2 * k3 + k4)
            x[6:10] /= np.linalg.norm(x[6:10])
        positions.append(x[:3].copy())
    return np.array(positions), rate


def test_drag_held_over_each_step_stays_within_its_bound_of_drag_at_every_stage() -> None:
    """Holding the drag over each RK4 step from its start (docs/wind.md §5) against the
    drag evaluated at every stage: 2 s of a quadrotor at 3 m/s tilting into moderate
    turbulence (the second implementation flies the wind the plant realised). Over a step
    of h the held force is off by at most R h (R the drag's largest rate of change over a
    step), so the velocity by R h t / (2 m) after t and the position by R h t^2 / (4 m);
    the attitude and rotors do not feel the drag, and its feedback on the velocity error
    is a damping of time constant m / (k_r T), about 2 s."""
    wind_field = WindField(
        turbulence=Turbulence(low_altitude_parameters(TurbulenceIntensity.MODERATE, 10.0)),
        seed=4,
    )
    plant = QuadrotorPlant(wind=wind_field)
    tilted = command_from_acceleration(np.array([1.0, 0.5, 0.0]), plant.mass)
    p0, v0, seconds = np.array([0.0, 0.0, 10.0]), np.array([3.0, 0.0, 0.0]), 2.0
    state = plant.initial_state(p0, v0)
    segment = plant.fly(state, tilted, 0.0, seconds)
    n_inner = round(seconds * plant.inner_rate)
    wind = wind_field.stream().sample(0.0, plant.inner_period, n_inner, p0, v0)  # the same air
    reference, rate = _every_stage_flight(plant, np.array(state.vector), tilted, wind)
    every = round(plant.inner_rate / plant.log_rate)
    difference = float(
        np.max(np.linalg.norm(segment.positions - reference[every - 1 :: every], axis=1))
    )
    bound = rate * plant.integration_step * seconds**2 / (4.0 * plant.mass)
    assert difference <= bound  # measured: 0.19 mm against a bound of 19 mm
    assert difference < 1e-3  # tiny: the air moves the vehicle 3.1 m in these 2 s
