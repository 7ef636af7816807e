"""A synthetic city written as a scenario beside its obstacles file reads back as that city."""

from __future__ import annotations

from pathlib import Path

import numpy as np

from waypoint_mpc.guidance.avoidance import AvoidanceMode
from waypoint_mpc.scenarios.city_files import (
    OBSTACLES_FILE,
    city_scenario_text,
    write_city_scenario,
)
from waypoint_mpc.scenarios.loading import load_scenario
from waypoint_mpc.world.city_worlds import city_world


def test_a_written_city_loads_with_the_same_buildings_volume_and_mission(tmp_path: Path) -> None:
    city = city_world(300, 30, seed=3)
    path = write_city_scenario(tmp_path, city, name="town")
    assert path == tmp_path / "city.yaml" and (tmp_path / OBSTACLES_FILE).is_file()
    scenario = load_scenario(str(path))
    loaded = scenario.build_obstacles()
    assert scenario.name == "town" and len(loaded) == len(city.obstacles) > 300
    assert [p.name for p in loaded] == [p.name for p in city.obstacles]
    for mine, theirs in zip(loaded, city.obstacles, strict=True):
        np.testing.assert_array_equal(mine.vertices, theirs.vertices)
    np.testing.assert_array_equal(scenario.mission.waypoints, city.waypoints)
    assert list(scenario.environment.max) == list(city.environment.upper)
    # a relative obstacles_file is the scenario folder's: the loaded path is absolute
    assert scenario.obstacles_file == str(tmp_path / OBSTACLES_FILE)


def test_the_city_text_without_obstacles_names_no_file() -> None:
    text = city_scenario_text(
        city_world(0), avoidance=AvoidanceMode.FACE, speed=2.0, obstacles_file=None
    )
    assert "obstacles_file" not in text
    assert "avoidance: face" in text and "speed: 2," in text
