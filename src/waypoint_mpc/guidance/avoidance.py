"""Obstacle perception and the face rule (METHOD §4): which half-space each obstacle imposes.

Decisions on the points METHOD §4 leaves open, in order of priority:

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
"""

from __future__ import annotations

import enum
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from waypoint_mpc.errors import ConfigError
from waypoint_mpc.world.polytope import Polytope

FloatArray = NDArray[np.float64]

_ON_FACE_TOLERANCE = 1e-9
"""[m] a point this close to a face plane counts as on its exterior side."""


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
    """All obstacles of a scenario, stacked for fast perception.

    Args:
        obstacles: the convex obstacles.
    """

    def __init__(self, obstacles: Sequence[Polytope]) -> None:
        self.obstacles = tuple(obstacles)
        if self.obstacles:
            self._normals = np.vstack([o.normals for o in self.obstacles])
            self._offsets = np.concatenate([o.offsets for o in self.obstacles])
        else:
            self._normals = np.zeros((0, 3))
            self._offsets = np.zeros(0)
        counts = [o.n_faces for o in self.obstacles]
        self._starts = np.concatenate([[0], np.cumsum(counts)]).astype(int)

    def __len__(self) -> int:
        return len(self.obstacles)

    def face_normal(self, choice: FaceChoice) -> FloatArray:
        return self.obstacles[choice.obstacle].normals[choice.face]

    def face_offset(self, choice: FaceChoice) -> float:
        return float(self.obstacles[choice.obstacle].offsets[choice.face])

    def perceive(self, position: FloatArray, radius: float) -> list[tuple[int, float]]:
        """Obstacles within ``radius`` [m] of ``position`` (METHOD §4, eq. 4.20): (index, distance).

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
