"""The flight volume: the box ``r_min <= r <= r_max`` the vehicle stays in (docs/method.md §1)."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numpy.typing import ArrayLike, NDArray

from waypoint_mpc.errors import ConfigError

FloatArray = NDArray[np.float64]


def box_corners(field: str, lower: ArrayLike, upper: ArrayLike) -> tuple[FloatArray, FloatArray]:
    try:
        lo = np.array(lower, dtype=float)
        hi = np.array(upper, dtype=float)
    except (TypeError, ValueError):  # ragged or non-numeric
        raise ConfigError(
            field, (lower, upper), "min and max must be 3-vectors of numbers"
        ) from None
    if lo.shape != (3,) or hi.shape != (3,):
        raise ConfigError(
            field, (np.shape(lower), np.shape(upper)), "min and max must be 3-vectors"
        )
    if not (np.all(np.isfinite(lo)) and np.all(np.isfinite(hi))):
        raise ConfigError(field, (lo.tolist(), hi.tolist()), "min and max must be finite numbers")
    if np.any(hi <= lo):
        axis = "xyz"[int(np.argmax(hi <= lo))]
        raise ConfigError(f"{field}.max", hi.tolist(), f"must exceed min {lo.tolist()} on {axis}")
    lo.setflags(write=False)
    hi.setflags(write=False)
    return lo, hi


@dataclass(frozen=True, slots=True, eq=False)
class EnvironmentBox:
    """Flight volume ``r_min <= r <= r_max`` [m], each (3,) (docs/method.md §1, eq. 3.3)."""

    lower: FloatArray
    upper: FloatArray

    def __post_init__(self) -> None:
        lo, hi = box_corners("environment", self.lower, self.upper)
        object.__setattr__(self, "lower", lo)
        object.__setattr__(self, "upper", hi)

    def contains(self, point: ArrayLike) -> bool:
        p = np.asarray(point, dtype=float)
        return bool(np.all(p >= self.lower) and np.all(p <= self.upper))
