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
wind (x in calm air), v across it, w vertical. The arithmetic is :func:`wind_into`, one
compiled call a period, which the quadrotor's flight call makes itself from
:meth:`WindStream.inputs` (docs/wind.md §9).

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
    dryden_wind_into,
    stationary_state,
)
from waypoint_mpc.atmosphere.gusts import GustStream, OneCosineGust, RandomGusts
from waypoint_mpc.atmosphere.mean_wind import MeanWind, ShearLaw
from waypoint_mpc.compilation import compiled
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
        state = np.full(AIR_STATE_SIZE, np.nan)  # the last wind: none sampled yet
        constants = np.zeros(AIR_CONSTANTS_SIZE)
        if self.turbulence is not None:
            p = self.turbulence.parameters
            state[:STATE_SIZE] = stationary_state(rng, p)
            constants[0] = self.turbulence.min_airspeed
            constants[1] = self.mean.heading  # u along the horizontal mean wind (§4)
            constants[2:5] = p.sigma
            constants[5:8] = p.length_scale
        else:
            state[:STATE_SIZE] = 0.0
        return WindStream(
            self,
            rng,
            state,
            constants,
            GustStream(self.gusts, self.random_gusts, np.random.default_rng(gust_seed)),
        )


AIR_STATE_SIZE = STATE_SIZE + 3
"""A realisation's state: the Dryden filters' (5), then the last wind sampled [m/s] (3,),
NaN before the first sample."""
AIR_CONSTANTS_SIZE = 8
"""``[V_min, heading, sigma (3), L (3)]`` of the turbulence (zeros without it)."""
NO_NORMALS = np.empty((0, STATE_SIZE))
"""The normals of a field without turbulence (none drawn)."""
NO_GUSTS = np.empty((0, 3))
"""The gusts of a field without any."""


@compiled
def wind_into(
    air_state: FloatArray,
    constants: FloatArray,
    period: float,
    normals: FloatArray,
    gusts: FloatArray,
    mean: FloatArray,
    velocity: FloatArray,
    out: FloatArray,
) -> None:
    """The wind [m/s] (n, 3) of ``n`` samples ``period`` [s] apart into ``out``, ground
    frame: ``mean`` (3,), plus the turbulence when ``normals`` (n, 5) are given (advected
    at the airspeed ``velocity`` [m/s] (3,) minus the last wind, or minus ``mean`` before
    the first), plus ``gusts`` (n, 3) when given; advances ``air_state`` (``AIR_STATE_SIZE``)
    in place. One compiled call a period: the quadrotor's flight call makes it itself."""
    n = out.shape[0]
    if normals.shape[0] > 0:
        base = mean if math.isnan(air_state[STATE_SIZE]) else air_state[STATE_SIZE:]
        air = np.empty(3)
        for i in range(3):
            air[i] = velocity[i] - base[i]
        dryden_wind_into(
            air_state[:STATE_SIZE],
            normals,
            period,
            constants[0],
            air,
            constants[2:5],
            constants[5:8],
            constants[1],
            mean,
            out,
        )
    else:
        for k in range(n):
            for i in range(3):
                out[k, i] = mean[i]
    if gusts.shape[0] > 0:
        for k in range(n):
            for i in range(3):
                out[k, i] += gusts[k, i]
    for i in range(3):
        air_state[STATE_SIZE + i] = out[n - 1, i]


@dataclass(slots=True)
class WindStream:
    """One realisation of a :class:`WindField`, advanced in time order by :meth:`sample`
    (or by a compiled flight call given :meth:`inputs`)."""

    field: WindField
    rng: np.random.Generator
    state: FloatArray
    """``AIR_STATE_SIZE``: the filters' state, then the last wind sampled (for the
    airspeed of the next call)."""
    constants: FloatArray
    """``AIR_CONSTANTS_SIZE``: what :func:`wind_into` needs of the turbulence."""
    gusts: GustStream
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

    def inputs(
        self, time: float, period: float, n: int, height: float
    ) -> tuple[FloatArray, FloatArray, FloatArray]:
        """``(mean (3,), normals (n, 5) or none, gusts (n, 3) or none)`` of :func:`wind_into`
        for the next ``n`` samples ``period`` [s] apart from ``time`` [s], the vehicle at
        ``height`` [m]: what is drawn or evaluated in Python (the stream's random
        draws, the gusts), nothing per sample."""
        f = self.field
        mean = f.mean.velocity if f.mean.shear is ShearLaw.NONE else f.mean.at(height)
        normals = NO_NORMALS if f.turbulence is None else self._normals(n)
        if f.gusts or f.random_gusts is not None:
            gusts = self.gusts.velocities(time + period * np.arange(n, dtype=np.float64))
        else:
            gusts = NO_GUSTS
        return mean, normals, gusts

    def sample(
        self, time: float, period: float, n: int, position: FloatArray, velocity: FloatArray
    ) -> FloatArray:
        """The wind [m/s] (n, 3), ground frame, at ``time + i period`` [s], i = 0..n-1, for a
        vehicle at ``position`` [m] moving at ``velocity`` [m/s] at ``time``."""
        mean, normals, gusts = self.inputs(time, period, n, float(position[2]))
        wind = np.empty((n, 3))
        wind_into(self.state, self.constants, period, normals, gusts, mean, velocity, wind)
        return wind
