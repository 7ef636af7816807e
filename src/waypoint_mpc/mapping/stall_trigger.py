"""The stall trigger: replan when a mapped flight stops getting nearer its target
(``map.stall_replan``, docs/unknown.md §4, docs/method.md §14.1).

The map-change trigger (:mod:`~waypoint_mpc.mapping.replanning`) replans only when a
voxel that became occupied comes near the route. A route that keeps the planner's clearance
can still be one the controller cannot fly: under the edge of a floating box, the
separating planes drawn from the last predicted plan hold the vehicle against the box's
underside while the straight line to the waypoint clears the edge; no voxel near the route
changes, and it hovers until the time limit.

*Progress* is the distance ``d`` from the vehicle to the waypoint it flies to (the
mission's row ``target``). The watch notes ``d`` when it starts, and starts afresh when
``d`` falls more than ``progress_m`` below that, when the target changes (a waypoint
reached, a route replaced), and after it fires. The vehicle is *stalled* when
``after_s`` has passed since the watch started without such a fall. A mission that has
finished is never stalled.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

FloatArray = NDArray[np.float64]

DEFAULT_STALL_AFTER_S = 5.0
"""[s] the time without progress that makes a stall (docs/method.md §14.1: the judge's
stall, §10.9, is 1 m in 5 s; 5 map-change replan intervals, 50 controller periods)."""

DEFAULT_STALL_PROGRESS_M = 1.0
"""[m] less than this nearer the target in ``after_s`` is no progress (two voxels of the
default 0.5 m map; the judge's 1 m)."""


@dataclass(frozen=True, slots=True)
class StallTrigger:
    """The stall trigger's settings (module docstring): stalled when the distance to the
    target fell by at most ``progress_m`` [m] in ``after_s`` [s]."""

    after_s: float = DEFAULT_STALL_AFTER_S
    progress_m: float = DEFAULT_STALL_PROGRESS_M


class ProgressWatch:
    """Whether the vehicle is stalled (module docstring), updated at each look."""

    def __init__(self, trigger: StallTrigger) -> None:
        self.trigger = trigger
        self._target: tuple[int, tuple[float, ...]] | None = None
        self._since = 0.0
        self._reference = np.inf

    def restart(self, t: float, distance: float = np.inf) -> None:
        """Count afresh from ``t`` [s], ``distance`` [m] the distance to beat."""
        self._since = t
        self._reference = distance

    def stalled_for(self, t: float, row: int, target: FloatArray, position: FloatArray) -> float:
        """At ``t`` [s], flying to ``target`` (3,) [m], the mission's row ``row``, from
        ``position`` (3,) [m]: the time [s] without progress if the vehicle is stalled, else
        0."""
        key = (row, tuple(float(v) for v in target))
        distance = float(np.linalg.norm(np.asarray(target) - np.asarray(position)))
        if key != self._target:
            self._target = key
            self.restart(t, distance)
            return 0.0
        if distance < self._reference - self.trigger.progress_m:
            self.restart(t, distance)
            return 0.0
        waited = t - self._since
        return waited if waited >= self.trigger.after_s else 0.0
