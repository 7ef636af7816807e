"""From a scenario to the route flown: planning on, off, or planned earlier; the planned
scenario file flies exactly the route it was written with; run_scenario plans first and
reports the route; a planner failure flies nothing."""

from __future__ import annotations

from typing import Any

import numpy as np
import pytest

from waypoint_mpc.errors import ConfigError
from waypoint_mpc.evaluation.runs import run_scenario
from waypoint_mpc.planning import NoRouteError, default_clearance, plan_route
from waypoint_mpc.scenarios.loading import apply_override, load_scenario
from waypoint_mpc.scenarios.routes import (
    flight_plan,
    planned_scenario,
    scenario_clearance,
)
from waypoint_mpc.scenarios.schema import Scenario

# A wall straight across the leg 0->1 (it reaches the ground and stops at z = 4).
CROSSING: dict[str, Any] = {
    "name": "crossing",
    "plant": "point-mass",
    "mission": {"speed": 2.0, "detection_radius": 0.5, "waypoints": [[0, 0, 2], [12, 0, 2]]},
    "environment": {"min": [-5, -8, 0], "max": [17, 8, 10]},
    "obstacles": [{"name": "wall", "box": {"min": [5, -3, 0], "max": [6, 3, 4]}}],
    "simulation": {"max_time": 40},
}


def scenario(*overrides: str) -> Scenario:
    data = CROSSING
    for assignment in overrides:
        data = apply_override(data, assignment)
    return Scenario.model_validate(data)


def test_planning_is_on_by_default_and_goes_around_the_wall() -> None:
    s = scenario()
    assert s.planning.enabled and s.controller.avoidance.value == "separating"
    plan = flight_plan(s)
    assert plan.planned and plan.via_points >= 1
    assert plan.user_index.tolist() == [0, len(plan.waypoints) - 1]
    # The same route as the planner gives for these inputs (and its corridors, one per leg).
    route = plan_route(
        np.array(CROSSING["mission"]["waypoints"], float),
        s.build_obstacles(),
        s.build_controller_config().environment,
        scenario_clearance(s),
    )
    np.testing.assert_array_equal(plan.waypoints, route.waypoints)
    assert len(plan.corridors) == len(plan.waypoints) - 1


def test_planning_off_flies_the_waypoints_as_given() -> None:
    plan = flight_plan(scenario("planning.enabled=false"))
    assert not plan.planned and plan.via_points == 0 and plan.corridors == ()
    np.testing.assert_array_equal(plan.waypoints, CROSSING["mission"]["waypoints"])


def test_the_builtins_fly_the_study_unplanned_with_the_face_rule() -> None:
    for name in ("thesis-a1", "thesis-a2", "roof-inspection"):
        s = load_scenario(name)
        assert not s.planning.enabled
        assert s.controller.avoidance.value == "face"
        assert not flight_plan(s).planned


TABLE_A = "controller.thrust={min: [-1, -1, 2], max: [1, 1, 19.81]}"
"""The study's box, +-1 N sideways."""


def test_the_default_clearance_is_the_braking_rule_with_the_wind_taken_off() -> None:
    """Thrust box +-1 N on 1 kg: a_lat = 1 m/s^2; a 0.3 N wind leaves 0.7 m/s^2. The default
    tilt pyramid (35 deg) at hover: k g = tan(35 deg) / sqrt(2) x 9.81 = 4.857 m/s^2."""
    assert scenario_clearance(scenario(TABLE_A)) == pytest.approx(default_clearance(2.0, 1.0, 0.1))
    windy = scenario(TABLE_A, "disturbance.force=[0.3, 0, 0]")
    assert scenario_clearance(windy) == pytest.approx(default_clearance(2.0, 0.7, 0.1))
    assert scenario_clearance(scenario("planning.clearance=0.8")) == 0.8
    assert scenario_clearance(scenario()) == pytest.approx(default_clearance(2.0, 4.857, 0.1), 1e-3)


def test_a_planned_scenario_flies_exactly_its_route_and_corridors() -> None:
    s = scenario("controller.avoidance=corridor")
    plan = flight_plan(s)
    written = planned_scenario(s, plan)
    again = Scenario.model_validate_json(written.model_dump_json())
    assert not again.planning.enabled and again.planning.route is not None
    replay = flight_plan(again)
    np.testing.assert_allclose(replay.waypoints, plan.waypoints, rtol=0, atol=1e-12)
    assert replay.user_index.tolist() == plan.user_index.tolist()
    for mine, theirs in zip(replay.corridors, plan.corridors, strict=True):
        np.testing.assert_allclose(mine.A, theirs.A, atol=1e-12)
        np.testing.assert_allclose(mine.b, theirs.b, atol=1e-12)
    assert replay.clearance_m == plan.clearance_m
    # And through YAML, as `waypoint-mpc plan --out` writes it.
    assert load_scenario_text(written.to_yaml()).planning.route is not None


def load_scenario_text(text: str) -> Scenario:
    import yaml

    return Scenario.model_validate(yaml.safe_load(text))


def test_a_route_given_with_planning_on_is_refused() -> None:
    with pytest.raises(ValueError, match=r"planning\.enabled: false"):
        scenario("planning.route={user_waypoints: [0, 1]}")


def test_corridor_mode_without_corridors_cannot_build_a_controller() -> None:
    s = scenario("controller.avoidance=corridor", "planning.enabled=false")
    with pytest.raises(ConfigError, match=r"controller\.avoidance"):
        flight_plan(s).build_controller(s)


def test_run_scenario_plans_first_and_reports_the_route() -> None:
    outcome = run_scenario(scenario())
    s = outcome.summary
    assert s.planning is not None
    assert s.planning.via_points == outcome.plan.via_points >= 1
    assert s.planning.user_waypoints == outcome.plan.user_index.tolist()
    assert len(s.planning.planned_waypoints) == len(outcome.mission.waypoints)
    # Waypoints and legs count the user's two waypoints, not the via-points.
    assert (s.waypoints_reached, s.waypoints_total) == (2, 2)
    assert len(s.legs) == 1
    assert s.passed and not s.collided
    assert s.to_dict()["planning"]["via_points"] == s.planning.via_points


def test_an_unplanned_run_has_no_planning_report() -> None:
    outcome = run_scenario(scenario("planning.enabled=false", "mission.waypoints.1=[12, 6, 6]"))
    assert outcome.summary.planning is None
    assert outcome.summary.to_dict()["planning"] is None


def test_no_route_raises_before_anything_flies() -> None:
    with pytest.raises(NoRouteError) as caught:
        run_scenario(scenario("planning.clearance=12"))
    assert caught.value.item == "environment"


def test_the_default_clearance_is_sized_for_the_fastest_leg() -> None:
    fast = scenario(TABLE_A, "mission.leg_speeds=[4.0]")
    assert scenario_clearance(fast) == pytest.approx(default_clearance(4.0, 1.0, 0.1))
    slow = scenario(TABLE_A, "mission.leg_speeds=[1.0]")
    assert scenario_clearance(slow) == pytest.approx(default_clearance(2.0, 1.0, 0.1))


def test_the_pre_flight_check_hands_its_plan_to_the_flight() -> None:
    """run flies the route check planned (not a second planning of the same route)."""
    from waypoint_mpc.evaluation.preflight import check_scenario

    s = scenario()
    report = check_scenario(s)
    assert report.ok and report.plan is not None
    np.testing.assert_array_equal(report.plan.waypoints, flight_plan(s).waypoints)
    assert check_scenario(scenario("planning.enabled=false")).plan is None
    assert check_scenario(scenario("planning.clearance=12")).plan is None  # no route
