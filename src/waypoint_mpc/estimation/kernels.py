"""The compiled arithmetic of :class:`~waypoint_mpc.estimation.kalman.KalmanEstimator`
(docs/method.md §12): one axis at a time, state ``[p, v, d]`` (position [m], velocity [m/s],
disturbance acceleration [m/s^2]); the three axes share no covariance (isotropic noise, a
ground-frame model), so each is a 3-state filter. Scalar code throughout: the matrices are
3x3, where a BLAS call or an allocation costs more than the arithmetic.

Buffers (the delayed horizon): entry ``i`` holds the time, the state ``(3 axes, 3)`` and the
covariance ``(3 axes, 3, 3)`` after the IMU tick ``i``, with that tick's inputs (the command
``u`` (3,), the measured acceleration (3,), whether there was one, the interval ``dt``).
"""

from __future__ import annotations

import math

import numpy as np

from waypoint_mpc.compilation import compiled, inlined


@inlined
def _propagate_axis(
    x: np.ndarray, P: np.ndarray, u: float, dt: float, qv2: float, qd2: float
) -> None:
    """``x <- F x + G u``, ``P <- F P F^T + Q`` for one axis (method.md §12, eq. 12.2-12.3):
    ``F = [[1, dt, dt^2/2], [0, 1, dt], [0, 0, 1]]``; ``Q`` of white acceleration (density^2
    ``qv2``) on ``v`` and a random-walk disturbance (density^2 ``qd2``), integrated exactly."""
    h = 0.5 * dt * dt
    w = u + x[2]
    x[0] += dt * x[1] + h * w
    x[1] += dt * w
    # F P: rows combine; then (F P) F^T: columns combine.
    a = np.empty((3, 3))
    for j in range(3):
        a[0, j] = P[0, j] + dt * P[1, j] + h * P[2, j]
        a[1, j] = P[1, j] + dt * P[2, j]
        a[2, j] = P[2, j]
    for i in range(3):
        P[i, 0] = a[i, 0] + dt * a[i, 1] + h * a[i, 2]
        P[i, 1] = a[i, 1] + dt * a[i, 2]
        P[i, 2] = a[i, 2]
    d2 = dt * dt
    d3 = d2 * dt
    d4 = d3 * dt
    d5 = d4 * dt
    q01 = qv2 * d2 / 2.0 + qd2 * d4 / 8.0
    q02 = qd2 * d3 / 6.0
    q12 = qd2 * d2 / 2.0
    P[0, 0] += qv2 * d3 / 3.0 + qd2 * d5 / 20.0
    P[1, 1] += qv2 * dt + qd2 * d3 / 3.0
    P[2, 2] += qd2 * dt
    P[0, 1] += q01
    P[1, 0] += q01
    P[0, 2] += q02
    P[2, 0] += q02
    P[1, 2] += q12
    P[2, 1] += q12


@inlined
def _fuse_scalar(x: np.ndarray, P: np.ndarray, index: int, innovation: float, r: float) -> float:
    """Fuse a measurement of state ``index`` with ``innovation`` and variance ``r``; returns
    ``innovation^2 / S``."""
    S = P[index, index] + r
    k0 = P[0, index] / S
    k1 = P[1, index] / S
    k2 = P[2, index] / S
    x[0] += k0 * innovation
    x[1] += k1 * innovation
    x[2] += k2 * innovation
    r0, r1, r2 = P[index, 0], P[index, 1], P[index, 2]
    P[0, 0] -= k0 * r0
    P[0, 1] -= k0 * r1
    P[0, 2] -= k0 * r2
    P[1, 0] -= k1 * r0
    P[1, 1] -= k1 * r1
    P[1, 2] -= k1 * r2
    P[2, 0] -= k2 * r0
    P[2, 1] -= k2 * r1
    P[2, 2] -= k2 * r2
    return innovation * innovation / S


@inlined
def _tick(
    x: np.ndarray,
    P: np.ndarray,
    u: np.ndarray,
    a: np.ndarray,
    measured: bool,
    dt: float,
    qv2: float,
    qd2: float,
    r: float,
) -> None:
    """One IMU tick on every axis: propagate, then fuse the measured acceleration
    ``a = u + d + n`` (variance ``r``, eq. 12.4)."""
    for k in range(3):
        _propagate_axis(x[k], P[k], u[k], dt, qv2, qd2)
        if measured:
            _fuse_scalar(x[k], P[k], 2, a[k] - u[k] - x[k, 2], r)


@compiled
def propagate(
    x: np.ndarray, P: np.ndarray, u: np.ndarray, dt: float, qv2: float, qd2: float
) -> None:
    """``x <- F x + G u``, ``P <- F P F^T + Q`` in place for every axis (eq. 12.2, 12.3)."""
    for k in range(3):
        _propagate_axis(x[k], P[k], u[k], dt, qv2, qd2)


@compiled
def fuse_fix(
    x: np.ndarray, P: np.ndarray, position: np.ndarray, velocity: np.ndarray, rp: float, rv: float
) -> float:
    """Fuse a position and velocity fix (variances ``rp``, ``rv``) per axis (eq. 12.5), as
    two sequential scalar updates (the noises are independent, so this is the joint
    update); returns the normalised innovation squared summed over the axes (6 degrees of
    freedom: the two scalar terms of each axis add up to its joint NIS)."""
    nis = 0.0
    for k in range(3):
        nis += _fuse_scalar(x[k], P[k], 0, position[k] - x[k, 0], rp)
        nis += _fuse_scalar(x[k], P[k], 1, velocity[k] - x[k, 1], rv)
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
    noise: np.ndarray,
) -> None:
    """Recompute the entries ``first .. stop-1`` from the one before each, with their own
    inputs (the re-propagation after a delayed fix, method.md §12.3). ``noise`` is
    ``[qv2, qd2, r]``: the two process densities squared and the IMU's variance."""
    for i in range(first, stop):
        states[i] = states[i - 1]
        covariances[i] = covariances[i - 1]
        _tick(
            states[i],
            covariances[i],
            commands[i],
            accelerations[i],
            measured[i],
            dts[i],
            noise[0],
            noise[1],
            noise[2],
        )


@compiled
def advance(
    times: np.ndarray,
    states: np.ndarray,
    covariances: np.ndarray,
    commands: np.ndarray,
    accelerations: np.ndarray,
    measured: np.ndarray,
    dts: np.ndarray,
    first: int,
    forces: np.ndarray,
    attitudes: np.ndarray,
    rotate: bool,
    u: np.ndarray,
    dt: float,
    noise: np.ndarray,
) -> bool:
    """Append one tick per row of ``forces`` (n, 3) (body frame; rotated by ``attitudes``
    (n, 3, 3) when ``rotate``; gravity ``noise[3]`` added) from entry ``first - 1``.
    Returns False (writing nothing) when an input is not finite."""
    n = forces.shape[0]
    for value in forces.ravel():
        if not math.isfinite(value):
            return False
    for value in u:
        if not math.isfinite(value):
            return False
    for j in range(n):
        i = first + j
        for k in range(3):
            if rotate:
                accelerations[i, k] = (
                    attitudes[j, k, 0] * forces[j, 0]
                    + attitudes[j, k, 1] * forces[j, 1]
                    + attitudes[j, k, 2] * forces[j, 2]
                )
            else:
                accelerations[i, k] = forces[j, k]
            commands[i, k] = u[k]
        if not (
            math.isfinite(accelerations[i, 0])
            and math.isfinite(accelerations[i, 1])
            and math.isfinite(accelerations[i, 2])
        ):
            return False
        accelerations[i, 2] -= noise[3]
        measured[i] = True
        dts[i] = dt
        times[i] = times[first - 1] + dt * (j + 1)
    replay(states, covariances, commands, accelerations, measured, dts, first, first + n, noise)
    return True


@compiled
def fuse_delayed(
    times: np.ndarray,
    states: np.ndarray,
    covariances: np.ndarray,
    commands: np.ndarray,
    accelerations: np.ndarray,
    measured: np.ndarray,
    dts: np.ndarray,
    count: int,
    stamp: float,
    position: np.ndarray,
    velocity: np.ndarray,
    noise: np.ndarray,
) -> tuple[int, float]:
    """Fuse a fix stamped ``stamp`` into the entry nearest it (within half a tick) and
    re-propagate the entries after it (method.md §12.3). Returns (the entry, the NIS), or
    (-1, NaN) when the stamp lies before the first entry (a stale fix).
    ``noise`` is ``[qv2, qd2, r_imu, gravity, r_position, r_velocity]``."""
    j = int(np.searchsorted(times[:count], stamp))
    if j == count or (j > 0 and stamp - times[j - 1] < times[j] - stamp):
        j -= 1
    half = 0.5 * dts[count - 1] if count > 1 else 0.0
    if j < 0 or abs(times[j] - stamp) > max(half, 1e-9) + 1e-9:
        return -1, math.nan
    nis = fuse_fix(states[j], covariances[j], position, velocity, noise[4], noise[5])
    replay(states, covariances, commands, accelerations, measured, dts, j + 1, count, noise)
    return j, nis
