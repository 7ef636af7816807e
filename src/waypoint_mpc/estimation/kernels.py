"""The compiled arithmetic of :class:`~waypoint_mpc.estimation.kalman.KalmanEstimator`
(docs/method.md §12): one axis at a time, state ``[p, v, d]`` (position [m], velocity [m/s],
disturbance acceleration [m/s^2]); the three axes share no covariance (isotropic noise, a
ground-frame model), so each is a 3-state filter.

Buffers (the delayed horizon): entry ``i`` holds the time, the state ``(3 axes, 3)`` and the
covariance ``(3 axes, 3, 3)`` after the IMU tick ``i``, with that tick's inputs (the command
``u`` (3,), the measured acceleration (3,), whether there was one, the interval ``dt``).
"""

from __future__ import annotations

import numpy as np

from waypoint_mpc.compilation import compiled, inlined


@inlined
def _transition(dt: float) -> np.ndarray:
    F = np.eye(3)
    F[0, 1] = dt
    F[0, 2] = 0.5 * dt * dt
    F[1, 2] = dt
    return F


@inlined
def _process_noise(dt: float, qv2: float, qd2: float) -> np.ndarray:
    """``Q`` of white acceleration (density^2 ``qv2``) on ``v`` and a random-walk disturbance
    (density^2 ``qd2``) on ``d``, integrated exactly over ``dt`` (method.md §12, eq. 12.3)."""
    Q = np.empty((3, 3))
    d2, d3, d4, d5 = dt * dt, dt**3, dt**4, dt**5
    Q[0, 0] = qv2 * d3 / 3.0 + qd2 * d5 / 20.0
    Q[0, 1] = qv2 * d2 / 2.0 + qd2 * d4 / 8.0
    Q[0, 2] = qd2 * d3 / 6.0
    Q[1, 1] = qv2 * dt + qd2 * d3 / 3.0
    Q[1, 2] = qd2 * d2 / 2.0
    Q[2, 2] = qd2 * dt
    Q[1, 0], Q[2, 0], Q[2, 1] = Q[0, 1], Q[0, 2], Q[1, 2]
    return Q


@compiled
def propagate(
    x: np.ndarray, P: np.ndarray, u: np.ndarray, dt: float, qv2: float, qd2: float
) -> None:
    """``x <- F x + G u``, ``P <- F P F^T + Q`` in place for every axis (eq. 12.2, 12.3)."""
    F = _transition(dt)
    Q = _process_noise(dt, qv2, qd2)
    for a in range(3):
        p, v, d = x[a, 0], x[a, 1], x[a, 2]
        w = u[a] + d
        x[a, 0] = p + dt * v + 0.5 * dt * dt * w
        x[a, 1] = v + dt * w
        P[a] = F @ P[a] @ F.T + Q


@compiled
def fuse_acceleration(x: np.ndarray, P: np.ndarray, u: np.ndarray, a: np.ndarray, r: float) -> None:
    """Fuse a measured acceleration ``a = u + d + n`` (variance ``r``) per axis (eq. 12.4)."""
    for k in range(3):
        S = P[k, 2, 2] + r
        y = a[k] - u[k] - x[k, 2]
        K = P[k, :, 2] / S
        x[k] += K * y
        P[k] -= np.outer(K, P[k, 2, :])
        P[k] = 0.5 * (P[k] + P[k].T)


@compiled
def fuse_fix(
    x: np.ndarray, P: np.ndarray, position: np.ndarray, velocity: np.ndarray, rp: float, rv: float
) -> float:
    """Fuse a position and velocity fix (variances ``rp``, ``rv``) per axis (eq. 12.5);
    returns the normalised innovation squared summed over the axes (6 degrees of freedom)."""
    nis = 0.0
    for k in range(3):
        S = np.empty((2, 2))
        S[0, 0] = P[k, 0, 0] + rp
        S[0, 1] = P[k, 0, 1]
        S[1, 0] = P[k, 1, 0]
        S[1, 1] = P[k, 1, 1] + rv
        det = S[0, 0] * S[1, 1] - S[0, 1] * S[1, 0]
        Si = np.empty((2, 2))
        Si[0, 0] = S[1, 1] / det
        Si[1, 1] = S[0, 0] / det
        Si[0, 1] = -S[0, 1] / det
        Si[1, 0] = -S[1, 0] / det
        y = np.empty(2)
        y[0] = position[k] - x[k, 0]
        y[1] = velocity[k] - x[k, 1]
        nis += y[0] * (Si[0, 0] * y[0] + Si[0, 1] * y[1]) + y[1] * (
            Si[1, 0] * y[0] + Si[1, 1] * y[1]
        )
        PH = np.ascontiguousarray(P[k, :, :2])  # P H^T, H = [I2 0]
        K = PH @ Si
        x[k] += K @ y
        P[k] -= K @ np.ascontiguousarray(P[k, :2, :])
        P[k] = 0.5 * (P[k] + P[k].T)
    return nis


@compiled
def replay(
    states: np.ndarray,
    covariances: np.ndarray,
    commands: np.ndarray,
    accelerations: np.ndarray,
    measured: np.ndarray,
    dts: np.ndarray,
    first: int,
    stop: int,
    qv2: float,
    qd2: float,
    r: float,
) -> None:
    """Recompute the entries ``first .. stop-1`` from the one before each, with their own
    inputs (the re-propagation after a delayed fix, method.md §12.3)."""
    for i in range(first, stop):
        states[i] = states[i - 1]
        covariances[i] = covariances[i - 1]
        propagate(states[i], covariances[i], commands[i], dts[i], qv2, qd2)
        if measured[i]:
            fuse_acceleration(states[i], covariances[i], commands[i], accelerations[i], r)


@compiled
def all_finite(x: np.ndarray) -> bool:
    return bool(np.all(np.isfinite(x)))
