"""The figures of a run's sensing (docs/results.md): how far the controller's estimate was
from the truth, whether the filter's innovations matched its noise model, what the
estimator cost; and the tracking error of the flight itself (any run)."""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from waypoint_mpc.guidance.mission import Mission
from waypoint_mpc.simulation import SimulationResult

NIS_DEGREES = 6
"""A GNSS fix's innovation: position and velocity, 3 axes each."""

NIS_CONFIDENCE = 0.95
"""The two-sided probability of the NIS bound (``innovations_consistent``)."""


@dataclass(frozen=True, slots=True)
class EstimationFigures:
    """``estimation_error_rms_m`` / ``_mps``: RMS over the controller samples of the
    distance between the state the controller was given and the true one; ``nis_mean``:
    the mean NIS of the fused fixes; ``innovations_consistent``: their sum inside the
    two-sided 95 % chi^2 bound for ``6 n`` degrees of freedom (None without fixes);
    ``estimator_us_median``: the estimator's median work per period [us]."""

    estimation_error_rms_m: float | None = None
    estimation_error_rms_mps: float | None = None
    nis_mean: float | None = None
    innovations_consistent: bool | None = None
    estimator_us_median: float | None = None


def _rms(values: np.ndarray) -> float:
    return float(math.sqrt(np.mean(np.sum(values * values, axis=1)))) if len(values) else 0.0


def nis_bounds(n_fixes: int) -> tuple[float, float]:
    """The two-sided :data:`NIS_CONFIDENCE` bounds of the sum of ``n_fixes`` NIS values."""
    # Imported here: scipy.stats costs most of a second to import, and only sensed runs
    # need it (every process that flies, or writes the study's report, imports this).
    from scipy import stats

    tail = 0.5 * (1.0 - NIS_CONFIDENCE)
    lo, hi = stats.chi2.ppf([tail, 1.0 - tail], NIS_DEGREES * n_fixes)
    return float(lo), float(hi)


def estimation_figures(result: SimulationResult) -> EstimationFigures:
    """The sensing figures of ``result`` (all None for a run on the exact state)."""
    e = result.estimation
    if e is None:
        return EstimationFigures()
    K = result.n_steps
    consistent: bool | None = None
    if len(e.nis):
        lo, hi = nis_bounds(len(e.nis))
        consistent = bool(lo <= float(np.sum(e.nis)) <= hi)
    return EstimationFigures(
        estimation_error_rms_m=_rms(e.positions[:K] - result.positions[:K]),
        estimation_error_rms_mps=_rms(e.velocities[:K] - result.velocities[:K]),
        nis_mean=float(np.mean(e.nis)) if len(e.nis) else None,
        innovations_consistent=consistent,
        estimator_us_median=float(np.median(e.estimator_times)) * 1e6 if K else None,
    )


def tracking_error_rms(result: SimulationResult, mission: Mission) -> float:
    """RMS [m] over the controller samples of the true position's distance from the leg
    it flies (waypoint ``target - 1`` to ``target``; the first waypoint before any)."""
    K = result.n_steps
    if K == 0:
        return 0.0
    w = mission.waypoints
    target = np.clip(result.targets, 0, len(w) - 1)
    start = w[np.maximum(target - 1, 0)]
    end = w[target]
    p = result.positions[:K]
    leg = end - start
    length2 = np.sum(leg * leg, axis=1)
    s = np.where(length2 > 0, np.sum((p - start) * leg, axis=1) / np.maximum(length2, 1e-300), 0)
    nearest = start + np.clip(s, 0.0, 1.0)[:, None] * leg
    return _rms(p - nearest)
