"""The fleet's distances measured on the plants' dense paths, independently of the
controllers (no plan, no half-space: only where the vehicles flew; docs/fleet.md §5).

Each path is taken as linear between its samples; on the union of the sample times both
vehicles of a pair move linearly, so their distance is the norm of a linear function of time
on each interval, minimised there in closed form. A *collision* is a pair whose centres
came closer than the separation ``s`` (each vehicle is a ball of diameter ``s`` to the
others): one entry per pair, at its closest approach.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

FloatArray = NDArray[np.float64]


@dataclass(frozen=True, slots=True)
class PairApproach:
    """Two vehicles' closest approach: indices ``a < b``, time [s] and distance [m]."""

    a: int
    b: int
    time_s: float
    distance_m: float


@dataclass(frozen=True, slots=True, eq=False)
class SeparationReport:
    """The fleet's distances (module docstring).

    Attributes:
        min_separation_m: the least distance between any two vehicles' centres [m] (inf
            with one vehicle).
        closest: every pair's closest approach, in pair order.
        collisions: the pairs closer than the separation, in pair order.
    """

    min_separation_m: float
    closest: tuple[PairApproach, ...]
    collisions: tuple[PairApproach, ...]


def _common_samples(
    times: Sequence[FloatArray], paths: Sequence[FloatArray]
) -> tuple[FloatArray, FloatArray]:
    """Every path on the union of the sample times, ``(n, L, 3)``, linear between samples
    (held before the first and after the last)."""
    first = times[0]
    if all(t.shape == first.shape and np.array_equal(t, first) for t in times):
        return first, np.stack(paths)
    grid = np.unique(np.concatenate(times))
    out = np.empty((len(paths), grid.size, 3))
    for i, (t, p) in enumerate(zip(times, paths, strict=True)):
        for axis in range(3):
            out[i, :, axis] = np.interp(grid, t, p[:, axis])
    return grid, out


def segment_minima(relative: FloatArray) -> tuple[FloatArray, FloatArray]:
    """For relative positions ``(m, L, 3)`` linear between samples: each interval's least
    distance ``(m, L - 1)`` and where it falls, as a fraction of the interval in [0, 1]."""
    start, step = relative[:, :-1], np.diff(relative, axis=1)
    along = np.einsum("mlj,mlj->ml", step, step)
    tau = np.divide(
        -np.einsum("mlj,mlj->ml", start, step), along, out=np.zeros_like(along), where=along > 0.0
    )
    tau = np.clip(tau, 0.0, 1.0)
    closest = start + tau[..., None] * step
    return np.sqrt(np.einsum("mlj,mlj->ml", closest, closest)), tau


def pairwise_separation(
    times: Sequence[FloatArray], paths: Sequence[FloatArray], separation_m: float
) -> SeparationReport:
    """The fleet's closest approaches from each vehicle's dense path (``times`` (L_i,) [s],
    ``paths`` (L_i, 3) [m]), against the separation ``s`` [m] (module docstring)."""
    n = len(paths)
    if n < 2:
        return SeparationReport(float("inf"), (), ())
    grid, stacked = _common_samples(
        [np.asarray(t, dtype=float) for t in times], [np.asarray(p, dtype=float) for p in paths]
    )
    approaches: list[PairApproach] = []
    for a in range(n - 1):
        relative = stacked[a + 1 :] - stacked[a][None]
        if grid.size == 1:
            distances = np.linalg.norm(relative[:, 0], axis=1)[:, None]
            when = np.zeros_like(distances)
        else:
            distances, tau = segment_minima(relative)
            when = grid[:-1][None] + tau * np.diff(grid)[None]
        at = distances.argmin(axis=1)
        for offset, row in enumerate(at.tolist()):
            approaches.append(
                PairApproach(
                    a,
                    a + 1 + offset,
                    float(when[offset, row]),
                    float(distances[offset, row]),
                )
            )
    least = min(p.distance_m for p in approaches)
    collisions = tuple(p for p in approaches if p.distance_m < separation_m)
    return SeparationReport(least, tuple(approaches), collisions)
