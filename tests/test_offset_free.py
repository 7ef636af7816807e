"""Offset-free MPC (docs/method.md §13.4): with a disturbance estimate ``d`` the free
response is the model's own under ``u_{k-1} + d`` (a rollout of the double integrator),
the braking reference plans with the box shifted by ``d``, and the compiled step equals its
readable twin and a fresh solve of the QP; without one nothing changes."""

from __future__ import annotations

import numpy as np
import pytest
from tests.test_step_kernel import BOX, DIAMOND, MISSION, _config

from waypoint_mpc.guidance.controller import GuidanceController
from waypoint_mpc.guidance.solver import PrioritySoftenedSolver


def test_the_free_response_is_a_rollout_of_the_model_under_the_disturbed_input() -> None:
    ctl = GuidanceController(_config(1.0, "separating"), MISSION, [BOX, DIAMOND])
    u_prev, d = np.array([0.3, -0.2, 0.1]), np.array([0.4, 0.25, -0.05])
    ctl.reset([0.5, -2.0, 1.5], [0.2, 0.1, 0.0], previous_input=u_prev)
    p, v = np.array([0.6, -1.9, 1.4]), np.array([0.5, -0.3, 0.2])
    qp = ctl.build_qp(p, v, d)
    T, N = ctl.config.period, ctl.model.horizon
    w, positions = u_prev + d, []
    for _ in range(N):
        p, v = p + T * v + 0.5 * T * T * w, v + T * w
        positions.append(p)
    np.testing.assert_allclose(qp.free_response, np.concatenate(positions), atol=1e-12)
    # The braking box is the acceleration box shifted by d.
    _, brake = ctl.disturbed_memory(p, v, d)
    box = ctl.acceleration_box
    np.testing.assert_allclose(brake.lower, box.lower + d)
    np.testing.assert_allclose(brake.upper, box.upper + d)


@pytest.mark.parametrize("mode", ["separating", "face"])
def test_the_compiled_step_with_a_disturbance_equals_its_readable_twin(mode: str) -> None:
    """Fly the model under a true disturbance, handing the step a noisy estimate of it."""
    rng = np.random.default_rng(11)
    ctl = GuidanceController(_config(1.5, mode), MISSION, [BOX, DIAMOND])
    T = ctl.config.period
    true = np.array([0.3, -0.2, 0.0])
    p, v = MISSION.waypoints[0].copy(), np.zeros(3)
    ctl.reset(p, v)
    for _ in range(60):
        d = true + rng.normal(scale=0.05, size=3)
        x = np.concatenate([p, v])
        previous, brake = ctl.disturbed_memory(p, v, d)
        if mode == "separating":
            twin = ctl._prepare_avoiding(p, x, previous, brake)
            qp, reference = twin.qp, twin.reference
        else:
            _, _, reference, qp = ctl._prepare(p, x, previous)
        out = ctl.step(p, v, d)
        np.testing.assert_allclose(out.diagnostics.reference, reference, rtol=0, atol=1e-12)
        if mode == "separating":
            assert out.diagnostics.speed_limit == pytest.approx(twin.speed_limit, abs=1e-12)
            fresh = PrioritySoftenedSolver(qp).solve(qp)
            np.testing.assert_allclose(out.diagnostics.solution.dU, fresh.dU, atol=1e-6)
        np.testing.assert_allclose(
            out.diagnostics.predicted,
            qp.predicted_positions(out.diagnostics.solution.dU),
            atol=1e-9,
        )
        a = out.command.acceleration + true
        p, v = p + T * v + 0.5 * T * T * a, v + T * a


def test_a_step_without_a_disturbance_after_one_with_plans_with_the_configured_box() -> None:
    ctl = GuidanceController(_config(1.0, "separating"), MISSION, [BOX])
    fresh = GuidanceController(_config(1.0, "separating"), MISSION, [BOX])
    p, v = MISSION.waypoints[0], np.zeros(3)
    ctl.step(p, v, [0.5, 0.0, 0.0])
    ctl.reset(p, v)
    a, b = ctl.step(p, v), fresh.step(p, v)
    np.testing.assert_array_equal(a.command.acceleration, b.command.acceleration)
    np.testing.assert_array_equal(a.diagnostics.reference, b.diagnostics.reference)
