"""The braking rule for unknown space (``map.unknown_space: occupied_beyond_range``,
docs/method.md §14, docs/unknown.md §4): a corridor that ends in a wall the sensor cannot
see from the start (a depth camera with a 5 m range), flown at several speeds with the braking
rule alone (no replanning: the planner would lead the vehicle back out); the vehicle
halts before the wall every time, judged against the true world."""

from __future__ import annotations

from pathlib import Path

import pytest

from waypoint_mpc.evaluation.runs import run_scenario
from waypoint_mpc.mapping.frontier import stopping_distance
from waypoint_mpc.scenarios.loading import load_scenario

WALL_X = 20.0

DEAD_END_YAML = """\
name: dead-end
plant: point-mass
planning: {enabled: false}
mission:
  speed: %s
  detection_radius: 0.5
  waypoints: [[0, 0, 1.5], [30, 0, 1.5]]
environment: {min: [-2, -4, 0], max: [32, 4, 4]}
obstacles:
  - name: left
    box: {min: [-1, 2, 0], max: [30, 3, 4]}
  - name: right
    box: {min: [-1, -3, 0], max: [30, -2, 4]}
  - name: end
    box: {min: [20, -2, 0], max: [21, 2, 4]}
sensors:
  range: {preset: realsense-d435, columns: 48, rows: 32, max_range_m: 5}
map: {mode: unknown, unknown_space: occupied_beyond_range, replan: false}
simulation: {max_time: 12}
"""


def test_stopping_distance_closed_form() -> None:
    # 4 m/s for 0.3 s, then v^2 / (2 a) at 5 m/s^2: 1.2 + 1.6 m.
    assert stopping_distance(4.0, 5.0, 0.3) == pytest.approx(2.8, rel=1e-12)


@pytest.mark.parametrize("speed", [2.0, 4.0, 8.0])
def test_a_corridor_ending_in_an_unseen_wall_is_stopped_before(
    tmp_path: Path, speed: float
) -> None:
    path = tmp_path / "dead-end.yaml"
    path.write_text(DEAD_END_YAML % speed)
    outcome = run_scenario(load_scenario(str(path)))
    s = outcome.summary
    assert not s.collided
    positions, velocities = outcome.result.positions, outcome.result.velocities
    assert float(positions[:, 0].max()) < WALL_X  # never reached the wall's face
    # Held in front of it to the end (the frontier wall can keep it creeping to and fro
    # by a little as the map's scans move the wall): the last 3 s within 5 m of the wall.
    last = outcome.result.times >= outcome.result.times[-1] - 3.0
    assert float(positions[last, 0].min()) > WALL_X - 5.0, velocities[-1]
    m = s.to_dict()["map"]
    assert m["unknown_space"] == "occupied_beyond_range"
    # At 2 m/s the 5 m range covers the stop (0.4 + 0.4 m at the default pyramid, with the
    # margins); at 8 m/s it does not, and the frontier held the vehicle back.
    if speed >= 8.0:
        assert m["braking_for_unknown_s"] > 0 and m["frontier_updates"] >= 1


def test_without_the_rule_the_fast_flight_goes_through(tmp_path: Path) -> None:
    # The control case: the optimistic rule at 8 m/s sees the wall 5 m ahead, inside its
    # stopping distance with the scan's latency (8 m/s for 0.3 s, then 64 / (2 a)), and
    # flies into it: the corridor test above can fail.
    path = tmp_path / "dead-end.yaml"
    text = (DEAD_END_YAML % 8.0).replace("occupied_beyond_range", "free")
    path.write_text(text.replace("max_time: 12", "max_time: 5"))
    outcome = run_scenario(load_scenario(str(path)))
    assert outcome.summary.collided
