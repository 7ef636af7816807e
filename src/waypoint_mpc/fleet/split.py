"""The fair split of the separation between two vehicles (docs/fleet.md §3).

For vehicles ``A`` and ``B`` at stage ``k`` let ``a`` be ``A``'s own shifted previous plan
(what its separating rows linearise at) and ``b`` ``B``'s received plan, time-shifted to
the same instant (``exchange``), ``d = a - b``. ``A`` sees ``B`` as a cube of half-width

    r = s / 2 + e          (s = fleet.separation_m, e the delay margin)

translated to the midpoint ``m = (a + b) / 2`` (``guidance.moving.StageObstacles``). The
controller's separating step keeps ``A``'s stage ``k`` behind the plane through the cube's
point ``c`` closest to ``a``, with normal ``n`` from ``c`` towards ``a``, plus its face margin.

*The split is fair and safe.* ``B`` builds the mirror image: its ``d`` is ``-d``, its cube
has the same centre ``m``, and its query point ``b = 2 m - a`` is ``a`` reflected through
``m``. A cube is centrally symmetric, so ``B``'s closest point is ``2 m - c`` and its normal
``-n``: the two planes are parallel, and along ``n`` their half-spaces are ``2 n . (c - m)``
apart. ``n . (c - m)`` is the cube's support in the direction ``n``, at least ``r`` (the cube
holds the ball of radius ``r``), so the gap is at least ``2 r = s + 2 e``: any two planned
positions of ``A`` and ``B`` at one stage are at least ``s`` apart, each vehicle keeping its
half. Each stage's plane also binds the next stage (the facility's chord rows), and the face
margin covers the bend between samples, so the flown paths between samples stay apart too
(docs/fleet.md §3 has the proof). Along a diagonal the cube's support is up to ``sqrt(3) r``:
the split is then conservative, never unsafe.

This is exact when ``B``'s received plan is ``B``'s own shifted plan: a broadcast every
controller period without delay. Otherwise the two vehicles linearise at plans up to
``tau = P - T + D`` apart in age; the delay margin ``e`` (``fleet.delay_margin_m``, by default
``D_u tau^2 / 2``, how far two plans from one state part in ``tau`` when their accelerations
differ by at most ``D_u``, the diameter of the acceleration limits) covers that drift.

Deadlock is not this module's: the right-hand rule is (``right_hand``).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np
from numpy.typing import NDArray

from waypoint_mpc.compilation import compiled
from waypoint_mpc.errors import ConfigError
from waypoint_mpc.guidance.moving import StageObstacles
from waypoint_mpc.world.polytope import Polytope

FloatArray = NDArray[np.float64]

HALF_DIAGONAL = math.sqrt(3.0)
"""A cube of half-width ``r`` lies within ``sqrt(3) r`` of its centre."""


def delay_margin(acceleration_span: float, extra_age_s: float) -> float:
    """The default delay margin ``e`` [m]: ``|u_max - u_min| tau^2 / 2``, how far two plans
    starting from one state may part in ``tau = extra_age_s`` [s] when their accelerations
    differ by at most ``acceleration_span`` [m/s^2] (module docstring)."""
    return 0.5 * acceleration_span * extra_age_s**2


@dataclass(frozen=True, slots=True, eq=False)
class FairSplit:
    """How each vehicle sees the others (module docstring).

    Attributes:
        separation_m: ``s`` [m] > 0, the least distance between two vehicles' centres.
        delay_margin_m: ``e`` [m] >= 0 added to each vehicle's half.
        right_hand_shift_m: ``kappa`` [m] >= 0, the right-hand rule's shift.
        shape: the cube of half-width ``s / 2 + e + kappa`` (built here).
    """

    separation_m: float
    delay_margin_m: float = 0.0
    shape: Polytope = field(init=False)
    _reach: float = field(init=False, repr=False)
    _tuples: dict[int, tuple[Polytope, ...]] = field(init=False, repr=False)
    _buffers: dict[tuple[int, ...], tuple[FloatArray, NDArray[np.int64]]] = field(
        init=False, repr=False
    )
    _combined: dict[tuple[int, int], tuple[tuple[Polytope, ...], tuple[Polytope, ...]]] = field(
        init=False, repr=False
    )

    def __post_init__(self) -> None:
        if not (math.isfinite(self.separation_m) and self.separation_m > 0.0):
            raise ConfigError("fleet.separation_m", self.separation_m, "must be a distance > 0 [m]")
        if not (math.isfinite(self.delay_margin_m) and self.delay_margin_m >= 0.0):
            raise ConfigError(
                "fleet.delay_margin_m", self.delay_margin_m, "must be a finite number >= 0 [m]"
            )
        r = self.half_width
        object.__setattr__(self, "shape", Polytope.from_box([-r] * 3, [r] * 3, name="vehicle"))
        object.__setattr__(self, "_reach", HALF_DIAGONAL * r)
        object.__setattr__(self, "_tuples", {})
        object.__setattr__(self, "_buffers", {})
        object.__setattr__(self, "_combined", {})

    @property
    def half_width(self) -> float:
        """``r = s / 2 + e`` [m], the cube's half-width."""
        return 0.5 * self.separation_m + self.delay_margin_m

    def stage_obstacles(
        self, own: FloatArray, received: FloatArray, others: NDArray[np.int64], reach: float
    ) -> tuple[StageObstacles, NDArray[np.int64]]:
        """The other vehicles ``others`` (indices into ``received``) as translated cubes for
        one vehicle, with the indices (into ``others``) of those kept: the ones whose cube
        can be perceived, i.e. whose lower bound ``|d_k| / 2 - sqrt(3) r`` on the distance
        from the relative point ``q_k = a_k - o_k = d_k / 2`` is within ``reach`` (the
        perception radius ``beta``) plus half the longest relative chord: what
        ``guidance.moving`` would perceive, and no more, so that a large fleet hands the
        controller only its neighbours. One compiled call (:func:`neighbour_poses`); its
        readable twin is :meth:`neighbour_poses_readable`.

        Args:
            own: ``(N + 1, 3)`` [m]: the position, then the own shifted plan.
            received: ``(n, N + 1, 3)`` [m]: every vehicle's received plan (row 0 now).
            others: the indices of the other vehicles.
            reach: the controller's perception radius ``beta`` [m].
        """
        poses, kept = self.neighbour_poses(own, received, others, reach)
        shapes = self._shapes(len(kept))
        return StageObstacles.unchecked(shapes, poses[:, 1:], poses[:, 0]), kept

    def neighbour_poses(
        self, own: FloatArray, received: FloatArray, others: NDArray[np.int64], reach: float
    ) -> tuple[FloatArray, NDArray[np.int64]]:
        """:meth:`stage_obstacles`' kept others as their cube poses ``(m, N + 1, 3)`` [m]
        (row 0 now; a view of a buffer the next call overwrites) and their indices into
        ``others`` (a copy): one compiled call (:func:`neighbour_poses`)."""
        key = received.shape
        buffers = self._buffers.get(key)
        if buffers is None:
            buffers = self._buffers[key] = (
                np.zeros((received.shape[0], received.shape[1], 3)),
                np.zeros(received.shape[0], dtype=np.int64),
            )
        poses, kept = buffers
        count = neighbour_poses(own, received, others, reach, self._reach, poses, kept)
        return poses[:count], kept[:count].copy()

    def shapes_after(self, first: tuple[Polytope, ...], count: int) -> tuple[Polytope, ...]:
        """``first`` (other stage shapes, e.g. the moving obstacles') then ``count`` cubes,
        one tuple object per ``(first, count)``: the controller keeps its record while the
        tuple stays the same."""
        held = self._combined.get((id(first), count))
        if held is None or held[0] is not first:  # a tuple of its own (ids are reused)
            held = self._combined[(id(first), count)] = (first, (*first, *self._shapes(count)))
        return held[1]

    def neighbour_poses_readable(
        self, own: FloatArray, received: FloatArray, others: NDArray[np.int64], reach: float
    ) -> tuple[FloatArray, NDArray[np.int64]]:
        """The readable twin of the compiled :func:`neighbour_poses`: the kept others'
        cube poses ``(m, N + 1, 3)`` [m] (the midpoints) and their indices into ``others``."""
        d = own[None, :, :] - received[others]
        squared = np.einsum("mkj,mkj->mk", d, d)
        steps = np.diff(d, axis=1)
        longest = np.sqrt(np.einsum("mkj,mkj->mk", steps, steps).max(axis=1, initial=0.0))
        bound = 0.5 * np.sqrt(squared.min(axis=1, initial=np.inf)) - self._reach
        kept = np.flatnonzero(bound <= reach + 0.25 * longest)
        return own[None, :, :] - 0.5 * d[kept], kept

    def _shapes(self, count: int) -> tuple[Polytope, ...]:
        """``count`` times the cube, one tuple object per count: the controller rebuilds
        its record of the stage shapes only when the tuple changes."""
        shapes = self._tuples.get(count)
        if shapes is None:
            shapes = self._tuples[count] = (self.shape,) * count
        return shapes


@compiled
def neighbour_poses(
    own: np.ndarray,
    received: np.ndarray,
    others: np.ndarray,
    reach: float,
    half_reach: float,
    poses: np.ndarray,
    kept: np.ndarray,
) -> int:
    """:meth:`FairSplit.stage_obstacles`' selection in one pass: for each other vehicle
    ``others[i]``, the least ``|d_k|`` and the longest ``|d_k - d_(k-1)|`` over the stages
    of ``d = own - received[others[i]]``; one whose bound ``|d|_min / 2 - half_reach`` is
    within ``reach + |chord|_max / 4`` gets its midpoints ``own - d / 2`` in ``poses[m]`` and
    ``i`` in ``kept[m]``. Returns how many were kept."""
    count = 0
    stages = own.shape[0]
    for i in range(others.shape[0]):
        j = others[i]
        least = np.inf
        longest = 0.0
        px = py = pz = 0.0
        for k in range(stages):
            dx = own[k, 0] - received[j, k, 0]
            dy = own[k, 1] - received[j, k, 1]
            dz = own[k, 2] - received[j, k, 2]
            least = min(least, dx * dx + dy * dy + dz * dz)
            if k > 0:
                sx, sy, sz = dx - px, dy - py, dz - pz
                longest = max(longest, sx * sx + sy * sy + sz * sz)
            px, py, pz = dx, dy, dz
        if 0.5 * np.sqrt(least) - half_reach <= reach + 0.25 * np.sqrt(longest):
            for k in range(stages):
                for a in range(3):
                    poses[count, k, a] = own[k, a] - 0.5 * (own[k, a] - received[j, k, a])
            kept[count] = i
            count += 1
    return count
