"""The random world generator: deterministic per seed, and every promise of its docstring."""

from __future__ import annotations

import numpy as np
import pytest
from scipy.optimize import minimize_scalar

from waypoint_mpc.errors import ConfigError
from waypoint_mpc.world.polytope import Polytope
from waypoint_mpc.world.random_worlds import random_world


def _leg_distance(a: np.ndarray, b: np.ndarray, obstacle: Polytope) -> float:
    """Independent: the exact point distance is convex along the leg; bounded scalar search."""
    at = lambda t: obstacle.distance(a + t * (b - a))  # noqa: E731
    res = minimize_scalar(at, bounds=(0.0, 1.0), method="bounded", options={"xatol": 1e-10})
    return min(at(0.0), at(1.0), float(res.fun))


def test_same_seed_same_mission_bit_for_bit() -> None:
    first, second = random_world(3), random_world(3)
    assert first.waypoints.tobytes() == second.waypoints.tobytes()
    assert [p.name for p in first.obstacles] == [p.name for p in second.obstacles]
    for p, q in zip(first.obstacles, second.obstacles, strict=True):
        assert p.normals.tobytes() == q.normals.tobytes()
        assert p.offsets.tobytes() == q.offsets.tobytes()
    assert random_world(4).waypoints.tobytes() != first.waypoints.tobytes()


def test_the_world_does_not_depend_on_the_leg_class() -> None:
    crossing = random_world(5, leg_class="crossing")
    anything = random_world(5, leg_class="any")
    for p, q in zip(crossing.obstacles, anything.obstacles, strict=True):
        assert p.vertices.tobytes() == q.vertices.tobytes()


@pytest.mark.parametrize("seed", range(6))
def test_waypoints_are_in_free_space_with_the_margin(seed: int) -> None:
    mission = random_world(seed, leg_class="any")
    env = mission.environment
    q = mission.waypoints.shape[0]
    assert 3 <= q <= 7
    assert 3 <= len(mission.obstacles) <= 15
    assert np.all(mission.waypoints >= env.lower + 1.5) and np.all(
        mission.waypoints <= env.upper - 1.5
    )
    for w in mission.waypoints:
        assert min(p.distance(w) for p in mission.obstacles) >= 1.5
    legs = np.linalg.norm(np.diff(mission.waypoints, axis=0), axis=1)
    assert np.all(legs >= 0.2 * 60.0)
    for p in mission.obstacles:
        assert p.vertices[:, 2].min() >= -1e-9 and p.vertices[:, 2].max() <= 0.95 * 30.0 + 1e-9


@pytest.mark.parametrize("seed", range(6))
def test_crossing_missions_cross_and_say_which_legs_do(seed: int) -> None:
    mission = random_world(seed, leg_class="crossing")
    assert mission.crossing_legs
    for i in range(mission.waypoints.shape[0] - 1):
        a, b = mission.waypoints[i], mission.waypoints[i + 1]
        crosses = any(float(p.segment_overlap(a, b)[0]) > 0.0 for p in mission.obstacles)
        assert crosses == (i in mission.crossing_legs)


@pytest.mark.parametrize("seed", range(4))
def test_clear_missions_keep_a_metre_from_every_obstacle(seed: int) -> None:
    mission = random_world(seed, leg_class="clear", n_obstacles=(3, 8))
    assert not mission.crossing_legs
    for a, b in zip(mission.waypoints[:-1], mission.waypoints[1:], strict=True):
        for p in mission.obstacles:
            assert _leg_distance(a, b, p) >= 1.0 - 1e-9


def test_every_kind_is_drawn_and_named() -> None:
    names = [p.name for seed in range(4) for p in random_world(seed, leg_class="any").obstacles]
    for kind in ("box", "hull", "rotated_box"):
        assert any(name.startswith(kind + "-") for name in names)
    boxes = random_world(0, kinds=("box",), leg_class="any").obstacles
    assert all(p.box_bounds is not None for p in boxes)


def test_an_impossible_class_is_a_clear_error() -> None:
    with pytest.raises(ConfigError, match="no waypoint set met the class"):
        random_world(0, n_obstacles=(15, 15), leg_class="clear", n_waypoints=(7, 7), max_tries=2)
    with pytest.raises(ConfigError, match="kinds"):
        random_world(0, kinds=("sphere",))  # type: ignore[arg-type]
