"""What the MPC believes: the incremental double-integrator model and its predictions.

docs/method.md §2: state ``x = [r; r']`` (6), input ``u = F/m + g`` [m/s^2] (3), output ``y = r``;
zero-order hold with period ``T`` [s]; incremental form ``z = [dx; y]`` (9). This module
knows nothing of any plant.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from waypoint_mpc.errors import ConfigError

FloatArray = NDArray[np.float64]


def _is_integer(value: float) -> bool:
    """True for an integral number; False (not an exception) for NaN, inf or non-numbers."""
    try:
        return int(value) == value
    except (TypeError, ValueError, OverflowError):
        return False


def _frozen(a: FloatArray) -> FloatArray:
    a.setflags(write=False)
    return a


@dataclass(frozen=True, slots=True, eq=False)
class PredictionModel:
    """The incremental model and the horizon matrices ``Y = F z + G dU`` (docs/method.md §2).

    Attributes:
        period: sampling period ``T`` [s].
        horizon: prediction horizon ``N`` (steps).
        control_horizon: ``M <= N``; ``du = 0`` beyond it.
        A, B, C: discrete double integrator (6x6, 6x3, 3x6) [4.7].
        Abar, Bbar, Cbar: incremental form (9x9, 9x3, 3x9) [4.9-4.16].
        F: free-response matrix (3N x 9). G: forced-response matrix (3N x 3M).
        T_M: block lower-triangular matrix of I3 blocks (3M x 3M): ``U = [u_{k-1}]_M + T_M dU``.
    """

    period: float
    horizon: int
    control_horizon: int
    A: FloatArray
    B: FloatArray
    C: FloatArray
    Abar: FloatArray
    Bbar: FloatArray
    Cbar: FloatArray
    F: FloatArray
    G: FloatArray
    T_M: FloatArray

    @classmethod
    def build(cls, period: float, horizon: int, control_horizon: int) -> PredictionModel:
        """Build every matrix for period ``T`` [s], horizon ``N`` and control horizon ``M``."""
        if not (np.isfinite(period) and period > 0.0):
            raise ConfigError("controller.period", period, "sampling period must be > 0 [s]")
        if not _is_integer(horizon) or horizon < 1:
            raise ConfigError(
                "controller.horizon", horizon, "prediction horizon N must be an integer >= 1"
            )
        if not _is_integer(control_horizon) or not 1 <= control_horizon <= horizon:
            raise ConfigError(
                "controller.control_horizon",
                control_horizon,
                f"control horizon M must be an integer with 1 <= M <= N = {horizon}",
            )
        T, N, M = float(period), int(horizon), int(control_horizon)
        I3, Z3 = np.eye(3), np.zeros((3, 3))
        A = np.block([[I3, T * I3], [Z3, I3]])
        B = np.vstack([0.5 * T**2 * I3, T * I3])
        C = np.hstack([I3, Z3])
        Abar = np.block([[A, np.zeros((6, 3))], [C @ A, I3]])
        Bbar = np.vstack([B, C @ B])
        Cbar = np.hstack([np.zeros((3, 6)), I3])

        # Markov parameters Cbar Abar^i Bbar (i = 0..N-1) and Cbar Abar^i (i = 1..N).
        F = np.empty((3 * N, 9))
        markov = np.empty((N, 3, 3))
        power = np.eye(9)
        for i in range(N):
            markov[i] = Cbar @ power @ Bbar
            power = power @ Abar
            F[3 * i : 3 * i + 3] = Cbar @ power
        G = np.zeros((3 * N, 3 * M))
        for i in range(N):
            for j in range(min(i + 1, M)):
                G[3 * i : 3 * i + 3, 3 * j : 3 * j + 3] = markov[i - j]
        T_M = np.asarray(np.kron(np.tril(np.ones((M, M))), I3), dtype=np.float64)
        return cls(
            period=T,
            horizon=N,
            control_horizon=M,
            A=_frozen(A),
            B=_frozen(B),
            C=_frozen(C),
            Abar=_frozen(Abar),
            Bbar=_frozen(Bbar),
            Cbar=_frozen(Cbar),
            F=_frozen(F),
            G=_frozen(G),
            T_M=_frozen(T_M),
        )

    @staticmethod
    def augmented_state(state: FloatArray, previous_state: FloatArray) -> FloatArray:
        """``z_k = [x_k - x_{k-1}; y_k]`` (9,) from ``x_k``, ``x_{k-1}`` (each (6,) [r; r'])."""
        return np.concatenate([state - previous_state, state[:3]])

    def free_response(self, z: FloatArray) -> FloatArray:
        """``f_k = F z_k`` [m], (3N,): the predicted positions if ``dU = 0``."""
        return self.F @ z

    def predict(self, z: FloatArray, dU: FloatArray) -> FloatArray:
        """``Y_k = F z_k + G dU_k`` [m], (3N,)."""
        return self.F @ z + self.G @ dU
