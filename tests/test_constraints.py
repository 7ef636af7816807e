"""Environment, thrust and acceleration boxes: the docs/method.md §8 envelope by hand, the prism
inside the tilt cone and magnitude shell, u = F/m + g [4.19], and every refusal."""

from __future__ import annotations

import itertools
import math

import numpy as np
import pytest

from waypoint_mpc.errors import ConfigError
from waypoint_mpc.guidance.constraints import AccelerationBox, ThrustBox
from waypoint_mpc.world.environment import EnvironmentBox

PHI_MAX = math.radians(35.0)
F_LO, F_HI = 2.0, 20.0
TABLE_MIN, TABLE_MAX = [-1.0, -1.0, 2.0], [1.0, 1.0, 19.81]
"""The rounded box of SCENARIOS.md Table A [N]."""


def _corners(box: ThrustBox) -> np.ndarray:
    return np.array(list(itertools.product(*zip(box.lower, box.upper, strict=True))))


# --- the envelope of docs/method.md §8 ---------------------------------------------------------


def test_envelope_box_matches_method_section_8_by_hand() -> None:
    box = ThrustBox.from_envelope(PHI_MAX, F_LO, F_HI)
    # tan 35 deg = 0.7002075382; F_lo tan = 1.4004150764; / sqrt 2 = 0.9902429970;
    # sqrt(20^2 - 1.4004150764^2) = sqrt(398.0388376) = 19.9509107.
    half = F_LO * math.tan(PHI_MAX) / math.sqrt(2.0)
    top = math.sqrt(F_HI**2 - (F_LO * math.tan(PHI_MAX)) ** 2)
    assert half == pytest.approx(0.9902429970, abs=1e-9)
    assert top == pytest.approx(19.9509107, abs=1e-6)
    np.testing.assert_allclose(box.lower, [-half, -half, F_LO], rtol=1e-15)
    np.testing.assert_allclose(box.upper, [half, half, top], rtol=1e-15)


def test_rounded_table_box_is_close_to_the_exact_envelope() -> None:
    exact = ThrustBox.from_envelope(PHI_MAX, F_LO, F_HI)
    table = ThrustBox(TABLE_MIN, TABLE_MAX)
    # Horizontal bounds: the table's +-1 N rounds +-0.990 N up by less than 0.01 N, so its
    # corners tilt slightly past the limit (atan(sqrt(2) / 2) = 35.26 deg).
    np.testing.assert_allclose(table.lower[:2], exact.lower[:2], atol=0.01)
    np.testing.assert_allclose(table.upper[:2], exact.upper[:2], atol=0.01)
    assert np.all(np.abs(table.upper[:2]) > exact.upper[:2])
    corner = np.array([1.0, 1.0, 2.0])
    assert math.degrees(math.atan2(math.hypot(*corner[:2]), corner[2])) == pytest.approx(
        35.264, abs=1e-3
    )
    # Vertical bounds: F_lo exactly; the top 19.81 N is 0.14 N under the exact 19.95 N
    # (conservative). It makes u_max,z = 19.81 / 1 - 9.81 = 10 m/s^2 for the 1 kg vehicle.
    assert table.lower[2] == exact.lower[2] == F_LO
    assert 0.13 < exact.upper[2] - table.upper[2] < 0.15


@pytest.mark.parametrize(
    ("phi_deg", "f_lo", "f_hi"),
    [(35.0, 2.0, 20.0), (10.0, 1.0, 5.0), (60.0, 3.0, 50.0), (80.0, 0.5, 30.0)],
)
def test_envelope_prism_lies_in_the_tilt_cone_and_the_magnitude_shell(
    phi_deg: float, f_lo: float, f_hi: float
) -> None:
    phi = math.radians(phi_deg)
    box = ThrustBox.from_envelope(phi, f_lo, f_hi)
    corners = _corners(box)
    tilt = np.arctan2(np.hypot(corners[:, 0], corners[:, 1]), corners[:, 2])
    magnitude = np.linalg.norm(corners, axis=1)
    assert np.all(tilt <= phi + 1e-12)
    assert np.all(magnitude <= f_hi * (1 + 1e-12))
    # Inscribed, not just inside: bottom corners touch the cone, top corners the sphere.
    bottom = corners[:, 2] == box.lower[2]
    np.testing.assert_allclose(tilt[bottom], phi, rtol=1e-12)
    np.testing.assert_allclose(magnitude[~bottom], f_hi, rtol=1e-12)
    # The lower magnitude bound is not convex: check the whole prism by sampling.
    rng = np.random.default_rng(0)
    samples = rng.uniform(box.lower, box.upper, size=(2000, 3))
    assert np.all(np.linalg.norm(samples, axis=1) >= f_lo)
    assert np.all(np.arctan2(np.hypot(samples[:, 0], samples[:, 1]), samples[:, 2]) <= phi)


@pytest.mark.parametrize(
    ("args", "field"),
    [
        ((0.0, F_LO, F_HI), "controller.thrust.max_tilt"),
        ((-0.1, F_LO, F_HI), "controller.thrust.max_tilt"),
        ((math.pi / 2, F_LO, F_HI), "controller.thrust.max_tilt"),
        ((math.nan, F_LO, F_HI), "controller.thrust.max_tilt"),
        ((PHI_MAX, 0.0, F_HI), "controller.thrust.min_thrust"),
        ((PHI_MAX, -1.0, F_HI), "controller.thrust.min_thrust"),
        ((PHI_MAX, math.inf, F_HI), "controller.thrust.min_thrust"),
        ((PHI_MAX, F_LO, 2.4), "controller.thrust.max_thrust"),  # F_lo / cos 35 = 2.4415
        ((PHI_MAX, F_LO, F_LO / math.cos(PHI_MAX)), "controller.thrust.max_thrust"),
        ((PHI_MAX, F_LO, math.nan), "controller.thrust.max_thrust"),
    ],
)
def test_from_envelope_refuses_bad_limits_and_names_the_field(
    args: tuple[float, float, float], field: str
) -> None:
    with pytest.raises(ConfigError) as info:
        ThrustBox.from_envelope(*args)
    assert info.value.field == field


def test_from_envelope_says_the_smallest_admissible_max_thrust() -> None:
    with pytest.raises(ConfigError, match=r"F_lo / cos\(phi_max\) = 2\.442 N"):
        ThrustBox.from_envelope(PHI_MAX, F_LO, 2.4)


# --- acceleration box [4.19] -----------------------------------------------------------


def test_acceleration_box_of_the_table_box_by_hand() -> None:
    accel = ThrustBox(TABLE_MIN, TABLE_MAX).acceleration_box(mass=1.0)
    np.testing.assert_allclose(accel.lower, [-1.0, -1.0, 2.0 - 9.81], atol=1e-15)
    np.testing.assert_allclose(accel.upper, [1.0, 1.0, 10.0], atol=1e-14)


def test_acceleration_box_divides_by_mass_and_adds_gravity() -> None:
    box = ThrustBox([-3.0, -2.0, 5.0], [3.0, 4.0, 40.0])
    accel = box.acceleration_box(mass=2.5, gravity=9.0)
    np.testing.assert_allclose(accel.lower, [-1.2, -0.8, 2.0 - 9.0], rtol=1e-15)
    np.testing.assert_allclose(accel.upper, [1.2, 1.6, 16.0 - 9.0], rtol=1e-15)
    # Hover (u = 0) is inside, as the controller needs.
    assert np.all(accel.lower <= 0.0) and np.all(accel.upper >= 0.0)


def test_acceleration_box_accepts_hover_exactly_on_the_bound() -> None:
    accel = ThrustBox([-1.0, -1.0, 2.0], [1.0, 1.0, 9.81]).acceleration_box(mass=1.0)
    assert accel.upper[2] == 0.0


@pytest.mark.parametrize(
    ("lower", "upper"),
    [
        ([-1.0, -1.0, 2.0], [1.0, 1.0, 9.0]),  # cannot lift m g = 9.81 N
        ([-1.0, -1.0, 10.0], [1.0, 1.0, 20.0]),  # cannot thrust as little as m g
        ([0.5, -1.0, 2.0], [1.0, 1.0, 20.0]),  # no zero horizontal thrust
        ([-1.0, -1.0, 2.0], [1.0, -0.5, 20.0]),
    ],
)
def test_acceleration_box_refuses_a_box_that_cannot_hold_hover(
    lower: list[float], upper: list[float]
) -> None:
    with pytest.raises(ConfigError, match=r"cannot hold hover.*\[0, 0, 9\.81\] N") as info:
        ThrustBox(lower, upper).acceleration_box(mass=1.0)
    assert info.value.field == "controller.thrust"


@pytest.mark.parametrize("mass", [0.0, -1.0, math.nan, math.inf])
def test_acceleration_box_refuses_a_bad_mass(mass: float) -> None:
    with pytest.raises(ConfigError, match=r"> 0 \[kg\]") as info:
        ThrustBox(TABLE_MIN, TABLE_MAX).acceleration_box(mass=mass)
    assert info.value.field == "vehicle.mass"


def test_acceleration_box_clips_componentwise() -> None:
    accel = AccelerationBox(lower=[-1.0, -1.0, -7.81], upper=[1.0, 1.0, 10.0])
    np.testing.assert_array_equal(accel.clip(np.array([5.0, -0.5, -20.0])), [1.0, -0.5, -7.81])


# --- environment and thrust box refusals -----------------------------------------------


def test_environment_box_contains_its_boundary() -> None:
    env = EnvironmentBox([-5, -5, -5], [50, 50, 50])
    assert env.contains([0.0, 0.0, 0.0])
    assert env.contains([50.0, -5.0, 10.0])
    assert not env.contains([50.01, 0.0, 0.0])
    assert not env.contains([0.0, 0.0, -5.01])
    assert env.lower.dtype == np.float64
    with pytest.raises(ValueError, match="read-only"):
        env.lower[0] = 0.0


@pytest.mark.parametrize(
    ("cls", "field"), [(EnvironmentBox, "environment"), (ThrustBox, "controller.thrust")]
)
@pytest.mark.parametrize(
    ("lower", "upper", "match", "suffix"),
    [
        ([0, 0, 0], [1, 1, 1, 1], "3-vectors", ""),
        ([0, 0], [1, 1, 1], "3-vectors", ""),
        ([[0, 0], [0]], [1, 1, 1], "3-vectors", ""),  # ragged
        ([0, math.nan, 0], [1, 1, 1], "finite", ""),
        ([0, 0, 0], [1, 1, math.inf], "finite", ""),
        ([0, 0, 0], [1, 0, 1], "must exceed min .* on y", ".max"),
        ([0, 0, 2], [1, 1, 1], "must exceed min .* on z", ".max"),
    ],
)
def test_boxes_refuse_bad_corners_and_name_the_field(
    cls: type, field: str, lower: object, upper: object, match: str, suffix: str
) -> None:
    with pytest.raises(ConfigError, match=match) as info:
        cls(lower, upper)
    assert info.value.field == field + suffix


def test_authority_is_the_longest_step_along_a_direction_inside_the_box() -> None:
    box = AccelerationBox(np.array([-1.0, -2.0, -7.81]), np.array([1.0, 1.0, 10.0]))
    assert box.authority(np.array([1.0, 0.0, 0.0])) == 1.0
    assert box.authority(np.array([0.0, -1.0, 0.0])) == 2.0
    assert box.authority(np.array([0.0, 0.0, -1.0])) == 7.81
    diagonal = np.array([1.0, 1.0, 0.0]) / math.sqrt(2.0)  # the corner (1, 1, 0)
    assert box.authority(diagonal) == pytest.approx(math.sqrt(2.0))
    steep = np.array([1.0, 0.0, 20.0]) / math.hypot(1.0, 20.0)  # the top face z = 10 first
    assert box.authority(steep) == pytest.approx(10.0 * math.hypot(1.0, 20.0) / 20.0)
