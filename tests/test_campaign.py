"""Random-mission campaigns: the scenario of a random world is that world exactly; missions
and their draws depend on the seed only; the table counts what happened; and the mission
that once stalled behind an obstacle (seed 76) now flies clean on both plants."""

from __future__ import annotations

import numpy as np
import pytest

from waypoint_mpc.experiments.campaign import (
    CampaignSettings,
    MissionRow,
    campaign_table,
    fly_campaign,
    fly_mission,
    mission_scenario,
)
from waypoint_mpc.world.random_worlds import random_world


def test_the_scenario_of_a_random_world_holds_that_world_exactly() -> None:
    mission = random_world(3, leg_class="crossing")
    scenario = mission_scenario(
        mission,
        plant="point-mass",
        speed=2.5,
        perception_radius=1.5,
        wind=(0.1, -0.2, 0.0),
        avoidance="separating",
        planning=True,
    )
    np.testing.assert_array_equal(scenario.build_mission().waypoints, mission.waypoints)
    for built, drawn in zip(scenario.build_obstacles(), mission.obstacles, strict=True):
        assert built.name == drawn.name
        np.testing.assert_allclose(
            built.normals, drawn.normals / np.linalg.norm(drawn.normals, axis=1, keepdims=True)
        )
    assert scenario.planning.enabled and scenario.controller.avoidance.value == "separating"
    assert scenario.disturbance.force == (0.1, -0.2, 0.0)


@pytest.mark.slow
@pytest.mark.usefixtures("reused_cluster")  # 2 workers: the session's cluster
def test_a_campaign_is_the_same_whatever_the_workers() -> None:
    settings = CampaignSettings(missions=2, plants=("point-mass",))
    serial = fly_campaign(settings, workers=1)
    parallel = fly_campaign(settings, workers=2)
    assert [(r.leg_class, r.seed) for r in serial] == [
        ("clear", 0),
        ("clear", 1),
        ("crossing", 0),
        ("crossing", 1),
    ]
    strip = [(r.verdict, r.speed_mps, r.waypoints_reached, r.max_penetration_m) for r in serial]
    assert strip == [
        (r.verdict, r.speed_mps, r.waypoints_reached, r.max_penetration_m) for r in parallel
    ]


def test_the_table_counts_each_outcome() -> None:
    def row(verdict: str, **flags: bool) -> MissionRow:
        return MissionRow(
            "crossing", "point-mass", 0, 5, 4, 1, 3.0, 1.0, 0.1, verdict,
            verdict == "complete", flags.get("collided", False), 4, flags.get("stalled", False),
            False, 0.0, 0.25 if flags.get("collided") else 0.0, None, 1.05, 0, 0, 2, 0.01, "",
        )  # fmt: skip

    rows = [row("complete"), row("collided", collided=True), row("waypoints-missed", stalled=True)]
    table = campaign_table(rows)
    line = next(x for x in table.splitlines() if x.startswith("| crossing"))
    assert line.startswith("| crossing | point-mass | 3 | 1 (33.3 %) | 1 (33.3 %) | 1 (33.3 %)")
    assert "| 0.250 | 1.05 |" in line


@pytest.mark.slow
@pytest.mark.parametrize("plant", ["point-mass", "quadrotor"])
def test_the_mission_that_stalled_behind_an_obstacle_now_flies_clean(plant: str) -> None:
    """Seed 76: pushed off the route beside a rotated box, the vehicle found its next
    target behind the box and rested in front of it for 150 s; heading back to the leg's
    start (avoidance.reference_aim) takes it round."""
    row = fly_mission(CampaignSettings(), "crossing", plant, 76)
    assert row.passed, row.verdict
    assert not row.collided and not row.stalled and row.via_points > 0
