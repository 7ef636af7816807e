"""The ``sensors`` section of a scenario: a preset (``ideal``: the exact state, no sensor
simulated; ``px4-defaults``: PX4 EKF2's parameter defaults) with per-sensor overrides
(docs/scenarios.md, docs/quadrotor.md §14)."""

from __future__ import annotations

import dataclasses
import enum
from typing import Annotated

from pydantic import Field, model_validator

from waypoint_mpc.scenarios.field_types import StrictModel, number_range
from waypoint_mpc.scenarios.map_section import RangeSensorSpec
from waypoint_mpc.vehicles.sensors import GnssModel, ImuModel, SensorSuite


class SensorPreset(enum.Enum):
    IDEAL = "ideal"
    PX4_DEFAULTS = "px4-defaults"


def _noise(le: float) -> object:
    return number_range(ge=0.0, le=le)


class GnssSpec(StrictModel):
    """GNSS receiver overrides; null fields keep the preset's value."""

    position_noise_m: Annotated[float, _noise(100.0)] | None = None
    """White position noise, each axis [m] (px4-defaults: EKF2_GPS_P_NOISE 0.5)."""
    velocity_noise_mps: Annotated[float, _noise(100.0)] | None = None
    """White velocity noise, each axis [m/s] (px4-defaults: EKF2_GPS_V_NOISE 0.3)."""
    bias_sigma_m: Annotated[float, _noise(100.0)] | None = None
    """Standard deviation of the first-order Gauss-Markov position bias [m] (0)."""
    bias_time_constant_s: Annotated[float, number_range(gt=0.0, le=1e5)] | None = None
    """Correlation time of that bias [s] (60)."""
    rate_hz: Annotated[float, number_range(gt=0.0, le=1000.0)] | None = None
    """Fix rate [Hz]; must divide simulation.log_rate (5)."""
    delay_s: Annotated[float, number_range(ge=0.0, le=1.0)] | None = None
    """Delay from a fix's instant to its delivery [s] (px4-defaults: EKF2_GPS_DELAY 0.11)."""


class ImuSpec(StrictModel):
    """IMU overrides; null fields keep the preset's value."""

    accelerometer_noise_density: Annotated[float, _noise(10.0)] | None = None
    """[m/s^2/sqrt(Hz)] (px4-defaults: EKF2_ACC_NOISE 0.35 m/s^2 at 100 Hz: 0.035)."""
    accelerometer_bias_random_walk: Annotated[float, _noise(1.0)] | None = None
    """[m/s^3/sqrt(Hz)] (px4-defaults: EKF2_ACC_B_NOISE 0.003 at 100 Hz: 0.0003)."""
    gyro_noise_density: Annotated[float, _noise(1.0)] | None = None
    """[rad/s/sqrt(Hz)] (px4-defaults: EKF2_GYR_NOISE 0.015 rad/s at 100 Hz: 0.0015)."""
    gyro_bias_random_walk: Annotated[float, _noise(1.0)] | None = None
    """[rad/s^2/sqrt(Hz)] (px4-defaults: EKF2_GYR_B_NOISE 0.001 at 100 Hz: 0.0001)."""
    attitude_time_constant_s: Annotated[float, number_range(gt=0.0, le=1000.0)] | None = None
    """[s] how fast the attitude estimate corrects its gyro-driven error (1)."""
    rate_hz: Annotated[float, number_range(gt=0.0, le=10_000.0)] | None = None
    """Sample rate [Hz]; must divide simulation.log_rate and fill a controller period (100)."""


class SensorsSpec(StrictModel):
    """The vehicle's sensors: a preset with overrides; ``ideal`` (the default) simulates
    none and the controller reads the exact state."""

    preset: SensorPreset = SensorPreset.IDEAL
    """ideal (no sensors: the exact state) or px4-defaults (PX4 EKF2's defaults)."""
    gnss: GnssSpec | None = None
    """GNSS overrides (needs preset px4-defaults)."""
    imu: ImuSpec | None = None
    """IMU overrides (needs preset px4-defaults)."""
    seed: Annotated[int, Field(ge=0, le=2**63 - 1)] | None = None
    """Seed of every sensor's noise (``None``: 0 when flown alone; in a sweep's random world
    the world's seed, so every run has its own noise, as with ``wind.seed``)."""
    range: RangeSensorSpec | None = None
    """A range sensor (lidar or depth camera) that maps the world as the vehicle flies
    (docs/unknown.md); flown with ``map.mode: unknown`` or ``partial``. null: none."""

    @model_validator(mode="after")
    def _overrides_need_sensors(self) -> SensorsSpec:
        if self.preset is SensorPreset.IDEAL and (self.gnss is not None or self.imu is not None):
            raise ValueError(
                "ideal sensors have nothing to override (the controller reads the exact "
                "state): set sensors.preset: px4-defaults to simulate GNSS and IMU"
            )
        return self

    def build(self) -> SensorSuite | None:
        """The sensors (``None`` for ideal)."""
        if self.preset is SensorPreset.IDEAL:
            return None
        seed = self.seed or 0
        base = SensorSuite.px4_defaults(seed)
        gnss: GnssModel = base.gnss
        imu: ImuModel = base.imu
        if self.gnss is not None:
            gnss = dataclasses.replace(gnss, **self.gnss.model_dump(exclude_none=True))
        if self.imu is not None:
            imu = dataclasses.replace(imu, **self.imu.model_dump(exclude_none=True))
        return SensorSuite(gnss=gnss, imu=imu, seed=seed)
