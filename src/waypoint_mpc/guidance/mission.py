"""Waypoint missions: the reference horizon and the switching rule (docs/method.md §5), and the
braking reference of the ``separating`` and ``corridor`` modes.

**Braking speeds** (:func:`braking_reference`; not in ``face`` mode, which keeps the
study's reference). The study's reference runs at ``v`` until it is clipped at the target,
whatever lies ahead; at the ~1 m/s^2 lateral authority of the usual thrust box a vehicle at
3 m/s then needs ~4.5 m to stop, and the hard QP becomes infeasible when an obstacle, or a
sharp turn, is nearer. So the reference only runs at speeds the vehicle can brake from.
With ``a(d)`` the acceleration the box allows along a unit direction ``d``
(``AccelerationBox.authority``) and ``f`` the braking fraction (``ControllerConfig``, 0.6:
the rest is left for the wind and the tracking), the deceleration along a motion ``d`` is
``a_b(d) = f a(-d)``. The reference still moves along the straight line to the target
``w_j``, by ``s_i = s_(i-1) + T v_i`` with

    v_i = min(v, v_cap, sqrt(v_w^2 + 2 a_b(e) max(0, L_w - s_(i-1))),
                        sqrt(2 a_b(e) max(0, L_o - s_(i-1))))

and never past ``L_o`` nor the target, ``e`` the direction to the target:

- *the target* (``L_w``, ``v_w``): the last waypoint is stopped at (``L_w = |w_q - y_k|``,
  ``v_w = 0``); any other is to be reached, at the edge of its detection ball (``L_w =
  |w_j - y_k| - lambda``), at the corner speed :func:`corner_speed`, at which the part of
  the velocity the next leg does not keep can be cancelled within ``lambda``;
- *obstacles ahead* (``L_o``, separating mode): the reference stops ``margin + 0.2 m``
  before the first perceived obstacle the line to the target meets;
- *the velocity* (``v_cap``): ``sqrt(2 a_b(ev) max(0, d_v - margin - 0.2 m))``, ``d_v`` the
  distance along the velocity ``ev`` to the nearest perceived obstacle (separating) or to
  the active corridor's boundary (corridor): what the vehicle is actually flying into.

The limits come from ``avoidance.braking_limits``; without any the reference is the study's.

**Leg speeds and holds** (optional; without them everything above is unchanged, bit for
bit). ``Mission.leg_speeds`` gives each leg ``w_j -> w_{j+1}`` its own reference speed,
used while ``w_{j+1}`` is the target. ``Mission.holds`` gives a waypoint a hold time: the
reference stops at it (a hold waypoint is braked to like the last one) and, once it is first
reached, stays there (the hover reference) for the hold time, rounded up to whole periods;
then the target switches on (:func:`timed_switch`). Holds are met in order, each once.
"""

from __future__ import annotations

import functools
import math
from dataclasses import dataclass

import numpy as np
from numpy.typing import ArrayLike, NDArray

from waypoint_mpc.errors import ConfigError
from waypoint_mpc.guidance.constraints import AccelerationBox

FloatArray = NDArray[np.float64]


@dataclass(frozen=True, slots=True, eq=False)
class Mission:
    """A sequence of waypoints flown at a reference speed.

    Attributes:
        waypoints: ``w_1..w_q`` [m], shape (q, 3), q >= 2, ground frame.
        speed: reference speed ``v`` [m/s], > 0.
        detection_radius: ``lambda`` [m], > 0: the target passes to the next waypoint once
            the position is within this distance of the current one.

    Consecutive duplicate waypoints are refused rather than merged: the leg between them has
    no direction, and a silent merge would hide a typo in a mission file.
    """

    waypoints: FloatArray
    speed: float
    detection_radius: float
    leg_speeds: FloatArray | None = None
    holds: FloatArray | None = None

    def __post_init__(self) -> None:
        try:
            w = np.array(self.waypoints, dtype=float)
        except (TypeError, ValueError):  # ragged or non-numeric rows
            raise ConfigError(
                "mission.waypoints", self.waypoints, "need at least two 3-D waypoints, shape (q, 3)"
            ) from None
        if w.ndim != 2 or w.shape[1] != 3 or w.shape[0] < 2:
            raise ConfigError(
                "mission.waypoints",
                np.shape(self.waypoints),
                "need at least two 3-D waypoints, shape (q, 3)",
            )
        if not np.all(np.isfinite(w)):
            bad = int(np.argmax(~np.all(np.isfinite(w), axis=1)))
            raise ConfigError(
                f"mission.waypoints[{bad}]", w[bad].tolist(), "must be finite numbers [m]"
            )
        steps = np.linalg.norm(np.diff(w, axis=0), axis=1)
        if np.any(steps == 0.0):
            i = int(np.argmax(steps == 0.0))
            raise ConfigError(
                f"mission.waypoints[{i + 1}]",
                w[i + 1].tolist(),
                f"repeats waypoint {i}: consecutive waypoints must differ (remove the duplicate)",
            )
        if not (np.isfinite(self.speed) and self.speed > 0.0):
            raise ConfigError(
                "mission.speed", self.speed, "reference speed must be a finite number > 0 [m/s]"
            )
        if not (np.isfinite(self.detection_radius) and self.detection_radius > 0.0):
            raise ConfigError(
                "mission.detection_radius", self.detection_radius, "must be a finite number > 0 [m]"
            )
        w.setflags(write=False)
        object.__setattr__(self, "waypoints", w)
        object.__setattr__(self, "speed", float(self.speed))
        object.__setattr__(self, "detection_radius", float(self.detection_radius))
        if self.leg_speeds is not None:
            given = list(self.leg_speeds)
            if len(given) != w.shape[0] - 1:
                raise ConfigError(
                    "mission.leg_speeds",
                    given,
                    f"{len(given)} entries: give one per leg ({w.shape[0] - 1})",
                )
            speeds = np.array([self.speed if s is None else s for s in given], dtype=float)
            for j, s in enumerate(speeds):
                if not (np.isfinite(s) and s > 0.0):
                    raise ConfigError(
                        f"mission.leg_speeds[{j}]", float(s), "must be a finite speed > 0 [m/s]"
                    )
            speeds.setflags(write=False)
            object.__setattr__(self, "leg_speeds", speeds)
        if self.holds is not None:
            holds = np.array(list(self.holds), dtype=float)
            if holds.shape != (w.shape[0],):
                raise ConfigError(
                    "mission.holds",
                    holds.tolist(),
                    f"{holds.size} entries: give one per waypoint ({w.shape[0]})",
                )
            for j, h in enumerate(holds):
                if not (np.isfinite(h) and h >= 0.0):
                    raise ConfigError(f"mission.holds[{j}]", float(h), "must be a time >= 0 [s]")
            holds.setflags(write=False)
            object.__setattr__(self, "holds", holds)

    @property
    def timed(self) -> bool:
        """Some leg flies at its own speed or some waypoint has a hold."""
        speeds, holds = self.leg_speeds, self.holds
        return bool(
            (speeds is not None and np.any(speeds != self.speed))
            or (holds is not None and np.any(holds > 0.0))
        )

    def leg_speed(self, target: int) -> float:
        """The reference speed [m/s] while ``target`` is the target: the speed of the leg
        into it (``mission.speed`` without leg speeds, or for ``target`` 0)."""
        if self.leg_speeds is None or target < 1:
            return self.speed
        return float(self.leg_speeds[target - 1])

    def hold_steps(self, waypoint: int, period: float) -> int:
        """Controller periods of ``waypoint``'s hold: its time over ``period``, rounded up."""
        if self.holds is None:
            return 0
        return math.ceil(float(self.holds[waypoint]) / period - 1e-9)

    def until(self, last: int) -> Mission:
        """The mission cut after waypoint ``last`` (the braking rule then stops there)."""
        if last >= self.n_waypoints - 1:
            return self
        return Mission(self.waypoints[: last + 1], self.speed, self.detection_radius)

    @property
    def n_waypoints(self) -> int:
        return int(self.waypoints.shape[0])

    @property
    def leg_lengths(self) -> FloatArray:
        """Length [m] of each leg ``w_j -> w_{j+1}``, shape (q - 1,)."""
        return np.linalg.norm(np.diff(self.waypoints, axis=0), axis=1)


@dataclass(frozen=True, slots=True)
class TargetState:
    """Progress along a mission.

    Attributes:
        target: 0-based index of the current target waypoint (starts at 1, i.e. ``w_2``).
        finished: True once the last waypoint has been reached; the reference then hovers.
    """

    target: int = 1
    finished: bool = False


def advance_target(state: TargetState, position: ArrayLike, mission: Mission) -> TargetState:
    """Apply the switching rule [4.27]: pass to the next waypoint inside the ball ``lambda``.

    Several waypoints can be passed in one call when their balls overlap the position, so
    the result does not depend on the sampling period. The last waypoint is never left.
    """
    if state.finished:
        return state
    p = [float(c) for c in np.asarray(position, dtype=float)]
    target = state.target
    last = mission.n_waypoints - 1
    while math.dist(mission.waypoints[target], p) <= mission.detection_radius:
        if target == last:
            return TargetState(target=last, finished=True)
        target += 1
    return state if target == state.target else TargetState(target=target, finished=False)


@dataclass(frozen=True, slots=True)
class HoldState:
    """The holds of a timed mission (see the module docstring).

    Attributes:
        waypoint: the waypoint held now, or -1.
        release: the controller step at which that hold ends.
        done: the last waypoint whose hold has started (holds are met in order), or -1.
    """

    waypoint: int = -1
    release: int = 0
    done: int = -1


@dataclass(frozen=True, slots=True)
class TimedProgress:
    """:func:`timed_switch`'s answer for one step.

    Attributes:
        state: target and finished after switching (not finished while holding).
        hold: the hold state after this step's switching.
        stop: the waypoint the reference must stop at: the next hold waypoint, else the
            last.
        holding: the reference hovers at ``state.target`` this step.
        speed: the reference speed [m/s] of the leg flown.
    """

    state: TargetState
    hold: HoldState
    stop: int
    holding: bool
    speed: float


def first_hold(mission: Mission, period: float) -> tuple[TargetState, HoldState]:
    """The start of a timed mission: a hold at ``w_1`` holds there first (target 0)."""
    steps = mission.hold_steps(0, period)
    if steps > 0:
        return TargetState(target=0), HoldState(0, steps, 0)
    return TargetState(), HoldState()


def timed_switch(
    state: TargetState,
    hold: HoldState,
    position: ArrayLike,
    mission: Mission,
    step: int,
    period: float,
) -> TimedProgress:
    """The switching rule with holds (module docstring) at controller step ``step``.

    Like :func:`advance_target` (the same arithmetic), except that the first time the
    position is inside a hold waypoint's ball the target stays there for
    ``mission.hold_steps`` steps (``holding``), then passes on, and that the switching never
    runs past the next hold waypoint (``stop``).
    """
    last = mission.n_waypoints - 1
    if state.finished:
        return TimedProgress(state, hold, last, False, mission.leg_speed(state.target))
    target = state.target
    if hold.waypoint >= 0:
        if step < hold.release:
            held = hold.waypoint
            return TimedProgress(TargetState(held), hold, held, True, mission.leg_speed(held))
        target = hold.waypoint + 1
        hold = HoldState(-1, 0, hold.waypoint)
    stop = last
    if mission.holds is not None:
        for k in range(max(target, hold.done + 1), last):
            if mission.hold_steps(k, period) > 0:
                stop = k
                break
    p = [float(c) for c in np.asarray(position, dtype=float)]
    w = mission.waypoints
    while True:
        dx, dy, dz = (
            float(w[target, 0]) - p[0],
            float(w[target, 1]) - p[1],
            float(w[target, 2]) - p[2],
        )
        if math.sqrt(dx * dx + dy * dy + dz * dz) > mission.detection_radius:
            break
        if target == last:
            return TimedProgress(
                TargetState(last, True), hold, stop, False, mission.leg_speed(last)
            )
        if target == stop:
            hold = HoldState(stop, step + mission.hold_steps(stop, period), stop)
            return TimedProgress(TargetState(stop), hold, stop, True, mission.leg_speed(stop))
        target += 1
    return TimedProgress(TargetState(target), hold, stop, False, mission.leg_speed(target))


def reference_horizon(
    position: ArrayLike, target: ArrayLike, speed: float, period: float, horizon: int, hover: bool
) -> FloatArray:
    """Future reference positions ``yref_{k+1..k+N|k}`` [m], (N, 3) (docs/method.md §5, 4.24-4.25).

    A straight line from ``position`` towards ``target`` at ``speed`` [m/s], sampled every
    ``period`` [s], clipped at the target (no overshoot); all at ``target`` when ``hover``.
    """
    p = np.asarray(position, dtype=float)
    w = np.asarray(target, dtype=float)
    if hover:
        return np.tile(w, (horizon, 1))
    offset = w - p
    distance = math.sqrt(float(offset @ offset))
    if distance == 0.0:
        return np.tile(w, (horizon, 1))
    travelled = np.minimum(_steps(horizon) * (speed * period), distance)
    travelled /= distance
    return p + travelled[:, None] * offset


@dataclass(frozen=True, slots=True)
class SpeedLimits:
    """The braking rule's limits of one step (see the module docstring); all [m], [m/s],
    [m/s^2]; inf where there is no such limit.

    Attributes:
        deceleration: ``a_b(e)`` along the line to the target.
        waypoint_at: ``L_w``, where along the line the target speed applies.
        waypoint_speed: ``v_w``, the speed there.
        stop_at: ``L_o``, where along the line the reference must stop.
        cap: ``v_cap``, a cap on every stage's speed.
    """

    deceleration: float = 0.0
    waypoint_at: float = math.inf
    waypoint_speed: float = 0.0
    stop_at: float = math.inf
    cap: float = math.inf


def corner_speed(
    waypoints: FloatArray, target: int, box: AccelerationBox, fraction: float, tolerance: float
) -> float:
    """Speed [m/s] at which the turn at waypoint ``target`` (not the first or last) can be
    taken: arriving along ``e_in`` at speed ``v_c``, the next leg ``e_out`` keeps
    ``max(0, e_in . e_out) e_out`` of the direction, and the rest, ``u = e_in - max(0, e_in .
    e_out) e_out``, must be cancelled within ``tolerance`` [m] (the detection radius) at
    ``fraction`` of the box's authority against it: ``v_c = sqrt(2 f a(-u/|u|) tolerance) /
    |u|``. inf for a straight continuation."""
    e_in = waypoints[target] - waypoints[target - 1]
    e_out = waypoints[target + 1] - waypoints[target]
    e_in = e_in / np.linalg.norm(e_in)
    e_out = e_out / np.linalg.norm(e_out)
    u = e_in - max(float(e_in @ e_out), 0.0) * e_out
    lost = float(np.linalg.norm(u))
    if lost < 1e-9:
        return math.inf
    a = fraction * box.authority(-u / lost)
    return math.sqrt(2.0 * a * tolerance) / lost


def braking_reference(
    position: ArrayLike,
    target: ArrayLike,
    speed: float,
    period: float,
    horizon: int,
    hover: bool,
    limits: SpeedLimits,
) -> tuple[FloatArray, float]:
    """The reference horizon (N, 3) [m] at braking speeds (module docstring) and the speed
    [m/s] of its first stage; all at ``target`` (speed 0) when ``hover`` or there."""
    p = np.asarray(position, dtype=float)
    w = np.asarray(target, dtype=float)
    offset = w - p
    distance = math.sqrt(float(offset @ offset))
    if hover or distance == 0.0:
        return np.tile(w, (horizon, 1)), 0.0
    e = offset / distance
    a = limits.deceleration
    out = np.empty((horizon, 3))
    s, first = 0.0, 0.0
    for i in range(horizon):
        v_i = min(speed, limits.cap)
        if limits.waypoint_at < math.inf:
            v_i = min(
                v_i,
                math.sqrt(limits.waypoint_speed**2 + 2.0 * a * max(limits.waypoint_at - s, 0.0)),
            )
        if limits.stop_at < math.inf:
            v_i = min(v_i, math.sqrt(2.0 * a * max(limits.stop_at - s, 0.0)))
        if i == 0:
            first = v_i
        advanced = s + period * v_i
        if advanced > limits.stop_at:
            advanced = max(s, limits.stop_at)
        s = min(advanced, distance)
        out[i] = p + s * e
    return out, first


@functools.lru_cache(maxsize=8)
def _steps(horizon: int) -> FloatArray:
    """``[1, 2, ..., N]`` (read-only, cached: the reference is built every step)."""
    steps = np.arange(1.0, horizon + 1.0)
    steps.setflags(write=False)
    return steps
