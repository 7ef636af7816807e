"""Replanning on the map as it grows (``map.replan``, docs/unknown.md §4): a wall the
vehicle does not know stands across its only leg; the controller alone stalls in front of
it, the replanned route goes round it. Also the "near the route" rule by hand."""

from __future__ import annotations

import itertools
from pathlib import Path

import numpy as np
import pytest

from waypoint_mpc.evaluation.runs import run_scenario
from waypoint_mpc.mapping.replanning import polyline_distances
from waypoint_mpc.scenarios.loading import load_scenario

UNSEEN_WALL_YAML = """\
name: unseen-wall
plant: point-mass
mission:
  speed: 3.0
  detection_radius: 0.5
  waypoints: [[0, 0, 1.5], [20, 0, 1.5]]
environment: {min: [-2, -12, 0], max: [22, 12, 6]}
obstacles:
  - name: wall
    box: {min: [10, -7, 0], max: [11, 7, 6]}
sensors:
  range: {preset: velodyne-vlp16, max_range_m: 30}
map: {mode: unknown, replan: %s}
simulation: {max_time: 30}
"""


def test_polyline_distances_by_hand() -> None:
    line = np.array([[0.0, 0.0, 0.0], [4.0, 0.0, 0.0], [4.0, 4.0, 0.0]])
    points = np.array([[2.0, 1.0, 0.0], [5.0, 2.0, 0.0], [-3.0, 4.0, 0.0], [4.0, 6.0, 2.0]])
    # Beside the first leg, beside the second, beyond the start (5 m to it), beyond the end.
    expected = [1.0, 1.0, 5.0, np.hypot(2.0, 2.0)]
    np.testing.assert_allclose(polyline_distances(points, line), expected, rtol=1e-12)


@pytest.mark.parametrize("replan", [True, False])
def test_an_unseen_wall_across_the_leg_is_flown_round(tmp_path: Path, replan: bool) -> None:
    path = tmp_path / "wall.yaml"
    path.write_text(UNSEEN_WALL_YAML % str(replan).lower())
    outcome = run_scenario(load_scenario(str(path)))
    s = outcome.summary
    assert not s.collided
    replans = s.to_dict()["map"]["replans"]
    if not replan:  # the control case: the controller alone stalls before the wall
        assert s.waypoints_reached == 1 and not replans
        assert float(outcome.result.positions[:, 0].max()) < 10.0
        return
    assert s.passed, s.verdict
    assert s.waypoints_reached == 2 and s.waypoints_total == 2  # the user's, not via-points
    assert any(r["outcome"] == "replanned" and r["via_points"] >= 1 for r in replans)
    times = [r["t_s"] for r in replans]
    assert all(b - a >= 1.0 - 1e-9 for a, b in itertools.pairwise(times))  # the rate limit
    assert all(r["planning_time_s"] > 0 for r in replans)
    # A flight that goes its way never stalls: every replan is the map's (docs/unknown.md §4).
    assert all(r["trigger"] == "map-change" for r in replans)
    # The route flown went round the wall's end (|y| beyond 7 m) while crossing x = 10.5.
    p = outcome.result.path_positions
    crossing = np.abs(p[:, 0] - 10.5) < 0.5
    assert crossing.any() and float(np.abs(p[crossing, 1]).min()) > 7.0


def test_a_replanned_route_that_drops_the_rows_flown_refused(tmp_path: Path) -> None:
    from waypoint_mpc.errors import ConfigError
    from waypoint_mpc.guidance.mission import Mission

    path = tmp_path / "wall.yaml"
    path.write_text(UNSEEN_WALL_YAML % "true")
    controller = load_scenario(str(path)).build_controller()
    # Past the first waypoint the target is row 2: a route of two rows would drop it.
    controller._progress = type(controller.progress)(target=2)
    short = Mission(np.array([[0.0, 0.0, 1.5], [20.0, 0.0, 1.5]]), 3.0, 0.5)
    with pytest.raises(ConfigError, match=r"mission\.waypoints.*keeps the rows flown"):
        controller.replace_mission(short)
    timed = Mission(
        np.array([[0.0, 0.0, 1.5], [20.0, 0.0, 1.5]]), 3.0, 0.5, holds=np.array([0.0, 2.0])
    )
    with pytest.raises(ConfigError, match=r"mission.*timed mission is not replanned"):
        controller.replace_mission(timed)
