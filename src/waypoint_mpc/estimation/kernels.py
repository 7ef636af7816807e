"""The compiled arithmetic of :class:`~waypoint_mpc.estimation.kalman.KalmanEstimator`
(docs/method.md §13): one axis at a time, state ``[p, v, d]`` (position [m], velocity [m/s],
disturbance acceleration [m/s^2]); the three axes share no covariance (isotropic noise, a
ground-frame model), so each is a 3-state filter. Each axis starts from the same prior,
has the same noise and is measured at the same instants, so the three covariances are
one: it is propagated and updated once a tick and its gains serve every axis (the
arithmetic each axis's own copy would get, a third of the work). Scalar code throughout:
the matrices are 3x3, where a BLAS call or an allocation costs more than the arithmetic.

The delayed horizon is one buffer, a row per IMU tick (one array, so that a call hands
numba few arguments): the tick's time, the state ``x[k, j]`` (axis ``k``, ``[p, v, d]``)
and the axes' covariance ``P[i, j]`` after it, and its inputs (the command ``u`` (3,), the
measured acceleration (3,), whether there was one, the interval ``dt``); the slices below.
"""

from __future__ import annotations

import math

import numpy as np

from waypoint_mpc.compilation import compiled, inlined

TIME = 0
STATE = 1  # 9 entries: x[k, j] at STATE + 3 k + j
COVARIANCE = 10  # 9 entries: P[i, j] at COVARIANCE + 3 i + j, every axis's
COMMAND = 19
ACCELERATION = 22
MEASURED = 25
DT = 26
ROW = 27

# Noise vector entries: [qv2, qd2, r_imu, gravity, r_position, r_velocity].
QV2, QD2, R_IMU, GRAVITY, R_POSITION, R_VELOCITY = range(6)


@inlined
def _propagate_state(row: np.ndarray, k: int, u: float, dt: float) -> None:
    """``x <- F x + G u`` for axis ``k`` (method.md §13, eq. 13.2):
    ``F = [[1, dt, dt^2/2], [0, 1, dt], [0, 0, 1]]``, ``G = [dt^2/2, dt, 0]``."""
    x = STATE + 3 * k
    h = 0.5 * dt * dt
    w = u + row[x + 2]
    row[x] += dt * row[x + 1] + h * w
    row[x + 1] += dt * w


@inlined
def _propagate_covariance(row: np.ndarray, dt: float, qv2: float, qd2: float) -> None:
    """``P <- F P F^T + Q`` (eq. 13.3): ``Q`` of white acceleration (density^2 ``qv2``) on
    ``v`` and a random-walk disturbance (density^2 ``qd2``), integrated exactly."""
    c = COVARIANCE
    h = 0.5 * dt * dt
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
def _fuse_axis(row: np.ndarray, k: int, innovation: float, k0: float, k1: float, k2: float) -> None:
    """Axis ``k``'s state update with the gains ``k0, k1, k2`` for ``innovation``."""
    x = STATE + 3 * k
    row[x] += k0 * innovation
    row[x + 1] += k1 * innovation
    row[x + 2] += k2 * innovation


@inlined
def _fuse_scalars(
    row: np.ndarray, index: int, i0: float, i1: float, i2: float, r: float
) -> tuple[float, float, float]:
    """Fuse a measurement of state ``index`` on every axis, innovations ``i0, i1, i2``
    with variance ``r``: the axes' one gain, each axis's state, the covariance once;
    returns each axis's ``innovation^2 / S``."""
    c = COVARIANCE
    S = row[c + 4 * index] + r
    k0 = row[c + index] / S
    k1 = row[c + 3 + index] / S
    k2 = row[c + 6 + index] / S
    _fuse_axis(row, 0, i0, k0, k1, k2)
    _fuse_axis(row, 1, i1, k0, k1, k2)
    _fuse_axis(row, 2, i2, k0, k1, k2)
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
    return i0 * i0 / S, i1 * i1 / S, i2 * i2 / S


@inlined
def _tick(row: np.ndarray, noise: np.ndarray) -> None:
    """One IMU tick on every axis from the previous tick's state (already copied into
    ``row``): propagate, then fuse the measured acceleration ``a = u + d + n`` (eq. 13.4)."""
    dt = row[DT]
    for k in range(3):
        _propagate_state(row, k, row[COMMAND + k], dt)
    _propagate_covariance(row, dt, noise[QV2], noise[QD2])
    if row[MEASURED] != 0.0:
        a = ACCELERATION
        u = COMMAND
        d = STATE + 2
        _fuse_scalars(
            row,
            2,
            row[a] - row[u] - row[d],
            row[a + 1] - row[u + 1] - row[d + 3],
            row[a + 2] - row[u + 2] - row[d + 6],
            noise[R_IMU],
        )


@inlined
def _fuse_fix(
    row: np.ndarray, position: np.ndarray, velocity: np.ndarray, rp: float, rv: float
) -> float:
    """Fuse a position and velocity fix (variances ``rp``, ``rv``) (eq. 13.5), as two
    sequential scalar updates (the noises are independent, so this is the joint update);
    returns the NIS summed over the axes (6 degrees of freedom: each axis's two scalar
    terms add up to its joint NIS), added axis by axis."""
    x = STATE
    p0, p1, p2 = _fuse_scalars(
        row, 0, position[0] - row[x], position[1] - row[x + 3], position[2] - row[x + 6], rp
    )
    x = STATE + 1
    v0, v1, v2 = _fuse_scalars(
        row, 1, velocity[0] - row[x], velocity[1] - row[x + 3], velocity[2] - row[x + 6], rv
    )
    nis = 0.0
    nis += p0
    nis += v0
    nis += p1
    nis += v1
    nis += p2
    nis += v2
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
def _write_inputs(
    buffer: np.ndarray,
    first: int,
    ticks: int,
    forces: np.ndarray,
    attitudes: np.ndarray,
    u: np.ndarray,
    dt: float,
    noise: np.ndarray,
) -> bool:
    """Write the inputs of ``ticks`` rows after row ``first - 1`` (rows the filter does not
    read yet): with ``forces`` of ``ticks`` rows (body frame; rotated by ``attitudes``
    unless that has no rows; gravity added) the ticks carry an IMU sample, with no rows
    none. False when a measured acceleration is not finite (checked here, where it is
    computed once)."""
    n = forces.shape[0]
    rotate = attitudes.shape[0] > 0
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
                if not math.isfinite(a):
                    return False
            row[ACCELERATION + k] = a
            row[COMMAND + k] = u[k]
        row[ACCELERATION + 2] -= noise[GRAVITY] if n else 0.0
        row[MEASURED] = 1.0 if n else 0.0
        row[DT] = dt
        row[TIME] = start + dt * (j + 1)
    return True


@inlined
def _inputs_valid(
    ticks: int, forces: np.ndarray, attitudes: np.ndarray, u: np.ndarray, dt: float
) -> bool:
    """Shapes as :func:`period` documents them, and the command and interval finite (the
    measured accelerations: :func:`_write_inputs`)."""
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
    return math.isfinite(u[0]) and math.isfinite(u[1]) and math.isfinite(u[2])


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
BAD_FIXES = -5
"""... for fixes that are not rows of ``FIX_WIDTH`` columns."""
NEED_ROOM = -4
"""... when the buffer or the NIS log must grow first (the caller grows them and calls
again; nothing was changed)."""

# A fix's row in an array of fixes: its stamp [s], position [m], velocity [m/s].
FIX_STAMP, FIX_POSITION, FIX_VELOCITY, FIX_WIDTH = 0, 1, 4, 7

# The filter's counters, one int array that the period updates in place: the buffer's row
# count, the rows the horizon keeps (at the last interval), the NIS values logged, the
# stale fixes, the outliers in a row, whether the last row is not finite; from REPORTS
# on, what the last call did with each of its fixes: the buffer row it was fused at (-1:
# stale).
COUNT, KEEP, NIS_COUNT, STALE, OUTLIERS, NOT_FINITE, REPORTS = range(7)

# The period's settings beside the noise vector (``settings[:6]``): the horizon [s] and
# the NIS gate; after them (from SETTINGS on) the NIS of every fused fix (one array: a
# call hands numba few arguments).
HORIZON, GATE, SETTINGS = 6, 7, 8


@inlined
def _room(buffer: np.ndarray, counters: np.ndarray, ticks: int, dt: float, horizon: float) -> bool:
    """Make room for ``ticks`` rows: past the buffer's end keep the horizon's last rows
    (``counters[KEEP]``, for the interval ``dt``) at its start. False when the buffer must
    first be reallocated (to twice the kept rows, the caller's ``_make_room``)."""
    if counters[KEEP] * dt < horizon:
        counters[KEEP] = math.ceil(horizon / dt) + 2
    count = counters[COUNT]
    size = buffer.shape[0]
    if count + ticks <= size:
        return True
    keep = min(count, counters[KEEP])
    if max(2 * counters[KEEP], keep + ticks + 1) != size:
        return False
    for i in range(keep):
        source = buffer[count - keep + i]
        target = buffer[i]
        for c in range(ROW):
            target[c] = source[c]
    counters[COUNT] = keep
    return True


@inlined
def _book(counters: np.ndarray, nis_log: np.ndarray, j: int, nis: float, gate: float) -> None:
    """Count a fix fused at row ``j`` (-1: stale) with ``nis``: the NIS log, the stale
    fixes, the outliers in a row (NIS beyond ``gate``)."""
    if j < 0:
        counters[STALE] += 1
        return
    nis_log[SETTINGS + counters[NIS_COUNT]] = nis
    counters[NIS_COUNT] += 1
    counters[OUTLIERS] = counters[OUTLIERS] + 1 if not nis <= gate else 0


@compiled
def period(
    buffer: np.ndarray,
    counters: np.ndarray,
    ticks: int,
    forces: np.ndarray,
    attitudes: np.ndarray,
    u: np.ndarray,
    dt: float,
    settings: np.ndarray,
    n_fixes: int,
    fixes: np.ndarray,
    estimate: np.ndarray,
) -> int:
    """A controller period of the filter in one call (method.md §13.3): append ``ticks``
    IMU ticks of ``dt`` under the command ``u`` (3,) after the buffer's last row
    (``forces`` (ticks, 3), body frame, rotated by ``attitudes`` (ticks, 3, 3) unless that
    has no rows; ``forces`` with no rows: ticks without an IMU sample), then fuse the first
    ``n_fixes`` rows of ``fixes`` (``FIX_WIDTH`` columns or more) at their stamps, each
    with the re-propagation since, in order, writing each one's row in ``counters`` (from
    :data:`REPORTS`); the
    fused fixes' NIS go to ``settings`` (after :data:`SETTINGS`) and the ``counters`` are
    updated; ``estimate``
    (3, 3) gets the last row's ``[p, v, d]`` (rows) per axis (columns). ``settings``: the
    noise vector, then :data:`HORIZON` and :data:`GATE`. Returns 0, or a negative code
    (:data:`BAD_INPUT`, :data:`NON_FINITE_FIX`, :data:`FIX_FROM_THE_FUTURE`,
    :data:`BAD_FIXES`, :data:`NEED_ROOM`) having changed nothing the filter reads. The
    caller preallocates every array: the period allocates nothing."""
    if not _inputs_valid(ticks, forces, attitudes, u, dt):
        return BAD_INPUT
    if estimate.shape[0] != 3 or estimate.shape[1] != 3:
        return BAD_INPUT
    count = counters[COUNT]
    last = buffer[count - 1, TIME] + dt * ticks if ticks else buffer[count - 1, TIME]
    last_dt = dt if ticks else buffer[count - 1, DT]
    half = 0.5 * last_dt if count + ticks > 1 else 0.0
    if n_fixes and (fixes.shape[1] < FIX_WIDTH or fixes.shape[0] < n_fixes):
        return BAD_FIXES
    for i in range(n_fixes):
        for c in range(FIX_WIDTH):
            if not math.isfinite(fixes[i, c]):
                return NON_FINITE_FIX
        if fixes[i, FIX_STAMP] > last + half + 1e-9:
            return FIX_FROM_THE_FUTURE
    if SETTINGS + counters[NIS_COUNT] + n_fixes > settings.shape[0]:
        return NEED_ROOM
    if REPORTS + n_fixes > counters.shape[0]:
        return NEED_ROOM
    if ticks:
        if not _room(buffer, counters, ticks, dt, settings[HORIZON]):
            return NEED_ROOM
        count = counters[COUNT]  # (the rows kept may have moved: the same rows)
        if not _write_inputs(buffer, count, ticks, forces, attitudes, u, dt, settings):
            return BAD_INPUT
        replay(buffer, count, count + ticks, settings)
    count += ticks
    counters[COUNT] = count
    for i in range(n_fixes):
        fix = fixes[i]
        j, nis = _fuse_one(
            buffer,
            count,
            fix[FIX_STAMP],
            fix[FIX_POSITION:FIX_VELOCITY],
            fix[FIX_VELOCITY:FIX_WIDTH],
            settings,
        )
        counters[REPORTS + i] = j
        _book(counters, settings, j, nis, settings[GATE])
    row = buffer[count - 1]
    total = 0.0
    for c in range(STATE, COMMAND):
        total += row[c]
    counters[NOT_FINITE] = 0 if math.isfinite(total) else 1
    for k in range(3):
        for s in range(3):
            estimate[s, k] = row[STATE + 3 * k + s]
    return 0
