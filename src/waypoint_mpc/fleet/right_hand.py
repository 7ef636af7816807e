"""The right-hand rule against deadlock: a via-point to each vehicle's right where the
routes meet (docs/fleet.md §4).

Why a rule is needed: the separating rows keep vehicles apart but never steer them round
one another. A vehicle brakes for what lies on its reference line (``guidance.moving``:
the reference stops before the first predicted pose of a shape on the line), and the fair
split's cube holds the ball of radius ``s / 2`` about the midpoint, so it always lies on the
line between two vehicles flying at each other. In the antipodal swap every vehicle's line
runs through the centre: each one stops before its neighbours' cubes, the constraint set of
each is symmetric about its line, and they all hover there for good (the swap tests show it
with the rule off).

The rule, before the flight, on the routes the planner gave (each taken at its reference
speed from time 0, sampled every ``sample_s``): two vehicles *conflict* when their routes
come closer than ``conflict_factor * s`` at one time. Each vehicle takes its earliest
conflict, at time ``t*`` and place ``P(t*)`` on its route, counts the ``m`` vehicles it
conflicts with within ``window_s`` of ``t*`` (a cluster meeting at one place), and adds one
via-point at ``P(t*)`` moved to its right (the horizontal ``f x z``, ``f`` its direction of
travel there) by

    delta = ring_factor * s * max(1/2, (m + 1) / (2 pi)),

so that the ``m + 1`` vehicles of a cluster meeting from all sides pass on a ring of
circumference ``ring_factor * s`` per vehicle, all turning the same way (a roundabout): every
vehicle of an encounter keeps right, which is symmetric (the mirror image of a right turn is
a right turn) and breaks the symmetry that deadlocks. A via-point is kept only where it
lies inside the environment (``s / 2`` from its walls) and both new legs keep
``clearance`` from every static obstacle; otherwise that vehicle flies its route as
planned. Later conflicts are the separating rows' alone (``RightHandRule.rounds`` > 1
repeats the rule on the new routes for each vehicle's next conflict: measured no better on
the random-world fleets of 32, and worse on the crossing flows, so one pass is the default).
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from waypoint_mpc.planning import segment_polytope_distance
from waypoint_mpc.world.environment import EnvironmentBox
from waypoint_mpc.world.polytope import Polytope

FloatArray = NDArray[np.float64]


@dataclass(frozen=True, slots=True)
class RightHandRule:
    """The rule's settings (module docstring); ``enabled`` False: no via-points."""

    separation_m: float
    enabled: bool = True
    ring_factor: float = 2.5
    conflict_factor: float = 2.0
    window_s: float = 2.0
    sample_s: float = 0.1
    rounds: int = 1


def route_positions(waypoints: FloatArray, speed: float, times: FloatArray) -> FloatArray:
    """Where a route ``waypoints`` (K, 3) flown at ``speed`` [m/s] from time 0 is at
    ``times`` (L,) [s]: arc length ``speed t`` along it, held at its end. (L, 3) [m]."""
    w = np.asarray(waypoints, dtype=float)
    lengths = np.linalg.norm(np.diff(w, axis=0), axis=1)
    arc = np.concatenate([[0.0], np.cumsum(lengths)])
    s = np.clip(speed * np.asarray(times, dtype=float), 0.0, arc[-1])
    return np.stack([np.interp(s, arc, w[:, axis]) for axis in range(3)], axis=1)


def _leg_at(waypoints: FloatArray, speed: float, t: float) -> int:
    """The leg ``j`` (``waypoints[j] -> waypoints[j + 1]``) flown at time ``t``."""
    lengths = np.linalg.norm(np.diff(waypoints, axis=0), axis=1)
    arc = np.cumsum(lengths)
    leg = int(np.searchsorted(arc, speed * t, side="left"))
    return min(leg, len(lengths) - 1)


def conflicts(
    routes: Sequence[FloatArray], speeds: Sequence[float], rule: RightHandRule
) -> tuple[FloatArray, FloatArray]:
    """Every pair's closest approach on the timed routes: ``(distances (n, n) [m], times
    (n, n) [s])``, the diagonal inf."""
    n = len(routes)
    durations = [
        float(np.linalg.norm(np.diff(r, axis=0), axis=1).sum()) / v
        for r, v in zip(routes, speeds, strict=True)
    ]
    times = np.arange(0.0, max(durations, default=0.0) + rule.sample_s, rule.sample_s)
    at = np.stack([route_positions(r, v, times) for r, v in zip(routes, speeds, strict=True)])
    distances = np.full((n, n), np.inf)
    when = np.full((n, n), np.inf)
    for i in range(n - 1):
        gaps = np.linalg.norm(at[i + 1 :] - at[i][None], axis=2)
        k = gaps.argmin(axis=1)
        rows = np.arange(n - 1 - i)
        distances[i, i + 1 :] = distances[i + 1 :, i] = gaps[rows, k]
        when[i, i + 1 :] = when[i + 1 :, i] = times[k]
    return distances, when


def right_hand_routes(
    routes: Sequence[FloatArray],
    speeds: Sequence[float],
    rule: RightHandRule,
    environment: EnvironmentBox,
    obstacles: Sequence[Polytope] = (),
    clearance: float = 0.0,
) -> list[tuple[FloatArray, int | None]]:
    """Each route with its right-hand via-points (module docstring), and the index the
    first via-point took in it (``None``: the route as given). ``rule.rounds`` passes: each
    pass times the routes as they are, and gives every vehicle at most one via-point, for
    its earliest conflict after the ones it already turned for."""
    out: list[tuple[FloatArray, int | None]] = [(np.asarray(r, dtype=float), None) for r in routes]
    if not rule.enabled or len(routes) < 2:
        return out
    s = rule.separation_m
    handled = np.full(len(routes), -np.inf)  # the time of each vehicle's last via-point
    for _ in range(rule.rounds):
        distances, when = conflicts([r for r, _ in out], speeds, rule)
        meets = (distances < rule.conflict_factor * s) & (when > handled[:, None] + rule.window_s)
        added = False
        for i, (route, first_index) in enumerate(out):
            if not meets[i].any():
                continue
            first = float(when[i][meets[i]].min())
            handled[i] = first
            cluster = int(np.count_nonzero(meets[i] & (np.abs(when[i] - first) <= rule.window_s)))
            leg = _leg_at(route, speeds[i], first)
            here = route_positions(route, speeds[i], np.array([first]))[0]
            travel = route[leg + 1] - route[leg]
            horizontal = math.hypot(travel[0], travel[1])
            if horizontal < 1e-9:
                continue  # a vertical leg has no right
            right = np.array([travel[1], -travel[0], 0.0]) / horizontal  # f x z
            delta = rule.ring_factor * s * max(0.5, (cluster + 1) / (2.0 * math.pi))
            via = here + delta * right
            a, b = route[leg], route[leg + 1]
            if not usable_via_point(a, via, b, environment, obstacles, clearance, 0.5 * s):
                continue
            grown = np.vstack([route[: leg + 1], via, route[leg + 1 :]])
            out[i] = (grown, leg + 1 if first_index is None else first_index)
            added = True
        if not added:
            break
    return out


def usable_via_point(
    a: FloatArray,
    via: FloatArray,
    b: FloatArray,
    environment: EnvironmentBox,
    obstacles: Sequence[Polytope],
    clearance: float,
    margin: float,
) -> bool:
    """The via-point lies in the environment, ``margin`` [m] from its walls (its height is
    its route's), and both legs through it keep ``clearance`` [m] from every obstacle."""
    lower, upper = environment.lower[:2] + margin, environment.upper[:2] - margin
    if np.any(via[:2] < lower) or np.any(via[:2] > upper):
        return False
    return all(
        segment_polytope_distance(p, q, o).distance >= clearance
        for o in obstacles
        for p, q in ((a, via), (via, b))
    )
