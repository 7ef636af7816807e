"""The controller in a city: the compiled step asks the obstacles' grid, and must see exactly
what its readable twin sees by scanning every obstacle; obstacles far from the flight must
not change a single command."""

from __future__ import annotations

import itertools

import numpy as np
import pytest

from waypoint_mpc.guidance.constraints import ThrustBox
from waypoint_mpc.guidance.controller import ControllerConfig, GuidanceController
from waypoint_mpc.guidance.mission import Mission
from waypoint_mpc.world.city_worlds import city_world
from waypoint_mpc.world.obstacle_set import ObstacleSet

WAYPOINTS = np.array([[20.0, 20.0, 8.0], [110.0, 60.0, 8.0], [170.0, 160.0, 12.0]])


LEGS = np.vstack(
    [np.linspace(a, b, int(np.linalg.norm(b - a) / 0.1)) for a, b in itertools.pairwise(WAYPOINTS)]
)
"""The legs, sampled every 0.1 m."""


def _street_city() -> ObstacleSet:
    """A dense city with the legs cleared to streets: buildings within 1.5 m of a leg
    are removed, so the flight passes close to many of them."""
    city = city_world(900, 90, seed=4, size=(200.0, 200.0, 30.0), waypoints=WAYPOINTS)
    keep = [p for p in city.obstacles if p.min_distance(LEGS)[0] > 1.5]
    return ObstacleSet.from_polytopes(keep)


CITY = city_world(0, seed=0, size=(200.0, 200.0, 30.0), waypoints=WAYPOINTS)  # the volume
OBSTACLES = _street_city()


def _controller(mode: str, obstacles: ObstacleSet, beta: float = 3.0) -> GuidanceController:
    config = ControllerConfig(
        avoidance=mode,  # type: ignore[arg-type]
        environment=CITY.environment,
        thrust=ThrustBox(np.array([-3.0, -3.0, 4.0]), np.array([3.0, 3.0, 19.81])),
        perception_radius=beta,
        mass=1.0,
    )
    return GuidanceController(config, Mission(WAYPOINTS, 3.0, 1.0), obstacles)


def _fly(ctl: GuidanceController, steps: int, twin: bool) -> tuple[np.ndarray, set[int]]:
    """Commands (steps, 3) of a model flight; at each step (``twin``) the compiled step's
    perceived obstacles must equal its readable twin's. Returns the commands and every
    obstacle perceived."""
    T = ctl.config.period
    x = np.concatenate([WAYPOINTS[0], np.zeros(3)])
    ctl.reset(x[:3], x[3:])
    commands = np.zeros((steps, 3))
    seen: set[int] = set()
    for k in range(steps):
        p, v = x[:3].copy(), x[3:].copy()
        if twin and ctl.config.avoidance.value == "face":
            _, faces, _, _ = ctl._prepare(p, x.copy())
        elif twin:
            expected = ctl._prepare_avoiding(p, x.copy())
        out = ctl.step(p, v)
        d = out.diagnostics
        if ctl.config.avoidance.value == "face":
            perceived = [c.obstacle for c in d.faces]
            if twin:
                assert perceived == [c.obstacle for c in faces]
                assert [c.face for c in d.faces] == [c.face for c in faces]
        else:
            n = ctl._n_perceived
            perceived = ctl._perceived_obstacles[:n].tolist()
            if twin:
                assert perceived == sorted(expected.distances)
                assert d.obstacles == expected.obstacles
        seen.update(perceived)
        a = out.command.acceleration
        commands[k] = a
        x = np.concatenate([p + v * T + 0.5 * a * T**2, v + a * T])
    return commands, seen


@pytest.mark.parametrize("mode", ["face", pytest.param("separating", marks=pytest.mark.slow)])
def test_the_indexed_step_perceives_what_a_scan_of_every_obstacle_perceives(mode: str) -> None:
    ctl = _controller(mode, OBSTACLES)
    _, seen = _fly(ctl, 700, twin=True)
    assert len(seen) >= 10  # it flew among buildings, boxes and turned ones alike
    assert any(OBSTACLES.is_box[i] for i in seen) and not all(OBSTACLES.is_box[i] for i in seen)


@pytest.mark.parametrize("mode", ["face", "separating"])
def test_obstacles_far_from_the_flight_change_no_command(mode: str) -> None:
    full, seen = _fly(_controller(mode, OBSTACLES), 900, twin=False)
    # Keep only the buildings within about 20 m of the legs: the rest are far away.
    near = np.unique(OBSTACLES.grid.near_boxes(LEGS - 20.0, LEGS + 20.0)[1])
    assert seen <= set(near.tolist()) and len(near) < len(OBSTACLES)
    subset = ObstacleSet.from_polytopes([OBSTACLES[int(k)] for k in near])
    alone, _ = _fly(_controller(mode, subset), 900, twin=False)
    np.testing.assert_array_equal(full, alone)
