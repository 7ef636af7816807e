"""Simulated sensors: GNSS and an IMU that read the plant's flight with noise, bias and
delay (docs/quadrotor.md §14). They belong to the simulated vehicle; what reads them (the
estimator) belongs to the user's stack (``waypoint_mpc.estimation``).

- **GNSS**: position and velocity with white noise, a first-order Gauss-Markov position
  bias (``sigma``, correlation time), at ``rate_hz``, each fix delivered ``delay_s`` after
  the instant it measures.
- **IMU**: the accelerometer's specific force ``f = R^T (a - g)`` in the body frame, the
  mean over each sample interval (what an IMU's delta velocity gives), with white noise of
  a density and a bias random walk; the attitude the vehicle's attitude estimate reports,
  in error by an angle that the gyro's noise and bias drive and the estimate's correction
  pulls back with its time constant. A point mass has no attitude: its IMU measures
  ``(F_c + F_d) / m`` in the ground frame, without attitude error.

All noise comes from one seeded generator: a run is reproducible.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Any

import numpy as np
from numpy.typing import NDArray

from waypoint_mpc.errors import ConfigError
from waypoint_mpc.guidance.commands import GRAVITY
from waypoint_mpc.vehicles.base import FlightSegment

FloatArray = NDArray[np.float64]

EKF2_PREDICT_PERIOD_S = 0.01
"""EKF2's prediction period (10 ms): it adds ``(sigma dt)^2`` per step for a noise figure
``sigma``, so that figure's density is ``sigma sqrt(dt)`` (``SensorSuite.px4_defaults``)."""


def _check(prefix: str, value: float, name: str, unit: str, positive: bool = False) -> None:
    ok = math.isfinite(value) and (value > 0.0 if positive else value >= 0.0)
    if not ok:
        raise ConfigError(
            f"{prefix}.{name}",
            value,
            f"must be a finite number {'>' if positive else '>='} 0 [{unit}]",
        )


@dataclass(frozen=True, slots=True)
class GnssModel:
    """A GNSS receiver (``sensors.gnss``): noise per axis, bias, rate and delay."""

    position_noise_m: float = 0.5
    velocity_noise_mps: float = 0.3
    bias_sigma_m: float = 0.0
    bias_time_constant_s: float = 60.0
    rate_hz: float = 5.0
    delay_s: float = 0.11

    def __post_init__(self) -> None:
        for name, unit, positive in (
            ("position_noise_m", "m", False),
            ("velocity_noise_mps", "m/s", False),
            ("bias_sigma_m", "m", False),
            ("bias_time_constant_s", "s", True),
            ("rate_hz", "Hz", True),
            ("delay_s", "s", False),
        ):
            _check("sensors.gnss", float(getattr(self, name)), name, unit, positive)


@dataclass(frozen=True, slots=True)
class ImuModel:
    """An IMU (``sensors.imu``): noise densities, bias random walks, rate, and the time
    constant with which the attitude estimate corrects the gyro's drift."""

    accelerometer_noise_density: float = 0.035
    """[m/s^2/sqrt(Hz)]."""
    accelerometer_bias_random_walk: float = 0.0003
    """[m/s^3/sqrt(Hz)]."""
    gyro_noise_density: float = 0.0015
    """[rad/s/sqrt(Hz)]."""
    gyro_bias_random_walk: float = 0.0001
    """[rad/s^2/sqrt(Hz)]."""
    attitude_time_constant_s: float = 1.0
    """[s] the attitude estimate pulls its error back with this time constant."""
    rate_hz: float = 100.0

    def __post_init__(self) -> None:
        for name, unit, positive in (
            ("accelerometer_noise_density", "m/s^2/sqrt(Hz)", False),
            ("accelerometer_bias_random_walk", "m/s^3/sqrt(Hz)", False),
            ("gyro_noise_density", "rad/s/sqrt(Hz)", False),
            ("gyro_bias_random_walk", "rad/s^2/sqrt(Hz)", False),
            ("attitude_time_constant_s", "s", True),
            ("rate_hz", "Hz", True),
        ):
            _check("sensors.imu", float(getattr(self, name)), name, unit, positive)

    @property
    def accelerometer_sigma_mps2(self) -> float:
        """One sample's white noise [m/s^2]: the density times ``sqrt(rate)``."""
        return self.accelerometer_noise_density * math.sqrt(self.rate_hz)


@dataclass(frozen=True, slots=True)
class SensorSuite:
    """The vehicle's sensors and the seed of their noise."""

    gnss: GnssModel = field(default_factory=GnssModel)
    imu: ImuModel = field(default_factory=ImuModel)
    seed: int = 0

    @classmethod
    def px4_defaults(cls, seed: int = 0) -> SensorSuite:
        """PX4 EKF2's parameter defaults: EKF2_GPS_P_NOISE 0.5 m, EKF2_GPS_V_NOISE 0.3 m/s,
        EKF2_GPS_DELAY 110 ms; EKF2_ACC_NOISE 0.35 m/s^2, EKF2_GYR_NOISE 0.015 rad/s,
        EKF2_ACC_B_NOISE 0.003 m/s^3, EKF2_GYR_B_NOISE 0.001 rad/s^2, as densities at EKF2's
        10 ms prediction step (``sigma sqrt(0.01 s)``), the IMU sampled at that 100 Hz. Not
        from PX4: GNSS at 5 Hz (a common receiver rate), no GNSS bias (EKF2 models none),
        a 1 s attitude correction time constant."""
        root = math.sqrt(EKF2_PREDICT_PERIOD_S)
        return cls(
            gnss=GnssModel(position_noise_m=0.5, velocity_noise_mps=0.3, delay_s=0.11),
            imu=ImuModel(
                accelerometer_noise_density=0.35 * root,
                accelerometer_bias_random_walk=0.003 * root,
                gyro_noise_density=0.015 * root,
                gyro_bias_random_walk=0.001 * root,
                rate_hz=1.0 / EKF2_PREDICT_PERIOD_S,
            ),
            seed=seed,
        )

    def check_rates(self, log_rate: float, period: float) -> None:
        """Both sensors sample on the plant's log (their rates divide ``log_rate`` [Hz]) and
        the IMU ticks fill a controller period ``period`` [s] exactly."""
        for name, rate in (("gnss", self.gnss.rate_hz), ("imu", self.imu.rate_hz)):
            ratio = log_rate / rate
            if rate > log_rate + 1e-9 or abs(ratio - round(ratio)) > 1e-9 * ratio:
                raise ConfigError(
                    f"sensors.{name}.rate_hz",
                    rate,
                    f"must divide simulation.log_rate ({log_rate:g} Hz): sensors sample the "
                    "plant's log",
                )
        ticks = period * self.imu.rate_hz
        if abs(ticks - round(ticks)) > 1e-9 * max(1.0, ticks) or round(ticks) < 1:
            raise ConfigError(
                "sensors.imu.rate_hz",
                self.imu.rate_hz,
                f"must give a whole number of samples per controller period ({period:g} s)",
            )


@dataclass(frozen=True, slots=True, eq=False)
class Readings:
    """What the sensors read over one segment.

    Attributes:
        specific_forces: IMU samples (n, 3) [m/s^2], body frame, one per IMU tick.
        attitudes: the attitude estimate at each (n, 3, 3), body to ground; ``None``: none
            (a point mass).
        imu_period: [s].
        fix_times: the instants the GNSS fixes measure (m,) [s].
        fix_positions, fix_velocities: (m, 3) [m], [m/s].
        delivered_fixes: the fixes the receiver delivered by the segment's end, late by
            ``delay_s`` (these or earlier segments' ones), in stamp order, a row each
            ``[stamp [s], position (3) [m], velocity (3) [m/s]]`` (n, 7).
    """

    specific_forces: FloatArray
    attitudes: FloatArray | None
    imu_period: float
    fix_times: FloatArray
    fix_positions: FloatArray
    fix_velocities: FloatArray
    delivered_fixes: FloatArray


def _rotations(quaternions: FloatArray) -> FloatArray:
    """``R`` (n, 3, 3), body to ground, of unit quaternions ``[x, y, z, w]`` (n, 4)."""
    x, y, z, w = quaternions.T
    return np.stack(
        [
            np.stack([1 - 2 * (y * y + z * z), 2 * (x * y - z * w), 2 * (x * z + y * w)], -1),
            np.stack([2 * (x * y + z * w), 1 - 2 * (x * x + z * z), 2 * (y * z - x * w)], -1),
            np.stack([2 * (x * z - y * w), 2 * (y * z + x * w), 1 - 2 * (x * x + y * y)], -1),
        ],
        axis=1,
    )


def _small_rotations(angles: FloatArray) -> FloatArray:
    """``exp([theta]x)`` (n, 3, 3) of rotation vectors (n, 3) [rad] (Rodrigues)."""
    theta = np.linalg.norm(angles, axis=1)
    safe = np.where(theta > 1e-12, theta, 1.0)
    k = angles / safe[:, None]
    K = np.zeros((len(angles), 3, 3))
    K[:, 0, 1], K[:, 0, 2], K[:, 1, 2] = -k[:, 2], k[:, 1], -k[:, 0]
    K[:, 1, 0], K[:, 2, 0], K[:, 2, 1] = k[:, 2], -k[:, 1], k[:, 0]
    s, c = np.sin(theta)[:, None, None], (1 - np.cos(theta))[:, None, None]
    return np.eye(3) + s * K + c * (K @ K)


class SensorSimulator:
    """The sensors of one run: they keep their biases and the attitude error between
    segments. ``read`` samples a segment flown from ``start_time`` [s]."""

    def __init__(self, suite: SensorSuite, gravity: float = GRAVITY) -> None:
        self.suite = suite
        self.gravity = float(gravity)
        self._rng = np.random.default_rng(suite.seed)
        gnss, imu = suite.gnss, suite.imu
        self._gnss_bias = self._rng.normal(0.0, gnss.bias_sigma_m, 3)
        self._accel_bias = np.zeros(3)
        self._gyro_bias = np.zeros(3)
        self._attitude_error = np.zeros(3)
        self._imu_period = 1.0 / imu.rate_hz
        self._fix_period = 1.0 / gnss.rate_hz
        self._on_the_way = np.zeros((0, 7))  # measured fixes not yet delivered, stamp order

    def read(
        self, start_time: float, start_velocity: FloatArray, segment: FlightSegment[Any]
    ) -> Readings:
        times = segment.times
        imu_index = self._sample_index(times, self._imu_period)
        velocities = np.vstack([start_velocity[None, :], segment.velocities[imu_index]])
        mean_acceleration = np.diff(velocities, axis=0) / self._imu_period
        specific = mean_acceleration + np.array([0.0, 0.0, self.gravity])
        n = len(imu_index)
        attitudes: FloatArray | None = None
        quaternions = segment.channels.get("attitude")
        if quaternions is not None and n:
            R = _rotations(np.asarray(quaternions)[imu_index])
            specific = np.einsum("nji,nj->ni", R, specific)  # R^T (a - g)
            attitudes = R @ _small_rotations(self._attitude_errors(n))
        specific = specific + self._accelerometer_errors(n)
        fix_index = self._fix_index(start_time, times)
        m = len(fix_index)
        fix_positions = segment.positions[fix_index] + self._gnss_biases(m)
        g = self.suite.gnss
        fix_positions = fix_positions + self._rng.normal(0.0, g.position_noise_m, (m, 3))
        fix_velocities = segment.velocities[fix_index] + self._rng.normal(
            0.0, g.velocity_noise_mps, (m, 3)
        )
        fix_times = start_time + times[fix_index]
        return Readings(
            specific,
            attitudes,
            self._imu_period,
            fix_times,
            fix_positions,
            fix_velocities,
            self._deliver(fix_times, fix_positions, fix_velocities, start_time + times[-1]),
        )

    def _deliver(
        self, stamps: FloatArray, positions: FloatArray, velocities: FloatArray, now: float
    ) -> FloatArray:
        """Queue the fixes just measured and hand over those that have arrived by ``now``
        [s] (``stamp + delay_s``), (n, 7) rows ``[stamp, position, velocity]``."""
        queue = self._on_the_way
        if len(stamps):
            queue = np.vstack([queue, np.column_stack([stamps, positions, velocities])])
        arrived = int(np.count_nonzero(queue[:, 0] + self.suite.gnss.delay_s <= now + 1e-9))
        self._on_the_way = queue[arrived:]
        return queue[:arrived]

    @staticmethod
    def _sample_index(times: FloatArray, period: float) -> NDArray[np.int64]:
        """Indices of the log samples at whole multiples of ``period`` after the start."""
        ticks = times / period
        on = np.abs(ticks - np.round(ticks)) < 1e-6
        return np.flatnonzero(on & (np.round(ticks) >= 1))

    def _fix_index(self, start_time: float, times: FloatArray) -> NDArray[np.int64]:
        """Log samples at whole multiples of the fix period in absolute time."""
        ticks = (start_time + times) / self._fix_period
        return np.flatnonzero(np.abs(ticks - np.round(ticks)) < 1e-6)

    def _accelerometer_errors(self, n: int) -> FloatArray:
        imu, dt = self.suite.imu, self._imu_period
        steps = self._rng.normal(0.0, imu.accelerometer_bias_random_walk * math.sqrt(dt), (n, 3))
        biases = self._accel_bias + np.cumsum(steps, axis=0)
        if n:
            self._accel_bias = biases[-1]
        return biases + self._rng.normal(0.0, imu.accelerometer_sigma_mps2, (n, 3))

    def _attitude_errors(self, n: int) -> FloatArray:
        """The attitude estimate's error (n, 3) [rad]: ``theta <- phi theta + dt (b_g + n_g)``
        with ``phi = exp(-dt / tau)`` and the gyro bias ``b_g`` a random walk."""
        imu, dt = self.suite.imu, self._imu_period
        phi = math.exp(-dt / imu.attitude_time_constant_s)
        rate_sigma = imu.gyro_noise_density * math.sqrt(imu.rate_hz)
        out = np.empty((n, 3))
        theta, bias = self._attitude_error, self._gyro_bias
        for i in range(n):
            bias = bias + self._rng.normal(0.0, imu.gyro_bias_random_walk * math.sqrt(dt), 3)
            theta = phi * theta + dt * (bias + self._rng.normal(0.0, rate_sigma, 3))
            out[i] = theta
        self._attitude_error, self._gyro_bias = theta, bias
        return out

    def _gnss_biases(self, m: int) -> FloatArray:
        """The Gauss-Markov bias at each of ``m`` fixes:
        ``b <- phi b + sigma sqrt(1 - phi^2) n``."""
        g = self.suite.gnss
        phi = math.exp(-self._fix_period / g.bias_time_constant_s)
        out = np.empty((m, 3))
        for i in range(m):
            self._gnss_bias = phi * self._gnss_bias + g.bias_sigma_m * math.sqrt(
                1.0 - phi * phi
            ) * self._rng.normal(size=3)
            out[i] = self._gnss_bias
        return out
