"""The QP of one step (docs/method.md §3, §6) against direct evaluation of the model and costs,
with the face rows of the study and the per-stage rows of the separating and corridor modes."""

from __future__ import annotations

import numpy as np
import pytest

from waypoint_mpc.guidance.prediction import PredictionModel
from waypoint_mpc.guidance.qp import GuidanceQP, cost_hessian


def _qp(
    rng: np.random.Generator, n_faces: int = 2, N: int = 8, M: int = 5, rho: float = 3.0
) -> GuidanceQP:
    model = PredictionModel.build(0.1, N, M)
    normals = rng.standard_normal((n_faces, 3))
    normals /= np.linalg.norm(normals, axis=1, keepdims=True)
    return GuidanceQP(
        model=model,
        H=cost_hessian(model, rho),
        free_response=model.F @ rng.standard_normal(9),
        reference=rng.standard_normal(3 * N),
        env_lower=np.array([-5.0, -5.0, -5.0]),
        env_upper=np.array([5.0, 6.0, 7.0]),
        accel_lower=np.array([-1.0, -1.0, -7.81]),
        accel_upper=np.array([1.0, 1.0, 10.0]),
        previous_input=np.array([0.2, -0.1, 0.5]),
        face_normals=normals,
        face_offsets=rng.standard_normal(n_faces),
    )


def test_cost_through_H_b_c_equals_tracking_error_plus_input_weight() -> None:
    rng = np.random.default_rng(1)
    qp = _qp(rng, rho=3.0)
    for _ in range(5):
        dU = rng.standard_normal(qp.H.shape[0])
        Y = qp.predicted_positions(dU).reshape(-1)
        direct = float(np.sum((Y - qp.reference) ** 2) + 3.0 * np.sum(dU**2))
        assert qp.cost(dU) == pytest.approx(direct, rel=1e-12)


def test_unconstrained_solution_is_H_inverse_b_and_zeroes_the_gradient() -> None:
    qp = _qp(np.random.default_rng(2))
    dU = qp.unconstrained_solution()
    assert np.allclose(2.0 * qp.H @ dU - 2.0 * qp.b, 0.0, atol=1e-10)
    # Any perturbation costs more (strict convexity).
    rng = np.random.default_rng(3)
    for _ in range(5):
        assert qp.cost(dU + 1e-3 * rng.standard_normal(dU.shape)) > qp.cost(dU)


def test_rows_of_Xi_xi_mean_what_method_section_3_says() -> None:
    """Each row block of Xi dU <= xi holds exactly when the quantity it encodes is in bounds."""
    rng = np.random.default_rng(4)
    qp = _qp(rng, n_faces=3)
    blocks = qp.row_blocks()
    N, M = qp.model.horizon, qp.model.control_horizon
    assert qp.Xi.shape == (6 * N + 3 * N + 6 * M, 3 * M)
    assert qp.xi.shape == (qp.Xi.shape[0],)
    for _ in range(20):
        dU = 2.0 * rng.standard_normal(3 * M)
        slack = qp.xi - qp.Xi @ dU
        Y = qp.predicted_positions(dU)  # (N, 3)
        U = qp.inputs(dU)  # (M, 3)
        assert np.allclose(slack[blocks["env_upper"]], (qp.env_upper - Y).reshape(-1))
        assert np.allclose(slack[blocks["env_lower"]], (Y - qp.env_lower).reshape(-1))
        # Obstacle rows: one per (step, face), exterior side n . y >= c.
        expected = (Y @ qp.face_normals.T - qp.face_offsets).reshape(-1)
        assert np.allclose(slack[blocks["obstacles"]], expected)
        assert np.allclose(slack[blocks["accel_upper"]], (qp.accel_upper - U).reshape(-1))
        assert np.allclose(slack[blocks["accel_lower"]], (U - qp.accel_lower).reshape(-1))


def test_inputs_are_previous_input_plus_cumulative_increments() -> None:
    qp = _qp(np.random.default_rng(5))
    dU = np.random.default_rng(6).standard_normal(qp.H.shape[0])
    expected = qp.previous_input + np.cumsum(dU.reshape(-1, 3), axis=0)
    assert np.allclose(qp.inputs(dU), expected)


def test_stage_rows_hold_exactly_when_each_stage_is_in_its_own_half_spaces() -> None:
    """Separating and corridor rows differ per stage: row (t, j) is n_tj . y_t >= c_tj, in
    the order stage, then face rows, then the stage's own rows."""
    import dataclasses

    rng = np.random.default_rng(7)
    base = _qp(rng, n_faces=1)
    N = base.model.horizon
    normals = rng.standard_normal((N, 2, 3))
    normals /= np.linalg.norm(normals, axis=2, keepdims=True)
    offsets = rng.standard_normal((N, 2))
    qp = dataclasses.replace(base, stage_normals=normals, stage_offsets=offsets)
    assert qp.n_stage_rows == 2 and qp.n_obstacle_rows == 3 * N
    rows = qp.row_blocks()["obstacles"]
    for _ in range(10):
        dU = 2.0 * rng.standard_normal(qp.H.shape[0])
        slack = (qp.xi - qp.Xi @ dU)[rows].reshape(N, 3)
        Y = qp.predicted_positions(dU)
        np.testing.assert_allclose(slack[:, 0], Y @ base.face_normals[0] - base.face_offsets[0])
        np.testing.assert_allclose(slack[:, 1:], np.einsum("tjk,tk->tj", normals, Y) - offsets)
    # Without stage rows the matrix is docs/method.md §3's blockdiag(Theta_k, ..., Theta_k).
    np.testing.assert_array_equal(base.obstacle_matrix(), np.kron(np.eye(N), base.face_normals))
