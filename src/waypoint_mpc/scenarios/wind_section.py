"""The ``wind`` section of a scenario file (docs/scenarios.md, docs/wind.md): mean wind
with shear, Dryden turbulence, 1-cosine gusts and random gusts, one pydantic model each,
and what they build (:class:`~waypoint_mpc.atmosphere.field.WindField`). The checks that
need the rest of the scenario (a gust outside the run, a mean wind whose drag exceeds the
vehicle's thrust) are :func:`wind_problems` and :func:`check_drag_within_thrust`."""

from __future__ import annotations

import enum
import math
from typing import Annotated

import numpy as np
from pydantic import Field, model_validator

from waypoint_mpc.atmosphere.dryden import (
    FOOT,
    HIGH_ALTITUDE_TABLE_FT,
    ScaleVariant,
    TurbulenceIntensity,
    TurbulenceParameters,
    mil_f_8785c_parameters,
)
from waypoint_mpc.atmosphere.field import DEFAULT_MIN_AIRSPEED, Turbulence, WindField
from waypoint_mpc.atmosphere.gusts import GustAmplitudes, OneCosineGust, RandomGusts
from waypoint_mpc.atmosphere.mean_wind import MeanWind, ShearLaw
from waypoint_mpc.errors import ConfigError
from waypoint_mpc.scenarios.field_types import MAX_TIME, StrictModel, number_range

WIND_SPEED_LIMIT = 100.0
"""[m/s] |component| of the mean wind and of a gust's amplitude (a category 5 hurricane
is about 70 m/s)."""

WindSpeed = Annotated[float, number_range(ge=-WIND_SPEED_LIMIT, le=WIND_SPEED_LIMIT)]
Wind3 = tuple[WindSpeed, WindSpeed, WindSpeed]
Sigma = Annotated[float, number_range(ge=0.0, le=50.0)]
LengthScale = Annotated[float, number_range(gt=0.0, le=100_000.0)]


class TurbulenceModel(enum.Enum):
    DRYDEN = "dryden"
    NONE = "none"


class TurbulenceLevel(enum.Enum):
    """MIL-F-8785C's intensities, and ``none`` (no turbulence: a sweep's calm cell)."""

    NONE = "none"
    LIGHT = "light"
    MODERATE = "moderate"
    SEVERE = "severe"


class TurbulenceSpec(StrictModel):
    """Dryden turbulence (docs/wind.md §2): an intensity of MIL-F-8785C's low-altitude model
    at ``height``, or explicit ``sigma`` and ``length_scale``."""

    model: TurbulenceModel = TurbulenceModel.DRYDEN
    """dryden (MIL-F-8785C's forms), or none."""
    intensity: TurbulenceLevel | None = None
    """none, light, moderate or severe (W20 = 15, 30, 45 kt); or give sigma and
    length_scale."""
    sigma: tuple[Sigma, Sigma, Sigma] | None = None
    """Standard deviations [m/s] of u (along the mean wind), v (across), w (vertical)."""
    length_scale: tuple[LengthScale, LengthScale, LengthScale] | None = None
    """Length scales L_u, L_v, L_w [m]."""
    height: Annotated[float, number_range(ge=0.0, le=HIGH_ALTITUDE_TABLE_FT[-1] * FOOT)] = 10.0
    """Height [m] the intensity's sigma and L are taken at (below 3.05 m: 3.05 m, the
    standard's 10 ft)."""
    scales: ScaleVariant = ScaleVariant.MIL_F_8785C
    """mil-f-8785c, or mil-hdbk-1797 (L_v and L_w halved)."""
    min_airspeed: Annotated[float, number_range(gt=0.0, le=100.0)] = DEFAULT_MIN_AIRSPEED
    """Floor V_min [m/s] on the speed the frozen field is advected at."""

    @model_validator(mode="after")
    def _one_source(self) -> TurbulenceSpec:
        if self.model is TurbulenceModel.NONE:
            return self
        explicit = self.sigma is not None or self.length_scale is not None
        if explicit == (self.intensity is not None):
            raise ValueError("give either intensity, or sigma and length_scale")
        if explicit and (self.sigma is None or self.length_scale is None):
            raise ValueError("explicit turbulence needs both sigma and length_scale")
        return self

    def build(self) -> Turbulence | None:
        if self.model is TurbulenceModel.NONE or self.intensity is TurbulenceLevel.NONE:
            return None
        if self.intensity is not None:
            level = TurbulenceIntensity(self.intensity.value)
            parameters = mil_f_8785c_parameters(level, self.height, self.scales)
        else:
            parameters = TurbulenceParameters(np.array(self.sigma), np.array(self.length_scale))
        return Turbulence(parameters, self.min_airspeed)


class GustSpec(StrictModel):
    """One 1-cosine gust (docs/wind.md §3)."""

    start: Annotated[float, number_range(ge=0.0, le=MAX_TIME)]
    """Start time [s] of the gust (within the run)."""
    duration: Annotated[float, number_range(gt=0.0, le=3600.0)]
    """Duration [s]; the peak comes half way."""
    amplitude: Wind3
    """Peak wind [m/s], ground frame."""


class RandomGustsSpec(StrictModel):
    """1-cosine gusts arriving at random (a Poisson process, docs/wind.md §3)."""

    rate: Annotated[float, number_range(gt=0.0, le=100.0)]
    """Mean arrivals per second [1/s]."""
    amplitude: Annotated[float, number_range(ge=0.0, le=WIND_SPEED_LIMIT)]
    """Peak speed [m/s]: each gust's (fixed) or their mean (rayleigh)."""
    distribution: GustAmplitudes = GustAmplitudes.RAYLEIGH
    """fixed or rayleigh."""
    duration: Annotated[float, number_range(gt=0.0, le=3600.0)] = 2.0
    """Each gust's duration [s]."""
    vertical: bool = False
    """Directions uniform on the sphere (true) or horizontal (false)."""


class WindSpec(StrictModel):
    """The air (docs/wind.md): with this section drag acts on the vehicle (the
    ``vehicle.body_drag`` and ``rotor_drag`` coefficients, published defaults if unset)."""

    mean: Wind3 = (0.0, 0.0, 0.0)
    """Steady wind [m/s], ground frame, at reference_height."""
    reference_height: Annotated[float, number_range(gt=0.0, le=1000.0)] = 10.0
    """Height [m] the mean wind is given at."""
    shear: ShearLaw = ShearLaw.NONE
    """none, power ((z / h_ref)^shear_exponent) or log (ln(z / z0) / ln(h_ref / z0))."""
    shear_exponent: Annotated[float, number_range(ge=0.0, le=1.0)] = 1.0 / 7.0
    """Power-law exponent alpha (1/7: open terrain)."""
    roughness_length: Annotated[float, number_range(gt=0.0, le=10.0)] = 0.03
    """Log-law roughness length z0 [m] (0.03 m: open flat terrain), below reference_height."""
    turbulence: TurbulenceSpec | None = None
    """Dryden turbulence; null: none."""
    gusts: list[GustSpec] = []  # noqa: RUF012 (pydantic copies defaults)
    """Discrete 1-cosine gusts."""
    random_gusts: RandomGustsSpec | None = None
    """Random 1-cosine gusts; null: none."""
    seed: Annotated[int, Field(ge=0, le=2**63 - 1)] | None = None
    """Seed of the turbulence and random gusts; null: 0 (in a sweep's random world: the
    world's seed, so every run has its own)."""

    def build(self) -> WindField:
        mean = MeanWind(
            np.array(self.mean, dtype=float),
            self.reference_height,
            self.shear,
            self.shear_exponent,
            self.roughness_length,
        )
        gusts = tuple(
            OneCosineGust(g.start, g.duration, np.array(g.amplitude), f"wind.gusts.{i}")
            for i, g in enumerate(self.gusts)
        )
        r = self.random_gusts
        random = (
            None
            if r is None
            else RandomGusts(r.rate, r.amplitude, r.distribution, r.duration, r.vertical)
        )
        turbulence = self.turbulence.build() if self.turbulence is not None else None
        return WindField(mean, turbulence, gusts, random, self.seed or 0)


def wind_problems(wind: WindSpec | None, time_limit: float) -> list[tuple[str, object, str]]:
    """Gusts outside the run: starting at or after its time limit [s] (they would never
    blow), each named by its field."""
    if wind is None:
        return []
    return [
        (
            f"wind.gusts.{i}.start",
            g.start,
            f"starts at or after the run's time limit ({time_limit:g} s): the gust would "
            "never blow; move it earlier or raise simulation.max_time",
        )
        for i, g in enumerate(wind.gusts)
        if g.start >= time_limit
    ]


def check_drag_within_thrust(
    field: WindField, drag_force: float, max_thrust: float, height: float
) -> None:
    """Refuse a mean wind whose drag [N] on the hovering vehicle exceeds its greatest
    thrust [N] (nothing could hold station in it); ``height`` [m] where it is strongest."""
    if drag_force > max_thrust:
        speed = float(np.linalg.norm(field.mean.at(height)))
        raise ConfigError(
            "wind.mean",
            [float(c) for c in field.mean.velocity],
            f"its drag on the hovering vehicle, {drag_force:.4g} N at {speed:.3g} m/s "
            f"(height {height:g} m), exceeds the vehicle's greatest thrust {max_thrust:.4g} N; "
            "nothing could hold station in it",
        )


def hover_drag(
    field: WindField, drag_body: np.ndarray, rotor: float, thrust: float, height: float
) -> float:
    """|drag| [N] on a level vehicle at rest in the mean wind at ``height`` [m] with
    collective ``thrust`` [N] (docs/wind.md §5): body drag per axis plus rotor drag."""
    u = -field.mean.at(height)  # air velocity relative to the vehicle
    speed = float(np.linalg.norm(u))
    force = -drag_body * speed * u
    force[:2] -= rotor * thrust * u[:2]
    return float(np.linalg.norm(force)) if math.isfinite(speed) else math.inf
