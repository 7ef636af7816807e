"""Obstacles whose pose is known per predicted stage: the separating rows against moving
shapes (``GuidanceController.step(..., stage_obstacles=...)``; docs/moving.md).

A :class:`StageObstacles` gives each shape's convex geometry about its reference point and
its translation at the current time and at every predicted stage ``k = 1..N`` (whoever
predicts it: a constant-velocity extrapolation of a moving obstacle, another vehicle's
broadcast plan). In ``separating`` mode every such shape gets per-stage rows like the static
obstacles' (``avoidance``), written in the frame that moves with the shape:

- *Stage rows*. With ``o_k`` the shape's translation at stage ``k`` and ``q_k = p_k - o_k``
  the shifted previous plan's stage-``k`` point seen from the shape, the half-space through
  the shape's point closest to ``q_k`` (normal ``n`` from the shape towards ``q_k``, offset
  ``c``) binds the stage: ``n . (y_k - o_k) >= c + margin``, i.e. ``n . y_k >= c + n . o_k +
  margin``. The translated shape lies behind it, so each row is safe on its own.
- *Chords*. Each stage's relative half-space also binds the next stage (and the one at the
  current position, against the current pose, binds stage 1). Between two samples the
  shape's translation is taken as linear (exact for the constant-velocity prediction), so
  the relative path ``y(t) - o(t)`` is the vehicle's path less a straight line: both ends of
  every relative chord lie in one half-space, hence the whole relative chord does, and the
  margin covers the vehicle's bend (``ControllerConfig.obstacle_margin``), as for static
  obstacles.
- *Inside*. When some relative stage point lies inside (or on) the shape (the previous
  plan runs into the shape's predicted path), take its deepest such point ``q`` (ties:
  the earliest), at stage ``s``. If the half-space at the position (``n_0``, the one the
  static rule chains: an inside stage keeps the previous stage's) can take ``q`` out in
  time, its depth to clear at most ``a(n_0) (s T)^2 / 2`` with ``a`` the acceleration
  box's authority along the normal, the static rule applies, stage by stage. Otherwise
  every stage of that shape takes one face, the one ``q`` leaves by soonest: least
  ``(margin - sd_k(q)) / a(n_k)`` (ties: the lower face index); one way out (over, under,
  round one side) for the whole horizon. A face is a separating plane too, and the chord
  rows keep stage 1 also in the half-space at the position. With ample sideways
  authority the static rule stands; with a box weak sideways and strong vertically, a
  shape met face on too late to back off (its closest-point planes horizontal) is
  climbed over or passed under. Only the position itself inside takes the nearest face,
  as for static obstacles.
- *Perceived*: a shape whose exact distance from some relative point ``q_k`` (``k = 0``:
  the position against the current pose) is at most ``beta + l / 2``, ``l`` the longest
  chord of that shape's relative path: the static rule in the moving frame.
- *Row bound*: only the ``K_m`` nearest perceived shapes
  (``ControllerConfig.max_moving_obstacles``, 4 by default; ties by index) get rows, two per
  stage each, after the static obstacles' slots (own half-spaces: static then moving; then
  the previous stage's: static then moving). So ``2 (K + K_m) N`` rows at most.
- *Braking* (``avoidance.braking_limits``): a perceived shape shortens the reference (and
  caps the speed along the velocity) at the first entry, along that line, into any of its
  predicted poses (now and at every stage), less the clearance, so the reference never stops
  inside the shape's predicted path. When one of those poses already covers the position
  (the shape will sweep over where the vehicle is), stopping cannot help: that shape does
  not brake the reference, and the rows alone move the vehicle aside.
- The reference's aim (``avoidance.reference_aim``) looks at static obstacles only.

The ``face`` and ``corridor`` modes refuse stage obstacles (the face rule's single face and a
fixed corridor have no per-stage pose). This module is the readable twin; the compiled step
(``step_kernel.prepare_avoiding_step``) does the same with the records of ``kernel_state``.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np
from numpy.typing import ArrayLike, NDArray

from waypoint_mpc.errors import ConfigError
from waypoint_mpc.guidance.avoidance import (
    INSIDE_TOLERANCE,
    obstacle_distance,
    ray_entry,
    separating_halfspace,
)
from waypoint_mpc.guidance.constraints import AccelerationBox
from waypoint_mpc.world.polytope import Polytope

FloatArray = NDArray[np.float64]

DEFAULT_MAX_MOVING_OBSTACLES = 4
"""``K_m``: the nearest perceived stage obstacles that get separating rows."""


def _read_only(a: FloatArray) -> FloatArray:
    out = np.array(a, dtype=np.float64, order="C")
    out.setflags(write=False)
    return out


@dataclass(frozen=True, slots=True, eq=False)
class StageObstacles:
    """Convex shapes whose pose is known per predicted stage (see the module docstring).

    Attributes:
        shapes: each shape's convex geometry about its reference point (translation 0).
        offsets: ``(n, N, 3)`` [m]: shape ``i``'s translation at predicted stage ``k = 1..N``
            (row ``k - 1``, aligned with ``StepDiagnostics.predicted``).
        current: ``(n, 3)`` [m]: each shape's translation now (stage 0), or ``None`` for
            the linear extrapolation back from stages 1 and 2, ``2 o_1 - o_2`` (exact for a
            constant velocity; ``o_1`` when ``N = 1``). Stored filled in.

    Construction refuses (ConfigError naming ``stage_obstacles.<field>``) shapes that are
    not polytopes and offsets of the wrong shape or not finite.
    """

    shapes: tuple[Polytope, ...]
    offsets: FloatArray
    current: FloatArray | None = None

    def __post_init__(self) -> None:
        shapes = tuple(self.shapes)
        for i, shape in enumerate(shapes):
            if not isinstance(shape, Polytope):
                raise ConfigError(
                    f"stage_obstacles.shapes[{i}]", type(shape).__name__, "must be a Polytope"
                )
        n = len(shapes)
        try:
            offsets = np.asarray(self.offsets, dtype=np.float64)
        except (TypeError, ValueError):
            raise ConfigError("stage_obstacles.offsets", self.offsets, "must be numbers") from None
        if n == 0 and offsets.size == 0:
            offsets = np.zeros((0, 1, 3))
        if offsets.ndim != 3 or offsets.shape[0] != n or offsets.shape[2] != 3:
            raise ConfigError(
                "stage_obstacles.offsets",
                offsets.shape,
                f"must have shape (n, N, 3) with n = {n} shapes",
            )
        if offsets.shape[1] < 1 or not np.all(np.isfinite(offsets)):
            raise ConfigError(
                "stage_obstacles.offsets", offsets.shape, "must be finite, with N >= 1 stages"
            )
        if self.current is None:
            current = offsets[:, 0] if offsets.shape[1] < 2 else 2 * offsets[:, 0] - offsets[:, 1]
        else:
            try:
                current = np.asarray(self.current, dtype=np.float64)
            except (TypeError, ValueError):
                raise ConfigError(
                    "stage_obstacles.current", self.current, "must be numbers"
                ) from None
            if current.shape != (n, 3) or not np.all(np.isfinite(current)):
                raise ConfigError(
                    "stage_obstacles.current",
                    current.shape,
                    f"must be finite with shape ({n}, 3)",
                )
        object.__setattr__(self, "shapes", shapes)
        object.__setattr__(self, "offsets", _read_only(offsets))
        object.__setattr__(self, "current", _read_only(current))

    @classmethod
    def unchecked(
        cls, shapes: tuple[Polytope, ...], offsets: FloatArray, current: FloatArray
    ) -> StageObstacles:
        """Stage obstacles from arrays their caller computed itself, as they are: ``offsets``
        ``(n, N, 3)`` and ``current`` ``(n, 3)`` float64, finite, one row per shape; no
        checks and no copies (a fleet builds them for every vehicle every period: the
        checks cost about a quarter of its step). The arrays must stay as they are while a
        controller steps with them."""
        out = object.__new__(cls)
        object.__setattr__(out, "shapes", shapes)
        object.__setattr__(out, "offsets", offsets)
        object.__setattr__(out, "current", current)
        return out

    def __len__(self) -> int:
        return len(self.shapes)

    @property
    def horizon(self) -> int:
        """``N``, the stages the offsets cover."""
        return int(self.offsets.shape[1])

    def poses(self) -> FloatArray:
        """``(n, N + 1, 3)`` [m]: the translation now, then at every stage."""
        assert self.current is not None  # filled in at construction
        return np.concatenate([self.current[:, None, :], self.offsets], axis=1)

    @classmethod
    def constant_velocity(
        cls,
        shapes: Sequence[Polytope],
        translations: ArrayLike,
        velocities: ArrayLike,
        period: float,
        horizon: int,
    ) -> StageObstacles:
        """The constant-velocity prediction: shape ``i`` now at ``translations[i]`` [m]
        (n, 3) moving at ``velocities[i]`` [m/s] (n, 3), at ``o_i + k T v_i`` on stage ``k``."""
        o = np.asarray(translations, dtype=np.float64).reshape(-1, 3)
        v = np.asarray(velocities, dtype=np.float64).reshape(-1, 3)
        k = np.arange(1, horizon + 1, dtype=np.float64)[None, :, None]
        return cls(tuple(shapes), o[:, None, :] + k * period * v[:, None, :], o)


NO_STAGE_OBSTACLES = StageObstacles((), np.zeros((0, 1, 3)), np.zeros((0, 3)))
"""No stage obstacles (what ``None`` means)."""


def relative_points(position: FloatArray, points: FloatArray, poses: FloatArray) -> FloatArray:
    """``(N + 1, 3)``: the position then the stage points ``points`` (N, 3), each less the
    shape's translation at that time ``poses`` (N + 1, 3): the path seen from the shape."""
    path = np.vstack([np.asarray(position, dtype=float), points])
    return path - poses


def perceive_stage_obstacles(
    stage: StageObstacles, position: FloatArray, points: FloatArray, radius: float
) -> list[tuple[int, float]]:
    """The shapes within ``beta + l_i / 2`` of their relative path (module docstring):
    (index, smallest distance [m]); none when ``beta = 0``."""
    if radius <= 0.0:
        return []
    out = []
    poses = stage.poses()
    for i, shape in enumerate(stage.shapes):
        q = relative_points(position, points, poses[i])
        reach = radius + 0.5 * float(np.linalg.norm(np.diff(q, axis=0), axis=1).max())
        bounds = (q @ shape.normals.T - shape.offsets).max(axis=1)  # lower bounds
        if float(bounds.min()) > reach:
            continue
        d = min(obstacle_distance(shape, point) for point in q)
        if d <= reach:
            out.append((i, d))
    return out


def exit_face(
    shape: Polytope,
    point: FloatArray,
    margin: float,
    box: AccelerationBox,
    natural: tuple[FloatArray, float] | None = None,
    reach_time: float = 0.0,
) -> int:
    """The face of ``shape`` a ``point`` inside it leaves by soonest (module docstring):
    least ``(margin - sd_k) / a(n_k)``, ``a`` the box's authority; ties: the lower index.
    -1 when the ``natural`` half-space ``(n, c)``, ``n . y >= c + margin``, can be reached
    within ``reach_time`` [s] at the authority along ``n``: ``depth <= a t^2 / 2``."""
    sd = shape.face_signed_distances(point)
    if natural is not None:
        n, c = natural
        if (c + margin) - float(n @ point) <= 0.5 * box.authority(n) * reach_time * reach_time:
            return -1
    best, best_face = math.inf, 0
    for k in range(shape.n_faces):
        a = box.authority(shape.normals[k])
        cost = (margin - float(sd[k])) / a if a > 0.0 else math.inf
        if cost < best:
            best, best_face = cost, k
    return best_face


def stage_halfspaces(
    stage: StageObstacles,
    indices: Sequence[int],
    points: FloatArray,
    margin: float,
    position: FloatArray,
    box: AccelerationBox,
    period: float,
) -> tuple[FloatArray, FloatArray]:
    """Stage rows ``(normals (N, 2k, 3), offsets (N, 2k))`` for the shapes ``indices``, in
    the slot layout of ``avoidance.separating_halfspaces``: slot ``j`` shape ``indices[j]``'s
    relative half-space at stage ``t``, slot ``k + j`` the one of stage ``t - 1`` (at the
    position against the current pose for ``t = 0``), each offset by ``n . o_t`` (module
    docstring)."""
    N, k = points.shape[0], len(indices)
    normals = np.zeros((N, 2 * k, 3))
    offsets = np.zeros((N, 2 * k))
    poses = stage.poses()
    for j, i in enumerate(indices):
        shape, o = stage.shapes[i], poses[i]
        q = relative_points(position, points, o)
        n, c, _ = separating_halfspace(shape, q[0], margin)
        normals[0, k + j], offsets[0, k + j] = n, c + float(n @ o[1])
        depth = (q[1:] @ shape.normals.T - shape.offsets).max(axis=1)
        face = -1
        if float(depth.min()) <= INSIDE_TOLERANCE:  # ties: the earliest stage
            deepest = int(np.argmin(depth))
            natural = (n, c - margin)
            face = exit_face(shape, q[1 + deepest], margin, box, natural, (deepest + 1) * period)
        for t in range(N):
            if face >= 0:
                n, c = np.array(shape.normals[face]), float(shape.offsets[face]) + margin
            else:
                n_t, c_t, inside = separating_halfspace(shape, q[t + 1], margin)
                if not inside:  # inside keeps the previous stage's (the static rule)
                    n, c = n_t, c_t
            normals[t, j], offsets[t, j] = n, c + float(n @ o[t + 1])
            if t + 1 < N:
                normals[t + 1, k + j], offsets[t + 1, k + j] = n, c + float(n @ o[t + 2])
    return normals, offsets


def swept_entry(
    shape: Polytope, poses: FloatArray, origin: FloatArray, direction: FloatArray
) -> float:
    """Distance [m] along the unit ``direction`` from ``origin`` to the first of the
    shape's poses ``poses`` (N + 1, 3) the ray meets; inf if it meets none, or if one of
    them covers ``origin`` (stopping short of a path that sweeps over the origin cannot
    help: module docstring)."""
    entry = math.inf
    for o in poses:
        d = ray_entry(shape, np.asarray(origin, dtype=float) - o, direction)
        if d == 0.0:
            return math.inf
        entry = min(entry, d)
    return entry


def stage_braking_runs(
    stage: StageObstacles,
    perceived: Sequence[int],
    position: FloatArray,
    aim_point: FloatArray,
    velocity: FloatArray,
) -> tuple[float, float]:
    """How far [m] the braking rule may go from ``position`` towards ``aim_point`` and along
    ``velocity`` before the predicted path of a ``perceived`` shape (:func:`swept_entry`);
    inf where none is in the way (and along a speed below 1e-6 m/s)."""
    p = np.asarray(position, dtype=float)
    offset = np.asarray(aim_point, dtype=float) - p
    distance = float(np.linalg.norm(offset))
    v = np.asarray(velocity, dtype=float)
    speed = float(np.linalg.norm(v))
    stop = along = math.inf
    poses = stage.poses()
    for i in perceived:
        if distance > 0.0:
            stop = min(stop, swept_entry(stage.shapes[i], poses[i], p, offset / distance))
        if speed > 1e-6:
            along = min(along, swept_entry(stage.shapes[i], poses[i], p, v / speed))
    return stop, along
