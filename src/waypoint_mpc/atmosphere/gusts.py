"""Discrete gusts (docs/wind.md §3): the 1-cosine gust, and random ones drawn as a
Poisson stream of 1-cosine gusts.

A 1-cosine gust of amplitude ``A`` [m/s] (3,), starting at ``t0`` [s], lasting ``T`` [s]::

    w(t) = A/2 (1 - cos(2 pi (t - t0) / T))   for t0 <= t <= t0 + T, 0 otherwise

MIL-F-8785C §3.7.4 writes its discrete gust as the rising half, ``v_m/2 (1 - cos(pi x /
d_m))`` over the gust length ``d_m``, held at ``v_m`` beyond; the full 1-cosine here is
that rise followed by its mirror image (rise time ``T/2``), the form the gust-load
standards fly. It is written in time, not distance: a hovering multirotor flies no
distance through a gust that the wind carries over it.
"""

from __future__ import annotations

import enum
import math
from dataclasses import dataclass, field

import numpy as np
from numpy.typing import NDArray

from waypoint_mpc.errors import ConfigError

FloatArray = NDArray[np.float64]


@dataclass(frozen=True, slots=True, eq=False)
class OneCosineGust:
    """One 1-cosine gust: ``start`` [s] >= 0, ``duration`` [s] > 0, ``amplitude`` [m/s] (3,)."""

    start: float
    duration: float
    amplitude: FloatArray
    field_name: str = "wind.gusts"

    def __post_init__(self) -> None:
        if not (math.isfinite(self.start) and self.start >= 0.0):
            raise ConfigError(f"{self.field_name}.start", self.start, "must be >= 0 [s]")
        if not (math.isfinite(self.duration) and self.duration > 0.0):
            raise ConfigError(f"{self.field_name}.duration", self.duration, "must be > 0 [s]")
        a = np.array(self.amplitude, dtype=float)
        if a.shape != (3,) or not np.all(np.isfinite(a)):
            raise ConfigError(
                f"{self.field_name}.amplitude", self.amplitude, "must be 3 finite numbers [m/s]"
            )
        a.setflags(write=False)
        object.__setattr__(self, "amplitude", a)

    @property
    def end(self) -> float:
        """[s]"""
        return self.start + self.duration

    def velocities(self, times: FloatArray) -> FloatArray:
        """The gust [m/s] (n, 3) at ``times`` [s] (n,)."""
        phase = (np.asarray(times, dtype=float) - self.start) / self.duration
        inside = (phase >= 0.0) & (phase <= 1.0)
        shape = np.where(inside, 0.5 * (1.0 - np.cos(2.0 * np.pi * phase)), 0.0)
        return np.asarray(shape[:, None] * self.amplitude[None, :])


class GustAmplitudes(enum.Enum):
    """How random gusts' peak speeds are drawn: all equal to ``amplitude``, or Rayleigh
    distributed with mean ``amplitude`` (the speed of a 2-D Gaussian gust vector)."""

    FIXED = "fixed"
    RAYLEIGH = "rayleigh"


@dataclass(frozen=True, slots=True)
class RandomGusts:
    """1-cosine gusts arriving as a Poisson process.

    Attributes:
        rate: mean arrivals per second [1/s] > 0.
        amplitude: peak speed [m/s] >= 0 (each gust's, or the Rayleigh mean).
        distribution: how peak speeds are drawn.
        duration: each gust's duration [s] > 0.
        vertical: also draw a vertical direction (uniform on the sphere); otherwise the
            gusts are horizontal, uniform in azimuth.
    """

    rate: float
    amplitude: float
    distribution: GustAmplitudes = GustAmplitudes.RAYLEIGH
    duration: float = 2.0
    vertical: bool = False

    def __post_init__(self) -> None:
        for name, value, ok in (
            ("rate", self.rate, self.rate > 0.0),
            ("amplitude", self.amplitude, self.amplitude >= 0.0),
            ("duration", self.duration, self.duration > 0.0),
        ):
            if not (math.isfinite(value) and ok):
                raise ConfigError(
                    f"wind.random_gusts.{name}", value, "out of range (see docs/wind.md §3)"
                )

    def draw(self, rng: np.random.Generator, after: float) -> OneCosineGust:
        """The next gust, starting an exponential gap after ``after`` [s]."""
        start = after + float(rng.exponential(1.0 / self.rate))
        if self.distribution is GustAmplitudes.RAYLEIGH:
            speed = float(rng.rayleigh(self.amplitude / math.sqrt(math.pi / 2.0)))
        else:
            speed = self.amplitude
        azimuth = float(rng.uniform(0.0, 2.0 * math.pi))
        elevation = math.asin(float(rng.uniform(-1.0, 1.0))) if self.vertical else 0.0
        direction = np.array(
            [
                math.cos(elevation) * math.cos(azimuth),
                math.cos(elevation) * math.sin(azimuth),
                math.sin(elevation),
            ]
        )
        return OneCosineGust(start, self.duration, speed * direction, "wind.random_gusts")


@dataclass(slots=True)
class GustStream:
    """The random gusts of one realisation, drawn as time advances (so any run length
    works), together with the fixed ones."""

    fixed: tuple[OneCosineGust, ...]
    random: RandomGusts | None
    rng: np.random.Generator
    drawn: list[OneCosineGust] = field(default_factory=list)
    horizon: float = 0.0
    """Every random gust starting before this time [s] is in ``drawn``."""

    def velocities(self, times: FloatArray) -> FloatArray:
        """The sum of the gusts [m/s] (n, 3) at ``times`` [s] (n,), increasing."""
        out = np.zeros((len(times), 3))
        if len(times) == 0:
            return out
        if self.random is not None:
            while self.horizon <= times[-1]:
                gust = self.random.draw(self.rng, self.horizon)
                self.drawn.append(gust)
                self.horizon = gust.start
            self.drawn = [g for g in self.drawn if g.end >= times[0]]
        for gust in (*self.fixed, *self.drawn):
            if gust.end >= times[0] and gust.start <= times[-1]:
                out += gust.velocities(times)
        return out
