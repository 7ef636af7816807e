"""The plans the vehicles broadcast, and what each one has received (docs/fleet.md §2).

All vehicles share one clock of controller period ``T``. At step ``j`` (time ``j T``) each
vehicle computes its plan, the predicted positions of stages ``1..N`` (times ``(j + 1) T ..
(j + N) T``: ``StepDiagnostics.predicted``). It broadcasts it on the steps that are whole
communication periods (``j`` a multiple of ``P / T``); a broadcast reaches the others for
step ``j + 1 + D / T`` (``D`` the communication delay): the vehicles step together, so even
without a delay a plan computed at step ``j`` is first used at step ``j + 1``. Before the
first broadcast arrives every vehicle knows the others' starting positions (held).

A received plan is **time-shifted** to the receiver's stages: at step ``k`` the stage-``i``
point of a plan computed at step ``j`` is its row ``k - j + i - 1`` (the same instant), the
last row held beyond its end; the current pose (stage 0, time ``k T``) is row ``k - j - 1``.
Every vehicle's newest plan comes from the same step ``j*(k)``, the latest broadcast step
``<= k - 1 - D / T``, so one stack of plans serves the whole fleet.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numpy.typing import ArrayLike, NDArray

from waypoint_mpc.errors import ConfigError

FloatArray = NDArray[np.float64]


def whole_periods(value: float, period: float, field: str) -> int:
    """``value`` [s] as a whole number of controller periods ``period`` [s], or ConfigError
    naming ``field``."""
    steps = value / period
    k = round(steps)
    if not np.isfinite(steps) or abs(steps - k) > 1e-9 * max(1.0, steps):
        raise ConfigError(
            field,
            value,
            f"must be a whole number of controller periods ({period:g} s): the vehicles "
            "step on one clock",
        )
    return int(k)


@dataclass(frozen=True, slots=True)
class CommunicationSettings:
    """How the plans travel.

    Attributes:
        period_steps: ``P / T`` >= 1, controller periods between two broadcasts.
        delay_steps: ``D / T`` >= 0, controller periods a broadcast takes to arrive.
    """

    period_steps: int = 1
    delay_steps: int = 0

    def __post_init__(self) -> None:
        if self.period_steps < 1:
            raise ConfigError(
                "fleet.communication_period_s", self.period_steps, "must be >= 1 controller period"
            )
        if self.delay_steps < 0:
            raise ConfigError("fleet.communication_delay_s", self.delay_steps, "must be >= 0")

    @classmethod
    def from_seconds(
        cls, period_s: float, delay_s: float, controller_period: float
    ) -> CommunicationSettings:
        """From the scenario's seconds; each must be a whole number of controller periods
        (ConfigError naming ``fleet.communication_period_s`` / ``_delay_s``)."""
        period = whole_periods(period_s, controller_period, "fleet.communication_period_s")
        if period < 1:
            raise ConfigError(
                "fleet.communication_period_s", period_s, "must be at least one controller period"
            )
        delay = whole_periods(delay_s, controller_period, "fleet.communication_delay_s")
        return cls(period, delay)

    @property
    def extra_age_steps(self) -> int:
        """How many steps older than a synchronous exchange's (``P = T``, ``D = 0``) the
        newest received plan can be: ``P / T - 1 + D / T``."""
        return self.period_steps - 1 + self.delay_steps

    def source_step(self, step: int) -> int:
        """``j*(k)``: the step whose broadcast is the newest received at step ``k``; -1
        when none has arrived yet (the starting positions stand in)."""
        latest = step - 1 - self.delay_steps
        if latest < 0:
            return -1
        return latest - latest % self.period_steps


class PlanExchange:
    """The broadcast plans of a fleet of ``n`` vehicles with horizon ``N``.

    :meth:`broadcast` records the plans of step ``j`` (kept only on broadcast steps);
    :meth:`received` gives every vehicle's newest received plan time-shifted to step
    ``k``'s stages, ``(n, N + 1, 3)``: row 0 the current pose, rows ``1..N`` stages
    ``1..N``. Plans no longer needed are dropped.
    """

    def __init__(self, settings: CommunicationSettings, starts: ArrayLike, horizon: int) -> None:
        self.settings = settings
        start = np.asarray(starts, dtype=np.float64).reshape(-1, 3)
        self.n_vehicles = int(start.shape[0])
        self.horizon = int(horizon)
        # The starting positions, held on every stage: what is known before any broadcast.
        self._held = np.repeat(start[:, None, :], horizon + 1, axis=1)
        self._plans: dict[int, FloatArray] = {}
        self._rows = np.zeros(horizon + 1, dtype=np.int64)

    def broadcast(self, step: int, plans: FloatArray) -> None:
        """The plans ``(n, N, 3)`` computed at ``step`` (stored on broadcast steps only)."""
        if step % self.settings.period_steps == 0:
            self._plans[step] = np.array(plans, dtype=np.float64)
        oldest = self.settings.source_step(step + 1)
        for j in [j for j in self._plans if j < oldest]:
            del self._plans[j]

    def received(self, step: int) -> FloatArray:
        """Every vehicle's newest received plan at ``step``, time-shifted (class docstring):
        ``(n, N + 1, 3)`` [m], a view that the next call may overwrite."""
        j = self.settings.source_step(step)
        if j < 0:
            return self._held
        plans = self._plans[j]
        # Stage i of step k is row k - j + i - 1 of step j's plan (i = 0: the current pose).
        rows = self._rows
        np.clip(np.arange(step - j - 1, step - j + self.horizon), 0, self.horizon - 1, out=rows)
        return plans[:, rows]
