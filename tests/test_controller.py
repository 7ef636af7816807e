"""The guidance controller: its steps against the model, the closed forms and its own QP;
the avoidance modes (face, separating, corridor) and what they decide."""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pytest

from waypoint_mpc import load_scenario, simulate
from waypoint_mpc.errors import ConfigError
from waypoint_mpc.guidance.avoidance import AvoidanceMode, FaceRule, separating_halfspace
from waypoint_mpc.guidance.constraints import ThrustBox
from waypoint_mpc.guidance.controller import ControllerConfig, GuidanceController
from waypoint_mpc.guidance.mission import Mission
from waypoint_mpc.guidance.solver import SolveStatus
from waypoint_mpc.world.corridor import Corridor
from waypoint_mpc.world.environment import EnvironmentBox
from waypoint_mpc.world.halfspaces import HalfSpaces
from waypoint_mpc.world.polytope import Polytope

THRUST = ThrustBox(np.array([-1.0, -1.0, 2.0]), np.array([1.0, 1.0, 19.81]))
ENV = EnvironmentBox(np.array([-5.0, -5.0, -5.0]), np.array([50.0, 50.0, 50.0]))


def _config(**overrides: object) -> ControllerConfig:
    """The study's law (face mode) unless ``avoidance`` says otherwise."""
    kwargs: dict[str, object] = {"environment": ENV, "thrust": THRUST, "avoidance": "face"}
    kwargs.update(overrides)
    return ControllerConfig(**kwargs)  # type: ignore[arg-type]


def _exact_step(x: np.ndarray, u: np.ndarray, T: float) -> np.ndarray:
    """Double integrator without disturbance, exact over one ZOH period."""
    p, v = x[:3], x[3:]
    return np.concatenate([p + v * T + 0.5 * u * T**2, v + u * T])


def test_first_predicted_positions_match_a_rollout_of_the_applied_plan() -> None:
    """On the model itself (no disturbance), Y_k of the step is exactly what the plan does."""
    mission = Mission(np.array([[0, 0, 0], [10, 2, 3], [10, 8, 3]], float), 3.0, 0.5)
    ctl = GuidanceController(_config(control_horizon=8), mission)
    x = np.zeros(6)
    for _ in range(15):
        out = ctl.step(x[:3], x[3:])
        x = _exact_step(x, out.command.acceleration, 0.1)
    qp = ctl.build_qp(x[:3], x[3:])
    out = ctl.step(x[:3], x[3:])
    U = qp.inputs(out.diagnostics.solution.dU)
    rollout, xr = [], x.copy()
    for i in range(ctl.model.horizon):
        xr = _exact_step(xr, U[min(i, U.shape[0] - 1)], 0.1)
        rollout.append(xr[:3])
    assert np.allclose(out.diagnostics.predicted, np.array(rollout), atol=1e-9)
    # and the first one is where the vehicle goes when the command is applied
    assert np.allclose(
        _exact_step(x, out.command.acceleration, 0.1)[:3], out.diagnostics.predicted[0], atol=1e-9
    )


def test_unconstrained_step_applies_the_first_block_of_H_inverse_b() -> None:
    """A slow, short hop with no obstacle: no constraint is active, so u_0 = (H^-1 b)[:3]."""
    mission = Mission(np.array([[0, 0, 0], [0.3, 0.1, 0.2]], float), 0.2, 0.05)
    ctl = GuidanceController(_config(), mission)
    qp = ctl.build_qp(np.zeros(3), np.zeros(3))
    out = ctl.step(np.zeros(3), np.zeros(3))
    assert out.diagnostics.solution.status is SolveStatus.OPTIMAL
    assert np.allclose(out.command.acceleration, qp.unconstrained_solution()[:3], atol=1e-9)


def test_hover_at_the_last_waypoint_commands_hover_thrust() -> None:
    mission = Mission(np.array([[0, 0, 0], [1, 0, 0]], float), 1.0, 0.5)
    ctl = GuidanceController(_config(mass=1.3), mission)
    ctl.reset(np.array([1.0, 0.0, 0.0]), np.zeros(3))
    out = ctl.step(np.array([1.0, 0.0, 0.0]), np.zeros(3))
    assert out.diagnostics.finished
    assert np.allclose(out.diagnostics.reference, np.tile([1.0, 0.0, 0.0], (20, 1)))
    assert np.allclose(out.command.acceleration, 0.0, atol=1e-9)
    assert out.command.thrust == pytest.approx(1.3 * 9.81)
    assert out.command.tilt == pytest.approx(0.0)


def test_commands_always_respect_the_acceleration_box_and_method_section_7() -> None:
    mission = Mission(np.array([[0, 0, 0], [30, -20, 10]], float), 8.0, 1.0)
    ctl = GuidanceController(_config(heading=0.4), mission)
    box = ctl.acceleration_box
    x = np.zeros(6)
    for _ in range(40):
        out = ctl.step(x[:3], x[3:])
        u = out.command.acceleration
        assert np.all(u >= box.lower - 1e-12) and np.all(u <= box.upper + 1e-12)
        F = 1.0 * (u + np.array([0.0, 0.0, 9.81]))
        assert np.allclose(out.command.thrust_vector, F)
        assert np.allclose(out.command.attitude[2], F / np.linalg.norm(F))
        x = _exact_step(x, u, 0.1)
    assert np.isclose(np.abs(ctl.previous_input).max(), 1.0)  # it did saturate on x/y


def test_obstacle_face_is_imposed_and_kept_on_every_predicted_position() -> None:
    """Sequence A1 near w3: the y <= 6 face of the box is imposed (exterior of row [0,-1,0])."""
    box = Polytope.from_box([6, 6, 0], [16, 16, 10])
    mission = Mission(np.array([[0, 0, 0], [8, 1, 5], [8, 5, 5], [25, 5, 5]], float), 3.0, 1.0)
    ctl = GuidanceController(_config(perception_radius=1.0, obstacle_margin=0.0), mission, [box])
    p, v = np.array([8.0, 5.3, 5.0]), np.array([0.0, 2.0, 0.0])  # heading at the face
    ctl.reset(p, v)
    out = ctl.step(p, v)
    (choice,) = out.diagnostics.faces
    assert choice.rule is FaceRule.POSITION_AND_TARGET
    assert np.allclose(box.normals[choice.face], [0.0, -1.0, 0.0])
    assert np.all(out.diagnostics.predicted[:, 1] <= 6.0 + 1e-7)


def test_auto_margin_bounds_the_bend_between_samples() -> None:
    cfg = _config()
    box = cfg.acceleration_box
    largest = np.linalg.norm(np.maximum(np.abs(box.lower), np.abs(box.upper)))
    assert cfg.face_margin == pytest.approx(0.1**2 / 8 * largest)
    assert _config(obstacle_margin=0.0).face_margin == 0.0


def test_a_failed_solve_falls_back_to_braking_and_is_recorded(
    monkeypatch: pytest.MonkeyPatch,
) -> None:
    from waypoint_mpc.guidance.solver import QPSolution

    mission = Mission(np.array([[0, 0, 0], [10, 0, 0]], float), 3.0, 0.5)
    ctl = GuidanceController(_config(), mission, compiled_solve=False)  # the readable solve

    def failing(*_: object) -> QPSolution:
        return QPSolution(
            np.zeros(60), np.zeros(20), SolveStatus.FAILED, -4, "iteration limit", 10000, 0.0
        )

    monkeypatch.setattr(ctl._solver, "solve_rows", failing)
    v = np.array([0.05, -2.0, 0.5])
    out = ctl.step(np.zeros(3), v)
    assert out.diagnostics.fallback
    assert np.allclose(
        out.command.acceleration,
        np.clip(-v / 0.1, ctl.acceleration_box.lower, ctl.acceleration_box.upper),
    )
    assert np.allclose(ctl.previous_input, out.command.acceleration)


@pytest.mark.parametrize(
    "overrides, field",
    [
        ({"control_weight": 0.0}, "controller.control_weight"),
        ({"control_weight": float("nan")}, "controller.control_weight"),
        ({"perception_radius": -0.1}, "controller.perception_radius"),
        ({"period": 0.0}, "controller.period"),
        ({"horizon": 0}, "controller.horizon"),
        ({"control_horizon": 21}, "controller.control_horizon"),
        ({"mass": -1.0}, "vehicle.mass"),
        ({"obstacle_margin": -0.01}, "controller.obstacle_margin"),
        ({"heading": float("inf")}, "mission.heading"),
        ({"avoidance": "faces"}, "controller.avoidance"),
        ({"max_obstacles": 0}, "controller.max_obstacles"),
        ({"max_obstacles": 2.5}, "controller.max_obstacles"),
        ({"braking_fraction": 0.0}, "controller.braking_fraction"),
        ({"braking_fraction": 1.5}, "controller.braking_fraction"),
        (
            {"thrust": ThrustBox(np.array([-1.0, -1.0, 12.0]), np.array([1.0, 1.0, 19.0]))},
            "controller.thrust",
        ),
    ],
)
def test_bad_controller_parameters_are_refused_naming_the_field(
    overrides: dict[str, object], field: str
) -> None:
    with pytest.raises(ConfigError, match=field.replace(".", r"\.")):
        _config(**overrides)


def test_reset_refuses_a_non_finite_state_or_an_input_outside_the_box() -> None:
    ctl = GuidanceController(_config(), Mission(np.array([[0, 0, 0], [1, 0, 0]], float), 1.0, 0.5))
    with pytest.raises(ConfigError, match="finite"):
        ctl.reset(np.array([0.0, np.nan, 0.0]), np.zeros(3))
    with pytest.raises(ConfigError, match="previous_input"):
        ctl.reset(np.zeros(3), np.zeros(3), previous_input=np.array([5.0, 0.0, 0.0]))


# --- avoidance modes ---------------------------------------------------------------------


def test_separating_is_the_default_mode_and_names_are_accepted() -> None:
    assert ControllerConfig(environment=ENV, thrust=THRUST).avoidance is AvoidanceMode.SEPARATING
    assert _config(avoidance="corridor").avoidance is AvoidanceMode.CORRIDOR


def test_corridor_mode_without_corridors_is_refused_naming_the_setting() -> None:
    mission = Mission(np.array([[0, 0, 0], [4, 0, 0]], float), 2.0, 0.5)
    with pytest.raises(ConfigError, match="needs corridors") as info:
        GuidanceController(_config(avoidance="corridor"), mission)
    assert info.value.field == "controller.avoidance"
    with pytest.raises(ConfigError, match="one corridor per mission leg"):
        GuidanceController(_config(avoidance="corridor"), mission, corridors=[])


def test_corridors_given_as_corridors_halfspaces_or_pairs_build_the_same_qp() -> None:
    """The controller keeps one HalfSpaces per leg: a Corridor's own, a HalfSpaces as given,
    a raw (A, b) pair scaled to unit rows at once; all three give the same QP rows."""
    mission = Mission(np.array([[0, 0, 1], [4, 0, 1]], float), 2.0, 0.5)
    pair = (np.array([[0.0, 2.0, 0.0], [0.0, -1.0, 0.0]]), np.array([2.0, 1.0]))  # |y| <= 1
    region = HalfSpaces.normalised(*pair)
    leg = Corridor(region, mission.waypoints[0], mission.waypoints[1], 0.5)
    rows = []
    for given in (pair, region, leg):
        ctl = GuidanceController(_config(avoidance="corridor"), mission, corridors=[given])
        assert isinstance(ctl.corridors[0], HalfSpaces)
        np.testing.assert_array_equal(ctl.corridors[0].A, [[0.0, 1.0, 0.0], [0.0, -1.0, 0.0]])
        qp = ctl.build_qp(np.array([1.0, 0.0, 1.0]), np.zeros(3))
        assert qp.stage_normals is not None and qp.stage_offsets is not None
        rows.append((qp.stage_normals.tobytes(), qp.stage_offsets.tobytes()))
    assert rows[0] == rows[1] == rows[2]
    with pytest.raises(ConfigError, match="a Corridor, a HalfSpaces or a pair") as info:
        GuidanceController(_config(avoidance="corridor"), mission, corridors=[(1.0, 2.0, 3.0)])
    assert info.value.field == "corridors[0]"


def test_the_first_separating_step_linearises_at_the_position_then_at_the_plan() -> None:
    """1.2 m beside a box's +y face, heading along it: every stage gets the plane y >= 1 +
    margin (the free response runs along that face); the next step's rows follow the first
    step's predicted positions, shifted one stage."""
    box = Polytope.from_box([0.0, -1.0, 0.0], [10.0, 1.0, 5.0])
    mission = Mission(np.array([[-2.0, 2.2, 2.0], [12.0, 2.2, 2.0]]), 2.0, 0.5)
    ctl = GuidanceController(_config(avoidance="separating", perception_radius=1.5), mission, [box])
    p, v = np.array([1.0, 2.2, 2.0]), np.array([2.0, 0.0, 0.0])
    ctl.reset(p, v)
    qp = ctl.build_qp(p, v)
    margin = ctl.config.face_margin
    assert qp.stage_normals is not None and qp.stage_offsets is not None
    np.testing.assert_array_equal(qp.stage_normals, np.tile([0.0, 1.0, 0.0], (20, 2, 1)))
    np.testing.assert_allclose(qp.stage_offsets, 1.0 + margin)
    out = ctl.step(p, v)
    assert out.diagnostics.obstacles == (0,) and out.diagnostics.faces == ()
    assert np.all(out.diagnostics.predicted[:, 1] >= 1.0 + margin - 1e-9)
    p2 = out.diagnostics.predicted[0]
    qp2 = ctl.build_qp(p2, v)
    points = np.vstack([out.diagnostics.predicted[1:], out.diagnostics.predicted[-1:]])
    for t, q in enumerate(points):
        n, c, _ = separating_halfspace(box, q, margin)
        np.testing.assert_allclose(qp2.stage_normals[t, 0], n, atol=1e-12)
        assert qp2.stage_offsets[t, 0] == pytest.approx(c)


def test_corridor_rows_are_the_active_corridor_on_every_stage() -> None:
    mission = Mission(np.array([[0, 0, 1], [4, 0, 1], [4, 4, 1]], float), 2.0, 0.5)
    corridors = [
        (np.array([[0.0, 1.0, 0.0], [0.0, -1.0, 0.0]]), np.array([1.0, 1.0])),  # |y| <= 1
        (np.array([[1.0, 0.0, 0.0], [-1.0, 0.0, 0.0]]), np.array([5.0, -3.8])),  # 3.8 <= x <= 5
    ]
    ctl = GuidanceController(_config(avoidance="corridor"), mission, corridors=corridors)
    margin = ctl.config.face_margin
    qp = ctl.build_qp(np.array([1.0, 0.0, 1.0]), np.zeros(3))
    assert qp.stage_normals is not None and qp.stage_offsets is not None
    np.testing.assert_array_equal(qp.stage_normals, np.tile([[0, -1, 0], [0, 1, 0]], (20, 1, 1)))
    np.testing.assert_allclose(qp.stage_offsets, -(1.0 - margin))
    # In the first waypoint's ball but not yet in the second corridor: still |y| <= 1.
    ctl.reset(np.array([3.6, 0.0, 1.0]), np.zeros(3))
    out = ctl.step(np.array([3.6, 0.0, 1.0]), np.zeros(3))
    assert out.diagnostics.target == 2 and out.diagnostics.corridor == 0
    out = ctl.step(np.array([3.9, 0.3, 1.0]), np.zeros(3))  # inside 3.8 <= x <= 5 now
    assert out.diagnostics.corridor == 1
    assert np.all(out.diagnostics.predicted[:, 0] >= 3.8 + margin - 1e-9)


def test_the_braking_reference_slows_for_an_obstacle_ahead_only() -> None:
    """Flying the model along +x towards a box: once it is perceived, the first stage's
    speed is sqrt(2 f a (d - margin - 0.2 m)), d the distance to the box ahead, f = 0.6 and
    a = 1 m/s^2 the box's authority along -x; before, the mission's 3 m/s."""
    box = Polytope.from_box([6.0, -3.0, 0.0], [7.0, 3.0, 5.0])
    mission = Mission(np.array([[-6.0, 0.0, 2.0], [12.0, 0.0, 2.0]]), 3.0, 0.5)
    ctl = GuidanceController(_config(avoidance="separating", perception_radius=1.5), mission, [box])
    clearance = ctl.config.face_margin + 0.2
    x = np.array([-6.0, 0.0, 2.0, 0.0, 0.0, 0.0])
    ctl.reset(x[:3], x[3:])
    seen = {"far": 0, "near": 0}
    for _ in range(150):
        out = ctl.step(x[:3], x[3:])
        d = out.diagnostics
        if not d.obstacles:
            assert d.speed_limit == 3.0
            seen["far"] += 1
        elif x[3] > 0.01:
            ahead = 6.0 - x[0]
            expected = min(3.0, math.sqrt(2 * 0.6 * 1.0 * max(ahead - clearance, 0.0)))
            assert d.speed_limit == pytest.approx(expected, abs=1e-9)
            seen["near"] += 1
        x = _exact_step(x, out.command.acceleration, 0.1)
    assert seen["far"] > 5 and seen["near"] > 20
    assert 6.0 - clearance - 0.1 < x[0] < 6.0 and abs(x[3]) < 0.05  # stopped in front
    face = GuidanceController(_config(), mission, [box])
    assert face.step(np.array([3.0, 0.0, 2.0]), np.zeros(3)).diagnostics.speed_limit == math.inf


HEAD_ON = """\
name: head-on
plant: point-mass
controller:
  {{perception_radius: 1.5, avoidance: {mode}, thrust: {{min: [-1, -1, 2], max: [1, 1, 19.81]}}}}
mission: {{speed: 3.0, detection_radius: 0.5, waypoints: [[0, 0, 2], [20, 0, 2]]}}
environment: {{min: [-5, -10, 0], max: [25, 10, 10]}}
obstacles: [{{name: wall, box: {{min: [8, -3, 0], max: [10, 3, 6]}}}}]
disturbance: {{force: [0.0, 0.3, 0.0]}}
simulation: {{max_time: 12}}
"""
"""Head-on at 3 m/s into a wall, beta 1.5 m (the issue's overrun): the study's face rule
perceives the wall 1.5 m ahead, too late to stop at ~1 m/s^2 (the study's Table A box,
pinned)."""


@pytest.mark.parametrize("mode", ["face", "separating"])
def test_a_head_on_approach_penetrates_with_the_face_rule_only(mode: str, tmp_path: Path) -> None:
    path = tmp_path / "head-on.yaml"
    path.write_text(HEAD_ON.format(mode=mode))
    scenario = load_scenario(str(path))
    (wall,) = scenario.build_obstacles()
    result = simulate(
        scenario.build_controller(), scenario.build_plant(), scenario.build_simulation_config()
    )
    depth = float(wall.penetrations(result.path_positions).max())
    clearance = float(wall.distances(result.path_positions).min())
    softened = result.softened
    if mode == "face":
        assert depth > 0.5 and softened.any()
        assert np.all(result.slack_of("obstacles")[softened] > 0.0)
        assert np.all(result.slack_of("ground")[softened] == 0.0)
    else:  # it stops in front of the wall (the leg goes through it: the planner's part)
        assert depth == 0.0 and clearance > 0.05 and not softened.any()
        assert result.positions[-1, 0] < 8.0 and np.linalg.norm(result.velocities[-1]) < 0.1
        assert np.linalg.norm(result.velocities, axis=1).max() < 3.0


@pytest.mark.parametrize("mode", ["separating", "corridor"])
def test_a_failed_solve_in_the_new_modes_falls_back_to_braking(
    mode: str, monkeypatch: pytest.MonkeyPatch
) -> None:
    from waypoint_mpc.guidance.solver import QPSolution

    mission = Mission(np.array([[0, 0, 0], [10, 0, 0]], float), 3.0, 0.5)
    corridors = [(np.array([[0.0, 1.0, 0.0]]), np.array([5.0]))]
    ctl = GuidanceController(
        _config(avoidance=mode), mission, corridors=corridors, compiled_solve=False
    )

    def failing(*_: object) -> QPSolution:
        return QPSolution(
            np.zeros(60), np.zeros(20), SolveStatus.FAILED, -4, "iteration limit", 10000, 0.0
        )

    monkeypatch.setattr(ctl._solver, "solve_rows", failing)
    v = np.array([0.05, -2.0, 0.5])
    out = ctl.step(np.zeros(3), v)
    assert out.diagnostics.fallback
    np.testing.assert_allclose(
        out.command.acceleration,
        np.clip(-v / 0.1, ctl.acceleration_box.lower, ctl.acceleration_box.upper),
    )


@pytest.mark.parametrize("mode", ["face", "separating"])
def test_a_failed_compiled_solve_falls_back_to_braking(mode: str) -> None:
    """DAQP itself fails in the compiled step (no iterations allowed, both stages): the
    braking fallback, with both exit flags in the message."""
    mission = Mission(np.array([[0, 0, 0], [10, 0, 0]], float), 3.0, 0.5)
    ctl = GuidanceController(_config(avoidance=mode), mission)
    assert ctl._compiled is not None
    for stage in (ctl._compiled.hard, ctl._compiled.soft):
        for model in stage.models:
            if model is not None:
                model.settings = {"iter_limit": 0}
    v = np.array([0.05, -2.0, 0.5])
    out = ctl.step(np.zeros(3), v)
    assert out.diagnostics.fallback
    assert out.diagnostics.solution.message == (
        "hard QP: iteration limit reached; softened QP: iteration limit reached"
    )
    np.testing.assert_allclose(
        out.command.acceleration,
        np.clip(-v / 0.1, ctl.acceleration_box.lower, ctl.acceleration_box.upper),
    )


THROWN = """\
name: thrown
plant: point-mass
controller:
  {{perception_radius: 1.5, avoidance: {mode}, thrust: {{min: [-1, -1, 2], max: [1, 1, 19.81]}}}}
mission: {{speed: 2.0, detection_radius: 0.5, waypoints: [[0, 0, 0.6], [6, 0, 0.6], [6, 6, 0.6]]}}
environment: {{min: [-5, -10, 0], max: [25, 10, 10]}}
obstacles: [{{name: wall, box: {{min: [4, -3, 0], max: [5, 3, 6]}}}}]
simulation: {{max_time: 6}}
"""
"""Thrown at 4 m/s towards a wall 1.5 m ahead, sinking at 1 m/s, 0.6 m above the ground:
no plan can stop in time with the Table A box (pinned), so every mode softens."""


@pytest.mark.parametrize("mode", ["face", "separating"])
def test_a_vehicle_that_cannot_stop_spends_obstacle_slack_not_ground(
    mode: str, tmp_path: Path
) -> None:
    path = tmp_path / "thrown.yaml"
    path.write_text(THROWN.format(mode=mode))
    scenario = load_scenario(str(path))
    result = simulate(
        scenario.build_controller(),
        scenario.build_plant(),
        scenario.build_simulation_config(),
        initial_position=np.array([2.5, 0.0, 0.6]),
        initial_velocity=np.array([4.0, 0.0, -1.0]),
    )
    softened = result.softened
    assert softened.any() and np.all(result.slack_of("obstacles")[softened] > 0.0)
    if mode == "face":  # the shared slack lets the plans dip below the ground as well
        assert result.slack_of("ground").max() > 0.05
    else:
        assert result.slack_of("ground").max() == 0.0 and result.slack_of("walls").max() == 0.0
        assert result.path_positions[:, 2].min() >= 0.0  # the ground keeps its margin


# --- leg speeds and holds -------------------------------------------------------------------

_SQUARE = np.array([[0, 0, 1], [8, 0, 1], [8, 8, 1], [0, 8, 1]], float)


@pytest.mark.parametrize("mode", ["face", "separating"])
def test_untimed_leg_speeds_and_holds_fly_bit_for_bit_as_without(mode: str) -> None:
    plain = GuidanceController(_config(avoidance=mode), Mission(_SQUARE, 2.0, 0.5))
    same = Mission(_SQUARE, 2.0, 0.5, np.array([2.0, 2.0, 2.0]), np.zeros(4))
    timed = GuidanceController(_config(avoidance=mode), same)
    x, y = np.zeros(6), np.zeros(6)
    x[:3] = y[:3] = _SQUARE[0]
    plain.reset(x[:3], x[3:])
    timed.reset(y[:3], y[3:])
    for _ in range(60):
        a, b = plain.step(x[:3], x[3:]), timed.step(y[:3], y[3:])
        assert np.array_equal(a.command.acceleration, b.command.acceleration)
        assert a.diagnostics.target == b.diagnostics.target
        x = _exact_step(x, a.command.acceleration, 0.1)
        y = _exact_step(y, b.command.acceleration, 0.1)


@pytest.mark.parametrize("mode", ["face", "separating"])
def test_the_reference_runs_at_the_speed_of_the_leg_flown(mode: str) -> None:
    mission = Mission(_SQUARE, 2.0, 0.5, np.array([1.0, 3.0, 2.0]))
    ctl = GuidanceController(_config(avoidance=mode), mission)
    out = ctl.step(_SQUARE[0], np.zeros(3))
    step = np.linalg.norm(np.diff(out.diagnostics.reference[:3], axis=0), axis=1)
    assert np.allclose(step, 1.0 * 0.1)  # leg 1 at 1 m/s, far from the corner
    # On the second leg (target 2), 3 m/s; the readable twin builds the same QP.
    p = np.array([8.0, 0.3, 1.0])
    ctl.reset(p, np.zeros(3))
    ctl._progress = type(ctl.progress)(2)  # the target on leg 2
    qp = ctl.build_qp(p, np.zeros(3))
    out = ctl.step(p, np.zeros(3))
    assert out.diagnostics.target == 2
    assert np.allclose(qp.reference.reshape(-1, 3), out.diagnostics.reference)
    first = np.linalg.norm(out.diagnostics.reference[0] - p)
    assert first == pytest.approx(0.3 if mode == "face" else out.diagnostics.speed_limit * 0.1)
    if mode == "separating":
        assert 2.0 < out.diagnostics.speed_limit <= 3.0  # above the mission's 2 m/s


@pytest.mark.parametrize("mode", ["face", "separating"])
def test_a_hold_hovers_at_the_waypoint_for_its_time_then_switches(mode: str) -> None:
    mission = Mission(_SQUARE, 2.0, 0.5, holds=np.array([0, 0.5, 0, 0]))
    ctl = GuidanceController(_config(avoidance=mode), mission)
    x = np.concatenate([_SQUARE[0], np.zeros(3)])
    ctl.reset(x[:3], x[3:])
    log = []
    for k in range(200):
        out = ctl.step(x[:3], x[3:])
        d = out.diagnostics
        log.append((k, d.target, d.holding, bool(np.allclose(d.reference, _SQUARE[1]))))
        x = _exact_step(x, out.command.acceleration, 0.1)
        if d.target == 2:
            break
    held = [entry for entry in log if entry[2]]
    assert len(held) == 5  # 0.5 s at T = 0.1 s
    assert all(target == 1 and hover for _, target, _, hover in held)
    assert [k for k, *_ in held] == list(range(held[0][0], held[0][0] + 5))
    assert log[-1][0] == held[-1][0] + 1 and log[-1][1] == 2  # then on to the next waypoint
    assert not any(d for _, _, d, _ in log[held[-1][0] + 1 :])
    # Reached: the step the hold began, inside the detection ball.
    assert not log[held[0][0] - 1][2]


def test_a_scenario_flies_its_leg_speeds_and_holds() -> None:
    """thesis-a1 on the point mass: leg 1 at 1.5 m/s, leg 3 at 4 m/s, 2 s at waypoint 2."""
    runs = {}
    for name, extra in (
        ("base", []),
        ("timed", ["mission.leg_speeds=[1.5, null, 4]", "mission.holds_s=[0, 2, 0, 0]"]),
    ):
        scenario = load_scenario("thesis-a1", ["plant=point-mass", *extra])
        runs[name] = simulate(
            scenario.build_controller(), scenario.build_plant(), scenario.build_simulation_config()
        )
    base, timed = runs["base"], runs["timed"]
    assert len(timed.waypoint_times) == 4
    # Leg 1 is flown slower; waypoint 2 (index 1) counts as reached when its hold ends.
    assert timed.waypoint_times[1] > base.waypoint_times[1] + 2.0
    speeds = np.linalg.norm(timed.velocities, axis=1)
    first_leg = timed.times <= timed.waypoint_times[1] - 2.0
    assert speeds[first_leg].max() < 1.5 * 1.1 < speeds.max()
    held = timed.targets == 1
    still = speeds[:-1][held & (timed.times[:-1] > timed.waypoint_times[1] - 1.0)]
    assert still.size >= 9 and still[-2:].max() < 0.05  # come to a hover at waypoint 2


def test_leg_speeds_and_holds_map_onto_a_planned_route() -> None:
    """Via-points split a user leg: its speed goes to all its route legs, a hold to the row of
    its user waypoint; a file written by `plan` keeps them per user waypoint."""
    from waypoint_mpc.scenarios.routes import flight_plan, planned_scenario

    scenario = load_scenario(
        "thesis-a2",
        [
            "planning.enabled=true",
            "mission.leg_speeds=[2, null, 1]",
            "mission.holds_s=[0, 1.5, 0, 0]",
        ],
    )
    plan = flight_plan(scenario)
    assert plan.via_points > 0
    mission = plan.build_controller(scenario).mission
    rows = plan.user_index
    speeds = np.asarray(mission.leg_speeds)
    for leg, expected in enumerate([2.0, 3.0, 1.0]):
        assert np.all(speeds[rows[leg] : rows[leg + 1]] == expected)
    holds = np.asarray(mission.holds)
    assert holds[rows[1]] == 1.5 and holds.sum() == 1.5
    written = planned_scenario(scenario, plan)
    again = flight_plan(written).build_controller(written).mission
    assert np.array_equal(again.leg_speeds, mission.leg_speeds)
    assert np.array_equal(again.holds, mission.holds)
