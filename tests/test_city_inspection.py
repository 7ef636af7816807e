"""The city-inspection built-in: a dense world whose legs cross buildings, flown through
the planner's route with the separating constraints, clean on both plants."""

from __future__ import annotations

import itertools

import pytest

from waypoint_mpc.evaluation.runs import run_scenario
from waypoint_mpc.scenarios.loading import load_scenario


def test_five_of_the_six_city_legs_cross_buildings() -> None:
    scenario = load_scenario("city-inspection")
    obstacles = scenario.build_obstacles()
    waypoints = scenario.build_mission().waypoints
    assert len(obstacles) == 25
    crossing = [
        any(o.segment_overlap(a, b)[0] > 0.0 for o in obstacles)
        for a, b in itertools.pairwise(waypoints)
    ]
    assert crossing == [True, True, False, True, True, True]


@pytest.mark.slow
@pytest.mark.parametrize("plant", ["point-mass", "quadrotor"])
def test_the_city_mission_flies_clean_through_its_planned_route(plant: str) -> None:
    outcome = run_scenario(load_scenario("city-inspection", [f"plant={plant}"]))
    s = outcome.summary
    assert s.passed, s.verdict_message
    assert s.planning is not None and s.planning.via_points >= 5
    assert s.min_clearance_m is not None and s.min_clearance_m > 0.5
    assert s.softened_steps == 0
