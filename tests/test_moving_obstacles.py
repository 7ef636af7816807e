"""Moving obstacles end to end (docs/moving.md): the motions against closed forms, the
``moving_obstacles`` section's refusals (field + reason), a box crossing a leg avoided on
the point mass (checked against the box's exact swept geometry, computed here by the
clamp at each sample's time), an inescapable one reported as such, and no trace of the
feature in a scenario without it."""

from __future__ import annotations

import math
from typing import Any

import numpy as np
import pytest

from waypoint_mpc.evaluation.moving_report import moving_summary
from waypoint_mpc.evaluation.preflight import CheckCode, check_scenario
from waypoint_mpc.evaluation.runs import run_scenario
from waypoint_mpc.scenarios.loading import scenario_from_dict
from waypoint_mpc.scenarios.problems import ScenarioError
from waypoint_mpc.world.motion import (
    CircularOrbit,
    ConstantVelocity,
    MovingObstacle,
    PiecewiseLinear,
)
from waypoint_mpc.world.polytope import Polytope

HALF = 0.5
"""[m] the moving box's half extent."""


def _scenario(moving: list[dict[str, Any]], **extra: Any) -> dict[str, Any]:
    return {
        "name": "moving",
        "plant": "point-mass",
        "mission": {"waypoints": [[0, 0, 2], [16, 0, 2]], "speed": 2.0},
        "environment": {"min": [-5, -20, 0], "max": [25, 20, 8]},
        "moving_obstacles": moving,
        "simulation": {"max_time": 30.0},
        **extra,
    }


def _box() -> dict[str, Any]:
    return {"box": {"min": [-HALF, -HALF, -3.0], "max": [HALF, HALF, 3.0]}}


START, VELOCITY = np.array([8.0, -4.5, 2.0]), np.array([0.0, 1.0, 0.0])
CROSSING = {
    "shape": _box(),
    "constant_velocity": {"start": START.tolist(), "velocity": VELOCITY.tolist()},
}
"""Crosses the leg at x = 8 at half the reference speed, arriving as the vehicle does."""


def test_the_motions_match_their_closed_forms() -> None:
    orbit = CircularOrbit(np.array([1.0, 2.0, 3.0]), 2.0, -4.0, math.pi / 2)
    t = np.array([0.0, 1.0, 2.5])
    a = math.pi / 2 - 2 * math.pi * t / 4.0  # clockwise
    expected = np.c_[1 + 2 * np.cos(a), 2 + 2 * np.sin(a), np.full(3, 3.0)]
    np.testing.assert_allclose(orbit.translation(t), expected, atol=1e-12)
    h = 1e-6  # the velocity is the derivative of the translation
    numeric = (orbit.translation(t + h) - orbit.translation(t - h)) / (2 * h)
    np.testing.assert_allclose(orbit.velocity(t), numeric, atol=1e-6)
    path = PiecewiseLinear(np.array([0.0, 2.0, 3.0]), np.array([[0, 0, 0], [4, 0, 0], [4, 2, 0.0]]))
    np.testing.assert_allclose(
        path.translation([-1.0, 1.0, 2.5, 9.0]), [[0, 0, 0], [2, 0, 0], [4, 1, 0], [4, 2, 0]]
    )
    np.testing.assert_allclose(path.velocity([1.0, 2.5, 9.0]), [[2, 0, 0], [0, 2, 0], [0, 0, 0]])


@pytest.mark.parametrize(
    ("motion", "field", "reason"),
    [
        (
            {"path": {"times": [0, 2, 1], "points": [[0, 0, 0], [1, 0, 0], [2, 0, 0]]}},
            "moving_obstacles.0.path",
            "times.2: 1 s does not follow 2 s",
        ),
        (
            {"orbit": {"centre": [5, 5, 2], "radius": -1.0, "period_s": 4.0}},
            "moving_obstacles.0.orbit.radius",
            "greater than or equal to 0",
        ),
        (
            {"orbit": {"centre": [5, 5, 2], "radius": 1.0, "period_s": -4.0}},
            "moving_obstacles.0.orbit.period_s",
            "greater than 0",
        ),
        (
            {"orbit": {"centre": [5, 5, 2], "radius": 1.0, "period_s": 4.0}, "path": None},
            None,
            None,
        ),
    ],
)
def test_bad_motions_are_refused_with_field_and_reason(
    motion: dict[str, Any], field: str | None, reason: str | None
) -> None:
    data = _scenario([{"shape": _box(), **motion}])
    if field is None:  # a good one, for contrast
        scenario_from_dict(data)
        return
    with pytest.raises(ScenarioError) as caught:
        scenario_from_dict(data, build=False)
    (problem,) = caught.value.problems
    assert problem[0] == field and reason in problem[2]


def test_a_moving_obstacle_on_the_start_position_is_refused_by_check() -> None:
    on_start = {"shape": _box(), "constant_velocity": {"start": [0.2, 0, 2], "velocity": [1, 0, 0]}}
    scenario = scenario_from_dict(_scenario([CROSSING, on_start]), build=False)
    findings = [f for f in check_scenario(scenario).findings if f.severity.value == "error"]
    (finding,) = findings
    assert finding.code is CheckCode.MOVING_OBSTACLE_AT_START
    assert finding.item == "moving_obstacles.1" and "start position" in finding.message
    with pytest.raises(ScenarioError, match=r"moving_obstacles\.1"):
        scenario_from_dict(_scenario([CROSSING, on_start]))


def _exact_clearance(times: np.ndarray, points: np.ndarray, start: np.ndarray, v: np.ndarray):
    """The box's clamp distance at each sample's time (independent of ``world.motion``)."""
    centre = start + times[:, None] * v
    excess = np.maximum(np.abs(points - centre) - [HALF, HALF, 3.0], 0.0)
    return np.linalg.norm(excess, axis=1)


def test_a_box_crossing_the_leg_is_avoided_and_its_clearance_reported() -> None:
    outcome = run_scenario(scenario_from_dict(_scenario([CROSSING])))
    result, moving = outcome.result, outcome.summary.moving_obstacles
    exact = _exact_clearance(result.path_times, result.path_positions, START, VELOCITY)
    assert exact.min() > 0.0  # never inside, at any sample
    assert moving.min_clearance_m == pytest.approx(exact.min(), abs=1e-9)
    assert moving.collisions == 0 and outcome.summary.passed
    # A real encounter: the leg flown straight at the reference speed meets the box
    # (t in [4, 4.25] s), and the flown path passes within 1.5 m of it.
    t = np.linspace(0.0, 8.0, 8001)
    straight = np.c_[2.0 * t, np.zeros_like(t), np.full_like(t, 2.0)]
    assert _exact_clearance(t, straight, START, VELOCITY).min() == 0.0
    assert exact.min() < 1.5
    (report,) = moving.obstacles
    assert report.error_bound_m < 0.05 and report.min_clearance_m > report.error_bound_m
    assert "moving_obstacles" in outcome.summary.to_dict()


def test_an_obstacle_no_vehicle_could_escape_is_reported_so() -> None:
    """A block far wider and taller than the flight volume and thicker than its length,
    at 25 m/s head-on: it sweeps the whole free space, and the report says so."""
    block = {
        "shape": {"box": {"min": [-30, -1000, -1000], "max": [30, 1000, 1000]}},
        "constant_velocity": {"start": [120, 0, 2], "velocity": [-25, 0, 0]},
    }
    limits = {"max_time": 8.0, "environment_margin": 1000.0}  # fly on wherever it flees
    outcome = run_scenario(scenario_from_dict(_scenario([block], simulation=limits)))
    moving = outcome.summary.moving_obstacles
    assert moving.collisions == 1 and moving.could_not_escape == 1
    assert moving.escapable_collisions == 0
    assert outcome.summary.collided and "could not be escaped" in outcome.summary.verdict_message


def test_a_scenario_without_moving_obstacles_carries_no_trace_of_them() -> None:
    data = _scenario([])
    scenario = scenario_from_dict(data)
    assert "moving_obstacles" not in scenario.to_yaml()
    outcome = run_scenario(scenario.model_copy(update={"simulation": scenario.simulation}))
    assert "moving_obstacles" not in outcome.summary.to_dict()


def test_a_collision_a_vehicle_could_have_dodged_is_not_called_inescapable() -> None:
    """A vehicle hovering at the origin, struck by a 1 m box at 1 m/s seen from 10 s away:
    the report counts the collision, and any acceleration box of 1 m/s^2 leaves room."""
    shape = Polytope.from_box([-0.5, -0.5, -0.5], [0.5, 0.5, 0.5], name="box")
    box = MovingObstacle(shape, ConstantVelocity(np.array([10.0, 0, 0]), np.array([-1.0, 0, 0])))
    times = np.linspace(0.0, 12.0, 1201)
    still = np.zeros((times.shape[0], 3))
    figures = moving_summary(
        [box], times, still, still, 1.0, 2.0, 2.0,
        (np.full(3, -1.0), np.full(3, 1.0)), (np.full(3, -50.0), np.full(3, 50.0)),
    )  # fmt: skip
    (report,) = figures.obstacles
    assert report.collided and report.first_contact_s == pytest.approx(9.5, abs=0.011)
    assert not report.could_not_escape and figures.escapable_collisions == 1
    assert report.time_inside_s == pytest.approx(1.0, abs=0.02)  # 1 m at 1 m/s


def test_random_moving_obstacles_are_seeded_cross_the_legs_and_spare_the_start() -> None:
    from waypoint_mpc.world.random_moving import random_moving_obstacles
    from waypoint_mpc.world.random_worlds import random_world

    world = random_world(3)
    a = random_moving_obstacles(3, world.waypoints, world.environment, top_speed=1.5)
    b = random_moving_obstacles(3, world.waypoints, world.environment, top_speed=1.5)
    assert len(a) == 10
    t = np.linspace(0.0, 60.0, 61)
    for x, y in zip(a, b, strict=True):
        np.testing.assert_array_equal(x.motion.translation(t), y.motion.translation(t))
        assert x.motion.top_speed <= 1.5 + 1e-9
        assert x.distances([0.0], world.waypoints[:1])[0] >= 1.5


def test_the_pages_draw_the_moving_obstacle_where_it_is_at_each_frame() -> None:
    pytest.importorskip("plotly")
    from waypoint_mpc.reports.interactive import build_interactive_figure
    from waypoint_mpc.reports.run_figure import build_run_png

    scenario = scenario_from_dict(_scenario([CROSSING], simulation={"max_time": 6.0}))
    outcome = run_scenario(scenario)
    fig = build_interactive_figure(outcome, max_frames=5)
    names = [trace.name for trace in fig.data]
    slot = names.index("moving obstacles")
    for frame in fig.frames:
        t = float(outcome.result.times[int(frame.name)])
        (drawn,) = [d for d, i in zip(frame.data, frame.traces, strict=True) if i == slot]
        xyz = np.c_[drawn.x, drawn.y, drawn.z].astype(float)
        xyz = xyz[~np.isnan(xyz).any(axis=1)]
        centre = START + VELOCITY * t  # the box's corners at the frame's time
        np.testing.assert_allclose(np.abs(xyz - centre).max(axis=0), [HALF, HALF, 3.0])
    png = build_run_png(
        outcome.result, outcome.mission, outcome.obstacles, outcome.acceleration_box, "t",
        outcome.summary, moving=scenario.build_moving_obstacles(),
    )  # fmt: skip
    labels = png.axes[0].get_legend_handles_labels()[1]
    assert "moving obstacle (start, closest approach)" in labels


def test_sweep_worlds_carry_moving_obstacles_only_when_asked() -> None:
    from importlib import resources

    from waypoint_mpc.experiments.sweeps.plan import plan_sweep
    from waypoint_mpc.experiments.sweeps.spec import WorldsSpec, load_spec
    from waypoint_mpc.experiments.sweeps.worlds import draw_world, with_world, world_template

    # Without moving obstacles the worlds arguments (hashed into every run's fingerprint)
    # have exactly their keys of before, so resumed sweeps keep their runs.
    assert "moving" not in WorldsSpec().arguments()
    asked = WorldsSpec(n_moving=(2, 2), moving_speed=1.0).arguments()
    assert asked["moving"] == {"n_moving": (2, 2), "top_speed": 1.0}
    world = draw_world(4, asked)
    assert len(world.moving) == 2 and draw_world(4, WorldsSpec().arguments()).moving == ()
    data = with_world(world_template(world), world)
    scenario = scenario_from_dict(data)
    assert [o.name for o in scenario.build_moving_obstacles()] == ["moving-0", "moving-1"]
    plain = with_world(data, draw_world(4, WorldsSpec().arguments()))
    assert "moving_obstacles" not in plain  # a world without them drops the old ones
    spec_file = resources.files("waypoint_mpc.experiments") / "specs" / "moving.yaml"
    plan = plan_sweep(load_spec(str(spec_file)), check=False)
    assert len(plan.runs) == 600 and all(run.worlds and run.worlds["moving"] for run in plan.runs)
