"""The compiled arithmetic of :class:`~waypoint_mpc.estimation.kalman.KalmanEstimator`
(docs/method.md §13): one axis at a time, state ``[p, v, d]`` (position [m], velocity [m/s],
disturbance acceleration [m/s^2]); the three axes share no covariance (isotropic noise, a
ground-frame model), so each is a 3-state filter. Scalar code throughout: the matrices are
3x3, where a BLAS call or an allocation costs more than the arithmetic.

The delayed horizon is one buffer, a row per IMU tick (one array, so that a call hands
numba few arguments): the tick's time, the state ``x[k, j]`` (axis ``k``, ``[p, v, d]``)
and covariance ``P[k, i, j]`` after it, and its inputs (the command ``u`` (3,), the
measured acceleration (3,), whether there was one, the interval ``dt``); the slices below.
"""

from __future__ import annotations

import math

import numpy as np

from waypoint_mpc.compilation import compiled, inlined

TIME = 0
STATE = 1  # 9 entries: x[k, j] at STATE + 3 k + j
COVARIANCE = 10  # 27 entries: P[k, i, j] at COVARIANCE + 9 k + 3 i + j
COMMAND = 37
ACCELERATION = 40
MEASURED = 43
DT = 44
ROW = 45

# Noise vector entries: [qv2, qd2, r_imu, gravity, r_position, r_velocity].
QV2, QD2, R_IMU, GRAVITY, R_POSITION, R_VELOCITY = range(6)


@inlined
def _propagate_axis(row: np.ndarray, k: int, u: float, dt: float, qv2: float, qd2: float) -> None:
    """``x <- F x + G u``, ``P <- F P F^T + Q`` for axis ``k`` (method.md §13, eq. 13.2-13.3):
    ``F = [[1, dt, dt^2/2], [0, 1, dt], [0, 0, 1]]``; ``Q`` of white acceleration (density^2
    ``qv2``) on ``v`` and a random-walk disturbance (density^2 ``qd2``), integrated exactly."""
    x = STATE + 3 * k
    c = COVARIANCE + 9 * k
    h = 0.5 * dt * dt
    w = u + row[x + 2]
    row[x] += dt * row[x + 1] + h * w
    row[x + 1] += dt * w
    # F P (rows combine), then (F P) F^T (columns combine), in place.
    for j in range(3):
        row[c + j] += dt * row[c + 3 + j] + h * row[c + 6 + j]
        row[c + 3 + j] += dt * row[c + 6 + j]
    for i in range(3):
        r = c + 3 * i
        row[r] += dt * row[r + 1] + h * row[r + 2]
        row[r + 1] += dt * row[r + 2]
    d2 = dt * dt
    d3 = d2 * dt
    d4 = d3 * dt
    d5 = d4 * dt
    q01 = qv2 * d2 / 2.0 + qd2 * d4 / 8.0
    q02 = qd2 * d3 / 6.0
    q12 = qd2 * d2 / 2.0
    row[c] += qv2 * d3 / 3.0 + qd2 * d5 / 20.0
    row[c + 4] += qv2 * dt + qd2 * d3 / 3.0
    row[c + 8] += qd2 * dt
    row[c + 1] += q01
    row[c + 3] += q01
    row[c + 2] += q02
    row[c + 6] += q02
    row[c + 5] += q12
    row[c + 7] += q12


@inlined
def _fuse_scalar(row: np.ndarray, k: int, index: int, innovation: float, r: float) -> float:
    """Fuse a measurement of state ``index`` of axis ``k`` with ``innovation`` and variance
    ``r``; returns ``innovation^2 / S``."""
    x = STATE + 3 * k
    c = COVARIANCE + 9 * k
    S = row[c + 4 * index] + r
    k0 = row[c + index] / S
    k1 = row[c + 3 + index] / S
    k2 = row[c + 6 + index] / S
    row[x] += k0 * innovation
    row[x + 1] += k1 * innovation
    row[x + 2] += k2 * innovation
    base = c + 3 * index
    r0, r1, r2 = row[base], row[base + 1], row[base + 2]
    row[c] -= k0 * r0
    row[c + 1] -= k0 * r1
    row[c + 2] -= k0 * r2
    row[c + 3] -= k1 * r0
    row[c + 4] -= k1 * r1
    row[c + 5] -= k1 * r2
    row[c + 6] -= k2 * r0
    row[c + 7] -= k2 * r1
    row[c + 8] -= k2 * r2
    return innovation * innovation / S


@inlined
def _tick(row: np.ndarray, noise: np.ndarray) -> None:
    """One IMU tick on every axis from the previous tick's state (already copied into
    ``row``): propagate, then fuse the measured acceleration ``a = u + d + n`` (eq. 13.4)."""
    dt = row[DT]
    for k in range(3):
        u = row[COMMAND + k]
        _propagate_axis(row, k, u, dt, noise[QV2], noise[QD2])
        if row[MEASURED] != 0.0:
            innovation = row[ACCELERATION + k] - u - row[STATE + 3 * k + 2]
            _fuse_scalar(row, k, 2, innovation, noise[R_IMU])


@inlined
def _fuse_fix(
    row: np.ndarray, position: np.ndarray, velocity: np.ndarray, rp: float, rv: float
) -> float:
    """Fuse a position and velocity fix (variances ``rp``, ``rv``) per axis (eq. 13.5), as
    two sequential scalar updates (the noises are independent, so this is the joint
    update); returns the NIS summed over the axes (6 degrees of freedom: each axis's two
    scalar terms add up to its joint NIS)."""
    nis = 0.0
    for k in range(3):
        x = STATE + 3 * k
        nis += _fuse_scalar(row, k, 0, position[k] - row[x], rp)
        nis += _fuse_scalar(row, k, 1, velocity[k] - row[x + 1], rv)
    return nis


@compiled
def replay(buffer: np.ndarray, first: int, stop: int, noise: np.ndarray) -> None:
    """Recompute the rows ``first .. stop-1`` from the one before each, with their own
    inputs (the re-propagation after a delayed fix, method.md §13.3)."""
    for i in range(first, stop):
        row = buffer[i]
        previous = buffer[i - 1]
        for j in range(STATE, COMMAND):
            row[j] = previous[j]
        _tick(row, noise)


@inlined
def _append_ticks(
    buffer: np.ndarray,
    first: int,
    ticks: int,
    forces: np.ndarray,
    attitudes: np.ndarray,
    rotate: bool,
    u: np.ndarray,
    dt: float,
    noise: np.ndarray,
) -> None:
    """Write ``ticks`` rows after row ``first - 1`` (inputs already checked finite): with
    ``forces`` of ``ticks`` rows (body frame; rotated by ``attitudes`` when ``rotate``;
    gravity added) the ticks carry an IMU sample, with no rows none; then propagate them."""
    n = forces.shape[0]
    start = buffer[first - 1, TIME]
    for j in range(ticks):
        row = buffer[first + j]
        for k in range(3):
            a = 0.0
            if n:
                if rotate:
                    a = (
                        attitudes[j, k, 0] * forces[j, 0]
                        + attitudes[j, k, 1] * forces[j, 1]
                        + attitudes[j, k, 2] * forces[j, 2]
                    )
                else:
                    a = forces[j, k]
            row[ACCELERATION + k] = a
            row[COMMAND + k] = u[k]
        row[ACCELERATION + 2] -= noise[GRAVITY] if n else 0.0
        row[MEASURED] = 1.0 if n else 0.0
        row[DT] = dt
        row[TIME] = start + dt * (j + 1)
    replay(buffer, first, first + ticks, noise)


@inlined
def _inputs_valid(
    ticks: int, forces: np.ndarray, attitudes: np.ndarray, u: np.ndarray, dt: float
) -> bool:
    """Shapes as :func:`period` documents them, and every number finite."""
    if ticks == 0:
        return True
    n = forces.shape[0]
    rotate = attitudes.shape[0] > 0
    if u.shape[0] != 3 or forces.shape[1] != 3 or (n != 0 and n != ticks):
        return False
    if rotate and (attitudes.shape[0] != n or attitudes.shape[1] != 3 or attitudes.shape[2] != 3):
        return False
    if not (math.isfinite(dt) and dt > 0.0):
        return False
    for value in u:
        if not math.isfinite(value):
            return False
    for j in range(n):
        for k in range(3):
            a = forces[j, k]
            if rotate:
                a = (
                    attitudes[j, k, 0] * forces[j, 0]
                    + attitudes[j, k, 1] * forces[j, 1]
                    + attitudes[j, k, 2] * forces[j, 2]
                )
            if not math.isfinite(a):
                return False
    return True


@inlined
def _fuse_one(
    buffer: np.ndarray,
    count: int,
    stamp: float,
    position: np.ndarray,
    velocity: np.ndarray,
    noise: np.ndarray,
) -> tuple[int, float]:
    """Fuse a fix stamped ``stamp`` into the row nearest it (within half a tick) and
    re-propagate the rows after it (method.md §13.3). Returns (the row, the NIS), or
    (-1, NaN) when the stamp lies before the first row (a stale fix)."""
    half = 0.5 * buffer[count - 1, DT] if count > 1 else 0.0
    j = count - 1
    while j > 0 and buffer[j, TIME] > stamp + half + 1e-9:  # fixes are recent: scan back
        j -= 1
    if abs(buffer[j, TIME] - stamp) > max(half, 1e-9) + 1e-9:
        return -1, math.nan
    nis = _fuse_fix(buffer[j], position, velocity, noise[R_POSITION], noise[R_VELOCITY])
    replay(buffer, j + 1, count, noise)
    return j, nis


BAD_INPUT = -1
""":func:`period`'s answer for IMU samples, a command or an interval that are not finite
or not of the documented shapes."""
NON_FINITE_FIX = -2
"""... for a fix that is not finite."""
FIX_FROM_THE_FUTURE = -3
"""... for a fix stamped after the filter's time (once the period's ticks are added)."""

# A fix's row in a batch of fixes: its stamp [s], position [m], velocity [m/s], and what
# fusing it did: the buffer row it was fused at (-1: stale) and its NIS.
FIX_STAMP, FIX_POSITION, FIX_VELOCITY, FIX_ROW, FIX_NIS, FIX_WIDTH = 0, 1, 4, 7, 8, 9


@compiled
def period(
    buffer: np.ndarray,
    count: int,
    ticks: int,
    forces: np.ndarray,
    attitudes: np.ndarray,
    u: np.ndarray,
    dt: float,
    noise: np.ndarray,
    n_fixes: int,
    fixes: np.ndarray,
    estimate: np.ndarray,
) -> int:
    """A controller period of the filter in one call (method.md §13.3): append ``ticks``
    IMU ticks of ``dt`` under the command ``u`` (3,) after row ``count - 1`` (``forces``
    (ticks, 3), body frame, rotated by ``attitudes`` (ticks, 3, 3) unless that has no rows;
    ``forces`` with no rows: ticks without an IMU sample), then fuse the first ``n_fixes``
    rows of ``fixes`` (``FIX_WIDTH`` columns) at their stamps, each with the
    re-propagation since, in order, writing each one's ``FIX_ROW`` and ``FIX_NIS``;
    ``estimate`` (3, 3) gets the last row's ``[p, v, d]`` (rows) per axis (columns).
    Returns the new row count, or a negative code (:data:`BAD_INPUT`,
    :data:`NON_FINITE_FIX`, :data:`FIX_FROM_THE_FUTURE`) having changed nothing the filter
    reads. The caller preallocates every array: the period allocates nothing."""
    if not _inputs_valid(ticks, forces, attitudes, u, dt):
        return BAD_INPUT
    last = buffer[count - 1, TIME] + dt * ticks if ticks else buffer[count - 1, TIME]
    last_dt = dt if ticks else buffer[count - 1, DT]
    half = 0.5 * last_dt if count + ticks > 1 else 0.0
    for i in range(n_fixes):
        for c in range(FIX_ROW):
            if not math.isfinite(fixes[i, c]):
                return NON_FINITE_FIX
        if fixes[i, FIX_STAMP] > last + half + 1e-9:
            return FIX_FROM_THE_FUTURE
    if ticks:
        rotate = attitudes.shape[0] > 0
        _append_ticks(buffer, count, ticks, forces, attitudes, rotate, u, dt, noise)
    count += ticks
    for i in range(n_fixes):
        fix = fixes[i]
        j, nis = _fuse_one(
            buffer,
            count,
            fix[FIX_STAMP],
            fix[FIX_POSITION:FIX_VELOCITY],
            fix[FIX_VELOCITY:FIX_ROW],
            noise,
        )
        fix[FIX_ROW] = j
        fix[FIX_NIS] = nis
    row = buffer[count - 1]
    for k in range(3):
        for s in range(3):
            estimate[s, k] = row[STATE + 3 * k + s]
    return count
