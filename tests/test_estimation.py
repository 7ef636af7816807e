"""The Kalman filter of ``estimation`` (docs/method.md §13) against independent answers: a
case worked by hand, a textbook filter written here, batch least squares over the whole
run, and the chi^2 consistency of its errors and innovations over a Monte Carlo."""

from __future__ import annotations

import math

import numpy as np
import pytest
from scipy import stats

from waypoint_mpc.errors import ConfigError
from waypoint_mpc.estimation.kalman import EstimatorSettings, FixBatch, KalmanEstimator
from waypoint_mpc.estimation.measurements import GnssFix, ImuSample

SETTINGS = EstimatorSettings(
    gnss_position_sigma_m=0.5,
    gnss_velocity_sigma_mps=0.3,
    accelerometer_sigma_mps2=0.35,
    unmodelled_acceleration_density=0.2,
    disturbance_random_walk=0.1,
    initial_position_sigma_m=0.4,
    initial_velocity_sigma_mps=0.2,
    initial_disturbance_sigma_mps2=0.5,
    gravity=9.81,
)


def transition(dt: float) -> np.ndarray:
    return np.array([[1.0, dt, dt * dt / 2], [0.0, 1.0, dt], [0.0, 0.0, 1.0]])


def process_noise(s: EstimatorSettings, dt: float) -> np.ndarray:
    """Q by numerical integration of e^{At} L Qc L^T e^{A^T t} (not the closed form)."""
    qc = np.diag([0.0, s.unmodelled_acceleration_density**2, s.disturbance_random_walk**2])
    ts = np.linspace(0.0, dt, 2001)
    values = np.array([transition(t) @ qc @ transition(t).T for t in ts])
    return np.trapezoid(values, ts, axis=0)


def level(a: np.ndarray) -> ImuSample:
    """An IMU sample of a level vehicle whose ground-frame acceleration is ``a``."""
    return ImuSample(np.asarray(a) + np.array([0.0, 0.0, 9.81]))


def test_one_prediction_and_one_fix_match_the_hand_worked_case() -> None:
    s = SETTINGS
    f = KalmanEstimator(s, [0.0, 0.0, 0.0], [0.0, 0.0, 0.0])
    # A fix at the initial instant: with a diagonal prior each of p and v is a scalar
    # update, mean z sigma0^2 / (sigma0^2 + r).
    report = f.update(GnssFix([1.0, -2.0, 0.5], [0.3, 0.0, -0.6]), 0.0)
    sp2, sv2 = s.initial_position_sigma_m**2, s.initial_velocity_sigma_mps**2
    rp, rv = s.gnss_position_sigma_m**2, s.gnss_velocity_sigma_mps**2
    np.testing.assert_allclose(f.position, np.array([1.0, -2.0, 0.5]) * sp2 / (sp2 + rp))
    np.testing.assert_allclose(f.velocity, np.array([0.3, 0.0, -0.6]) * sv2 / (sv2 + rv))
    expected_nis = (1 + 4 + 0.25) / (sp2 + rp) + (0.09 + 0.36) / (sv2 + rv)
    assert report.fused and report.nis == pytest.approx(expected_nis)
    P = f.covariance[0]
    assert P[0, 0] == pytest.approx(sp2 * rp / (sp2 + rp))
    assert P[1, 1] == pytest.approx(sv2 * rv / (sv2 + rv))
    # One prediction of 0.1 s at u = 2 m/s^2 along x, without an IMU: p += v dt + u dt^2/2,
    # v += u dt, P <- F P F^T + Q.
    p0, v0, P0 = f.position, f.velocity, f.covariance[0]
    f.predict(None, 0.1, [2.0, 0.0, 0.0])
    assert f.position[0] == pytest.approx(p0[0] + 0.1 * v0[0] + 0.5 * 2.0 * 0.01)
    assert f.velocity[0] == pytest.approx(v0[0] + 0.2)
    F = transition(0.1)
    np.testing.assert_allclose(f.covariance[0], F @ P0 @ F.T + process_noise(s, 0.1), rtol=1e-6)
    assert f.time == pytest.approx(0.1)


def simulate_model(
    s: EstimatorSettings, rng: np.random.Generator, n: int, dt: float
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """A truth drawn from the filter's own model: states (n+1, 3 axes, 3), commands (n, 3),
    accelerometer readings (n, 3) at the end of each tick."""
    F, Q = transition(dt), process_noise(s, dt)
    chol = np.linalg.cholesky(Q + 1e-18 * np.eye(3))
    x = np.zeros((n + 1, 3, 3))
    prior = [s.initial_position_sigma_m, s.initial_velocity_sigma_mps]
    x[0, :, :2] = rng.normal(0.0, 1.0, (3, 2)) * prior
    x[0, :, 2] = rng.normal(0.0, s.initial_disturbance_sigma_mps2, 3)
    u = np.stack([np.sin(0.3 * np.arange(n) * dt + k) for k in range(3)], axis=1)
    acc = np.zeros((n, 3))
    G = np.array([dt * dt / 2, dt, 0.0])
    for i in range(n):
        for a in range(3):
            x[i + 1, a] = F @ x[i, a] + G * u[i, a] + chol @ rng.normal(size=3)
        acc[i] = u[i] + x[i + 1, :, 2] + rng.normal(0.0, s.accelerometer_sigma_mps2, 3)
    return x, u, acc


def fix_of(s: EstimatorSettings, rng: np.random.Generator, x: np.ndarray) -> GnssFix:
    return GnssFix(
        x[:, 0] + rng.normal(0.0, s.gnss_position_sigma_m, 3),
        x[:, 1] + rng.normal(0.0, s.gnss_velocity_sigma_mps, 3),
    )


def textbook_filter(
    s: EstimatorSettings, u: np.ndarray, acc: np.ndarray, fixes: dict[int, GnssFix], dt: float
) -> np.ndarray:
    """The plain filter, written out: fixes fused at their own tick (no delay). Axis x."""
    F, Q = transition(dt), process_noise(s, dt)
    G = np.array([dt * dt / 2, dt, 0.0])
    x = np.zeros(3)
    P = np.diag([s.initial_position_sigma_m, s.initial_velocity_sigma_mps, 0.0]) ** 2
    P[2, 2] = s.initial_disturbance_sigma_mps2**2
    for i in range(len(u)):
        x, P = F @ x + G * u[i, 0], F @ P @ F.T + Q
        updates = [
            (
                np.array([[0.0, 0.0, 1.0]]),
                np.array([[s.accelerometer_sigma_mps2**2]]),
                np.array([acc[i, 0] - u[i, 0]]),
            )
        ]
        if i + 1 in fixes:
            updates.append(
                (
                    np.eye(3)[:2],
                    np.diag([s.gnss_position_sigma_m**2, s.gnss_velocity_sigma_mps**2]),
                    np.array([fixes[i + 1].position[0], fixes[i + 1].velocity[0]]),
                )
            )
        for H, R, z in updates:
            K = P @ H.T @ np.linalg.inv(H @ P @ H.T + R)
            x, P = x + K @ (z - H @ x), (np.eye(3) - K @ H) @ P
    return x


def test_without_delay_the_buffered_filter_equals_a_textbook_filter() -> None:
    rng = np.random.default_rng(1)
    dt, n = 0.01, 120
    truth, u, acc = simulate_model(SETTINGS, rng, n, dt)
    fixes = {i: fix_of(SETTINGS, rng, truth[i]) for i in range(10, n + 1, 10)}
    f = KalmanEstimator(SETTINGS, np.zeros(3), np.zeros(3))
    for i in range(n):
        f.predict(level(acc[i]), dt, u[i])
        if i + 1 in fixes:
            assert f.update(fixes[i + 1], f.time).fused
    expected = textbook_filter(SETTINGS, u, acc, fixes, dt)
    np.testing.assert_allclose(
        [f.position[0], f.velocity[0], f.disturbance[0]], expected, rtol=1e-9, atol=1e-12
    )


def test_with_delayed_fixes_the_filter_equals_batch_least_squares() -> None:
    """Every state of the run as unknowns, every prior, model step and measurement a
    weighted residual, the fixes at the ticks they were measured: the solution's last state
    is the filter's estimate, and its covariance the filter's."""
    s, rng = SETTINGS, np.random.default_rng(2)
    dt, n, delay = 0.02, 40, 4
    truth, u, acc = simulate_model(s, rng, n, dt)
    fixes = {i: fix_of(s, rng, truth[i]) for i in range(5, n + 1 - delay, 5)}
    f = KalmanEstimator(s, np.zeros(3), np.zeros(3))
    for i in range(n):
        f.predict(level(acc[i]), dt, u[i])
        measured = i + 1 - delay
        if measured in fixes:
            f.update(fixes[measured], measured * dt)
    F, G = transition(dt), np.array([dt * dt / 2, dt, 0.0])
    Qi = np.linalg.cholesky(np.linalg.inv(process_noise(s, dt))).T
    for axis in range(3):
        rows: list[np.ndarray] = []
        rhs: list[np.ndarray] = []

        def residual(
            coefficients: dict[int, np.ndarray],
            value: np.ndarray,
            w: np.ndarray,
            rows: list[np.ndarray] = rows,
            rhs: list[np.ndarray] = rhs,
        ) -> None:
            block = np.zeros((len(value), 3 * (n + 1)))
            for k, c in coefficients.items():
                block[:, 3 * k : 3 * k + 3] = c
            rows.append(w @ block)
            rhs.append(w @ value)

        prior = [s.initial_position_sigma_m, s.initial_velocity_sigma_mps]
        residual({0: np.eye(3)}, np.zeros(3), np.diag(1 / np.array([*prior, 0.5])))
        for i in range(n):
            residual({i + 1: np.eye(3), i: -F}, G * u[i, axis], Qi)
            residual(
                {i + 1: np.array([[0.0, 0.0, 1.0]])},
                np.array([acc[i, axis] - u[i, axis]]),
                np.array([[1 / s.accelerometer_sigma_mps2]]),
            )
        for k, fix in fixes.items():
            residual(
                {k: np.eye(3)[:2]},
                np.array([fix.position[axis], fix.velocity[axis]]),
                np.diag([1 / s.gnss_position_sigma_m, 1 / s.gnss_velocity_sigma_mps]),
            )
        A, b = np.vstack(rows), np.concatenate(rhs)
        solution = np.linalg.lstsq(A, b, rcond=None)[0]
        cov = np.linalg.inv(A.T @ A)
        got = np.array([f.position[axis], f.velocity[axis], f.disturbance[axis]])
        np.testing.assert_allclose(got, solution[-3:], rtol=1e-7, atol=1e-9)
        np.testing.assert_allclose(f.covariance[axis], cov[-3:, -3:], rtol=1e-6, atol=1e-12)


def test_with_delay_the_buffered_filter_beats_a_plain_filter_fed_late_fixes() -> None:
    s, rng = SETTINGS, np.random.default_rng(3)
    dt, n, delay = 0.01, 600, 15
    u = 8.0 * np.stack([np.sin(0.3 * np.arange(n) * dt + k) for k in range(3)], axis=1)
    truth, acc = simulate_model_with(s, np.random.default_rng(4), u, dt)  # brisk manoeuvres
    fixes = {i: fix_of(s, rng, truth[i]) for i in range(10, n + 1, 10)}
    buffered = KalmanEstimator(s, np.zeros(3), np.zeros(3))
    plain = KalmanEstimator(s, np.zeros(3), np.zeros(3))
    errors = {"buffered": [], "plain": []}
    for i in range(n):
        for f in (buffered, plain):
            f.predict(level(acc[i]), dt, u[i])
        measured = i + 1 - delay
        if measured in fixes:
            buffered.update(fixes[measured], measured * dt)
            plain.update(fixes[measured], plain.time)  # as if it had just been measured
        errors["buffered"].append(np.linalg.norm(buffered.position - truth[i + 1, :, 0]))
        errors["plain"].append(np.linalg.norm(plain.position - truth[i + 1, :, 0]))
    rms = {k: math.sqrt(np.mean(np.square(v[100:]))) for k, v in errors.items()}
    assert rms["buffered"] < 0.8 * rms["plain"], rms


def simulate_model_with(
    s: EstimatorSettings, rng: np.random.Generator, u: np.ndarray, dt: float
) -> tuple[np.ndarray, np.ndarray]:
    """A truth under the commands ``u`` (n, 3), from the prior's mean."""
    n = len(u)
    F, Q = transition(dt), process_noise(s, dt)
    chol = np.linalg.cholesky(Q)
    G = np.array([dt * dt / 2, dt, 0.0])
    x = np.zeros((n + 1, 3, 3))
    acc = np.zeros((n, 3))
    for i in range(n):
        for a in range(3):
            x[i + 1, a] = F @ x[i, a] + G * u[i, a] + chol @ rng.normal(size=3)
        acc[i] = u[i] + x[i + 1, :, 2] + rng.normal(0.0, s.accelerometer_sigma_mps2, 3)
    return x, acc


def test_errors_and_innovations_are_chi2_consistent_over_a_monte_carlo() -> None:
    """M runs of 1 s (IMU 100 Hz, fixes 10 Hz, 50 ms late). NEES at the end summed over the
    runs is chi^2 with 9 M degrees of freedom; the NIS of all fixes, chi^2 with 6 per fix.
    M = 40: the mean NEES's relative spread is sqrt(2 / (9 M)) = 7 %, so a filter whose
    covariance is off by 25 % or more falls outside the 99 % interval."""
    s, rng, M, n, dt, delay = SETTINGS, np.random.default_rng(5), 40, 100, 0.01, 5
    nees, nis = 0.0, []
    for _ in range(M):
        truth, u, acc = simulate_model(s, rng, n, dt)
        fixes = {i: fix_of(s, rng, truth[i]) for i in range(10, n + 1, 10)}
        f = KalmanEstimator(s, np.zeros(3), np.zeros(3))
        for i in range(n):
            f.predict(level(acc[i]), dt, u[i])
            if i + 1 - delay in fixes:
                f.update(fixes[i + 1 - delay], (i + 1 - delay) * dt)
        P = f.covariance
        for a in range(3):
            e = np.array([f.position[a], f.velocity[a], f.disturbance[a]]) - truth[n, a]
            nees += float(e @ np.linalg.solve(P[a], e))
        nis.extend(f.nis)
    lo, hi = stats.chi2.ppf([0.005, 0.995], 9 * M)
    assert lo <= nees <= hi, (lo, nees, hi)
    lo, hi = stats.chi2.ppf([0.005, 0.995], 6 * len(nis))
    assert lo <= sum(nis) <= hi, (lo, sum(nis), hi)


def test_a_fix_older_than_the_horizon_is_dropped_and_counted() -> None:
    f = KalmanEstimator(EstimatorSettings(horizon_s=0.2), np.zeros(3), np.zeros(3))
    for _ in range(300):
        f.predict(None, 0.01, np.zeros(3))
    report = f.update(GnssFix(np.ones(3), np.zeros(3)), 0.5)
    assert not report.fused and f.stale_fixes == 1
    assert f.update(GnssFix(np.ones(3), np.zeros(3)), f.time - 0.1).fused


def test_bad_measurements_are_refused_with_the_field_and_the_reason() -> None:
    nan = float("nan")
    with pytest.raises(ConfigError, match=r"gnss\.position.*must be 3 finite numbers \[m\]"):
        GnssFix([0.0, nan, 0.0], [0.0, 0.0, 0.0])
    with pytest.raises(ConfigError, match=r"gnss\.velocity.*finite numbers \[m/s\]"):
        GnssFix([0.0, 0.0, 0.0], [0.0, 0.0, float("inf")])
    with pytest.raises(ConfigError, match=r"imu\.specific_force.*finite"):
        ImuSample([nan, 0.0, 9.81])
    with pytest.raises(ConfigError, match=r"(?s)imu\.attitude.*rotation matrix"):
        ImuSample([0.0, 0.0, 9.81], 2.0 * np.eye(3))
    f = KalmanEstimator(SETTINGS, np.zeros(3), np.zeros(3))
    with pytest.raises(ConfigError, match=r"(?s)imu\.specific_force.*must be finite numbers"):
        f.predict_many([[0.0, nan, 9.81]], None, 0.01, np.zeros(3))
    with pytest.raises(ConfigError, match=r"estimator\.command"):
        f.predict(None, 0.01, [nan, 0.0, 0.0])
    with pytest.raises(ConfigError, match=r"estimator\.dt.*> 0"):
        f.predict(None, 0.0, np.zeros(3))
    with pytest.raises(ConfigError, match=r"gnss\.stamp.*later than the filter's time"):
        f.update(GnssFix(np.zeros(3), np.zeros(3)), 1.0)
    with pytest.raises(ConfigError, match=r"estimator\.gnss_position_sigma_m.*> 0"):
        EstimatorSettings(gnss_position_sigma_m=-0.1)
    with pytest.raises(ConfigError, match=r"estimator\.disturbance_random_walk.*>= 0"):
        EstimatorSettings(disturbance_random_walk=nan)


def test_a_filter_fed_fixes_far_beyond_its_noise_model_counts_as_diverged() -> None:
    f = KalmanEstimator(SETTINGS, np.zeros(3), np.zeros(3))
    for k in range(12):
        for _ in range(10):
            f.predict(None, 0.01, np.zeros(3))
        f.update(GnssFix([50.0 * (-1) ** k, 0.0, 0.0], np.zeros(3)), f.time)
    assert f.diverged


def test_a_period_in_one_call_equals_its_ticks_and_fixes_one_by_one() -> None:
    """The simulator's path (``period``: a controller period's IMU ticks and delayed fixes
    in one compiled call) against the object API (``predict`` per tick, ``update`` per
    fix), bit for bit: tilted attitudes, 10 ticks a period, a fix every other period
    fused 11 ticks late, and a stale one."""
    rng = np.random.default_rng(11)
    one_by_one = KalmanEstimator(SETTINGS, np.zeros(3), np.zeros(3))
    batched = KalmanEstimator(SETTINGS, np.zeros(3), np.zeros(3))
    batch = FixBatch(capacity=1)  # grows to 2 below
    dt, ticks = 0.01, 10
    for k in range(12):
        forces = rng.normal([0.0, 0.0, 9.81], 0.5, (ticks, 3))
        angles = rng.normal(0.0, 0.2, (ticks, 3))
        R = np.array([rotation(a) for a in angles])
        u = rng.normal(0.0, 1.0, 3)
        for j in range(ticks):
            one_by_one.predict(ImuSample(forces[j], R[j]), dt, u)
        batch.clear()
        if k % 2 == 1:
            for stamp in (one_by_one.time - 0.11, one_by_one.time - 5.0):  # late; stale
                fix = GnssFix(rng.normal(0.0, 0.5, 3), rng.normal(0.0, 0.3, 3))
                one_by_one.update(fix, stamp)
                batch.add(stamp, fix.position, fix.velocity)
        estimate = batched.period(forces, R, dt, u, batch)
        assert np.array_equal(estimate, np.array(one_by_one.estimate()))
    assert np.array_equal(batched.covariance, one_by_one.covariance)
    assert batched.nis == one_by_one.nis and len(batched.nis) == 6
    assert batched.stale_fixes == one_by_one.stale_fixes == 6
    assert [r.fused for r in batched.last_reports] == [True, False]


def rotation(angles: np.ndarray) -> np.ndarray:
    """``exp([angles]x)`` (Rodrigues)."""
    theta = float(np.linalg.norm(angles))
    k = angles / theta
    K = np.array([[0.0, -k[2], k[1]], [k[2], 0.0, -k[0]], [-k[1], k[0], 0.0]])
    return np.eye(3) + math.sin(theta) * K + (1.0 - math.cos(theta)) * K @ K


def test_a_period_refuses_bad_inputs_with_the_field_and_changes_nothing() -> None:
    f = KalmanEstimator(SETTINGS, np.zeros(3), np.zeros(3))
    f.period(np.tile([0.0, 0.0, 9.81], (10, 1)), None, 0.01, np.zeros(3))
    before = (f.time, f.covariance, f.estimate())
    level = np.tile([0.0, 0.0, 9.81], (10, 1))
    with pytest.raises(ConfigError, match=r"imu\.attitude.*\(10, 3, 3\), one per sample"):
        f.period(level, np.tile(np.eye(3), (9, 1, 1)), 0.01, np.zeros(3))
    with pytest.raises(ConfigError, match=r"imu\.specific_force.*\(n, 3\)"):
        f.period(np.zeros((10, 2)), None, 0.01, np.zeros(3))
    bad = FixBatch()
    bad.add(f.time, [0.0, float("nan"), 0.0], np.zeros(3))
    with pytest.raises(ConfigError, match=r"gnss\.fix.*must be finite numbers"):
        f.period(level, None, 0.01, np.zeros(3), bad)
    late = FixBatch()
    late.add(f.time + 0.5, np.zeros(3), np.zeros(3))
    with pytest.raises(ConfigError, match=r"gnss\.stamp.*later than the filter's time"):
        f.period(level, None, 0.01, np.zeros(3), late)
    assert f.time == before[0] and np.array_equal(f.covariance, before[1])
    assert np.array_equal(np.array(f.estimate()), np.array(before[2]))


def test_the_hot_path_equals_period_and_refuses_what_is_not_an_array() -> None:
    """``period_of_arrays`` (the simulator's call, no Python checks) against ``period``,
    bit for bit, and a list where an array belongs refused by name (numba's typing)."""
    rng = np.random.default_rng(5)
    checked = KalmanEstimator(SETTINGS, np.zeros(3), np.zeros(3))
    hot = KalmanEstimator(SETTINGS, np.zeros(3), np.zeros(3))
    batch, out = FixBatch(), np.zeros((3, 3))
    for k in range(30):  # 300 ticks: past the first buffer (128 rows), so it grows
        forces = rng.normal([0.0, 0.0, 9.81], 0.5, (10, 3))
        u = rng.normal(0.0, 1.0, 3)
        batch.clear()
        if k % 2:
            batch.add(checked.time, rng.normal(0.0, 0.5, 3), rng.normal(0.0, 0.3, 3))
        estimate = checked.period(forces, None, 0.01, u, batch)
        hot.period_of_arrays(forces, None, 0.01, u, batch.rows[: batch.count], out)
        assert np.array_equal(out, estimate)
    assert hot.nis == checked.nis and len(hot.nis) == 15
    with pytest.raises(ConfigError, match=r"estimator\.period_of_arrays.*takes float arrays"):
        hot.period_of_arrays(np.zeros(3), None, 0.01, np.zeros(3), batch.rows, out)
    with pytest.raises(ConfigError, match=r"gnss\.fixes.*\(m, 7\)"):
        hot.period_of_arrays(forces, None, 0.01, u, np.zeros((1, 6)), out)
