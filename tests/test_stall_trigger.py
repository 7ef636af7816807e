"""The stall trigger (``map.stall_replan``, docs/unknown.md §4, docs/method.md §14.1): the
progress watch by hand, its settings refused, and the deadlock under a floating box's edge
that it breaks."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from waypoint_mpc.evaluation.runs import run_scenario
from waypoint_mpc.mapping.stall_trigger import ProgressWatch, StallTrigger
from waypoint_mpc.scenarios.loading import load_scenario
from waypoint_mpc.scenarios.problems import ScenarioError
from waypoint_mpc.scenarios.routes import scenario_clearance

DEADLOCK = str(Path(__file__).parent / "data" / "box_edge_deadlock.yaml")


def test_the_watch_fires_after_the_time_without_a_fall_of_the_distance() -> None:
    watch = ProgressWatch(StallTrigger(after_s=5.0, progress_m=1.0))
    target, row = np.array([10.0, 0.0, 0.0]), 3

    def at(t: float, x: float, r: int = row) -> float:
        return watch.stalled_for(t, r, target, np.array([x, 0.0, 0.0]))

    assert at(0.0, 0.0) == 0.0  # starts: 10 m to beat
    assert at(4.5, 0.9) == 0.0  # 0.9 m nearer is no progress yet
    assert at(5.0, 0.95) == 5.0  # 5 s without a fall of more than 1 m: stalled
    watch.restart(5.0)  # after it fires
    assert at(5.5, 0.95) == 0.0  # the distance to beat is taken afresh
    assert at(6.0, 2.0) == 0.0  # 1.05 m nearer: progress, counted from 6 s
    assert at(10.9, 2.5) == 0.0
    assert at(11.0, 2.5) == pytest.approx(5.0)
    assert at(11.5, 2.5, r=4) == 0.0  # a new target restarts the watch
    moved = np.array([10.0, 0.5, 0.0])  # the same row, moved (a new route): restarts too
    assert watch.stalled_for(16.6, 4, moved, np.array([2.5, 0.0, 0.0])) == 0.0


@pytest.mark.parametrize(
    ("override", "field", "reason"),
    [
        ("map.stall_after_s=0", "map.stall_after_s", "greater than 0"),
        ("map.stall_progress_m=-1", "map.stall_progress_m", "greater than 0"),
        ("map.stall_replan=maybe", "map.stall_replan", "valid boolean"),
    ],
)
def test_bad_stall_settings_refused(override: str, field: str, reason: str) -> None:
    with pytest.raises(ScenarioError) as caught:
        load_scenario(DEADLOCK, [override])
    assert any(path == field and reason in why for path, _, why in caught.value.problems), (
        caught.value.problems
    )


@pytest.mark.parametrize("stall_replan", [False, True])
def test_the_deadlock_under_a_box_edge_is_broken_by_the_stall_trigger(stall_replan: bool) -> None:
    # Off: the control case, cut at 30 s (the deadlock starts at about 13 s).
    overrides = [f"map.stall_replan={str(stall_replan).lower()}"]
    if not stall_replan:
        overrides.append("simulation.max_time=30")
    scenario = load_scenario(DEADLOCK, overrides)
    s = run_scenario(scenario).summary
    replans = s.to_dict()["map"]["replans"]
    assert not s.collided
    stalls = [r for r in replans if r["trigger"] == "stall"]
    assert all(r["trigger"] in ("map-change", "stall") for r in replans)
    if not stall_replan:
        assert s.waypoints_reached == 2 and not stalls
        assert s.stall is not None and s.stall.duration_s > 15.0
        return
    assert s.passed, s.verdict_message
    assert s.waypoints_reached == 3
    assert stalls and all(r["stalled_s"] >= 5.0 for r in stalls)
    # The deadlock is broken by a route planned with the grown clearance (the stop and a
    # voxel more than the planner's, docs/method.md §14.1): the planner's own returned the
    # route flown, or one that did not help.
    assert replans[0]["trigger"] == "map-change"
    planner = scenario_clearance(scenario)
    grown = [r for r in stalls if r["outcome"] == "replanned" and r["clearance_m"] > planner + 0.5]
    assert grown, (planner, stalls)
