"""The edge conversions of the served vehicle: ENU/FLU inside, NED/FRD on the wire, and
PX4's custom-mode numbers."""

from __future__ import annotations

import math

import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from waypoint_mpc.mavlink.codec import FlightMode
from waypoint_mpc.mavlink.telemetry import enu_to_ned, euler_ned, ned_to_enu


def test_enu_to_ned_swaps_east_and_north_and_flips_up() -> None:
    assert enu_to_ned(np.array([1.0, 2.0, 3.0])).tolist() == [2.0, 1.0, -3.0]
    assert ned_to_enu(enu_to_ned(np.array([1.0, 2.0, 3.0]))).tolist() == [1.0, 2.0, 3.0]


def _body_facing_north() -> Rotation:
    # FLU body to ENU: forward (x) north, left (y) west, up (z) up
    return Rotation.from_matrix(np.array([[0.0, -1.0, 0.0], [1.0, 0.0, 0.0], [0.0, 0.0, 1.0]]))


@pytest.mark.parametrize("angle_deg", [5.0, 30.0])
def test_a_nose_up_body_facing_north_has_positive_pitch_and_no_yaw(angle_deg: float) -> None:
    # nose up: forward turns towards up, a rotation of -angle about the body's left axis
    body = _body_facing_north() * Rotation.from_euler("y", -angle_deg, degrees=True)
    roll, pitch, yaw = euler_ned(body.as_matrix(), 0.0)
    assert math.degrees(pitch) == pytest.approx(angle_deg)
    assert roll == pytest.approx(0.0, abs=1e-12) and yaw == pytest.approx(0.0, abs=1e-12)


def test_a_right_wing_down_body_has_positive_roll() -> None:
    # the left wing (body y) up: a rotation of +angle about the forward axis
    body = _body_facing_north() * Rotation.from_euler("x", 20.0, degrees=True)
    roll, pitch, _ = euler_ned(body.as_matrix(), 0.0)
    assert math.degrees(roll) == pytest.approx(20.0) and pitch == pytest.approx(0.0, abs=1e-12)


def test_a_level_body_facing_east_has_yaw_90_degrees() -> None:
    assert math.degrees(euler_ned(np.eye(3), 0.0)[2]) == pytest.approx(90.0)
    # the point mass (no attitude) faces the mission heading: 0 deg ENU is east
    assert math.degrees(euler_ned(None, 0.0)[2]) == pytest.approx(90.0)
    assert math.degrees(euler_ned(None, 90.0)[2]) == pytest.approx(0.0)


def test_px4_custom_modes_are_main_and_sub_mode_in_their_bytes() -> None:
    # PX4's px4_custom_mode.h: AUTO = 4, MISSION = 4, LOITER = 3, RTL = 5; OFFBOARD = 6
    assert FlightMode.MISSION.custom_mode == 0x04040000
    assert FlightMode.HOLD.custom_mode == 0x03040000
    assert FlightMode.OFFBOARD.custom_mode == 0x00060000
    assert FlightMode.from_custom_mode(0x05040000) is FlightMode.RETURN
    assert FlightMode.from_px4(6, 0) is FlightMode.OFFBOARD and FlightMode.from_px4(9, 0) is None
