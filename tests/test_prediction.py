"""PredictionModel: the matrices of docs/method.md §2-3 against direct rollouts, both of the
incremental model and of the original double integrator driven by u_k = u_{k-1} + du_k."""

from __future__ import annotations

import math

import numpy as np
import pytest

from waypoint_mpc.errors import ConfigError
from waypoint_mpc.guidance.prediction import PredictionModel

HORIZONS = [(0.1, 20, 20), (0.1, 20, 5), (0.05, 7, 1), (0.3, 4, 4), (1.0, 1, 1), (0.02, 12, 7)]
"""(T, N, M) cases, M = N and M < N."""


def _rollout_incremental(model: PredictionModel, z0: np.ndarray, dU: np.ndarray) -> np.ndarray:
    """y_{k+1..k+N} from z_{k+1} = Abar z_k + Bbar du_k, du = 0 beyond M, stacked (3N,)."""
    z, out = z0.copy(), []
    for i in range(model.horizon):
        du = dU[i] if i < model.control_horizon else np.zeros(3)
        z = model.Abar @ z + model.Bbar @ du
        out.append(model.Cbar @ z)
    return np.concatenate(out)


def _double_integrator(T: float) -> tuple[np.ndarray, np.ndarray]:
    """ZOH double integrator per axis, written out by hand: r+ = r + T v + T^2/2 u, v+ = v + T u."""
    A = np.eye(6)
    A[:3, 3:] = T * np.eye(3)
    B = np.vstack([0.5 * T * T * np.eye(3), T * np.eye(3)])
    return A, B


@pytest.mark.parametrize(("T", "N", "M"), HORIZONS)
def test_model_matrices_have_the_documented_shapes(T: float, N: int, M: int) -> None:
    model = PredictionModel.build(T, N, M)
    assert (model.period, model.horizon, model.control_horizon) == (T, N, M)
    assert model.A.shape == (6, 6) and model.B.shape == (6, 3) and model.C.shape == (3, 6)
    assert model.Abar.shape == (9, 9) and model.Bbar.shape == (9, 3) and model.Cbar.shape == (3, 9)
    assert model.F.shape == (3 * N, 9)
    assert model.G.shape == (3 * N, 3 * M)
    assert model.T_M.shape == (3 * M, 3 * M)


def test_double_integrator_matrices_match_the_zero_order_hold_by_hand() -> None:
    T = 0.1
    model = PredictionModel.build(T, 3, 2)
    A, B = _double_integrator(T)
    np.testing.assert_array_equal(model.A, A)
    np.testing.assert_allclose(model.B, B, rtol=1e-15)
    np.testing.assert_array_equal(model.C, np.hstack([np.eye(3), np.zeros((3, 3))]))
    # Exact discretisation: expm of [[0, I, 0], [0, 0, I], [0, 0, 0]] T for one axis.
    from scipy.linalg import expm

    cont = np.zeros((3, 3))
    cont[0, 1] = cont[1, 2] = 1.0
    exact = expm(cont * T)
    np.testing.assert_allclose(model.A[[0, 3]][:, [0, 3]], exact[:2, :2], atol=1e-15)
    np.testing.assert_allclose(model.B[[0, 3], 0], exact[:2, 2], atol=1e-15)


def test_matrices_are_read_only() -> None:
    model = PredictionModel.build(0.1, 5, 3)
    for name in ("A", "B", "C", "Abar", "Bbar", "Cbar", "F", "G", "T_M"):
        with pytest.raises(ValueError, match="read-only"):
            getattr(model, name)[0, 0] = 1.0


@pytest.mark.parametrize(("T", "N", "M"), HORIZONS)
def test_prediction_matches_a_rollout_of_the_incremental_model(T: float, N: int, M: int) -> None:
    model = PredictionModel.build(T, N, M)
    rng = np.random.default_rng(N * 100 + M)
    for _ in range(5):
        z0 = rng.normal(size=9)
        dU = rng.normal(size=(M, 3))
        expected = _rollout_incremental(model, z0, dU)
        np.testing.assert_allclose(model.predict(z0, dU.ravel()), expected, rtol=1e-12, atol=1e-12)
        # The free response is the rollout with dU = 0.
        free = _rollout_incremental(model, z0, np.zeros((M, 3)))
        np.testing.assert_allclose(model.free_response(z0), free, rtol=1e-12, atol=1e-12)


@pytest.mark.parametrize(("T", "N", "M"), HORIZONS)
def test_g_columns_beyond_the_diagonal_are_zero_and_blocks_are_toeplitz(
    T: float, N: int, M: int
) -> None:
    G = PredictionModel.build(T, N, M).G
    for i in range(N):
        for j in range(M):
            block = G[3 * i : 3 * i + 3, 3 * j : 3 * j + 3]
            if j > i:
                np.testing.assert_array_equal(block, 0.0)
            else:
                # Output at step i+1 from a unit increment at step j: that acceleration step
                # then acts for n = i - j + 1 periods from rest, moving the position by
                # (n T)^2 / 2 (the step response of the ZOH double integrator).
                n = i - j + 1
                np.testing.assert_allclose(block, 0.5 * T * T * n * n * np.eye(3), rtol=1e-12)


@pytest.mark.parametrize(("T", "N", "M"), HORIZONS)
def test_prediction_matches_the_original_double_integrator_end_to_end(
    T: float, N: int, M: int
) -> None:
    """x_{k+1} = A x_k + B u_k with u_k = u_{k-1} + du_k, started from x_{k-1}, x_k, u_{k-1}."""
    model = PredictionModel.build(T, N, M)
    A, B = _double_integrator(T)
    rng = np.random.default_rng(7 * N + M)
    for _ in range(5):
        x_prev = rng.normal(size=6)
        u_prev_prev = rng.normal(size=3)  # the input that took x_{k-1} to x_k
        x = A @ x_prev + B @ u_prev_prev
        dU = rng.normal(size=(M, 3))
        u = u_prev_prev.copy()
        positions = []
        state = x.copy()
        for i in range(N):
            if i < M:
                u = u + dU[i]
            state = A @ state + B @ u
            positions.append(state[:3])
        z = PredictionModel.augmented_state(x, x_prev)
        np.testing.assert_allclose(z, np.concatenate([x - x_prev, x[:3]]))
        np.testing.assert_allclose(
            model.predict(z, dU.ravel()), np.concatenate(positions), rtol=1e-10, atol=1e-10
        )


def test_free_response_of_a_hovering_vehicle_stays_put() -> None:
    model = PredictionModel.build(0.1, 20, 20)
    x = np.array([1.0, 2.0, 3.0, 0.0, 0.0, 0.0])
    z = PredictionModel.augmented_state(x, x)
    np.testing.assert_allclose(model.free_response(z), np.tile(x[:3], 20), atol=1e-14)


def test_free_response_of_a_coasting_vehicle_keeps_its_velocity_and_acceleration() -> None:
    # dx carries the last velocity change, so with dU = 0 the free response keeps the last
    # input a = u_{k-1} held: r_i = r + v i T + a (i T)^2 / 2 (exact under ZOH).
    T, N = 0.1, 10
    model = PredictionModel.build(T, N, 3)
    A, B = _double_integrator(T)
    a = np.array([0.5, -1.0, 2.0])
    x_prev = np.array([0.0, 0.0, 0.0, 1.0, 2.0, 3.0])
    x = A @ x_prev + B @ a
    free = model.free_response(PredictionModel.augmented_state(x, x_prev)).reshape(N, 3)
    for i in range(1, N + 1):
        expected = x[:3] + x[3:] * i * T + a * (i * T) ** 2 / 2
        np.testing.assert_allclose(free[i - 1], expected, atol=1e-12)


@pytest.mark.parametrize("M", [1, 3, 8])
def test_t_m_turns_increments_into_cumulative_inputs(M: int) -> None:
    model = PredictionModel.build(0.1, 10, M)
    rng = np.random.default_rng(M)
    u_prev = rng.normal(size=3)
    dU = rng.normal(size=(M, 3))
    U = np.tile(u_prev, M) + model.T_M @ dU.ravel()
    np.testing.assert_allclose(U.reshape(M, 3), u_prev + np.cumsum(dU, axis=0), atol=1e-14)
    np.testing.assert_array_equal(model.T_M, np.kron(np.tril(np.ones((M, M))), np.eye(3)))


@pytest.mark.parametrize("period", [0.0, -0.1, math.nan, math.inf])
def test_build_refuses_a_bad_period(period: float) -> None:
    with pytest.raises(ConfigError, match=r"> 0 \[s\]") as info:
        PredictionModel.build(period, 10, 5)
    assert info.value.field == "controller.period"


@pytest.mark.parametrize("horizon", [0, -3, 2.5, math.nan, math.inf])
def test_build_refuses_a_horizon_that_is_not_a_positive_integer(horizon: float) -> None:
    with pytest.raises(ConfigError, match="integer >= 1") as info:
        PredictionModel.build(0.1, horizon, 1)  # type: ignore[arg-type]
    assert info.value.field == "controller.horizon"


@pytest.mark.parametrize("control_horizon", [0, 11, 2.5, math.nan])
def test_build_refuses_a_control_horizon_outside_one_to_n(control_horizon: float) -> None:
    with pytest.raises(ConfigError, match=r"1 <= M <= N = 10") as info:
        PredictionModel.build(0.1, 10, control_horizon)  # type: ignore[arg-type]
    assert info.value.field == "controller.control_horizon"


def test_build_accepts_integral_floats_for_the_horizons() -> None:
    model = PredictionModel.build(0.1, 10.0, 4.0)  # type: ignore[arg-type]
    assert (model.horizon, model.control_horizon) == (10, 4)
    assert isinstance(model.horizon, int)
