"""Obstacle perception and the face rule (docs/method.md §4): the half-space each obstacle imposes.

Decisions on the points docs/method.md §4 leaves open, in order of priority:

1. **Faces admitting both the position and the target** (the rule of eq. 4.22 as written in
   its formula: the exterior half-space contains ``y_k`` and ``w_j``). Every such face keeps
   the whole straight segment to the target feasible. If the face chosen at the previous
   step is still among them it is kept (no chattering between equivalent faces, so the
   constraint set, and the command, stay smooth); otherwise the face with the largest
   margin ``min(sd(y_k), sd(w_j))`` is taken: the one that leaves the most room on both ends.
2. **No face admits the target** (the waypoints break the study's assumption, e.g. a target
   behind the obstacle): among the faces whose exterior contains the position, the one the
   target violates least (largest ``sd(w_j)``). The vehicle is kept outside and slides along
   that face towards the target's projection; past the edge, rule 1 applies again. Safety
   first: never impose a half-space the current position already violates while one exists.
3. **The position is inside the obstacle** (it has already entered, e.g. with perception too
   short to brake): the face nearest to the position (largest ``sd(y_k)``, the shortest way
   out). The constraint is then infeasible at once; the softened QP (see ``solver``) pushes
   the vehicle out as hard as the thrust allows.

Signed distances ``sd`` are positive outside a face (unit normals, see ``geometry``).

The rule above is ``AvoidanceMode.FACE``, the study's. Two further modes replace it (the
controller's ``avoidance`` setting), each still one QP per step with a bounded number of rows:

**separating** (the default). For each perceived obstacle and each predicted stage ``i``
the position is kept in the half-space through the obstacle's point closest to the
*previous plan's* stage-``i`` position, with its normal from the obstacle towards that point:
``n . y_i >= n . c + margin`` (``margin`` is the controller's ``face_margin``). The previous
plan is the last step's predicted positions shifted one step, the last one repeated (the
first step after a reset has none: the stages use the free response, the prediction that
holds the last input, which at rest is the current position on every stage). A convex
obstacle lies entirely behind each such plane, so every row is safe on its own, and as the
plan slides along an obstacle the planes turn with it: the prediction wraps around edges and
corners instead of meeting the next face head-on.

- *Perceived*: with ``beta > 0``, an obstacle within ``beta + l/2`` (exact distance) of the
  position or of any point of the previous plan, ``l`` the plan's longest chord (so the
  path between its samples is covered too): the obstacles the horizon reaches, in a tube of
  radius ``beta`` about the predicted path, rather than a ball about the position (which
  would also count obstacles behind the vehicle, and cost rows). The new plan can leave the
  old tube only gradually (its first stages are bound by the velocity and the thrust box),
  and an obstacle the new plan reaches is perceived at the next step. ``beta = 0`` still
  switches avoidance off (docs/method.md §4).
- *Chords*: a row per stage only keeps the samples out; two consecutive samples on planes
  of different orientation (wrapping around an edge) could still have the straight path
  between them cut the edge. So each stage's half-space also binds the next stage (and the
  first stage also gets the half-space at the current position): both ends of every chord
  lie in one half-space, hence the whole chord does (the margin covers the bend).
- *Row bound*: only the ``K`` nearest perceived obstacles (``ControllerConfig.max_obstacles``,
  4 by default; ties by index) get rows, two per stage each: ``2 K N`` at most, ordered by
  stage, then own half-spaces by obstacle index, then the previous stage's.
- *A stage point inside (or on) the obstacle* (largest face signed distance at most
  :data:`INSIDE_TOLERANCE`; the previous plan went in, because the obstacle was not yet
  perceived or the step was softened): that stage keeps the half-space of the stage before
  it, and the first stage the one at the current position, so the plan stays on the
  vehicle's side. (The nearest face of a deep point may be the far one, which would pull
  the plan through.) Only when the position itself is inside does the nearest face apply,
  the shortest way out, as in the face rule's case 3.
- *Exact closest points*: the box clamp for boxes; for other polytopes an exact projection
  (``world.polytope_kernels.project_polytope``, a primal active-set method on the faces, in
  the compiled step; here, in the readable twin, a tight DAQP QP: the independent answer).
- *Only nearby obstacles are visited* by the compiled step: those whose bounding box meets
  the tube's bounding box, from the obstacles' grid (docs/method.md §12); this readable twin
  scans them all.

**corridor**. The controller is given one convex free region ``A y <= b`` per mission leg
(leg ``j``: waypoints ``j -> j+1``; unit rows, at most :data:`MAX_CORRIDOR_FACES`), e.g. by a
route planner: a :class:`~waypoint_mpc.world.corridor.Corridor`, its
:class:`~waypoint_mpc.world.halfspaces.HalfSpaces`, or a raw pair ``(A, b)``, which
:func:`validate_corridors` turns into a HalfSpaces at once (rows scaled to unit length), so
everything past the boundary holds HalfSpaces; every stage must stay in the active
corridor, pulled in by the margin: ``A y_i <= b - margin``. The active corridor is the
flown leg's (towards the current target); when the target switches, the next corridor
becomes active only once the position is inside it, and until then the previous one stays
(consecutive corridors are expected to overlap around their shared waypoint, which both must
contain). Obstacles themselves add no rows in this mode; ``beta = 0`` switches the corridor
rows off as it switches avoidance off in the other modes.

Both new modes also brake for what lies ahead (``mission.braking_reference``, with the
limits of :func:`braking_limits`) and soften with per-kind slacks (``solver``).
"""

from __future__ import annotations

import dataclasses
import enum
import math
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np
from numpy.typing import ArrayLike, NDArray

from waypoint_mpc.errors import ConfigError
from waypoint_mpc.guidance.constraints import AccelerationBox
from waypoint_mpc.guidance.mission import Mission, SpeedLimits, corner_speed
from waypoint_mpc.world.corridor import Corridor
from waypoint_mpc.world.halfspaces import HalfSpaces
from waypoint_mpc.world.obstacle_set import ObstacleSet, as_obstacle_set
from waypoint_mpc.world.polytope import Polytope

FloatArray = NDArray[np.float64]

_ON_FACE_TOLERANCE = 1e-9
"""[m] a point this close to a face plane counts as on its exterior side."""

INSIDE_TOLERANCE = 1e-9
"""[m] a point whose largest face signed distance is at most this counts as inside (or on)
an obstacle (``separating``: it then takes the nearest face's half-space)."""

DEFAULT_MAX_OBSTACLES = 4
"""``K``: the nearest perceived obstacles that get separating rows (``2 K N`` rows at
most)."""

MAX_CORRIDOR_FACES = 32
"""Most faces a corridor may have (its rows are repeated on every stage)."""

BRAKING_BUFFER = 0.2
"""[m] the braking rule stops this far (plus the face margin) before an obstacle or a
corridor's boundary (``braking_limits``)."""


class AvoidanceMode(enum.StrEnum):
    """How obstacles enter the QP (``ControllerConfig.avoidance``; see the module docstring)."""

    FACE = "face"
    """The study's rule (docs/method.md §4): one face per perceived obstacle, on every stage."""
    SEPARATING = "separating"
    """Per stage, the half-space through the obstacle's point closest to the previous plan."""
    CORRIDOR = "corridor"
    """Per stage, the convex free region given for the leg being flown."""


def avoidance_mode(value: object) -> AvoidanceMode:
    """``value`` (a mode or its name) as an :class:`AvoidanceMode`, or a ConfigError naming
    ``controller.avoidance``."""
    if isinstance(value, AvoidanceMode):
        return value
    if isinstance(value, str) and value in AvoidanceMode._value2member_map_:
        return AvoidanceMode(value)
    choices = ", ".join(m.value for m in AvoidanceMode)
    raise ConfigError("controller.avoidance", value, f"choose one of {choices}")


class FaceRule(enum.Enum):
    """Why a face was chosen (see the module docstring)."""

    POSITION_AND_TARGET = "exterior contains the position and the target"
    POSITION_ONLY = "no face admits the target: the face it violates least"
    INSIDE = "position inside the obstacle: the nearest face"


@dataclass(frozen=True, slots=True)
class FaceChoice:
    """The half-space imposed for one perceived obstacle: ``normal . y >= offset``.

    Attributes:
        obstacle: index of the obstacle in the scenario's list.
        face: index of the face (row of its ``Theta``).
        rule: which case of the face rule chose it.
        distance: distance [m] from the position to the obstacle at perception time.
    """

    obstacle: int
    face: int
    rule: FaceRule
    distance: float


class ObstacleField:
    """All obstacles of a scenario, stacked for fast perception (the readable twin of the
    compiled step scans them all; the step itself asks their spatial index).

    Args:
        obstacles: the convex obstacles (a list of polytopes is stacked once).
    """

    def __init__(self, obstacles: Sequence[Polytope] | ObstacleSet) -> None:
        self.obstacles = as_obstacle_set(obstacles)
        self._normals = self.obstacles.normals
        self._offsets = self.obstacles.offsets
        self._starts = self.obstacles.face_starts

    def __len__(self) -> int:
        return len(self.obstacles)

    def face_normal(self, choice: FaceChoice) -> FloatArray:
        return self.obstacles[choice.obstacle].normals[choice.face]

    def face_offset(self, choice: FaceChoice) -> float:
        return float(self.obstacles[choice.obstacle].offsets[choice.face])

    def perceive(self, position: FloatArray, radius: float) -> list[tuple[int, float]]:
        """Obstacles within ``radius`` [m] of ``position``: (index, distance) (docs/method.md §4,
        eq. 4.20).

        ``radius = 0`` switches avoidance off. The largest face distance is a lower bound of
        the true distance, so the exact distance (closed form or QP) is only computed for
        obstacles that bound admits.
        """
        if radius <= 0.0 or not self.obstacles:
            return []
        sd = self._normals @ position - self._offsets
        bounds = np.maximum.reduceat(sd, self._starts[:-1])
        out = []
        for i in np.nonzero(bounds <= radius)[0]:
            d = self.obstacles[i].distance(position)
            if d <= radius:
                out.append((int(i), d))
        return out

    def choose_faces(
        self,
        position: FloatArray,
        target: FloatArray,
        radius: float,
        previous: Sequence[FaceChoice] = (),
    ) -> tuple[FaceChoice, ...]:
        """One face per perceived obstacle [4.23], by the rule in the module docstring."""
        kept = {c.obstacle: c.face for c in previous}
        choices = []
        for index, distance in self.perceive(position, radius):
            face, rule = choose_face(self.obstacles[index], position, target, kept.get(index))
            choices.append(FaceChoice(obstacle=index, face=face, rule=rule, distance=distance))
        return tuple(choices)


def choose_face(
    obstacle: Polytope, position: FloatArray, target: FloatArray, previous: int | None = None
) -> tuple[int, FaceRule]:
    """Index of the face to impose for ``obstacle`` and the rule that chose it (see module)."""
    sd_position = obstacle.face_signed_distances(position)
    sd_target = obstacle.face_signed_distances(target)
    outside_position = sd_position >= -_ON_FACE_TOLERANCE
    both = outside_position & (sd_target >= -_ON_FACE_TOLERANCE)
    if np.any(both):
        if previous is not None and 0 <= previous < obstacle.n_faces and both[previous]:
            return previous, FaceRule.POSITION_AND_TARGET
        margin = np.where(both, np.minimum(sd_position, sd_target), -np.inf)
        return int(np.argmax(margin)), FaceRule.POSITION_AND_TARGET
    if np.any(outside_position):
        return int(
            np.argmax(np.where(outside_position, sd_target, -np.inf))
        ), FaceRule.POSITION_ONLY
    return int(np.argmax(sd_position)), FaceRule.INSIDE


def validate_perception_radius(radius: float) -> float:
    """``beta`` [m] must be finite and >= 0 (0 turns avoidance off)."""
    if not (np.isfinite(radius) and radius >= 0.0):
        raise ConfigError(
            "controller.perception_radius", radius, "must be a finite number >= 0 [m]"
        )
    return float(radius)


# --- separating half-spaces (AvoidanceMode.SEPARATING) -----------------------------------


def closest_point(obstacle: Polytope, point: FloatArray) -> FloatArray:
    """The obstacle's point nearest to ``point`` [m] (3,): ``point`` itself inside, the clamp
    for a box, else the projection QP solved by DAQP to a tight tolerance (1e-12)."""
    import daqp

    p = np.asarray(point, dtype=float)
    if float(np.max(obstacle.face_signed_distances(p))) <= 0.0:
        return p.copy()
    if obstacle.box_bounds is not None:
        return np.clip(p, *obstacle.box_bounds)
    x, _, exitflag, _ = daqp.solve(
        np.eye(3), -p, np.array(obstacle.normals), np.array(obstacle.offsets), primal_tol=1e-12
    )
    if exitflag != 1:  # cannot happen for a polytope with an interior; guard anyway
        raise ConfigError(obstacle.name, exitflag, "projection QP failed")
    return np.asarray(x, dtype=float)


def obstacle_distance(obstacle: Polytope, point: FloatArray) -> float:
    """Exact distance [m] from ``point`` to ``obstacle``; 0 inside or on it."""
    p = np.asarray(point, dtype=float)
    if float(np.max(obstacle.face_signed_distances(p))) <= 0.0:
        return 0.0
    return float(np.linalg.norm(p - closest_point(obstacle, p)))


def separating_halfspace(
    obstacle: Polytope, point: FloatArray, margin: float = 0.0
) -> tuple[FloatArray, float, bool]:
    """``(n, c, inside)`` with ``n . y >= c`` the half-space through the obstacle's point
    closest to ``point``, ``n`` the unit normal from the obstacle towards ``point``, ``c`` its
    offset plus ``margin`` [m]. When ``point`` lies inside or on the obstacle (largest face
    signed distance at most :data:`INSIDE_TOLERANCE`) it is the nearest face's (largest
    signed distance) and ``inside`` is True (see the module docstring for what stages do)."""
    p = np.asarray(point, dtype=float)
    sd = obstacle.face_signed_distances(p)
    if float(np.max(sd)) > INSIDE_TOLERANCE:
        c = closest_point(obstacle, p)
        gap = p - c
        n = gap / np.linalg.norm(gap)
        return n, float(n @ c) + margin, False
    k = int(np.argmax(sd))
    return np.array(obstacle.normals[k]), float(obstacle.offsets[k]) + margin, True


def shifted_plan(previous: FloatArray | None, free_response: FloatArray) -> FloatArray:
    """The stage points (N, 3) the separating rows linearise at: the previous step's
    predicted positions shifted one step (the last one repeated), or, without a previous
    plan, the free response ``f`` (N, 3): the prediction holding the last input (at rest,
    the position on every stage)."""
    if previous is None:
        return np.asarray(free_response, dtype=float).reshape(-1, 3)
    prev = np.asarray(previous, dtype=float)
    return np.vstack([prev[1:], prev[-1:]])


def perception_reach(radius: float, position: FloatArray, points: FloatArray) -> float:
    """``beta + l / 2`` [m], ``l`` the longest chord of the path from ``position`` through
    ``points`` (the shifted previous plan): every point of that path is within ``l / 2`` of
    one of its samples. 0 when ``beta = 0`` (avoidance off)."""
    if radius <= 0.0:
        return 0.0
    path = np.vstack([np.asarray(position, dtype=float), points])
    return radius + 0.5 * float(np.linalg.norm(np.diff(path, axis=0), axis=1).max())


def perceive_along(
    field: ObstacleField, position: FloatArray, points: FloatArray, reach: float
) -> list[tuple[int, float]]:
    """Obstacles whose exact distance from ``position`` or from any of ``points`` is at most
    ``reach`` [m]: (index, that smallest distance)."""
    if reach <= 0.0:
        return []
    samples = np.vstack([np.asarray(position, dtype=float), points])
    out = []
    for i, o in enumerate(field.obstacles):
        bounds = (samples @ o.normals.T - o.offsets).max(axis=1)  # lower bounds
        if float(bounds.min()) > reach:
            continue
        d = min(obstacle_distance(o, q) for q in samples)
        if d <= reach:
            out.append((i, d))
    return out


def nearest_obstacles(perceived: Sequence[tuple[int, float]], count: int) -> tuple[int, ...]:
    """The ``count`` nearest of ``perceived`` (ties: the lower index), in index order."""
    ranked = sorted(perceived, key=lambda item: (item[1], item[0]))[:count]
    return tuple(sorted(i for i, _ in ranked))


def separating_halfspaces(
    field: ObstacleField,
    indices: Sequence[int],
    points: FloatArray,
    margin: float,
    position: FloatArray,
) -> tuple[FloatArray, FloatArray]:
    """Stage rows ``(normals (N, 2k, 3), offsets (N, 2k))`` for the obstacles ``indices``:
    on stage ``t``, slot ``j`` is obstacle ``indices[j]``'s separating half-space at the stage
    point ``points[t]`` (:func:`separating_halfspace`; a point inside or on the obstacle keeps
    the previous stage's, ultimately the one at ``position``), and slot ``k + j`` the one of
    stage ``t - 1`` (at ``position`` for ``t = 0``): both ends of every chord ``y_(t-1) ->
    y_t`` then lie in one half-space (see the module docstring)."""
    N, k = points.shape[0], len(indices)
    normals = np.zeros((N, 2 * k, 3))
    offsets = np.zeros((N, 2 * k))
    for j, i in enumerate(indices):
        obstacle = field.obstacles[i]
        n, c, _ = separating_halfspace(obstacle, position, margin)
        normals[0, k + j], offsets[0, k + j] = n, c
        for t in range(N):
            n_t, c_t, inside = separating_halfspace(obstacle, points[t], margin)
            if not inside:
                n, c = n_t, c_t
            normals[t, j], offsets[t, j] = n, c
            if t + 1 < N:
                normals[t + 1, k + j], offsets[t + 1, k + j] = n, c
    return normals, offsets


# --- corridors (AvoidanceMode.CORRIDOR) ----------------------------------------------------


_CORRIDOR_FORMS = "must be a Corridor, a HalfSpaces or a pair (A (m, 3), b (m,))"

CorridorLike = Corridor | HalfSpaces | tuple[ArrayLike, ArrayLike]
"""What the controller accepts as one leg's corridor: a planner's :class:`Corridor`, its
:class:`HalfSpaces`, or a raw pair ``(A (m, 3), b (m,))`` (converted at once)."""


def _corridor_region(item: CorridorLike, where: str) -> HalfSpaces:
    """The half-spaces of one corridor given as :data:`CorridorLike`: a Corridor's or a
    HalfSpaces' own (unit rows already), a raw pair's rows scaled to unit normals."""
    if isinstance(item, Corridor):
        return item.halfspaces
    if isinstance(item, HalfSpaces):
        return item
    try:
        A_raw, b_raw = item
    except (TypeError, ValueError):
        raise ConfigError(where, item, _CORRIDOR_FORMS) from None
    return HalfSpaces.normalised(A_raw, b_raw, name=where)


def validate_corridors(
    corridors: Sequence[CorridorLike], mission: Mission
) -> tuple[HalfSpaces, ...]:
    """One corridor per leg of ``mission`` as a :class:`HalfSpaces` (see
    :data:`CorridorLike`; a raw pair is converted here, its rows scaled to unit normals):
    ``1 <=`` faces ``<=`` :data:`MAX_CORRIDOR_FACES`, each containing its leg's two
    waypoints (within 1e-6 m). A ConfigError (GeometryError for malformed arrays) names the
    corridor, ``corridors[j]``."""
    legs = mission.n_waypoints - 1
    if len(corridors) != legs:
        raise ConfigError("corridors", len(corridors), f"need one corridor per mission leg: {legs}")
    out = []
    for j, item in enumerate(corridors):
        where = f"corridors[{j}]"
        region = _corridor_region(item, where)
        if region.n_faces == 0:
            raise ConfigError(where, 0, "needs at least one face")
        if region.n_faces > MAX_CORRIDOR_FACES:
            raise ConfigError(where, region.n_faces, f"at most {MAX_CORRIDOR_FACES} faces")
        for end in (j, j + 1):
            if not region.contains(mission.waypoints[end], 1e-6):
                raise ConfigError(
                    where,
                    mission.waypoints[end].tolist(),
                    f"must contain its leg's waypoints {j} and {j + 1}",
                )
        out.append(region)
    return tuple(out)


def active_corridor(
    previous: int, target: int, position: FloatArray, corridors: Sequence[HalfSpaces]
) -> int:
    """The corridor (leg index) the stages use: the flown leg's (``target - 1``) if the
    position is inside it (``INSIDE_TOLERANCE``); else the latest leg in between whose
    corridor holds the position; else ``previous`` (see the module docstring)."""
    for leg in range(target - 1, previous, -1):
        if corridors[leg].contains(position, INSIDE_TOLERANCE):
            return leg
    return previous


def corridor_halfspaces(
    corridor: HalfSpaces, horizon: int, margin: float
) -> tuple[FloatArray, FloatArray]:
    """Stage rows ``(normals (N, m, 3), offsets (N, m))`` in the ``n . y >= c`` form of
    :class:`~waypoint_mpc.guidance.qp.GuidanceQP`: ``A y <= b - margin`` on every stage."""
    normals = np.tile(-corridor.A, (horizon, 1, 1))
    offsets = np.tile(-(corridor.b - margin), (horizon, 1))
    return normals, offsets


# --- braking (separating and corridor modes; mission.braking_reference) ---------------


def ray_entry(obstacle: Polytope, origin: FloatArray, direction: FloatArray) -> float:
    """Distance [m] along the unit ``direction`` from ``origin`` into ``obstacle``: 0 inside,
    inf if the ray misses it (Cyrus-Beck)."""
    room = obstacle.offsets - obstacle.normals @ origin
    rate = obstacle.normals @ direction
    if np.any((rate == 0.0) & (room < 0.0)):
        return math.inf
    with np.errstate(divide="ignore", invalid="ignore"):
        ratio = room / rate
    lo = float(np.max(ratio[rate < 0.0], initial=0.0))
    hi = float(np.min(ratio[rate > 0.0], initial=math.inf))
    return lo if lo <= hi else math.inf


def ray_exit(corridor: HalfSpaces, origin: FloatArray, direction: FloatArray) -> float:
    """Distance [m] along the unit ``direction`` from ``origin`` out of ``corridor``: 0 if
    ``origin`` is outside it, inf if the ray never leaves."""
    room = corridor.b - corridor.A @ origin
    if np.any(room < 0.0):
        return 0.0
    rate = corridor.A @ direction
    with np.errstate(divide="ignore"):
        return float(np.min(room[rate > 0.0] / rate[rate > 0.0], initial=math.inf))


AIM_TOLERANCE = 0.05
"""[m] the previous waypoint is not aimed at from closer than this (it is there already)."""


def reference_aim(
    position: FloatArray,
    target: int,
    mission: Mission,
    obstacles: Sequence[Polytope],
) -> int:
    """The waypoint the reference heads for (separating mode): the target, unless a
    perceived obstacle (``obstacles``) stands on the straight line to it while both the line
    back to the waypoint before it (the start of the leg being flown) and the leg itself are
    clear; then that one.

    A vehicle pushed off a clear leg (a planned one) near an obstacle can find its target
    behind the obstacle; a reference that stops in front of it would keep it there for
    good (a local minimum). Heading back to the leg's start restores the view of the
    target, after which the reference heads for the target again. A leg that itself
    crosses an obstacle (planning off) gains nothing from going back: there the reference
    stops in front of the obstacle as before.
    """
    if target == 0 or not obstacles:
        return target
    p = np.asarray(position, dtype=float)

    def blocked(origin: FloatArray, point: FloatArray) -> tuple[bool, float]:
        offset = point - origin
        distance = float(np.linalg.norm(offset))
        if distance == 0.0:
            return False, 0.0
        e = offset / distance
        return min(ray_entry(o, origin, e) for o in obstacles) < distance, distance

    ahead, start = mission.waypoints[target], mission.waypoints[target - 1]
    if not blocked(p, ahead)[0]:
        return target
    back_blocked, back = blocked(p, start)
    leg_clear = not blocked(start, ahead)[0]
    return target - 1 if not back_blocked and back > AIM_TOLERANCE and leg_clear else target


def braking_limits(
    mode: AvoidanceMode,
    position: FloatArray,
    velocity: FloatArray,
    target: int,
    mission: Mission,
    box: AccelerationBox,
    fraction: float,
    clearance: float,
    obstacles: Sequence[Polytope] = (),
    corridor: HalfSpaces | None = None,
    aim: int | None = None,
    moving_runs: tuple[float, float] = (math.inf, math.inf),
) -> SpeedLimits:
    """The braking rule's limits for this step (``mission.braking_reference``).

    ``aim`` (default: the target) is the waypoint the reference heads for
    (:func:`reference_aim`); one other than the target is stopped at.

    With ``e`` the direction to the target, ``ev`` the velocity's and ``a_b(d) = fraction *
    box.authority(-d)`` the deceleration along a motion ``d``:

    - the target waypoint: stop there if it is the last one, else reach its ball at the
      corner speed (``mission.corner_speed``), decelerating at ``a_b(e)``;
    - ``separating``: stop ``clearance`` before the first of ``obstacles`` (the perceived
      ones) that the reference line meets; cap the speed at ``sqrt(2 a_b(ev) (d_v -
      clearance))``, ``d_v`` the distance along the velocity to the nearest of them;
    - ``corridor`` (with a ``corridor``): the same cap, ``d_v`` the distance along the
      velocity to the corridor's boundary.

    ``moving_runs`` (separating): how far the stage obstacles' predicted paths leave along
    the reference line and along the velocity (``moving.stage_braking_runs``); the nearer of
    those and the static obstacles' distances counts.
    """
    p = np.asarray(position, dtype=float)
    v = np.asarray(velocity, dtype=float)
    aim = target if aim is None else aim
    w = mission.waypoints[aim]
    offset = w - p
    distance = float(np.linalg.norm(offset))
    last = target == mission.n_waypoints - 1 or aim != target
    limits = SpeedLimits()
    if distance > 0.0:
        e = offset / distance
        deceleration = fraction * box.authority(-e)
        if last:
            waypoint_at, waypoint_speed = distance, 0.0
        else:
            waypoint_at = distance - mission.detection_radius
            waypoint_speed = corner_speed(
                mission.waypoints, target, box, fraction, mission.detection_radius
            )
        stop = min((ray_entry(o, p, e) for o in obstacles), default=math.inf)
        stop = min(stop, moving_runs[0])
        limits = SpeedLimits(
            deceleration=deceleration,
            waypoint_at=waypoint_at,
            waypoint_speed=waypoint_speed,
            stop_at=stop - clearance,
        )
    speed = float(np.linalg.norm(v))
    if speed > 1e-6:
        ev = v / speed
        if mode is AvoidanceMode.CORRIDOR:
            along = ray_exit(corridor, p, ev) if corridor is not None else math.inf
        else:
            along = min((ray_entry(o, p, ev) for o in obstacles), default=math.inf)
            along = min(along, moving_runs[1])
        if along < math.inf:
            a_v = fraction * box.authority(-ev)
            limits = dataclasses.replace(
                limits, cap=math.sqrt(2.0 * a_v * max(along - clearance, 0.0))
            )
    return limits
