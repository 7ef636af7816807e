"""The Kalman filter on position, velocity and a disturbance acceleration (docs/method.md
§13), with EKF2's delayed horizon: every IMU tick's state, covariance and inputs are kept
for ``horizon_s``; a GNSS fix stamped in the past is fused into the state of its own
instant and the ticks since are re-propagated from it.

Model, per ground axis: ``p' = v``, ``v' = u + d + w_v``, ``d' = w_d``, where ``u`` is the
commanded acceleration (what the MPC asked for, ``F/m + g``) and ``d`` the acceleration
the command does not explain (wind, thrust error); ``w_v``, ``w_d`` white, of densities
``unmodelled_acceleration_density`` and ``disturbance_random_walk``. The accelerometer,
rotated to the ground with the vehicle's attitude and with gravity added, measures
``u + d``; a GNSS fix measures ``p`` and ``v``.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any

import numpy as np
from numba.core.errors import NumbaError
from numpy.typing import ArrayLike, NDArray

from waypoint_mpc.errors import ConfigError
from waypoint_mpc.estimation import kernels
from waypoint_mpc.estimation.measurements import GnssFix, ImuSample, finite_vector

FloatArray = NDArray[np.float64]

GRAVITY = 9.81
"""[m/s^2], as ``guidance.commands.GRAVITY`` (estimation sits beside guidance, not above)."""

NIS_GATE = 27.856
"""chi^2 with 6 degrees of freedom at 0.9999: a fix whose NIS lies beyond it is an outlier."""

DIVERGED_AFTER = 10
"""Consecutive outlier fixes after which the filter counts as diverged (its covariance no
longer describes its error: a sensor fault, or a model far from the vehicle)."""


def _non_negative(name: str, value: float, unit: str, positive: bool = False) -> None:
    ok = math.isfinite(value) and (value > 0.0 if positive else value >= 0.0)
    if not ok:
        raise ConfigError(
            name, value, f"must be a finite number {'>' if positive else '>='} 0 [{unit}]"
        )


@dataclass(frozen=True, slots=True)
class EstimatorSettings:
    """The filter's noise model and its delayed horizon (method.md §13).

    Attributes:
        gnss_position_sigma_m: a fix's position noise, each axis [m] (> 0).
        gnss_velocity_sigma_mps: a fix's velocity noise, each axis [m/s] (> 0).
        accelerometer_sigma_mps2: an IMU sample's acceleration noise, each axis, at the
            IMU rate [m/s^2] (> 0); with the unmodelled acceleration's share (below).
        unmodelled_acceleration_density: ``w_v`` [m/s^2/sqrt(Hz)]: what neither ``u`` nor
            ``d`` explains. Small with an IMU: the accelerometer sees the attitude loop's
            lag, so ``d`` takes it up at the IMU rate (0.3 left the innovations 10-20 %
            below their chi^2 mean on both plants, method.md §13.2); larger without one.
        disturbance_random_walk: ``w_d`` [m/s^3/sqrt(Hz)]: how fast ``d`` may change.
        initial_position_sigma_m, initial_velocity_sigma_mps,
        initial_disturbance_sigma_mps2: the prior's spread about the initial state (and
            ``d = 0``).
        horizon_s: how far back [s] a fix may be stamped and still be fused (older ones are
            dropped and counted as stale).
        gravity: [m/s^2].
    """

    gnss_position_sigma_m: float = 0.5
    gnss_velocity_sigma_mps: float = 0.3
    accelerometer_sigma_mps2: float = 0.35
    unmodelled_acceleration_density: float = 0.03
    disturbance_random_walk: float = 0.1
    initial_position_sigma_m: float = 0.5
    initial_velocity_sigma_mps: float = 0.3
    initial_disturbance_sigma_mps2: float = 1.0
    horizon_s: float = 1.0
    gravity: float = GRAVITY

    def __post_init__(self) -> None:
        for name, unit, positive in (
            ("gnss_position_sigma_m", "m", True),
            ("gnss_velocity_sigma_mps", "m/s", True),
            ("accelerometer_sigma_mps2", "m/s^2", True),
            ("unmodelled_acceleration_density", "m/s^2/sqrt(Hz)", False),
            ("disturbance_random_walk", "m/s^3/sqrt(Hz)", False),
            ("initial_position_sigma_m", "m", True),
            ("initial_velocity_sigma_mps", "m/s", True),
            ("initial_disturbance_sigma_mps2", "m/s^2", True),
            ("horizon_s", "s", True),
            ("gravity", "m/s^2", True),
        ):
            _non_negative(f"estimator.{name}", float(getattr(self, name)), unit, positive)


@dataclass(frozen=True, slots=True)
class FixReport:
    """What :meth:`KalmanEstimator.update` did with a fix: ``fused`` (False for a stale fix,
    stamped before the horizon), its normalised innovation squared ``nis`` (6 degrees of
    freedom; NaN when not fused) and the stamp of the tick it was fused at [s]."""

    fused: bool
    nis: float
    fused_at: float


_CAPACITY_FLOOR = 64


class KalmanEstimator:
    """Position, velocity and disturbance acceleration of a vehicle from IMU and GNSS.

    Args:
        settings: the noise model and the horizon.
        position: initial position [m] (3,); velocity: [m/s] (3,); the prior's mean
            (with ``d = 0``), spread by the settings' initial sigmas.
        time: the initial time [s].

    ``predict`` once per IMU tick, ``update`` for each GNSS fix with the instant it was
    measured (its stamp, earlier than the filter's time by the receiver's delay).
    """

    def __init__(
        self,
        settings: EstimatorSettings,
        position: ArrayLike,
        velocity: ArrayLike,
        time: float = 0.0,
    ) -> None:
        self.settings = s = settings
        # [qv2, qd2, r_imu, gravity, r_position, r_velocity, horizon, gate], as the kernels
        # take them
        self._settings = np.zeros(kernels.SETTINGS + _CAPACITY_FLOOR)  # then the NIS log
        self._settings[: kernels.HORIZON] = [
            s.unmodelled_acceleration_density**2,
            s.disturbance_random_walk**2,
            s.accelerometer_sigma_mps2**2,
            s.gravity,
            s.gnss_position_sigma_m**2,
            s.gnss_velocity_sigma_mps**2,
        ]
        self._settings[kernels.HORIZON] = s.horizon_s
        self._settings[kernels.GATE] = NIS_GATE
        self._no_command = np.zeros(3)
        self._identity = np.zeros((0, 3, 3))
        self._no_force = np.zeros((0, 3))
        self._buffer = np.zeros((2 * _CAPACITY_FLOOR, kernels.ROW))
        self._counters = np.zeros(kernels.REPORTS + 4, dtype=np.int64)
        self._counters[kernels.KEEP] = _CAPACITY_FLOOR
        p = finite_vector("estimator.position", position, "m")
        v = finite_vector("estimator.velocity", velocity, "m/s")
        if not math.isfinite(time):
            raise ConfigError("estimator.time", time, "must be a finite number [s]")
        first = self._buffer[0]
        first[kernels.TIME] = float(time)
        first[kernels.STATE : kernels.STATE + 9 : 3] = p
        first[kernels.STATE + 1 : kernels.STATE + 9 : 3] = v
        prior = np.diag(
            [
                s.initial_position_sigma_m**2,
                s.initial_velocity_sigma_mps**2,
                s.initial_disturbance_sigma_mps2**2,
            ]
        )
        first[kernels.COVARIANCE : kernels.COMMAND] = prior.ravel()
        self._counters[kernels.COUNT] = 1
        self._estimate = np.zeros((3, 3))  # [p, v, d] rows, axes columns
        self._estimate[:] = first[kernels.STATE : kernels.COVARIANCE].reshape(3, 3).T
        self._estimate_view = self._estimate.view()
        self._estimate_view.setflags(write=False)
        self._no_fixes = FixBatch(1)
        self._one_fix = FixBatch(1)
        self._reported = 0  # the last call's fixes (their rows: counters from REPORTS)

    @property
    def _count(self) -> int:
        """The buffer's rows in use."""
        return int(self._counters[kernels.COUNT])

    @property
    def nis(self) -> list[float]:
        """Every fused fix's NIS, in the order fused."""
        logged = kernels.SETTINGS + self._counters[kernels.NIS_COUNT]
        return self._settings[kernels.SETTINGS : logged].tolist()

    @property
    def stale_fixes(self) -> int:
        """The fixes stamped before the horizon, dropped."""
        return int(self._counters[kernels.STALE])

    def _last_state(self) -> FloatArray:
        """The last row's state, (3 axes, 3) ``[p, v, d]`` (a view)."""
        row = self._buffer[self._count - 1]
        return row[kernels.STATE : kernels.COVARIANCE].reshape(3, 3)

    # --- the estimate ---------------------------------------------------------------------

    @property
    def time(self) -> float:
        """The filter's time [s]: its last tick."""
        return float(self._buffer[self._count - 1, kernels.TIME])

    @property
    def position(self) -> FloatArray:
        """[m] (3,), a copy."""
        return self._last_state()[:, 0].copy()

    @property
    def velocity(self) -> FloatArray:
        """[m/s] (3,), a copy."""
        return self._last_state()[:, 1].copy()

    @property
    def disturbance(self) -> FloatArray:
        """The disturbance acceleration ``d`` [m/s^2] (3,), a copy."""
        return self._last_state()[:, 2].copy()

    def estimate(self) -> tuple[FloatArray, FloatArray, FloatArray]:
        """Position [m], velocity [m/s] and disturbance acceleration [m/s^2], each (3,), in
        one copy."""
        row = self._buffer[self._count - 1]
        p, v, d = row[kernels.STATE : kernels.COVARIANCE].reshape(3, 3).T.copy()
        return p, v, d

    @property
    def covariance(self) -> FloatArray:
        """Per axis, the covariance of ``[p, v, d]`` (3 axes, 3, 3), a copy."""
        row = self._buffer[self._count - 1]
        return np.tile(row[kernels.COVARIANCE : kernels.COMMAND].reshape(1, 3, 3), (3, 1, 1))

    @property
    def diverged(self) -> bool:
        """The state or covariance is not finite, or the last :data:`DIVERGED_AFTER` fixes
        were all outliers (NIS beyond :data:`NIS_GATE`)."""
        counters = self._counters
        return bool(counters[kernels.NOT_FINITE]) or counters[kernels.OUTLIERS] >= DIVERGED_AFTER

    # --- prediction -------------------------------------------------------------------------

    def predict(self, imu: ImuSample | None, dt: float, command: ArrayLike) -> None:
        """Advance one IMU tick of ``dt`` [s] under the commanded acceleration ``command``
        [m/s^2] (3,), then fuse ``imu`` (taken at the tick's end; ``None``: no IMU)."""
        u, step = _command(command), _interval(dt)
        if imu is None:
            no_fixes = self._no_fixes
            self._run(1, self._no_force, self._identity, u, step, 0, no_fixes.rows, self._estimate)
        else:
            # Writable copies: one compiled signature for every caller (the samples are
            # read-only).
            force, attitude = np.array(imu.specific_force[None, :]), np.array(imu.attitude[None])
            self._run(1, force, attitude, u, step, 0, self._no_fixes.rows, self._estimate)

    def predict_many(
        self, specific_forces: ArrayLike, attitudes: ArrayLike | None, dt: float, command: ArrayLike
    ) -> None:
        """``predict`` for ``n`` consecutive IMU ticks of ``dt`` [s] under one held command:
        specific forces (n, 3) [m/s^2], body frame; attitudes (n, 3, 3) body to ground or
        ``None`` (identity). One compiled call."""
        self.period(specific_forces, attitudes, dt, command)

    def period(
        self,
        specific_forces: ArrayLike | None,
        attitudes: ArrayLike | None,
        dt: float,
        command: ArrayLike,
        fixes: FixBatch | None = None,
        out: FloatArray | None = None,
    ) -> FloatArray:
        """A controller period in one compiled call (the simulator's path; method.md §13.3):
        ``n`` IMU ticks of ``dt`` [s] under one held ``command`` [m/s^2] (3,), as ``n``
        calls of ``predict`` (``specific_forces`` (n, 3) [m/s^2], body frame, or ``None``:
        one tick without an IMU sample; ``attitudes`` (n, 3, 3) body to ground or ``None``),
        then the fixes of ``fixes`` fused at their stamps, as ``update`` would, in order
        (their reports: :attr:`last_reports`). Returns the estimate, ``[p, v, d]`` (rows)
        per axis (columns), (3, 3): written into ``out`` (a writable float (3, 3) array)
        when given, else a read-only view that the next call rewrites."""
        batch = self._no_fixes if fixes is None else fixes
        estimate = self._estimate if out is None else out
        f, R = specific_forces, attitudes
        if (
            type(f) is np.ndarray
            and (R is None or type(R) is np.ndarray)
            and type(command) is np.ndarray
            and type(estimate) is np.ndarray
            and estimate.dtype is _FLOAT
            and len(f)
        ):
            R = self._identity if R is None else R
            self._run(len(f), f, R, command, dt, batch.count, batch.rows, estimate)
        else:
            self._checked_period(specific_forces, attitudes, dt, command, batch, estimate)
        return self._estimate_view if out is None else out

    def period_of_arrays(
        self,
        specific_forces: FloatArray,
        attitudes: FloatArray | None,
        dt: float,
        command: FloatArray,
        fixes: FloatArray,
        out: FloatArray,
    ) -> None:
        """:meth:`period` for a hot loop that hands arrays (a simulator, a vehicle's IMU
        and GNSS drivers): the same call, every argument given, the fixes as an array of
        rows ``[stamp [s], position (3) [m], velocity (3) [m/s]]`` (m, 7) (a receiver's
        delivered fixes, no copy into a :class:`FixBatch`), the estimate written into
        ``out`` (a float (3, 3) array), with no type checks in Python (run cold after each
        MPC step, each costs as much as the filter's arithmetic, docs/method.md §13.3).
        The values and shapes are checked by the compiled call, as in :meth:`period`; an
        argument that is not an array of the right rank is refused by numba's typing, as
        ConfigError."""
        R = self._identity if attitudes is None else attitudes
        self._run(len(specific_forces), specific_forces, R, command, dt, len(fixes), fixes, out)

    def _checked_period(
        self,
        specific_forces: ArrayLike | None,
        attitudes: ArrayLike | None,
        dt: float,
        command: ArrayLike,
        batch: FixBatch,
        estimate: Any,
    ) -> None:
        """``period`` for inputs of other types than the simulator's: converted, checked."""
        if type(estimate) is not np.ndarray or estimate.dtype is not _FLOAT:
            raise ConfigError("estimator.out", estimate, "must be a float (3, 3) array")
        u, step = _command(command), _interval(dt)
        if specific_forces is None:
            self._run(1, self._no_force, self._identity, u, step, batch.count, batch.rows, estimate)
            return
        f, R = _float_array(specific_forces), self._identity
        if attitudes is not None:
            R = _float_array(attitudes)
        if f.ndim != 2 or f.shape[0] < 1 or R.ndim != 3:
            raise ConfigError(
                "imu.specific_force",
                f.shape,
                "must be (n, 3) [m/s^2], n >= 1, with attitudes (n, 3, 3) or None",
            )
        self._run(f.shape[0], f, R, u, step, batch.count, batch.rows, estimate)

    def _run(
        self,
        ticks: int,
        f: FloatArray,
        R: FloatArray,
        u: FloatArray,
        dt: float,
        n_fixes: int,
        fixes: FloatArray,
        estimate: FloatArray,
    ) -> None:
        """The one compiled call behind ``predict``, ``period``, ``period_of_arrays`` and
        ``update``; the estimate goes to ``estimate``. No context manager and no checks:
        the hot path (what numba cannot type is refused here, as ConfigError)."""
        try:
            code = kernels.period(
                self._buffer,
                self._counters,
                ticks,
                f,
                R,
                u,
                dt,
                self._settings,
                n_fixes,
                fixes,
                estimate,
            )
        except NumbaError as exc:
            raise ConfigError(
                "estimator.period_of_arrays",
                type(exc).__name__,
                "takes float arrays: specific forces (n, 3), attitudes (n, 3, 3) or None, "
                "the command (3,), fixes (m, 7), out (3, 3) (use period for other inputs)",
            ) from None
        if code:
            self._retry(code, ticks, f, R, u, dt, n_fixes, fixes, estimate)
        self._reported = n_fixes

    def _retry(
        self,
        code: int,
        ticks: int,
        f: FloatArray,
        R: FloatArray,
        u: FloatArray,
        dt: float,
        n_fixes: int,
        fixes: FloatArray,
        estimate: FloatArray,
    ) -> None:
        """After the kernel's ``code``: make room and run again, or refuse."""
        if code == kernels.NEED_ROOM:
            self._make_room(ticks, dt, n_fixes)  # room for the call: it cannot recur
            self._run(ticks, f, R, u, dt, n_fixes, fixes, estimate)
            return
        self._refuse(code, f, R, u, dt, fixes[:n_fixes], estimate)

    def _refuse(
        self,
        code: int,
        f: FloatArray,
        R: FloatArray,
        u: FloatArray,
        dt: float,
        rows: FloatArray,
        out: FloatArray,
    ) -> None:
        if code == kernels.BAD_FIXES:
            raise ConfigError(
                "gnss.fixes",
                np.shape(rows),
                "must be rows of stamp [s], position (3) [m], velocity (3) [m/s]: (m, 7)",
            )
        if code == kernels.BAD_INPUT:
            if out.shape != (3, 3):
                raise ConfigError("estimator.out", out.shape, "must be a float (3, 3) array")
            if u.shape != (3,):
                raise ConfigError("estimator.command", u, "must be 3 finite numbers [m/s^2]")
            if not (math.isfinite(dt) and dt > 0.0):
                raise ConfigError("estimator.dt", dt, "must be a finite number > 0 [s]")
            if f.shape[1:] != (3,):
                raise ConfigError("imu.specific_force", f.shape, "must be (n, 3) [m/s^2]")
            if len(R) and R.shape != (len(f), 3, 3):
                raise ConfigError(
                    "imu.attitude", R.shape, f"must be ({len(f)}, 3, 3), one per sample"
                )
            what = "estimator.command" if not np.all(np.isfinite(u)) else "imu.specific_force"
            raise ConfigError(
                what,
                {"specific_forces": f.tolist(), "command": u.tolist()},
                "must be finite numbers [m/s^2], with a finite attitude (a sensor fault?); "
                "the filter was left unchanged",
            )
        if code == kernels.NON_FINITE_FIX:
            raise ConfigError(
                "gnss.fix",
                rows[:, : kernels.FIX_WIDTH].tolist(),
                "must be finite numbers (stamp [s], position [m], velocity [m/s]); the filter "
                "was left unchanged",
            )
        stamps = rows[:, kernels.FIX_STAMP].tolist()
        raise ConfigError(
            "gnss.stamp",
            stamps[0] if len(stamps) == 1 else stamps,
            f"is later than the filter's time {self.time:.6g} s: predict up to a fix's "
            "instant before fusing it",
        )

    @property
    def last_reports(self) -> list[FixReport]:
        """What the last call did with each of its fixes, in order."""
        rows = self._counters[kernels.REPORTS : kernels.REPORTS + self._reported].tolist()
        # The fused fixes' NIS are the last entries of the log, in order.
        logged = kernels.SETTINGS + int(self._counters[kernels.NIS_COUNT])
        nis = iter(self._settings[logged - sum(j >= 0 for j in rows) : logged].tolist())
        return [
            FixReport(True, next(nis), float(self._buffer[j, kernels.TIME]))
            if j >= 0
            else FixReport(False, math.nan, math.nan)
            for j in rows
        ]

    def _make_room(self, ticks: int, dt: float, fixes: int) -> None:
        """Keep the horizon's rows (``counters[KEEP]``) in a buffer large enough for
        ``ticks`` more, and make the NIS log large enough for ``fixes`` more (the kernel
        asked: :data:`kernels.NEED_ROOM`)."""
        if kernels.REPORTS + fixes > len(self._counters):
            grown_counters = np.zeros(kernels.REPORTS + 2 * fixes, dtype=np.int64)
            grown_counters[: kernels.REPORTS] = self._counters[: kernels.REPORTS]
            self._counters = grown_counters
        counters = self._counters
        logged = int(counters[kernels.NIS_COUNT])
        if kernels.SETTINGS + logged + fixes > len(self._settings):
            grown = np.zeros(kernels.SETTINGS + 2 * (logged + fixes))
            grown[: kernels.SETTINGS + logged] = self._settings[: kernels.SETTINGS + logged]
            self._settings = grown
        if not ticks:
            return
        horizon = float(self._settings[kernels.HORIZON])
        if counters[kernels.KEEP] * dt < horizon:
            counters[kernels.KEEP] = math.ceil(horizon / dt) + 2
        capacity = int(counters[kernels.KEEP])
        count = self._count
        if count + ticks <= len(self._buffer):
            return
        keep = min(count, capacity)
        size = max(2 * capacity, keep + ticks + 1)
        kept = self._buffer[count - keep : count].copy()
        if size != self._buffer.shape[0]:
            self._buffer = np.zeros((size, kernels.ROW))
        self._buffer[:keep] = kept
        counters[kernels.COUNT] = keep

    # --- GNSS -----------------------------------------------------------------------------

    def update(self, fix: GnssFix, stamp: float) -> FixReport:
        """Fuse ``fix``, measured at ``stamp`` [s] (at most the filter's time), into the
        state of the tick nearest its stamp, then re-propagate the ticks since (method.md
        §13.3). A fix stamped before the horizon is dropped (``fused`` False)."""
        if not math.isfinite(stamp):
            raise ConfigError("gnss.stamp", stamp, "must be a finite time [s]")
        one = self._one_fix
        one.clear()
        one.add(stamp, fix.position, fix.velocity)
        no_ticks = (self._no_force, self._identity, self._no_command, math.nan)
        self._run(0, *no_ticks, 1, one.rows, self._estimate)
        return self.last_reports[0]


_FLOAT = np.dtype(np.float64)


def _command(value: ArrayLike) -> FloatArray:
    """A commanded acceleration as a float (3,) array (finiteness: the kernel's check)."""
    try:
        u = np.array(value, dtype=np.float64)
    except (TypeError, ValueError):
        raise ConfigError("estimator.command", value, "must be 3 finite numbers [m/s^2]") from None
    if u.shape != (3,):
        raise ConfigError("estimator.command", value, "must be 3 finite numbers [m/s^2]")
    return u


def _interval(value: float) -> float:
    """An IMU tick's interval as a float (its range: the kernel's check)."""
    try:
        return float(value)
    except (TypeError, ValueError):
        raise ConfigError("estimator.dt", value, "must be a finite number > 0 [s]") from None


def _float_array(value: ArrayLike) -> FloatArray:
    """``value`` as a writable float64 array, copied only when it is not one already (one
    compiled signature for every caller, and no copy on the simulator's path)."""
    if isinstance(value, np.ndarray) and value.dtype == np.float64 and value.flags.writeable:
        return value
    return np.array(value, dtype=np.float64)


class FixBatch:
    """Room for the GNSS fixes of a period (:meth:`KalmanEstimator.period`), allocated once:
    ``rows`` (capacity, ``kernels.FIX_WIDTH``), a fix a row (stamp [s], position [m],
    velocity [m/s]); the first ``count`` are the fixes."""

    def __init__(self, capacity: int = 4) -> None:
        self.rows = np.zeros((max(capacity, 1), kernels.FIX_WIDTH))
        self.count = 0

    def clear(self) -> None:
        self.count = 0

    def add(self, stamp: float, position: ArrayLike, velocity: ArrayLike) -> None:
        """Append a fix measured at ``stamp`` [s] (checked when fused)."""
        i = self.count
        if i == len(self.rows):
            grown = np.zeros((2 * i, kernels.FIX_WIDTH))
            grown[:i] = self.rows
            self.rows = grown
        row = self.rows[i]
        row[kernels.FIX_STAMP] = stamp
        row[kernels.FIX_POSITION : kernels.FIX_VELOCITY] = position
        row[kernels.FIX_VELOCITY : kernels.FIX_WIDTH] = velocity
        self.count = i + 1
