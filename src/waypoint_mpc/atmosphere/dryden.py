"""Dryden turbulence (MIL-F-8785C §3.7; MIL-HDBK-1797), realised exactly at any step.

Spectra, one-sided in the spatial frequency Omega [rad/m] (docs/wind.md §2)::

    Phi_u(Omega) = sigma_u^2 (2 L_u / pi) / (1 + (L_u Omega)^2)
    Phi_v(Omega) = sigma_v^2 (L_v / pi) (1 + 3 (L_v Omega)^2) / (1 + (L_v Omega)^2)^2

(``w`` as ``v``). They are the outputs of the standard's shaping filters on distance ``x``
flown through the frozen field, driven by unit-intensity white noise ``n(x)``::

    u = sigma_u sqrt(2 L_u) / (1 + L_u p) n
    v = sigma_v sqrt(L_v) (1 + sqrt(3) L_v p) / (1 + L_v p)^2 n

(``p = d/dx``; the standard's ``sqrt(1/pi)`` belongs to its unit one-sided noise spectrum).
Both filters are linear with constant coefficients in ``x``, so their state transition
and the covariance of the noise they gather over a step ``h = V dt`` have closed forms
(:func:`_lateral_coefficients`): the sampled sequence has exactly the continuous
process's covariance at every step, whatever ``h``, which is what makes the realised
sigma and spectrum independent of the integration step (docs/wind.md §2).

Low-altitude parameters (below 1000 ft, h in ft, :func:`low_altitude_parameters`):
``sigma_w = 0.1 W20``, ``sigma_u = sigma_v = sigma_w / (0.177 + 0.000823 h)^0.4``,
``L_w = h``, ``L_u = L_v = h / (0.177 + 0.000823 h)^1.2``, with ``W20`` = 15, 30, 45 kt for
light, moderate, severe; MIL-HDBK-1797 halves ``L_w`` and ``L_v``. Higher up,
:func:`mil_f_8785c_parameters` (the medium/high-altitude model from 2000 ft, linear blend
from 1000 ft).
"""

from __future__ import annotations

import enum
import math
from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from waypoint_mpc.compilation import compiled
from waypoint_mpc.errors import ConfigError

FloatArray = NDArray[np.float64]

FOOT = 0.3048
"""[m]"""
KNOT = 1852.0 / 3600.0
"""[m/s]"""
LOW_ALTITUDE_MIN_FT = 10.0
"""The low-altitude model's lowest height (MIL-F-8785C: 10 ft); lower heights use it."""
LOW_ALTITUDE_MAX_FT = 1000.0
"""Its highest height; from 1000 to 2000 ft the standard blends it linearly into the
medium/high-altitude model (:func:`mil_f_8785c_parameters`)."""
MEDIUM_ALTITUDE_MIN_FT = 2000.0
"""The medium/high-altitude model's lowest height."""
MEDIUM_ALTITUDE_LENGTH_FT = 1750.0
"""The medium/high-altitude Dryden scale, L_u = L_v = L_w [ft] (MIL-F-8785C's form;
MIL-HDBK-1797 writes it L_u = 2 L_v = 2 L_w = 1750 ft)."""
HIGH_ALTITUDE_TABLE_FT = (
    500.0, 1750.0, 3750.0, 7500.0, 15000.0, 25000.0, 35000.0, 45000.0, 55000.0, 65000.0,
    75000.0, 80000.0,
)  # fmt: skip
"""Heights [ft] of the standard's probability-of-exceedance chart (MIL-F-8785C Figure 7, as
tabulated by the MATLAB Aerospace Blockset's Dryden and von Karman blocks)."""
HIGH_ALTITUDE_SIGMA_FT_S = {
    # Exceedance probability 1e-2 (light), 1e-3 (moderate), 1e-5 (severe), one per height.
    "light": (6.6, 6.9, 7.4, 6.7, 4.6, 2.7, 0.4, 0.0, 0.0, 0.0, 0.0, 0.0),
    "moderate": (8.6, 9.6, 10.6, 10.1, 8.0, 6.6, 5.0, 4.2, 2.7, 0.0, 0.0, 0.0),
    "severe": (15.6, 17.6, 23.0, 23.6, 22.1, 20.0, 16.0, 15.1, 12.1, 7.9, 6.2, 5.1),
}
"""sigma_u = sigma_v = sigma_w [ft/s] of the medium/high-altitude model at
:data:`HIGH_ALTITUDE_TABLE_FT`, linear in height between them."""
STATE_SIZE = 5
"""Filter state: u (1), then v and w (2 each: the two states of the lateral filter)."""


class TurbulenceIntensity(enum.Enum):
    """MIL-F-8785C's low-altitude intensities, by the wind speed at 20 ft, W20 [kt]."""

    LIGHT = "light"
    MODERATE = "moderate"
    SEVERE = "severe"

    @property
    def wind_at_20_ft(self) -> float:
        """W20 [m/s]: 15, 30, 45 kt."""
        knots = {"light": 15.0, "moderate": 30.0, "severe": 45.0}[self.value]
        return knots * KNOT


class ScaleVariant(enum.Enum):
    """Which length scales: MIL-F-8785C's, or MIL-HDBK-1797's (L_v, L_w halved)."""

    MIL_F_8785C = "mil-f-8785c"
    MIL_HDBK_1797 = "mil-hdbk-1797"


@dataclass(frozen=True, slots=True, eq=False)
class TurbulenceParameters:
    """Standard deviations ``sigma`` [m/s] and length scales ``length_scale`` [m] of the
    u (along the mean wind), v (across it, horizontal) and w (vertical) components, (3,)
    each; sigma >= 0, length scales > 0."""

    sigma: FloatArray
    length_scale: FloatArray

    def __post_init__(self) -> None:
        s = np.array(self.sigma, dtype=float)
        length = np.array(self.length_scale, dtype=float)
        if s.shape != (3,) or not np.all(np.isfinite(s)) or np.any(s < 0.0):
            raise ConfigError(
                "wind.turbulence.sigma", self.sigma, "must be 3 finite numbers >= 0 [m/s]"
            )
        if length.shape != (3,) or not np.all(np.isfinite(length)) or np.any(length <= 0.0):
            raise ConfigError(
                "wind.turbulence.length_scale",
                self.length_scale,
                "must be 3 finite numbers > 0 [m]",
            )
        s.setflags(write=False)
        length.setflags(write=False)
        object.__setattr__(self, "sigma", s)
        object.__setattr__(self, "length_scale", length)


def low_altitude_parameters(
    intensity: TurbulenceIntensity,
    height: float,
    variant: ScaleVariant = ScaleVariant.MIL_F_8785C,
) -> TurbulenceParameters:
    """MIL-F-8785C's low-altitude sigma and L at ``height`` [m] above the ground.

    Heights below 10 ft (3.05 m) use 10 ft; above 1000 ft (304.8 m) are refused.
    """
    h = height / FOOT
    if not (math.isfinite(h) and h <= LOW_ALTITUDE_MAX_FT * (1.0 + 1e-12)):
        raise ConfigError(
            "wind.turbulence.height",
            height,
            f"must be at most {LOW_ALTITUDE_MAX_FT * FOOT:g} m (1000 ft: the low-altitude model)",
        )
    h = max(h, LOW_ALTITUDE_MIN_FT)
    denominator = 0.177 + 0.000823 * h
    sigma_w = 0.1 * intensity.wind_at_20_ft
    sigma_uv = sigma_w / denominator**0.4
    length_uv = h / denominator**1.2 * FOOT
    length_w = h * FOOT
    halve = 0.5 if variant is ScaleVariant.MIL_HDBK_1797 else 1.0
    return TurbulenceParameters(
        sigma=np.array([sigma_uv, sigma_uv, sigma_w]),
        length_scale=np.array([length_uv, halve * length_uv, halve * length_w]),
    )


def mil_f_8785c_parameters(
    intensity: TurbulenceIntensity,
    height: float,
    variant: ScaleVariant = ScaleVariant.MIL_F_8785C,
) -> TurbulenceParameters:
    """MIL-F-8785C's sigma and L at ``height`` [m] above the ground, at any height up to
    80,000 ft (docs/wind.md §2).

    Up to 1000 ft the low-altitude model (:func:`low_altitude_parameters`); from 2000 ft the
    medium/high-altitude one: isotropic, sigma from the probability-of-exceedance chart
    (light 1e-2, moderate 1e-3, severe 1e-5; :data:`HIGH_ALTITUDE_SIGMA_FT_S`, linear in
    height), L = 1750 ft; between them each sigma and L linear in height from its value
    at 1000 ft to its value at 2000 ft. Above 80,000 ft (the chart's top) refused.
    """
    h = height / FOOT
    top = HIGH_ALTITUDE_TABLE_FT[-1]
    if not (math.isfinite(h) and h <= top * (1.0 + 1e-12)):
        raise ConfigError(
            "wind.turbulence.height",
            height,
            f"must be at most {top * FOOT:g} m (80000 ft: the top of MIL-F-8785C's chart)",
        )
    if h <= LOW_ALTITUDE_MAX_FT:
        return low_altitude_parameters(intensity, height, variant)
    high = _high_altitude_parameters(intensity, max(h, MEDIUM_ALTITUDE_MIN_FT), variant)
    if h >= MEDIUM_ALTITUDE_MIN_FT:
        return high
    low = low_altitude_parameters(intensity, LOW_ALTITUDE_MAX_FT * FOOT, variant)
    weight = (h - LOW_ALTITUDE_MAX_FT) / (MEDIUM_ALTITUDE_MIN_FT - LOW_ALTITUDE_MAX_FT)
    return TurbulenceParameters(
        sigma=(1.0 - weight) * low.sigma + weight * high.sigma,
        length_scale=(1.0 - weight) * low.length_scale + weight * high.length_scale,
    )


def _high_altitude_parameters(
    intensity: TurbulenceIntensity, height_ft: float, variant: ScaleVariant
) -> TurbulenceParameters:
    """The medium/high-altitude model at ``height_ft`` [ft] >= 2000."""
    sigma = (
        float(
            np.interp(height_ft, HIGH_ALTITUDE_TABLE_FT, HIGH_ALTITUDE_SIGMA_FT_S[intensity.value])
        )
        * FOOT
    )
    length = MEDIUM_ALTITUDE_LENGTH_FT * FOOT
    halve = 0.5 if variant is ScaleVariant.MIL_HDBK_1797 else 1.0
    return TurbulenceParameters(
        sigma=np.array([sigma, sigma, sigma]),
        length_scale=np.array([length, halve * length, halve * length]),
    )


def dryden_psd(omega: FloatArray, sigma: float, length: float, longitudinal: bool) -> FloatArray:
    """The standard's one-sided spectrum [(m/s)^2 / (rad/m)] at ``omega`` [rad/m]."""
    x = (length * np.asarray(omega, dtype=float)) ** 2
    if longitudinal:
        return np.asarray(sigma**2 * (2.0 * length / np.pi) / (1.0 + x))
    return np.asarray(sigma**2 * (length / np.pi) * (1.0 + 3.0 * x) / (1.0 + x) ** 2)


def stationary_state(rng: np.random.Generator, parameters: TurbulenceParameters) -> FloatArray:
    """A filter state (5,) drawn from the stationary distribution, so a realisation is
    stationary from its first sample (lateral states' covariance: L^3/4, L^2/4, L/2)."""
    n = rng.standard_normal(STATE_SIZE)
    x = np.empty(STATE_SIZE)
    x[0] = n[0]  # u is kept in units of sigma_u
    for axis, i in ((1, 1), (2, 3)):
        root = math.sqrt(parameters.length_scale[axis])
        x[i] = 0.5 * root * parameters.length_scale[axis] * n[i]
        x[i + 1] = 0.5 * root * (n[i] + n[i + 1])
    return x


@compiled
def _tail(x: float, m: int) -> float:
    """``1 - e^-x sum_{k<=m} x^k / k!`` = ``e^-x sum_{k>m} x^k / k!``, without cancellation."""
    if x >= 1.0:
        term = 1.0
        total = 1.0
        for k in range(1, m + 1):
            term *= x / k
            total += term
        return 1.0 - math.exp(-x) * total
    term = 1.0
    for k in range(1, m + 1):
        term *= x / k
    total = 0.0
    for k in range(m + 1, m + 25):
        term *= x / k
        total += term
    return math.exp(-x) * total


@compiled
def _lateral_coefficients(h: float, length: float, out: FloatArray) -> None:
    """Exact step ``h`` [m] of the lateral filter's states (z1, z2), ``z2' = -z2/L + n``,
    ``z1' = -z1/L + z2``: ``out = [e^(-h/L), h e^(-h/L), l11, l21, l22]``, the transition
    and the Cholesky factor of the noise covariance
    ``Q = int_0^h e^(-2t/L) [[t^2, t], [t, 1]] dt``."""
    a = 1.0 / length
    x = 2.0 * a * h
    q22 = _tail(x, 0) / (2.0 * a)
    q12 = _tail(x, 1) / (4.0 * a * a)
    q11 = 2.0 * _tail(x, 2) / (8.0 * a * a * a)
    decay = math.exp(-a * h)
    out[0] = decay
    out[1] = h * decay
    l11 = math.sqrt(q11)
    l21 = q12 / l11 if l11 > 0.0 else 0.0
    out[2] = l11
    out[3] = l21
    out[4] = math.sqrt(max(q22 - l21 * l21, 0.0))


@compiled
def dryden_advance(
    state: FloatArray,
    normals: FloatArray,
    distances: FloatArray,
    sigma: FloatArray,
    length: FloatArray,
    out: FloatArray,
) -> None:
    """Advance the filter ``state`` (5,) in place over ``n`` steps and write the
    turbulence (u, v, w) [m/s] after each into ``out`` (n, 3).

    Args:
        state: u / sigma_u, then (z1, z2) of v, then of w (module docstring).
        normals: standard normal draws (n, 5), one row a step.
        distances: distance flown through the field each step, V dt [m] (n,), > 0.
        sigma, length: sigma [m/s] and L [m] of u, v, w (3,).
    """
    c = np.empty((2, 5))
    last = -1.0
    decay_u = 0.0
    gain_u = 0.0
    sqrt3 = math.sqrt(3.0)
    for i in range(normals.shape[0]):
        h = distances[i]
        if h != last:  # coefficients change only with the distance step
            decay_u = math.exp(-h / length[0])
            gain_u = math.sqrt(_tail(2.0 * h / length[0], 0))  # sqrt(1 - decay_u^2)
            _lateral_coefficients(h, length[1], c[0])
            _lateral_coefficients(h, length[2], c[1])
            last = h
        state[0] = decay_u * state[0] + gain_u * normals[i, 0]
        out[i, 0] = sigma[0] * state[0]
        for j in range(2):
            k = 1 + 2 * j
            z1 = state[k]
            z2 = state[k + 1]
            state[k] = c[j, 0] * z1 + c[j, 1] * z2 + c[j, 2] * normals[i, k]
            state[k + 1] = c[j, 0] * z2 + c[j, 3] * normals[i, k] + c[j, 4] * normals[i, k + 1]
            L = length[1 + j]
            # v = sigma L^(-3/2) ((1 - sqrt 3) z1 + sqrt 3 L z2): unit variance at sigma = 1.
            out[i, 1 + j] = (
                sigma[1 + j]
                * ((1.0 - sqrt3) * state[k] + sqrt3 * L * state[k + 1])
                / (L * math.sqrt(L))
            )


@compiled
def dryden_wind_into(
    state: FloatArray,
    normals: FloatArray,
    period: float,
    min_airspeed: float,
    air_velocity: FloatArray,
    sigma: FloatArray,
    length: FloatArray,
    heading: float,
    mean: FloatArray,
    out: FloatArray,
) -> None:
    """The wind (n, 3) [m/s], ground frame, into ``out``: ``mean`` (3,) plus the turbulence
    of :func:`dryden_advance` over ``n`` samples ``period`` [s] apart, advected at
    ``V = max(|air_velocity|, min_airspeed)`` [m/s] (``h = V period`` a sample) and turned
    from the wind axes (u along ``heading`` [rad] from +x, v to its left, w up) into the
    ground frame."""
    n = normals.shape[0]
    speed = math.sqrt(
        air_velocity[0] * air_velocity[0]
        + air_velocity[1] * air_velocity[1]
        + air_velocity[2] * air_velocity[2]
    )
    local = np.empty((n, 3))
    dryden_advance(
        state, normals, np.full(n, max(speed, min_airspeed) * period), sigma, length, local
    )
    c = math.cos(heading)
    s = math.sin(heading)
    for i in range(n):
        out[i, 0] = mean[0] + (c * local[i, 0] - s * local[i, 1])
        out[i, 1] = mean[1] + (s * local[i, 0] + c * local[i, 1])
        out[i, 2] = mean[2] + local[i, 2]
