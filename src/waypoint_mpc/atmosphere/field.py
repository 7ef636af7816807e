"""The wind at the vehicle: mean wind with shear, Dryden turbulence and gusts, composed
(docs/wind.md §4).

:class:`WindField` is the description (a frozen value, what a scenario's ``wind`` section
builds); :meth:`WindField.stream` starts one realisation of it, a :class:`WindStream`,
which a plant advances as it flies: each call gives the air velocity at the vehicle for
the next ``n`` sample periods, in time order. Turbulence is the frozen field of
MIL-F-8785C advected past the vehicle at its airspeed: each sample advances the Dryden
filters by ``V dt``, ``V = max(|v - w|, V_min)`` with the vehicle's velocity ``v`` and the
wind ``w`` at the start of the call (held over the call: a controller period, in which a
multirotor's airspeed changes little). The u component lies along the horizontal mean
wind (x in calm air), v across it, w vertical.

Seeding: ``seed`` starts a ``numpy`` ``SeedSequence`` that spawns one generator for the
turbulence and one for the random gusts: the same seed and the same calls give
bit-identical wind, and the noise drawn does not depend on how the samples are split into
calls (5 normals a sample, in order), so two control periods see the same noise (the same
wind where the advection speed is the same) and adding random gusts changes the
turbulence only through the airspeed.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from dataclasses import field as dataclass_field

import numpy as np
from numpy.typing import NDArray

from waypoint_mpc.atmosphere.dryden import (
    STATE_SIZE,
    TurbulenceParameters,
    dryden_wind,
    stationary_state,
)
from waypoint_mpc.atmosphere.gusts import GustStream, OneCosineGust, RandomGusts
from waypoint_mpc.atmosphere.mean_wind import MeanWind, ShearLaw
from waypoint_mpc.errors import ConfigError

FloatArray = NDArray[np.float64]

NORMAL_BLOCK = 4096
"""Samples of normals drawn at once (about 8 s of turbulence at 500 Hz)."""

DEFAULT_MIN_AIRSPEED = 2.0
"""[m/s] the floor V_min on the advection speed (docs/wind.md §2): the frozen-field form
needs V >> sigma, which a hovering multirotor in calm air breaks."""


@dataclass(frozen=True, slots=True, eq=False)
class Turbulence:
    """Dryden turbulence: its parameters and the advection floor ``min_airspeed`` [m/s] > 0."""

    parameters: TurbulenceParameters
    min_airspeed: float = DEFAULT_MIN_AIRSPEED

    def __post_init__(self) -> None:
        if not (math.isfinite(self.min_airspeed) and self.min_airspeed > 0.0):
            raise ConfigError(
                "wind.turbulence.min_airspeed",
                self.min_airspeed,
                "must be a finite number > 0 [m/s]",
            )


@dataclass(frozen=True, slots=True, eq=False)
class WindField:
    """Everything the air does: mean wind, turbulence (or none), gusts, and the seed."""

    mean: MeanWind = dataclass_field(default_factory=MeanWind)
    turbulence: Turbulence | None = None
    gusts: tuple[OneCosineGust, ...] = ()
    random_gusts: RandomGusts | None = None
    seed: int = 0

    def stream(self) -> WindStream:
        """A new realisation, from the start (time 0)."""
        turbulence_seed, gust_seed = np.random.SeedSequence(self.seed).spawn(2)
        rng = np.random.default_rng(turbulence_seed)
        state = (
            stationary_state(rng, self.turbulence.parameters)
            if self.turbulence is not None
            else np.zeros(STATE_SIZE)
        )
        return WindStream(
            self,
            rng,
            state,
            GustStream(self.gusts, self.random_gusts, np.random.default_rng(gust_seed)),
        )


@dataclass(slots=True)
class WindStream:
    """One realisation of a :class:`WindField`, advanced in time order by :meth:`sample`."""

    field: WindField
    rng: np.random.Generator
    state: FloatArray
    gusts: GustStream
    last: FloatArray | None = None
    """The last wind sampled [m/s] (3,), for the airspeed of the next call."""
    heading: float = 0.0
    """The mean wind's heading [rad]: the turbulence's u axis."""
    buffer: FloatArray = dataclass_field(default_factory=lambda: np.empty((0, STATE_SIZE)))
    """Normals drawn ahead, in blocks (one draw is slow next to a controller period's
    filter steps); the stream of draws is the same whatever the block size."""
    used: int = 0

    def _normals(self, n: int) -> FloatArray:
        """The next ``n`` rows of standard normals (n, 5), in the generator's order."""
        if self.used + n > len(self.buffer):
            rest = self.buffer[self.used :]
            block = self.rng.standard_normal((max(NORMAL_BLOCK, n), STATE_SIZE))
            self.buffer = np.concatenate([rest, block]) if len(rest) else block
            self.used = 0
        rows = self.buffer[self.used : self.used + n]
        self.used += n
        return rows

    def sample(
        self, time: float, period: float, n: int, position: FloatArray, velocity: FloatArray
    ) -> FloatArray:
        """The wind [m/s] (n, 3), ground frame, at ``time + i period`` [s], i = 0..n-1, for a
        vehicle at ``position`` [m] moving at ``velocity`` [m/s] at ``time``."""
        f = self.field
        mean = f.mean.velocity if f.mean.shear is ShearLaw.NONE else f.mean.at(float(position[2]))
        if f.turbulence is not None:
            p = f.turbulence.parameters
            wind = dryden_wind(
                self.state,
                self._normals(n),
                period,
                f.turbulence.min_airspeed,
                velocity - (mean if self.last is None else self.last),
                p.sigma,
                p.length_scale,
                self.heading,
                mean,
            )
        else:
            wind = np.empty((n, 3))
            wind[:] = mean
        if f.gusts or f.random_gusts is not None:
            wind += self.gusts.velocities(time + period * np.arange(n, dtype=np.float64))
        self.last = wind[-1].copy()
        return wind
