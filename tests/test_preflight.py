"""Pre-flight checks: for every code one scenario that triggers it and a close one that does
not, with the offending item named; the braking check against its closed form (numbers
worked out by hand below); the built-ins; and that every problem is reported at once,
also where the mission or the controller cannot be built."""

from __future__ import annotations

import json
import math
from dataclasses import dataclass
from typing import Any

import numpy as np
import pytest

from waypoint_mpc.errors import ConfigError
from waypoint_mpc.evaluation.preflight import (
    CheckCode,
    CheckReport,
    Finding,
    Severity,
    braking_deceleration,
    check_scenario,
)
from waypoint_mpc.scenarios.loading import apply_override, builtin_names, load_scenario
from waypoint_mpc.scenarios.problems import ScenarioError
from waypoint_mpc.scenarios.schema import Scenario

# A point-mass mission flown at 1 m/s: leg 0->1 heads along +x straight at the wall's face
# x = 10 and stops 1 m before it; leg 1->2 runs along +y, parallel to that face. The
# thrust box is the study's, so the acceleration box is x, y in [-1, 1], z in [-7.81, 10]
# m/s^2 (mass 1 kg, g = 9.81). Face margin 0.05 m, perception radius 1 m, lambda 0.5 m.
# The study's face rule without planning: the checks of legs and faces are about it.
BASE: dict[str, Any] = {
    "name": "base",
    "plant": "point-mass",
    "planning": {"enabled": False},
    "controller": {
        "avoidance": "face",
        "perception_radius": 1.0,
        "obstacle_margin": 0.05,
        "thrust": {"min": [-1.0, -1.0, 2.0], "max": [1.0, 1.0, 19.81]},
    },
    "mission": {
        "speed": 1.0,
        "detection_radius": 0.5,
        "waypoints": [[0, 0, 1], [9, 0, 1], [9, 6, 1]],
    },
    "environment": {"min": [-5, -5, -5], "max": [20, 20, 20]},
    "obstacles": [{"name": "wall", "box": {"min": [10, -1, 0], "max": [12, 1, 2]}}],
}
WALL = "obstacles.0 (wall)"


def scenario(*overrides: str) -> Scenario:
    data = BASE
    for assignment in overrides:
        data = apply_override(data, assignment)
    return Scenario.model_validate(data)  # schema only: what check_scenario is given


def check(*overrides: str) -> CheckReport:
    return check_scenario(scenario(*overrides))


def found(report: CheckReport, code: CheckCode) -> list[Finding]:
    return [f for f in report.findings if f.code is code]


def test_the_base_scenario_is_clean() -> None:
    report = check()
    assert report.findings == ()
    assert report.ok


# --- one trigger and one close non-trigger per code ----------------------------------------


@dataclass(frozen=True)
class Case:
    code: CheckCode
    severity: Severity
    item: str
    trigger: tuple[str, ...]
    similar: tuple[str, ...]  # close to the trigger, without the problem


CASES = [
    Case(
        CheckCode.INVALID_VALUE,
        Severity.ERROR,
        "mission.speed",
        ("mission.speed=-1",),
        ("mission.speed=0.5",),
    ),
    Case(
        CheckCode.INVALID_VALUE,
        Severity.ERROR,
        "obstacles.0.box.max",
        ("obstacles.0.box.max=[12, 1, 0]",),  # flat: no interior
        ("obstacles.0.box.max=[12, 1, 0.5]",),
    ),
    Case(
        CheckCode.WAYPOINT_DUPLICATE,
        Severity.ERROR,
        "mission.waypoints.2",
        ("mission.waypoints=[[0, 0, 1], [9, 0, 1], [9, 0, 1], [9, 6, 1]]",),
        ("mission.waypoints=[[0, 0, 1], [9, 0, 1], [9, 0, 2], [9, 6, 1]]",),
    ),
    Case(
        CheckCode.WAYPOINT_OUTSIDE_ENVIRONMENT,
        Severity.ERROR,
        "mission.waypoints.2",
        ("mission.waypoints.2=[9, 20.5, 1]",),
        ("mission.waypoints.2=[9, 20, 1]",),  # on the environment's boundary: inside
    ),
    Case(
        CheckCode.WAYPOINT_OUTSIDE_ENVIRONMENT,
        Severity.ERROR,
        "mission.waypoints.0",
        ("mission.waypoints.0=[-6, 0, 1]",),  # the start
        ("mission.waypoints.0=[-4, 0, 1]",),
    ),
    Case(
        CheckCode.WAYPOINT_IN_OBSTACLE,
        Severity.ERROR,
        "mission.waypoints.1",
        ("mission.waypoints.1=[10.5, 0, 1]",),
        ("mission.waypoints.1=[9.5, 0, 1]",),
    ),
    Case(
        CheckCode.WAYPOINT_IN_OBSTACLE,
        Severity.ERROR,
        "mission.waypoints.1",
        ("mission.waypoints.1=[10, 0, 1]",),  # on the face: contact
        ("mission.waypoints.1=[9.99, 0, 1]",),
    ),
    Case(
        CheckCode.LEG_CROSSES_OBSTACLE,
        Severity.ERROR,
        f"leg 0->1, {WALL}",
        ("mission.waypoints=[[0, 0, 1], [14, 0, 1], [14, 6, 1]]",),
        ("mission.waypoints=[[0, 0, 3], [14, 0, 3], [14, 6, 3]]",),  # 1 m over the top
    ),
    Case(
        CheckCode.HOVER_INFEASIBLE,
        Severity.ERROR,
        "controller.thrust",
        ("controller.thrust.min=[-1, -1, 10]",),  # F_min,z > m g = 9.81 N
        ("controller.thrust.min=[-1, -1, 9.81]",),  # exactly m g: hover is at the bound
    ),
    Case(
        CheckCode.HOVER_INFEASIBLE,
        Severity.ERROR,
        "controller.thrust",
        ("vehicle.mass=2.1",),  # m g = 20.6 N > F_max,z = 19.81 N
        ("vehicle.mass=2.0",),  # 19.62 N
    ),
    Case(
        CheckCode.HOVER_INFEASIBLE,
        Severity.ERROR,
        "controller.thrust",
        ("controller.thrust.min=[0.2, -1, 2]",),  # the x range excludes 0
        ("controller.thrust.min=[0, -1, 2]",),
    ),
    Case(
        CheckCode.DISTURBANCE_UNCOMPENSABLE,
        Severity.ERROR,
        "disturbance.force",
        ("disturbance.force=[0, 1.2, 0]",),  # cancelling needs -1.2 N, F_min,y = -1 N
        ("disturbance.force=[0, 1.0, 0]",),
    ),
    Case(
        CheckCode.DISTURBANCE_UNCOMPENSABLE,
        Severity.ERROR,
        "disturbance.force",
        ("disturbance.force=[0, 0, -10]",),  # needs 19.81 + 0.01 N upwards
        ("disturbance.force=[0, 0, -9.99]",),  # exactly F_max,z = 19.81 N
    ),
    Case(
        CheckCode.WAYPOINT_REPEATED,
        Severity.WARNING,
        "mission.waypoints.3",
        ("mission.waypoints=[[0, 0, 1], [9, 0, 1], [9, 6, 1], [0, 0, 1]]",),
        ("mission.waypoints=[[0, 0, 1], [9, 0, 1], [9, 6, 1], [0, 0, 1.5]]",),
    ),
    Case(
        CheckCode.LEG_SHORTER_THAN_DETECTION,
        Severity.WARNING,
        "leg 1->2",
        ("mission.waypoints=[[0, 0, 1], [9, 0, 1], [9, 0.4, 1], [9, 6, 1]]",),
        ("mission.waypoints=[[0, 0, 1], [9, 0, 1], [9, 0.6, 1], [9, 6, 1]]",),
    ),
    Case(
        # Leg 1->2 rounds the wall's corner (10, 1): waypoint 1 is outside the -x face only,
        # waypoint 2 outside the +y face only; the leg passes at y = 1.1 over x = 10.
        CheckCode.NO_EXTERIOR_FACE,
        Severity.WARNING,
        f"leg 1->2, {WALL}",
        ("mission.waypoints.2=[11, 2.2, 1]",),
        ("mission.waypoints.2=[9.9, 2.2, 1]",),  # both outside the -x face
    ),
    Case(
        CheckCode.BRAKING_DISTANCE,
        Severity.WARNING,
        f"leg 0->1, {WALL}",
        ("mission.speed=3",),
        ("mission.speed=1",),
    ),
    Case(
        # Separating mode, 0.95 N along leg 1->2 (+y): 0.05 m/s^2 left to stop from 2 m/s
        # takes 40 m; the leg is 6 m and the box's face 14 m beyond waypoint 2.
        CheckCode.BRAKING_WIND,
        Severity.WARNING,
        "mission.waypoints.2",
        ("controller.avoidance=separating", "disturbance.force=[0, 0.95, 0]", "mission.speed=2"),
        ("controller.avoidance=separating", "disturbance.force=[0, 0.8, 0]", "mission.speed=2"),
    ),
    Case(
        CheckCode.WIND_AUTHORITY,
        Severity.WARNING,
        "wind",
        ("wind={mean: [1, 0, 0], turbulence: {intensity: light}}",),
        ("wind={mean: [1, 0, 0]}",),
    ),
    Case(
        CheckCode.ESTIMATOR_WITHOUT_SENSORS,
        Severity.ERROR,
        "controller.estimator",
        ("controller.estimator=kalman",),
        ("controller.estimator=kalman", "sensors.preset=px4-defaults"),
    ),
    Case(
        CheckCode.SENSORS_UNREAD,
        Severity.WARNING,
        "sensors",
        ("sensors.preset=px4-defaults",),
        ("sensors.preset=px4-defaults", "controller.estimator=kalman"),
    ),
    Case(
        # A box on the first waypoint at t = 0 (docs/moving.md), then one that starts aside.
        CheckCode.MOVING_OBSTACLE_AT_START,
        Severity.ERROR,
        "moving_obstacles.0",
        (
            "moving_obstacles=[{shape: {box: {min: [-1, -1, -1], max: [1, 1, 1]}}, "
            "constant_velocity: {start: [0, 0, 1], velocity: [1, 0, 0]}}]",
        ),
        (
            "moving_obstacles=[{shape: {box: {min: [-1, -1, -1], max: [1, 1, 1]}}, "
            "constant_velocity: {start: [0, 3, 1], velocity: [1, 0, 0]}}]",
        ),
    ),
    Case(
        CheckCode.AVOIDANCE_OFF,
        Severity.WARNING,
        "controller.perception_radius",
        ("controller.perception_radius=0",),
        ("controller.perception_radius=0.1",),
    ),
    Case(
        CheckCode.OBSTACLE_OUTSIDE_ENVIRONMENT,
        Severity.WARNING,
        "obstacles.1 (far)",
        (
            "obstacles=[{box: {min: [10, -1, 0], max: [12, 1, 2]}}, "
            "{name: far, box: {min: [21, 0, 0], max: [22, 1, 1]}}]",
        ),
        (
            "obstacles=[{box: {min: [10, -1, 0], max: [12, 1, 2]}}, "
            "{name: far, box: {min: [19, 0, 0], max: [22, 1, 1]}}]",
        ),  # straddles the edge
    ),
    Case(
        # The environment is 25 m across: no route keeps 13 m from its walls.
        CheckCode.NO_ROUTE,
        Severity.ERROR,
        "environment",
        ("planning.enabled=true", "planning.clearance=13"),
        ("planning.enabled=true", "planning.clearance=1"),
    ),
    Case(
        # A corridor written for leg 0->1 that stops at x = 5, short of waypoint 1 (x = 9).
        CheckCode.NO_ROUTE,
        Severity.ERROR,
        "planning.route.corridors.0",
        (
            "planning.route={user_waypoints: [0, 1, 2], corridors: ["
            "{Theta: [[1, 0, 0]], theta: [5]}, {Theta: [[1, 0, 0]], theta: [9.5]}]}",
        ),
        (
            "planning.route={user_waypoints: [0, 1, 2], corridors: ["
            "{Theta: [[1, 0, 0]], theta: [9.5]}, {Theta: [[1, 0, 0]], theta: [9.5]}]}",
        ),
    ),
]


@pytest.mark.parametrize("case", CASES, ids=lambda c: f"{c.code.value}:{c.trigger[0]}")
def test_code_is_reported_for_its_item_and_not_for_a_close_scenario(case: Case) -> None:
    triggered = found(check(*case.trigger), case.code)
    assert [(f.item, f.severity) for f in triggered] == [(case.item, case.severity)]
    assert triggered[0].message  # says what is wrong
    assert found(check(*case.similar), case.code) == []


FLEET_CODES = {
    CheckCode.VEHICLE_NAME_REPEATED,
    CheckCode.VEHICLES_TOO_CLOSE,
    CheckCode.FLEET_INVALID,
}
"""A fleet's own codes (``check_fleet``): their triggers and close non-triggers are in
tests/test_fleet.py."""


def test_every_code_has_a_case() -> None:
    assert {c.code for c in CASES} == set(CheckCode) - FLEET_CODES


def test_with_planning_a_crossing_leg_is_routed_around_not_an_error() -> None:
    crossing = "mission.waypoints=[[0, 0, 1], [14, 0, 1], [14, 6, 1]]"
    assert found(check(crossing), CheckCode.LEG_CROSSES_OBSTACLE)
    planned = check(crossing, "planning.enabled=true")
    assert not found(planned, CheckCode.LEG_CROSSES_OBSTACLE)
    assert not found(planned, CheckCode.NO_ROUTE)
    assert planned.ok


def test_no_route_names_the_enclosed_waypoint_and_why() -> None:
    """Waypoint 1 sits in a closed room of four walls, a floor and a roof."""
    room = (
        "obstacles=["
        "{box: {min: [7, -2, 0], max: [8, 2, 4]}}, {box: {min: [10, -2, 0], max: [11, 2, 4]}},"
        "{box: {min: [7, -3, 0], max: [11, -2, 4]}}, {box: {min: [7, 2, 0], max: [11, 3, 4]}},"
        "{box: {min: [7, -3, -1], max: [11, 3, 0]}}, {box: {min: [7, -3, 4], max: [11, 3, 5]}}]"
    )
    report = check(room, "planning.enabled=true", "planning.clearance=0.3")
    [finding] = found(report, CheckCode.NO_ROUTE)
    assert finding.item == "mission.waypoints.1"
    assert "enclosed" in finding.message
    assert not report.ok


def test_corridor_mode_without_corridors_is_an_error_naming_the_field() -> None:
    report = check("controller.avoidance=corridor")
    [finding] = found(report, CheckCode.INVALID_VALUE)
    assert finding.item == "controller.avoidance"
    assert check("controller.avoidance=corridor", "planning.enabled=true").ok


def test_a_planned_route_must_list_its_user_waypoints_in_order() -> None:
    report = check("planning.route={user_waypoints: [0, 2, 1]}")
    assert [f.item for f in found(report, CheckCode.INVALID_VALUE)] == [
        "planning.route.user_waypoints"
    ]


def test_codes_have_stable_string_values() -> None:
    assert CheckCode("braking-distance") is CheckCode.BRAKING_DISTANCE
    assert {c.value for c in CheckCode} == {
        "invalid-value",
        "waypoint-duplicate",
        "waypoint-outside-environment",
        "waypoint-in-obstacle",
        "leg-crosses-obstacle",
        "hover-infeasible",
        "disturbance-uncompensable",
        "waypoint-repeated",
        "leg-shorter-than-detection",
        "no-exterior-face",
        "braking-distance",
        "braking-wind",
        "avoidance-off",
        "obstacle-outside-environment",
        "no-route",
        "wind-authority",
        "estimator-without-sensors",
        "sensors-unread",
        "vehicle-name-repeated",
        "vehicles-too-close",
        "fleet-invalid",
        "moving-obstacle-at-start",
    }


# --- details of single checks -----------------------------------------------------------


def test_crossing_length_is_exact() -> None:
    # y = 0, z = 1 runs through the wall from x = 10 to x = 12: 2 m of the 14 m leg.
    (finding,) = found(
        check("mission.waypoints=[[0, 0, 1], [14, 0, 1], [14, 6, 1]]"),
        CheckCode.LEG_CROSSES_OBSTACLE,
    )
    assert "for 2 m" in finding.message


def test_a_leg_past_a_corner_by_a_hair_does_not_cross() -> None:
    # Over x = 10 the leg is at y = 1.1 (0.1 m beside the corner): near, not crossing.
    report = check("mission.waypoints.2=[11, 2.2, 1]")
    assert found(report, CheckCode.LEG_CROSSES_OBSTACLE) == []
    # Through the corner's other side (y = 0.9 over x = 10) it crosses.
    report = check("mission.waypoints.2=[11, 1.8, 1]")
    assert [f.item for f in found(report, CheckCode.LEG_CROSSES_OBSTACLE)] == [f"leg 1->2, {WALL}"]


def test_a_leg_through_a_corner_edge_touches_and_prints_no_length() -> None:
    # (9, 0) -> (11, 2) at z = 1 meets the wall's vertical edge x = 10, y = 1 in one point.
    (finding,) = found(
        check("mission.waypoints=[[0, 0, 1], [9, 0, 1], [11, 2, 1], [11, 6, 1]]"),
        CheckCode.LEG_CROSSES_OBSTACLE,
    )
    assert finding.item == f"leg 1->2, {WALL}"
    assert "touches it" in finding.message and "crosses it for" not in finding.message


def test_a_crossing_leg_is_not_also_reported_for_its_faces() -> None:
    report = check("mission.waypoints=[[0, 0, 1], [14, 0, 1], [14, 6, 1]]", "mission.speed=3")
    on_leg = [f for f in report.findings if f.item == f"leg 0->1, {WALL}"]
    assert [f.code for f in on_leg] == [CheckCode.LEG_CROSSES_OBSTACLE]


def test_leg_along_a_face_counts_as_contact() -> None:
    # z = 2 is the wall's top face: the leg lies on it over x in [10, 12].
    report = check("mission.waypoints=[[0, 0, 2], [14, 0, 2], [14, 6, 2]]")
    assert [f.item for f in found(report, CheckCode.LEG_CROSSES_OBSTACLE)] == [f"leg 0->1, {WALL}"]


def test_near_means_within_beta_plus_lambda_of_the_leg() -> None:
    # Leg (7, 0) -> (11, 4.5) passes the corner (10, 1) at |3 * 4.5 - 1 * 4| / |(4, 4.5)|
    # = 9.5 / sqrt(36.25) = 1.578 m, beyond beta + lambda = 1.5 m and within 1.6 m.
    leg = "mission.waypoints=[[0, 0, 1], [7, 0, 1], [11, 4.5, 1]]"
    assert math.isclose(9.5 / math.sqrt(36.25), 1.5778641, rel_tol=1e-7)
    assert found(check(leg), CheckCode.NO_EXTERIOR_FACE) == []
    report = check(leg, "mission.detection_radius=0.6")
    assert [f.item for f in found(report, CheckCode.NO_EXTERIOR_FACE)] == [f"leg 1->2, {WALL}"]


def test_avoidance_off_skips_the_face_and_braking_checks() -> None:
    corner = "mission.waypoints.2=[11, 2.2, 1]"
    report = check(corner, "mission.speed=3", "controller.perception_radius=0")
    assert report.codes() == {CheckCode.AVOIDANCE_OFF}
    # ... and is not reported without obstacles.
    assert check("controller.perception_radius=0", "obstacles=[]").findings == ()


def test_repeated_waypoint_is_only_a_warning() -> None:
    report = check("mission.waypoints=[[0, 0, 1], [9, 0, 1], [9, 6, 1], [0, 0, 1]]")
    assert report.ok
    assert report.codes() == {CheckCode.WAYPOINT_REPEATED}


# --- braking distance: closed form --------------------------------------------------------
#
# Leg 0->1 heads along +x at v straight at the face x = 10 (outward normal -x). Braking
# along -x: u_x >= -1 m/s^2, so a = 1 m/s^2; with a tail wind F_d = 0.2 N along +x the
# plant's acceleration is u_x + 0.2, so a = 0.8 m/s^2. The warning fires when
#     v_c^2 / (2 a) > beta - margin - v_c T = 1 - 0.05 - 0.1 v_c,
# i.e. above the root of x^2 / (2a) + 0.1 x - 0.95 = 0:
#     a = 1:   v* = -0.1 + sqrt(0.01 + 1.9)            = 1.282027 m/s
#     a = 0.8: v* = 0.8 (-0.1 + sqrt(0.01 + 1.9 / 0.8)) = 1.155476 m/s
# With the default face margin T^2/8 max|u| = 0.01/8 sqrt(1 + 1 + 100) = 0.012624 m:
#     v* = -0.1 + sqrt(0.01 + 2 (1 - 0.012624)) = 1.308812 m/s.
# Leg at 60 deg from the normal: v_c = v cos 60 = v / 2, so v* doubles: 2.564055 m/s.


def braking(*overrides: str) -> list[Finding]:
    return found(check(*overrides), CheckCode.BRAKING_DISTANCE)


@pytest.mark.parametrize(
    ("overrides", "threshold"),
    [
        ((), 1.282027),
        (("disturbance.force=[0.2, 0, 0]",), 1.155476),
        (("controller.obstacle_margin=null",), 1.308812),
        (
            (
                f"mission.waypoints=[[{9 - 6 * 0.5}, {-6 * math.sqrt(3) / 2}, 1], "
                "[9, 0, 1], [9, 6, 1]]",
            ),
            2.564055,
        ),
    ],
    ids=["no-wind", "tail-wind", "default-margin", "oblique-60deg"],
)
def test_braking_warning_switches_at_the_closed_form_speed(
    overrides: tuple[str, ...], threshold: float
) -> None:
    below = braking(*overrides, f"mission.speed={threshold - 1e-3}")
    above = braking(*overrides, f"mission.speed={threshold + 1e-3}")
    assert below == []
    assert [f.item for f in above] == [f"leg 0->1, {WALL}"]
    # The fix it suggests is that speed.
    assert f"<= {threshold:.3g} m/s" in above[0].message


def test_braking_message_gives_distances() -> None:
    # v = 3: 3^2 / (2 * 1) = 4.5 m needed; 1 - 0.05 - 0.3 = 0.65 m available; beta needed
    # 4.5 + 0.3 + 0.05 = 4.85 m.
    (finding,) = braking("mission.speed=3")
    assert "takes 4.5 m" in finding.message
    assert "= 0.65 m remain" in finding.message
    assert ">= 4.85 m" in finding.message


def test_no_braking_warning_for_a_leg_parallel_to_the_face() -> None:
    # Leg 1->2 runs along the face x = 10 at 1 m: nothing to cancel, at any speed.
    report = check("mission.speed=20", "mission.waypoints.0=[9, -4, 1]")
    assert report.findings == ()


@pytest.mark.parametrize(
    ("normal", "wind", "expected"),
    [
        ([-1.0, 0.0, 0.0], [0.0, 0.0, 0.0], 1.0),
        ([-1.0, 0.0, 0.0], [0.2, 0.0, 0.0], 0.8),  # wind pushes towards the face
        ([1.0, 0.0, 0.0], [0.2, 0.0, 0.0], 1.2),  # wind helps
        ([0.0, 0.0, 1.0], [0.0, 0.0, 0.0], 10.0),  # braking a descent: 19.81 - 9.81
        ([0.0, 0.0, -1.0], [0.0, 0.0, 0.0], 7.81),  # braking a climb: 9.81 - 2
        # Diagonal: u = s (x + y)/sqrt 2 with |u_x|, |u_y| <= 1 gives s = sqrt 2.
        ([1 / math.sqrt(2), 1 / math.sqrt(2), 0.0], [0.0, 0.0, 0.0], math.sqrt(2)),
    ],
)
def test_braking_deceleration_closed_form(
    normal: list[float], wind: list[float], expected: float
) -> None:
    lower = np.array([-1.0, -1.0, 2.0 - 9.81])
    upper = np.array([1.0, 1.0, 19.81 - 9.81])
    got = braking_deceleration(lower, upper, np.array(normal), np.array(wind))
    assert got == pytest.approx(expected, rel=1e-12)


# --- everything at once, and never a crash ------------------------------------------------


def test_every_problem_is_reported_at_once() -> None:
    report = check(
        "mission.waypoints=[[0, 0, 1], [0, 0, 1], [11, 0, 1], [30, 0, 1], [9, 6, 1]]",
        "mission.detection_radius=-1",
        "controller.thrust.min=[-1, -1, 10]",
        "controller.horizon=5",  # < M = 20
        "obstacles.0.box.max=[12, 1, 2]",
        "controller.perception_radius=0.5",
    )
    assert {(f.code, f.item) for f in report.errors} >= {
        (CheckCode.INVALID_VALUE, "mission.detection_radius"),
        (CheckCode.INVALID_VALUE, "controller.control_horizon"),
        (CheckCode.WAYPOINT_DUPLICATE, "mission.waypoints.1"),
        (CheckCode.WAYPOINT_IN_OBSTACLE, "mission.waypoints.2"),
        (CheckCode.WAYPOINT_OUTSIDE_ENVIRONMENT, "mission.waypoints.3"),
        (CheckCode.LEG_CROSSES_OBSTACLE, f"leg 1->2, {WALL}"),
        (CheckCode.LEG_CROSSES_OBSTACLE, f"leg 2->3, {WALL}"),
        (CheckCode.HOVER_INFEASIBLE, "controller.thrust"),
    }
    # Each problem once: no field reported twice as invalid.
    invalid = [f.item for f in found(report, CheckCode.INVALID_VALUE)]
    assert len(invalid) == len(set(invalid))


def test_the_checker_reports_what_the_loader_refuses() -> None:
    # load_scenario builds the mission and the controller, and refuses both of these ...
    for overrides in (
        ["mission.waypoints=[[0, 0, 1], [9, 0, 1], [9, 0, 1]]"],
        ["controller.thrust.min=[-1, -1, 10]"],
    ):
        data = BASE
        for assignment in overrides:
            data = apply_override(data, assignment)
        with pytest.raises(ConfigError):
            Scenario.model_validate(data).validate_run()
        # ... which the checker reports as findings instead.
        assert not check(*overrides).ok


def test_fewer_than_two_waypoints_is_a_finding() -> None:
    report = check("mission.waypoints=[[0, 0, 1]]")
    assert [f.item for f in found(report, CheckCode.INVALID_VALUE)] == ["mission.waypoints"]


def test_report_lists_errors_first_and_converts_to_json() -> None:
    report = check("mission.speed=3", "mission.waypoints.2=[9, 25, 1]")
    assert [f.severity for f in report.findings] == [Severity.ERROR, Severity.WARNING]
    assert report.errors == report.findings[:1]
    assert report.warnings == report.findings[1:]
    assert not report.ok
    data = json.loads(json.dumps(report.to_dict()))
    assert data["ok"] is False
    assert (data["errors"], data["warnings"]) == (1, 1)
    assert data["findings"][0] == {
        "code": "waypoint-outside-environment",
        "severity": "error",
        "item": "mission.waypoints.2",
        "message": report.findings[0].message,
    }


def test_loading_without_building_keeps_domain_problems_and_refuses_schema_errors() -> None:
    loaded = load_scenario("thesis-a1", ["mission.waypoints.2=[8, 1, 5]"], build=False)
    assert loaded.mission.waypoints[2] == (8.0, 1.0, 5.0)
    assert CheckCode.WAYPOINT_DUPLICATE in check_scenario(loaded).codes()
    with pytest.raises(ScenarioError, match=r"mission\.sped"):
        load_scenario("thesis-a1", ["mission.sped=1"], build=False)
    with pytest.raises(ScenarioError, match=r"mission\.speed"):
        load_scenario("thesis-a1", ["mission.speed=fast"], build=False)


# --- the built-ins ----------------------------------------------------------------------------


@pytest.mark.parametrize("name", builtin_names())
def test_builtins_have_no_errors(name: str) -> None:
    assert check_scenario(load_scenario(name)).errors == ()


def test_builtin_findings_are_the_expected_ones() -> None:
    # A1's leg 1->2 heads along +y straight at the box's face y = 6 and ends 1 m before
    # it: at 3 m/s with 1 m/s^2 it needs 4.5 m, and 1 - 0.0126 - 0.3 = 0.687 m remain.
    a1 = check_scenario(load_scenario("thesis-a1"))
    assert [(f.code, f.item) for f in a1.findings] == [
        (CheckCode.BRAKING_DISTANCE, "leg 1->2, obstacles.0 (box)")
    ]
    assert "takes 4.5 m" in a1.findings[0].message
    assert "0.687 m" in a1.findings[0].message
    # A2 descends onto the roof at 3 m/s with 10 m/s^2 upwards: 0.45 m <= 0.687 m.
    assert check_scenario(load_scenario("thesis-a2")).findings == ()
    assert check_scenario(load_scenario("roof-inspection")).findings == ()
    # The city's legs all cross buildings; with planning they are routed, not errors.
    assert check_scenario(load_scenario("city-inspection")).findings == ()
    off = check_scenario(load_scenario("roof-inspection", ["controller.perception_radius=0"]))
    assert [(f.code, f.item) for f in off.findings] == [
        (CheckCode.AVOIDANCE_OFF, "controller.perception_radius")
    ]


def test_a2_fast_with_short_perception_warns_about_braking() -> None:
    # 5 m/s down onto the roof needs 25 / 20 = 1.25 m; beta = 0.1 m leaves less than 0
    # (the closed-loop test suite records this run softening against the roof).
    report = check_scenario(
        load_scenario("thesis-a2", ["mission.speed=5", "controller.perception_radius=0.1"])
    )
    assert [(f.code, f.item) for f in report.findings] == [
        (CheckCode.BRAKING_DISTANCE, "leg 1->2, obstacles.0 (box)")
    ]
    assert "takes 1.25 m" in report.findings[0].message


def test_leg_speeds_and_holds_of_the_wrong_length_are_findings() -> None:
    report = check("mission.leg_speeds=[1.0]", "mission.holds_s=[0, 1]")
    items = [f.item for f in found(report, CheckCode.INVALID_VALUE)]
    assert items == ["mission.leg_speeds"]  # the first problem of the timing fields
    assert check("mission.leg_speeds=[1.0, null]", "mission.holds_s=[0, 1, 0]").ok


# --- large worlds: only the obstacles near a waypoint or a leg are visited --------------------

FAR_ENVIRONMENT = {"min": [-5, -5, -5], "max": [400, 400, 30]}


def _far_obstacles(seed: int, x_min: float, boxes: int = 250, hulls: int = 30) -> list[Any]:
    """Boxes and hulls at x >= ``x_min``, inside FAR_ENVIRONMENT, one of them many grid
    cells wide: far from every leg of the missions below."""
    rng = np.random.default_rng(seed)
    out: list[Any] = []
    for k in range(boxes):
        lo = [rng.uniform(x_min, 380.0), rng.uniform(0.0, 380.0), 0.0]
        size = rng.uniform(1.0, 12.0, 3)
        out.append({"name": f"far-box-{k}", "box": {"min": lo, "max": (lo + size).tolist()}})
    for k in range(hulls):
        middle = [rng.uniform(x_min + 10.0, 380.0), rng.uniform(10.0, 380.0), 10.0]
        points = np.array(middle) + rng.normal(size=(8, 3)) * 3.0
        out.append({"name": f"far-hull-{k}", "vertices": points.tolist()})
    out.append({"name": "far-slab", "box": {"min": [x_min, 0, 0], "max": [395, 395, 0.5]}})
    return out


def _with_far_obstacles(data: dict[str, Any], x_min: float) -> tuple[Scenario, Scenario]:
    """``data`` in FAR_ENVIRONMENT without and with far obstacles appended."""
    near = {**data, "environment": FAR_ENVIRONMENT}
    far = {**near, "obstacles": [*data["obstacles"], *_far_obstacles(0, x_min)]}
    return Scenario.model_validate(near), Scenario.model_validate(far)


@pytest.mark.parametrize(
    "overrides",
    [
        ("mission.waypoints.1=[10.5, 0, 1]",),  # waypoint-in-obstacle
        ("mission.waypoints=[[0, 0, 1], [14, 0, 1], [14, 6, 1]]",),  # crossing
        ("mission.waypoints=[[0, 0, 2], [14, 0, 2], [14, 6, 2]]",),  # along a face
        ("mission.waypoints=[[0, 0, 1], [9, 0, 1], [11, 2, 1], [11, 6, 1]]",),  # a corner
        ("mission.waypoints.2=[11, 2.2, 1]",),  # no-exterior-face
        ("mission.speed=3",),  # braking-distance
        ("mission.waypoints.2=[11, 2.2, 1]", "controller.perception_radius=6"),
        ("obstacles.0.box.max=[12, 1, 0]",),  # cannot be built: invalid-value
    ],
)
def test_far_obstacles_change_no_finding(overrides: tuple[str, ...]) -> None:
    data = BASE
    for assignment in overrides:
        data = apply_override(data, assignment)
    near, far = _with_far_obstacles(data, x_min=40.0)
    findings = check_scenario(near).findings
    assert findings  # each case finds something about the wall
    assert check_scenario(far).findings == findings


def _random_scenario(seed: int, leg_class: str, beta: float) -> dict[str, Any]:
    from waypoint_mpc.world.random_worlds import random_world

    world = random_world(seed, n_obstacles=(5, 20), leg_class=leg_class)  # type: ignore[arg-type]
    obstacles: list[Any] = []
    for o in world.obstacles:
        if o.box_bounds is not None:
            lo, hi = o.box_bounds
            obstacles.append({"name": o.name, "box": {"min": lo.tolist(), "max": hi.tolist()}})
        else:
            obstacles.append({"name": o.name, "vertices": o.vertices.tolist()})
    return apply_override(
        {
            **BASE,
            "mission": {**BASE["mission"], "waypoints": world.waypoints.tolist(), "speed": 3},
            "obstacles": obstacles,
        },
        f"controller.perception_radius={beta}",
    )


def test_random_worlds_find_the_same_with_and_without_far_obstacles() -> None:
    """Boxes, rotated boxes and hulls in a 60 m world (crossing and other legs), then 280
    more obstacles beyond x = 100 m: every finding stays as it was."""
    codes: set[CheckCode] = set()
    for seed in range(6):
        for leg_class, beta in (("crossing", 1.0), ("any", 4.0)):
            near, far = _with_far_obstacles(_random_scenario(seed, leg_class, beta), 100.0)
            findings = check_scenario(near).findings
            assert check_scenario(far).findings == findings
            codes |= {f.code for f in findings}
    assert {CheckCode.LEG_CROSSES_OBSTACLE, CheckCode.NO_EXTERIOR_FACE} <= codes


def test_a_leg_across_an_obstacle_many_grid_cells_wide_crosses_it() -> None:
    data = apply_override(BASE, "mission.waypoints=[[0, 0, 1], [300, 200, 1], [300, 260, 1]]")
    _, far = _with_far_obstacles(data, x_min=40.0)
    crossed = {f.item for f in found(check_scenario(far), CheckCode.LEG_CROSSES_OBSTACLE)}
    slab = len(_far_obstacles(0, 40.0))  # the last, after the wall
    assert f"leg 0->1, obstacles.{slab} (far-slab)" not in crossed  # 0.5 m high, z = 1
    data = apply_override(data, "mission.waypoints.1=[300, 200, 0.25]")
    _, far = _with_far_obstacles(data, x_min=40.0)
    crossed = {f.item for f in found(check_scenario(far), CheckCode.LEG_CROSSES_OBSTACLE)}
    assert f"leg 0->1, obstacles.{slab} (far-slab)" in crossed
    assert f"leg 1->2, obstacles.{slab} (far-slab)" in crossed


def test_an_obstacle_that_cannot_be_built_keeps_the_others_labels() -> None:
    report = check(
        "obstacles=[{box: {min: [10, -1, 0], max: [12, 1, 0]}}, "
        "{name: wall, box: {min: [10, -1, 0], max: [12, 1, 2]}}]",
        "mission.waypoints=[[0, 0, 1], [14, 0, 1], [14, 6, 1]]",
    )
    assert [f.item for f in found(report, CheckCode.INVALID_VALUE)] == ["obstacles.0.box.max"]
    assert [f.item for f in found(report, CheckCode.LEG_CROSSES_OBSTACLE)] == [
        "leg 0->1, obstacles.1 (wall)"
    ]


def test_obstacles_of_an_obstacles_file_are_checked_and_labelled_by_their_entry(
    tmp_path: Any,
) -> None:
    """A YAML obstacles file after the inline wall: an unnamed box on leg 0->1 is labelled
    ``obstacles_file.0``, a post on leg 1->2 ``obstacles_file.1 (post)``."""
    path = tmp_path / "more.yaml"
    path.write_text(
        "- {box: {min: [4, -0.5, 0], max: [5, 0.5, 2]}}\n"
        "- {name: post, box: {min: [8.5, 3, 0], max: [9.5, 4, 2]}}\n"
    )
    crossings = ["leg 0->1, obstacles_file.0", "leg 1->2, obstacles_file.1 (post)"]
    data = {**BASE, "obstacles_file": str(path)}
    report = check_scenario(Scenario.model_validate(data))
    assert [f.item for f in found(report, CheckCode.LEG_CROSSES_OBSTACLE)] == crossings
    off = check_scenario(
        Scenario.model_validate(apply_override(data, "controller.perception_radius=0"))
    )
    assert "none of the 3 obstacle(s)" in found(off, CheckCode.AVOIDANCE_OFF)[0].message
    # With an inline obstacle that cannot be built, the file's are still checked.
    broken = apply_override(data, "obstacles.0.box.max=[12, 1, 0]")
    report = check_scenario(Scenario.model_validate(broken))
    assert [f.item for f in found(report, CheckCode.INVALID_VALUE)] == ["obstacles.0.box.max"]
    assert [f.item for f in found(report, CheckCode.LEG_CROSSES_OBSTACLE)] == crossings
