"""Walls with openings: a seeded family of missions that must pass a window, a door or a
slot framed by several obstacles (docs/planning.md, "Openings").

Each world is a box ``[-12, 12] x [-14, 14] x [0, 10]`` m crossed by one or two walls that
reach beyond the box on every side but the ground, so the only ways from the front
(``y < 0``) to the back pass through the walls' openings. A wall is 2 to 6 boxes: a slot
(two boxes, the full height), a door (three: left, right, above, on the ground) or a
window (four: left, right, below, above), with the left and right boxes of a 5- or 6-box
wall split at a random height into two that touch. Openings are ``2c + 1 cm`` to ``5c``
wide and high, at random places; a wall may be turned about the vertical (its boxes then
general polytopes; two walls turn alike). Two walls stand at least ``2c + 0.1 m`` apart,
so the space between them is free, and their openings are offset at random. By
construction a route keeping ``c`` exists: through each opening's free core (its opening
shrunk by ``c`` on every framed side), at least 1 cm wide.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from waypoint_mpc.world.environment import EnvironmentBox
from waypoint_mpc.world.polytope import Polytope

FloatArray = NDArray[np.float64]

OPENING_ENVIRONMENT = EnvironmentBox(np.array([-12.0, -14.0, 0.0]), np.array([12.0, 14.0, 10.0]))
"""[m] The flight volume of every opening world."""

_REACH = 20.0
"""[m] Walls reach this far from their centre along their length (beyond the box)."""


@dataclass(frozen=True, slots=True)
class Opening:
    """One wall's opening in the wall's own frame: ``kind`` ("slot", "door", "window"),
    its centre along the wall ``u`` [m], its bottom and top ``z`` [m], its width [m]."""

    kind: str
    u: float
    bottom: float
    top: float
    width: float


@dataclass(frozen=True, slots=True)
class OpeningMission:
    """A seeded opening world (module docstring).

    Attributes:
        seed: the generator's seed.
        environment: :data:`OPENING_ENVIRONMENT`.
        obstacles: the walls' boxes (turned walls: hulls of the turned corners).
        waypoints: [m] (2, 3): one in front of the walls, one behind.
        clearance: ``c`` [m] the openings were drawn for.
        openings: one per wall, front wall first.
        core_m: [m] the narrowest free core of the openings (>= 1 cm).
    """

    seed: int
    environment: EnvironmentBox
    obstacles: tuple[Polytope, ...]
    waypoints: FloatArray
    clearance: float
    openings: tuple[Opening, ...]
    core_m: float


def _wall_boxes(
    opening: Opening, y0: float, y1: float, boxes: int, split: FloatArray
) -> list[tuple[FloatArray, FloatArray]]:
    """The wall's boxes (lower, upper corners [m]) in its own frame (``u`` along x)."""
    lo_u, hi_u = opening.u - 0.5 * opening.width, opening.u + 0.5 * opening.width
    top = OPENING_ENVIRONMENT.upper[2] + 1.0
    out: list[tuple[FloatArray, FloatArray]] = []
    sides = [(-_REACH, lo_u), (hi_u, _REACH)]
    for s, (u0, u1) in enumerate(sides):
        # A 5-box wall splits the left side, a 6-box wall both: two boxes that touch.
        if boxes - {"slot": 2, "door": 3, "window": 4}[opening.kind] > s:
            cut = float(split[s])
            out.append((np.array([u0, y0, -1.0]), np.array([u1, y1, cut])))
            out.append((np.array([u0, y0, cut]), np.array([u1, y1, top])))
        else:
            out.append((np.array([u0, y0, -1.0]), np.array([u1, y1, top])))
    if opening.kind in ("door", "window"):
        out.append((np.array([lo_u, y0, opening.top]), np.array([hi_u, y1, top])))
    if opening.kind == "window":
        out.append((np.array([lo_u, y0, -1.0]), np.array([hi_u, y1, opening.bottom])))
    return out


def _turned(
    lower: FloatArray, upper: FloatArray, yaw: float, pivot: FloatArray, name: str
) -> Polytope:
    if yaw == 0.0:
        return Polytope.from_box(lower + pivot, upper + pivot, name=name)
    corners = np.array(
        [
            [x, y, z]
            for z in (lower[2], upper[2])
            for y in (lower[1], upper[1])
            for x in (lower[0], upper[0])
        ]
    )
    cos, sin = math.cos(yaw), math.sin(yaw)
    turn = np.array([[cos, -sin, 0.0], [sin, cos, 0.0], [0.0, 0.0, 1.0]])
    return Polytope.from_vertices(corners @ turn.T + pivot, name=name)


def opening_mission(
    seed: int,
    *,
    clearance: float = 1.13,
    walls: int | None = None,
    turned: bool | None = None,
) -> OpeningMission:
    """The opening world of ``seed`` (module docstring). ``walls`` (1 or 2) and ``turned``
    (walls turned by 5 to 20 degrees) are drawn when not given."""
    rng = np.random.Generator(np.random.PCG64(seed))
    c = float(clearance)
    n_walls = int(rng.integers(1, 3)) if walls is None else int(walls)
    is_turned = bool(rng.random() < 0.5) if turned is None else bool(turned)
    height = float(OPENING_ENVIRONMENT.upper[2])
    # One turn for both walls: parallel walls keep the free space between them.
    yaw = math.radians(float(rng.uniform(5.0, 20.0)) * float(rng.choice([-1.0, 1.0])))
    if n_walls == 1:
        centres = [float(rng.uniform(-2.0, 2.0))]
    else:
        first = float(rng.uniform(-4.0, -1.0))
        # Faces at least 2c + 0.1 m apart across the turned walls (each at most 1 m thick).
        apart = (2.0 * c + 0.1 + 1.0 + float(rng.uniform(0.0, 3.0))) / math.cos(yaw)
        centres = [first, first + apart]
    obstacles: list[Polytope] = []
    openings: list[Opening] = []
    cores: list[float] = []
    for w, y_centre in enumerate(centres):
        boxes = int(rng.integers(2, 7))
        kind = (
            "slot"
            if boxes == 2
            else ("door" if boxes == 3 else str(rng.choice(["door", "window"])))
        )
        width = float(rng.uniform(2.0 * c + 0.01, 5.0 * c))
        rise = float(rng.uniform(2.0 * c + 0.01, 5.0 * c))
        u = float(rng.uniform(-6.0, 6.0))
        if kind == "slot":
            bottom, top = -1.0, height + 1.0
        elif kind == "door":
            bottom, top = -1.0, rise
        else:
            bottom = float(rng.uniform(0.3, height - rise - 0.3))
            top = bottom + rise
        opening = Opening(kind, u, bottom, top, width)
        thickness = float(rng.uniform(0.3, 1.0))
        split = rng.uniform(1.0, height - 1.0, size=2)
        pivot = np.array([0.0, y_centre, 0.0])
        for b, (lower, upper) in enumerate(
            _wall_boxes(opening, -0.5 * thickness, 0.5 * thickness, boxes, split)
        ):
            obstacles.append(
                _turned(lower, upper, yaw if is_turned else 0.0, pivot, f"wall{w}-{b}")
            )
        openings.append(opening)
        # The free core: the opening shrunk by c on each framed side (a door's bottom is
        # the ground, which the route keeps c above as well).
        cores.append(width - 2.0 * c if kind == "slot" else min(width, rise) - 2.0 * c)
    margin = c + 0.5
    lower, upper = OPENING_ENVIRONMENT.lower, OPENING_ENVIRONMENT.upper
    start = np.array(
        [
            rng.uniform(-8.0, 8.0),
            lower[1] + margin + rng.uniform(0.0, 1.0),
            rng.uniform(margin, upper[2] - margin),
        ]
    )
    goal = np.array(
        [
            rng.uniform(-8.0, 8.0),
            upper[1] - margin - rng.uniform(0.0, 1.0),
            rng.uniform(margin, upper[2] - margin),
        ]
    )
    return OpeningMission(
        seed=seed,
        environment=OPENING_ENVIRONMENT,
        obstacles=tuple(obstacles),
        waypoints=np.vstack([start, goal]),
        clearance=c,
        openings=tuple(openings),
        core_m=float(min(cores)),
    )
