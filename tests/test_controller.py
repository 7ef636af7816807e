"""The guidance controller: its steps against the model, the closed forms and its own QP."""

from __future__ import annotations

import numpy as np
import pytest

from waypoint_mpc.errors import ConfigError
from waypoint_mpc.guidance.avoidance import FaceRule
from waypoint_mpc.guidance.constraints import ThrustBox
from waypoint_mpc.guidance.controller import ControllerConfig, GuidanceController
from waypoint_mpc.guidance.mission import Mission
from waypoint_mpc.guidance.solver import SolveStatus
from waypoint_mpc.world.environment import EnvironmentBox
from waypoint_mpc.world.polytope import Polytope

THRUST = ThrustBox(np.array([-1.0, -1.0, 2.0]), np.array([1.0, 1.0, 19.81]))
ENV = EnvironmentBox(np.array([-5.0, -5.0, -5.0]), np.array([50.0, 50.0, 50.0]))


def _config(**overrides: object) -> ControllerConfig:
    kwargs: dict[str, object] = {"environment": ENV, "thrust": THRUST}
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
    ctl = GuidanceController(_config(), mission)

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
