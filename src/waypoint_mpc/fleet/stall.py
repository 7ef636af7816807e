"""The stall rule: a vehicle standing still next to another turns right again, in flight
(docs/fleet.md §4).

The right-hand rule (``fleet.right_hand``) acts once per vehicle, before the flight, on
routes timed at their reference speeds. A flight departs from that timing: a vehicle held
up by one encounter meets another where the timed routes did not, or finds a vehicle that
has completed hovering at its goal on its route; the separating rows keep them apart and
never steer one round the other, so both stand still for good (the braking reference stops
before the other's cube, which always lies on the line between them).

The rule, checked every controller period for every vehicle that has not completed: it is
*stalled* when its speed has stayed below ``speed_mps`` for ``after_s`` while another
vehicle is within ``reach_factor * w`` of it (``w = s + 2 e``, the width of the fair
split's cube). A stalled vehicle flies next to a *detour*: its position moved to its right
(the horizontal ``f x z``, ``f`` the direction to its current target) by
``delta = ring_factor * w / 2``, the right-hand rule's offset for a pair, then on to its
target and the rest of its route. Two vehicles stalled face to face both turn right, which is
symmetric (the mirror image of a right turn is a right turn), so they pass each other; one
stalled behind a vehicle that has completed goes round it alone. A detour is taken only
where it lies inside the environment (``s / 2`` from its walls) and both new legs keep
``clearance_m`` from every static obstacle (as the right-hand rule's via-points); a vehicle
takes at most ``max_detours``, and the count of standing time starts afresh after each
(and after a detour refused).
Missions with holds or leg speeds (timed missions) are left alone.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from waypoint_mpc.fleet.right_hand import usable_via_point
from waypoint_mpc.guidance.mission import Mission
from waypoint_mpc.world.environment import EnvironmentBox
from waypoint_mpc.world.polytope import Polytope

FloatArray = NDArray[np.float64]


@dataclass(frozen=True, slots=True)
class StallRule:
    """The stall rule's settings (module docstring): ``width_m`` the cube's width
    ``s + 2 e`` [m]; the environment, static obstacles and clearance a detour must keep."""

    width_m: float
    environment: EnvironmentBox
    obstacles: tuple[Polytope, ...] = ()
    clearance_m: float = 0.0
    speed_mps: float = 0.1
    after_s: float = 20.0
    reach_factor: float = 3.0
    ring_factor: float = 2.5
    max_detours: int = 4

    def detour(
        self, position: FloatArray, target: FloatArray, others: FloatArray
    ) -> FloatArray | None:
        """The detour (3,) [m] of a stalled vehicle at ``position`` flying to ``target``, or
        ``None``: no other vehicle within reach (``others`` (n, 3), their positions), no
        horizontal direction to the target, or the detour is not usable."""
        if len(others) == 0:
            return None
        if float(np.min(np.linalg.norm(others - position, axis=1))) > (
            self.reach_factor * self.width_m
        ):
            return None
        travel = target - position
        horizontal = math.hypot(travel[0], travel[1])
        if horizontal < 1e-9:
            return None  # straight up or down, or at the target: no right
        right = np.array([travel[1], -travel[0], 0.0]) / horizontal  # f x z
        via = position + 0.5 * self.ring_factor * self.width_m * right
        usable = usable_via_point(
            position,
            via,
            target,
            self.environment,
            self.obstacles,
            self.clearance_m,
            0.5 * self.width_m,
        )
        return via if usable else None


def detour_mission(mission: Mission, target: int, position: FloatArray, via: FloatArray) -> Mission:
    """``mission`` (the vehicle's own, as planned) flown from ``position`` through ``via``
    to its waypoint ``target`` and on: waypoint ``k >= 2`` of the result is ``mission``'s
    ``target + k - 2`` (``original_target``)."""
    waypoints = np.vstack([position, via, mission.waypoints[target:]])
    return Mission(waypoints, mission.speed, mission.detection_radius)


def original_target(base: int, target: int) -> int:
    """The index in the vehicle's own mission of target ``target`` of a detour mission
    built for its waypoint ``base`` (``detour_mission``): the start and the detour stand
    for ``base``."""
    return base + max(target - 2, 0)
