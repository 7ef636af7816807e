"""Disturbance forces acting on the vehicle (wind), ground frame, [N].

The controller never sees these (docs/method.md §2, assumption A1); only plants apply them.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Protocol

import numpy as np
from numpy.typing import NDArray

FloatArray = NDArray[np.float64]


class Disturbance(Protocol):
    """A disturbance force field: ``force(t, position) -> (3,)`` [N], ground frame."""

    def force(self, time: float, position: FloatArray) -> FloatArray: ...

    @property
    def is_constant(self) -> bool:
        """True when the force depends on neither time nor position (plants may hoist it)."""
        ...


@dataclass(frozen=True, slots=True)
class ConstantForce:
    """Constant disturbance force ``F_d`` [N], ground frame, shape (3,) (the study's wind)."""

    vector: FloatArray = field(default_factory=lambda: np.zeros(3))

    def __post_init__(self) -> None:
        from waypoint_mpc.errors import ConfigError

        v = np.asarray(self.vector, dtype=float)
        if v.shape != (3,) or not np.all(np.isfinite(v)):
            raise ConfigError("disturbance.force", self.vector, "must be 3 finite numbers [N]")
        v = v.copy()
        v.setflags(write=False)
        object.__setattr__(self, "vector", v)

    def force(self, time: float, position: FloatArray) -> FloatArray:
        return self.vector

    @property
    def is_constant(self) -> bool:
        return True
