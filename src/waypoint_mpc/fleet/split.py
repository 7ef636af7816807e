"""The fair split of the separation between two vehicles, and the right-hand rule
(docs/fleet.md §3, §4).

For vehicles ``A`` and ``B`` at stage ``k`` let ``a`` be ``A``'s own shifted previous plan
(what its separating rows linearise at) and ``b`` ``B``'s received plan, time-shifted to
the same instant (``exchange``), ``d = a - b``. ``A`` sees ``B`` as a cube of half-width

    r = s / 2 + e + kappa          (s = fleet.separation_m, e the delay margin)

translated to ``o = (a + b) / 2 + w``, ``w = kappa (d_h x z) / |d_h|`` (``d_h`` the
horizontal part of ``d``; ``w = 0`` when it vanishes): the midpoint, moved ``kappa`` to the
right of the line from ``B`` to ``A``. The controller's separating step keeps ``A``'s stage
``k`` behind the plane through the cube's point closest to ``a`` (``guidance.moving``).

*The split is fair and safe.* ``B`` builds the mirror image: its ``d`` is ``-d``, so its
``w`` is ``-w`` and its picture (cube centre, query point) is ``A``'s reflected through the
midpoint ``m``. A cube is centrally symmetric, so ``B``'s plane is ``A``'s reflected: the
normals are opposite, and along ``n`` the two half-spaces are ``2 n . (c - m)`` apart, ``c``
the closest point. ``n . (c - o) >= r`` (a cube of half-width ``r`` holds the ball of radius
``r``) and ``n . w >= -kappa``, so the gap is at least ``2 (r - kappa) = s + 2 e``: any two
planned positions of ``A`` and ``B`` at the same stage are at least ``s`` apart, each
vehicle keeping its half. The controller's face margin (the bend between samples) is added
on each side, and each stage's plane also binds the next stage, so the whole chords, hence
the flown paths between samples, stay apart (docs/fleet.md §3 has the proof). This is exact
when ``B``'s received plan is ``B``'s own shifted plan: a broadcast every controller period
without delay. Otherwise the two vehicles linearise at plans up to ``tau = P - T + D`` apart
in age; the delay margin ``e`` (``fleet.delay_margin_m``, by default ``|u_max - u_min| tau^2
/ 2``, how far two plans from one state part in ``tau`` under the acceleration box) covers
that drift.

*The right-hand rule.* With ``kappa = 0`` every plane is the bisector of the two plans, and
in a symmetric encounter (the antipodal swap) each vehicle's feasible set is symmetric
about its straight line to the goal: every QP keeps the vehicle on it and they all stop at
the centre. The shift ``w`` turns each pair's plane by ``atan(2 kappa / |d|)`` the same way for
both vehicles (the mirror image of a right turn is a right turn), so every vehicle slides to
its right and the encounter turns into a roundabout. ``kappa`` enlarges the cube by as much,
which keeps the proof above.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np
from numpy.typing import NDArray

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
    right_hand_shift_m: float = 0.0
    shape: Polytope = field(init=False)

    def __post_init__(self) -> None:
        if not (math.isfinite(self.separation_m) and self.separation_m > 0.0):
            raise ConfigError("fleet.separation_m", self.separation_m, "must be a distance > 0 [m]")
        for name in ("delay_margin_m", "right_hand_shift_m"):
            value = getattr(self, name)
            if not (math.isfinite(value) and value >= 0.0):
                raise ConfigError(f"fleet.{name}", value, "must be a finite number >= 0 [m]")
        r = self.half_width
        object.__setattr__(self, "shape", Polytope.from_box([-r] * 3, [r] * 3, name="vehicle"))

    @property
    def half_width(self) -> float:
        """``r = s / 2 + e + kappa`` [m], the cube's half-width."""
        return 0.5 * self.separation_m + self.delay_margin_m + self.right_hand_shift_m

    def poses(self, own: FloatArray, others: FloatArray) -> FloatArray:
        """The cube's translations ``(m, N + 1, 3)`` [m] for the own points ``own``
        (N + 1, 3) (row 0 the position, then the shifted plan) against the others' received
        points ``others`` (m, N + 1, 3): ``(a + b) / 2 + w`` (module docstring)."""
        d = own[None, :, :] - others
        poses = 0.5 * (own[None, :, :] + others)
        kappa = self.right_hand_shift_m
        if kappa > 0.0:
            horizontal = np.hypot(d[..., 0], d[..., 1])
            scale = np.divide(
                kappa, horizontal, out=np.zeros_like(horizontal), where=horizontal > 1e-12
            )
            poses[..., 0] += scale * d[..., 1]  # (d x z)_x = d_y
            poses[..., 1] -= scale * d[..., 0]  # (d x z)_y = -d_x
        return poses

    def stage_obstacles(
        self, own: FloatArray, others: FloatArray, reach: float
    ) -> tuple[StageObstacles, NDArray[np.int64]]:
        """The others as translated cubes for one vehicle, with the indices (into
        ``others``) of those kept: the others whose cube can be perceived, i.e. whose
        lower bound ``|q_k| - sqrt(3) r`` on the distance from some relative point ``q_k =
        a_k - o_k`` is within ``reach`` (the perception radius ``beta``) plus half the
        longest relative chord: what ``guidance.moving`` would perceive, and no more, so
        that a large fleet hands the controller only its neighbours.

        Args:
            own: ``(N + 1, 3)`` [m]: the position, then the own shifted plan.
            others: ``(m, N + 1, 3)`` [m]: the others' received plans (row 0 now).
            reach: the controller's perception radius ``beta`` [m].
        """
        poses = self.poses(own, others)
        relative = own[None, :, :] - poses
        lengths = np.sqrt(np.einsum("mkj,mkj->mk", relative, relative))
        chords = np.diff(relative, axis=1)
        longest = np.sqrt(np.einsum("mkj,mkj->mk", chords, chords)).max(axis=1, initial=0.0)
        bound = lengths.min(axis=1, initial=np.inf) - HALF_DIAGONAL * self.half_width
        kept = np.flatnonzero(bound <= reach + 0.5 * longest)
        shapes = (self.shape,) * len(kept)
        chosen = poses[kept]
        return StageObstacles(shapes, chosen[:, 1:], chosen[:, 0]), kept
