"""QuadrotorParams: the Table V preset, derived quantities, and every refusal rule."""

from __future__ import annotations

import math

import numpy as np
import pytest

from waypoint_mpc.errors import ConfigError
from waypoint_mpc.vehicles.quadrotor import QuadrotorParams, RotorLayout

TABLE_V = {
    "mass": 1.0,
    "inertia": np.diag([0.02, 0.02, 0.03]),
    "arm_length": 0.2,
    "motor_time_constant": 0.01,
    "max_rotor_speed": 10000 * 2 * math.pi / 60,
    "k_f": 3.13e-5,
    "k_t": 7.5e-7,
}


def _params(**overrides: object) -> QuadrotorParams:
    return QuadrotorParams(**{**TABLE_V, **overrides})  # type: ignore[arg-type]


def test_table_v_preset_matches_the_table() -> None:
    p = QuadrotorParams.table_v()
    assert p.mass == 1.0
    np.testing.assert_array_equal(p.inertia, np.diag([0.02, 0.02, 0.03]))
    assert p.arm_length == 0.2
    assert p.motor_time_constant == 0.01
    assert p.max_rotor_speed == pytest.approx(1047.1975511965977, rel=1e-15)
    assert (p.k_f, p.k_t) == (3.13e-5, 7.5e-7)
    assert p.layout is RotorLayout.X
    np.testing.assert_array_equal(p.spin_directions, [1, -1, 1, -1])


def test_table_v_thrust_envelope_and_hover_speed() -> None:
    p = QuadrotorParams.table_v()
    # 4 * 3.13e-5 * 1047.2^2 and sqrt(9.81 / (4 * 3.13e-5)), evaluated by hand.
    assert p.max_thrust == pytest.approx(137.30, abs=0.01)
    assert p.hover_rotor_speed == pytest.approx(279.919, abs=1e-3)
    assert 4 * p.k_f * p.hover_rotor_speed**2 == pytest.approx(p.mass * p.gravity, rel=1e-14)


def test_x_layout_puts_rotor_one_front_left_on_the_diagonal() -> None:
    pos = QuadrotorParams.table_v().rotor_positions
    a = 0.2 / math.sqrt(2)
    np.testing.assert_allclose(
        pos, [[a, a, 0], [-a, a, 0], [-a, -a, 0], [a, -a, 0]], rtol=0, atol=1e-16
    )


def test_plus_layout_puts_rotor_one_on_the_x_axis() -> None:
    pos = _params(layout=RotorLayout.PLUS).rotor_positions
    np.testing.assert_array_equal(pos, [[0.2, 0, 0], [0, 0.2, 0], [-0.2, 0, 0], [0, -0.2, 0]])


def test_arrays_are_read_only() -> None:
    p = QuadrotorParams.table_v()
    with pytest.raises(ValueError):
        p.inertia[0, 0] = 1.0
    with pytest.raises(ValueError):
        p.spin_directions[0] = -1.0


@pytest.mark.parametrize(
    "field",
    ["mass", "arm_length", "motor_time_constant", "max_rotor_speed", "k_f", "k_t"],
)
@pytest.mark.parametrize("bad", [0.0, -1.0, math.nan, math.inf])
def test_non_positive_or_non_finite_scalar_is_refused_naming_the_field(
    field: str, bad: float
) -> None:
    with pytest.raises(ConfigError, match=rf"quadrotor\.{field}") as info:
        _params(**{field: bad})
    assert info.value.field == f"quadrotor.{field}"


def test_non_symmetric_inertia_is_refused() -> None:
    J = np.diag([0.02, 0.02, 0.03])
    J[0, 1] = 0.001
    with pytest.raises(ConfigError, match=r"quadrotor\.inertia.*symmetric"):
        _params(inertia=J)


def test_indefinite_inertia_is_refused() -> None:
    with pytest.raises(ConfigError, match=r"quadrotor\.inertia.*positive definite"):
        _params(inertia=np.diag([0.02, -0.02, 0.03]))


def test_inertia_violating_the_triangle_inequality_is_refused() -> None:
    with pytest.raises(ConfigError, match=r"quadrotor\.inertia.*J1 \+ J2 >= J3"):
        _params(inertia=np.diag([0.01, 0.01, 0.03]))


def test_inertia_of_wrong_shape_is_refused() -> None:
    with pytest.raises(ConfigError, match=r"quadrotor\.inertia.*3x3"):
        _params(inertia=np.ones(3))


def test_max_thrust_below_weight_is_refused() -> None:
    # 4 k_f w^2 < m g  <=>  w < 279.9 rad/s
    with pytest.raises(ConfigError, match=r"quadrotor\.max_rotor_speed.*below the weight"):
        _params(max_rotor_speed=250.0)


def test_spins_that_cannot_cancel_are_refused() -> None:
    with pytest.raises(ConfigError, match=r"quadrotor\.spin_directions.*two rotors"):
        _params(spin_directions=np.array([1.0, 1.0, 1.0, -1.0]))


def test_spins_not_shared_by_opposite_rotors_are_refused() -> None:
    with pytest.raises(ConfigError, match=r"quadrotor\.spin_directions.*opposite"):
        _params(spin_directions=np.array([1.0, 1.0, -1.0, -1.0]))


def test_spins_that_are_not_signs_are_refused() -> None:
    with pytest.raises(ConfigError, match=r"quadrotor\.spin_directions.*signs"):
        _params(spin_directions=np.array([0.5, -0.5, 0.5, -0.5]))


def test_layout_must_be_the_enum() -> None:
    with pytest.raises(ConfigError, match=r"quadrotor\.layout"):
        _params(layout="x")


def test_equal_parameters_compare_and_hash_equal() -> None:
    a, b = QuadrotorParams.table_v(), QuadrotorParams.table_v()
    assert a == b
    assert hash(a) == hash(b)
    assert a != _params(mass=1.1)
