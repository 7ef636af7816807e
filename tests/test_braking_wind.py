"""Braking that knows the wind (docs/method.md §11.3): in the separating and corridor modes
the braking reference and the corner speeds plan with the braking box, the acceleration
box shifted by the scenario's steady disturbance; ``check`` warns (``braking-wind``) where
a stop waypoint leaves too little room to stop against it. The issue's wall case: a 100 m
world, 0.66 N of wind towards a wall, 3 m/s, the last waypoint 3.6 m from the wall."""

from __future__ import annotations

from typing import Any

import numpy as np
import pytest

from waypoint_mpc.evaluation.preflight import CheckCode, check_scenario
from waypoint_mpc.scenarios.loading import apply_override
from waypoint_mpc.scenarios.schema import Scenario

WALL_CASE: dict[str, Any] = {
    "name": "wind-towards-a-wall",
    "plant": "point-mass",
    "mission": {"speed": 3.0, "waypoints": [[10.0, 50.0, 10.0], [96.4, 50.0, 10.0]]},
    "environment": {"min": [0, 0, 0], "max": [100, 100, 20]},
    "disturbance": {"force": [0.66, 0.0, 0.0]},
    "simulation": {"max_time": 80},
    # The study's Table A box (1 m/s^2 sideways on 1 kg), which the hand-derived figures
    # below assume; the default tilt pyramid is in tests/test_thrust_pyramid.py.
    "controller": {"thrust": {"min": [-1, -1, 2], "max": [1, 1, 19.81]}},
}


def scenario(*overrides: str) -> Scenario:
    data = WALL_CASE
    for assignment in overrides:
        data = apply_override(data, assignment)
    return Scenario.model_validate(data)


def test_the_braking_box_is_the_acceleration_box_shifted_by_the_wind() -> None:
    config = scenario().build_controller_config()
    box, brake = config.acceleration_box, config.braking_box
    np.testing.assert_array_equal(brake.lower, box.lower + np.array([0.66, 0.0, 0.0]))
    np.testing.assert_array_equal(brake.upper, box.upper + np.array([0.66, 0.0, 0.0]))
    # Braking a motion along +x (with the wind) has 1 - 0.66 m/s^2 left; braking one along
    # -x (into the wind) gets 1 + 0.66.
    assert brake.authority(np.array([-1.0, 0.0, 0.0])) == pytest.approx(0.34)
    assert brake.authority(np.array([1.0, 0.0, 0.0])) == pytest.approx(1.66)
    # Without a disturbance it is the acceleration box itself: nothing else changes.
    still = scenario("disturbance.force=[0, 0, 0]").build_controller_config()
    assert still.braking_box.lower.tolist() == still.acceleration_box.lower.tolist()
    assert still.braking_box.upper.tolist() == still.acceleration_box.upper.tolist()


def test_the_controller_refuses_a_disturbance_that_is_not_three_numbers() -> None:
    from waypoint_mpc.errors import ConfigError
    from waypoint_mpc.guidance.controller import ControllerConfig

    base = scenario().build_controller_config()
    with pytest.raises(ConfigError, match=r"disturbance\.force"):
        ControllerConfig(base.environment, base.thrust, known_disturbance=(1.0, float("nan"), 0))


@pytest.mark.slow
def test_the_wall_case_completes_without_leaving_the_environment() -> None:
    from waypoint_mpc.evaluation.runs import run_scenario

    s = scenario()
    assert check_scenario(s).ok
    outcome = run_scenario(s)
    summary = outcome.summary
    assert summary.passed, summary.verdict_message
    assert float(outcome.result.positions[:, 0].max()) < 100.0


def test_check_warns_where_the_wind_leaves_too_little_room_to_stop() -> None:
    # 0.9 N towards the wall leaves 0.1 m/s^2: stopping from 3 m/s takes 45 m, and the
    # 20 m leg and the 3.6 m beyond the waypoint are 23.6 m.
    s = scenario("disturbance.force=[0.9, 0, 0]", "mission.waypoints.0=[76.4, 50, 10]")
    report = check_scenario(s)
    found = [f for f in report.findings if f.code is CheckCode.BRAKING_WIND]
    assert len(found) == 1
    finding = found[0]
    assert finding.item == "mission.waypoints.1"
    assert "takes 45 m" in finding.message and "the environment box lies 3.6 m" in finding.message
    # The advice is the speed that stops within the room: sqrt(2 * 0.1 * 23.6).
    assert f"<= {np.sqrt(2 * 0.1 * 23.6):.3g} m/s" in finding.message
    # An obstacle on the ray beyond the waypoint is what lies ahead when it is nearer.
    blocked = scenario(
        "disturbance.force=[0.9, 0, 0]",
        "mission.waypoints.0=[76.4, 50, 10]",
        "obstacles=[{name: post, box: {min: [98, 45, 0], max: [99, 55, 20]}}]",
    )
    messages = [
        f.message for f in check_scenario(blocked).findings if f.code is CheckCode.BRAKING_WIND
    ]
    assert len(messages) == 1 and "obstacles.0 (post) lies 1.6 m" in messages[0]


def test_face_mode_and_calm_air_have_no_wind_braking_finding() -> None:
    for overrides in (("controller.avoidance=face",), ("disturbance.force=[0, 0, 0]",)):
        s = scenario(
            "disturbance.force=[0.9, 0, 0]", "mission.waypoints.0=[76.4, 50, 10]", *overrides
        )
        assert CheckCode.BRAKING_WIND not in check_scenario(s).codes()


def corner_case(*overrides: str) -> Scenario:
    # A corner at waypoint 1 (not a stop: the mission turns to +y there), 6 m after the
    # start, with a post 3.6 m beyond it straight ahead and the wind blowing into the post.
    return scenario(
        "mission.waypoints=[[84, 50, 10], [90, 50, 10], [90, 80, 10]]",
        "obstacles=[{name: post, box: {min: [93.6, 45, 0], max: [95, 55, 20]}}]",
        *overrides,
    )


def test_check_warns_of_a_face_a_leg_heads_into_downwind_past_a_turn() -> None:
    # Hand-derived: leg 0->1 runs along +x into the post's face x = 93.6 (normal -x), 9.6 m
    # from the leg's start. 0.66 N on 1 kg leaves 1 - 0.66 = 0.34 m/s^2 along -x: cancelling
    # 3 m/s takes 9 / 0.68 = 13.2 m > 9.6 m. The speed that fits: sqrt(2 * 0.34 * 9.6).
    found = [f for f in check_scenario(corner_case()).findings if f.code is CheckCode.BRAKING_WIND]
    assert [f.item for f in found] == ["leg 0->1, obstacles.0 (post)"]
    message = found[0].message
    assert "normal [-1, 0, 0]" in message and "3.6 m beyond waypoint 1" in message
    assert "takes 13.2 m" in message and "9.6 m from the leg's start" in message
    assert f"<= {np.sqrt(2 * 0.34 * 9.6):.3g} m/s" in message
    # A turned leg closes on the face at v cos(30 deg), along the normal only: the leg
    # from (84, 50 - 6 tan 30, 10) reaches the face's plane 9.6 m along the normal, over
    # which cancelling (3 cos 30)^2 takes 6.75 / 0.68 = 9.93 m: still a warning; at
    # 2.9 m/s, 6.31 / 0.68 = 9.28 m fits.
    turned = "mission.waypoints.0=[84, 46.5359, 10]"
    found = [
        f for f in check_scenario(corner_case(turned)).findings if f.code is CheckCode.BRAKING_WIND
    ]
    assert len(found) == 1 and "takes 9.93 m" in found[0].message
    assert (
        CheckCode.BRAKING_WIND
        not in check_scenario(corner_case(turned, "mission.speed=2.9")).codes()
    )
    # A face of the environment box counts too: the wall x = 100 lies 3.6 m beyond a turn
    # 6.4 m from the start, 10 m in all < 13.2 m.
    walled = scenario("mission.waypoints=[[90, 50, 10], [96.4, 50, 10], [96.4, 80, 10]]")
    found = [f for f in check_scenario(walled).findings if f.code is CheckCode.BRAKING_WIND]
    assert [f.item for f in found] == ["leg 0->1, environment"]
    assert "a face of the environment box (normal [-1, 0, 0])" in found[0].message
    assert "10 m from the leg's start" in found[0].message


def test_no_face_warning_where_the_wind_does_not_push_into_it_or_leaves_enough() -> None:
    # 0.5 N leaves 0.5 m/s^2: 9 m <= 9.6 m. The wind away from the post (or across the
    # leg) only helps. Waypoint 1 with a hold is a stop: the stop check alone speaks.
    for overrides in (
        ("disturbance.force=[0.5, 0, 0]",),
        ("disturbance.force=[-0.66, 0, 0]",),
        ("disturbance.force=[0, 0.66, 0]",),
    ):
        assert CheckCode.BRAKING_WIND not in check_scenario(corner_case(*overrides)).codes()
    held = check_scenario(corner_case("mission.holds_s=[0, 2, 0]")).findings
    assert [f.item for f in held if f.code is CheckCode.BRAKING_WIND] == ["mission.waypoints.1"]
