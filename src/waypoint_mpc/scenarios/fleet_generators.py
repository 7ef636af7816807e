"""Fleet scenarios drawn by rule, as scenario data (``waypoint-mpc generate``; docs/fleet.md
§6): the antipodal swap, opposite flows in a corridor, and many vehicles in a random static
world. Each returns the data of a scenario file (a mapping), which the loader validates.

The controller of every generated fleet is the study's (N = M = 20, T = 0.1 s, rho = 20,
the thrust box of Table A) with separating avoidance; a generated swap or corridor has no
obstacles, so each vehicle's planned route is its straight leg.
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np

from waypoint_mpc.errors import ConfigError
from waypoint_mpc.world.random_worlds import random_world

DEFAULT_SEPARATION_M = 1.0
"""[m] the generators' ``fleet.separation_m``."""


def _fleet_scenario(
    name: str,
    plant: str,
    starts: np.ndarray,
    goals: np.ndarray,
    speed: float,
    environment: tuple[list[float], list[float]],
    separation: float,
    description: str,
) -> dict[str, Any]:
    vehicles = [
        {
            "name": f"agent-{i:02d}" if len(starts) <= 100 else f"agent-{i:03d}",
            "mission": {
                "waypoints": [
                    [round(float(x), 9) + 0.0 for x in a],
                    [round(float(x), 9) + 0.0 for x in b],
                ],
                "speed": speed,
                "detection_radius": 0.5,
            },
        }
        for i, (a, b) in enumerate(zip(starts, goals, strict=True))
    ]
    return {
        "name": name,
        "description": description,
        "plant": plant,
        "controller": {"avoidance": "separating", "perception_radius": 1.0},
        "environment": {"min": environment[0], "max": environment[1]},
        "planning": {"enabled": True},
        "vehicles": vehicles,
        "fleet": {"separation_m": separation},
    }


def swap_scenario(
    agents: int,
    *,
    radius: float | None = None,
    altitude: float = 5.0,
    speed: float = 2.0,
    separation: float = DEFAULT_SEPARATION_M,
    plant: str = "point-mass",
) -> dict[str, Any]:
    """The antipodal swap: ``agents`` vehicles evenly on a horizontal circle of ``radius``
    [m] at ``altitude`` [m] about the origin, each flying to the opposite point at
    ``speed`` [m/s]. ``radius`` null: ``max(10, 2.5 s N / pi)``: twice the ring the
    right-hand rule's via-points make (docs/fleet.md §4), so that the vehicles start well
    outside it. Refuses (ConfigError) fewer than 2 agents and a circle on
    which neighbours start closer than ``s``."""
    if agents < 2:
        raise ConfigError("--agents", agents, "a swap needs at least 2 agents")
    r = max(10.0, 2.5 * separation * agents / math.pi) if radius is None else radius
    spacing = 2.0 * r * math.sin(math.pi / agents)
    if not spacing >= separation:
        raise ConfigError(
            "--radius",
            r,
            f"neighbours would start {spacing:.3g} m apart, closer than the separation "
            f"{separation:g} m: give a radius of at least "
            f"{separation / (2.0 * math.sin(math.pi / agents)):.3g} m",
        )
    angles = 2.0 * math.pi * np.arange(agents) / agents
    ring = np.stack([r * np.cos(angles), r * np.sin(angles), np.full(agents, altitude)], axis=1)
    goals = ring * np.array([-1.0, -1.0, 1.0])
    room = r + 5.0
    data = _fleet_scenario(
        f"swap-{agents}",
        plant,
        ring,
        goals,
        speed,
        ([-room, -room, 0.0], [room, room, altitude + 10.0]),
        separation,
        f"antipodal swap: {agents} agents on a circle of radius {r:g} m at {altitude:g} m, "
        f"each to the opposite point at {speed:g} m/s",
    )
    # The crowd at the centre takes its time: 5 x the straight flight, plus 20 s (64 agents
    # complete in about 3.8 x; docs/fleet.md §8).
    data["simulation"] = {"max_time": round(5.0 * 2.0 * r / speed + 20.0, 1)}
    return data


def corridor_scenario(
    agents: int,
    *,
    length: float = 30.0,
    width: float = 6.0,
    altitude: float = 3.0,
    speed: float = 2.0,
    separation: float = DEFAULT_SEPARATION_M,
    plant: str = "point-mass",
    keep_right: bool = True,
) -> dict[str, Any]:
    """Opposite flows in a corridor: ``agents`` vehicles in two groups at the ends of a
    corridor ``length`` x ``width`` [m] (its walls the environment's), each group flying to
    the other end at ``speed`` [m/s] (docs/fleet.md §6).

    ``keep_right`` (the lane rule): each flow keeps to the half on its right, in lanes
    ``1.4 s`` apart from ``s`` off the centre line (opposite lanes ``2 s`` apart) to ``0.6 s``
    from the walls, in rows ``1.5 s`` apart, and the whole block moves along the corridor,
    keeping its order: no vehicle's goal lies ahead of another of its flow on its lane.
    ``False``: the hard case, both flows staggered across the whole width, each vehicle's
    goal its start mirrored across the middle (the front of a flow ends behind its back).
    With the lane rule the right-hand rule is off (the scenario's ``fleet.right_hand_rule``)."""
    if agents < 2:
        raise ConfigError("--agents", agents, "the flows need at least 2 agents")
    ends = _kept_right if keep_right else _mixed
    starts, goals = ends(agents, length, width, altitude, separation)
    half = 0.5 * length + 2.0
    data = _fleet_scenario(
        f"corridor-{agents}",
        plant,
        starts,
        goals,
        speed,
        ([-half, -0.5 * width, 0.0], [half, 0.5 * width, altitude + 4.0]),
        separation,
        f"opposite flows ({'keep right' if keep_right else 'mixed'}): {agents} agents in a "
        f"corridor {length:g} m x {width:g} m",
    )
    if keep_right:
        # The lanes keep the flows apart; the right-hand rule would count two lanes of one
        # flow (1.4 s apart, never meeting) as a conflict and turn vehicles into the next.
        data["fleet"]["right_hand_rule"] = False
    return data


def _kept_right(
    agents: int, length: float, width: float, altitude: float, s: float
) -> tuple[np.ndarray, np.ndarray]:
    """The corridor's starts and goals (agents, 3) under the lane rule (``corridor_scenario``)."""
    lanes = max(1, int((0.5 * width - 0.6 * s - s) // (1.4 * s)) + 1)
    rows = -(-((agents + 1) // 2) // lanes)  # the larger flow's rows
    shift = length - 1.5 * s * (rows - 1)
    if shift < 3.0 * s:
        raise ConfigError(
            "--agents", agents, f"{rows} rows of {lanes} lanes do not fit a {length:g} m corridor"
        )
    i = np.arange(agents)
    k = i // 2
    sign = np.where(i % 2 == 0, -1.0, 1.0)  # even: flies +x, keeps to y < 0 (its right)
    lane, row = k % lanes, k // lanes
    starts = np.stack(
        [
            sign * (0.5 * length - 1.5 * s * row),
            sign * (s + 1.4 * s * lane),
            np.full(agents, altitude),
        ],
        axis=1,
    )
    goals = starts - np.stack([sign * shift, np.zeros(agents), np.zeros(agents)], axis=1)
    return starts, goals


def _mixed(
    agents: int, length: float, width: float, altitude: float, separation: float
) -> tuple[np.ndarray, np.ndarray]:
    """The corridor's starts and goals without the lane rule (``keep_right=False``)."""
    lanes = max(1, int((width - 2.0) // (1.5 * separation)) + 1)
    starts, goals = [], []
    for i in range(agents):
        side, k = i % 2, i // 2
        lane, row = k % lanes, k // lanes
        y = -0.5 * (width - 2.0) + (lane + 0.5 * side) * (width - 2.0) / max(lanes, 1)
        x = 0.5 * length - 1.5 * separation * row
        start = np.array([-x if side == 0 else x, y, altitude])
        starts.append(start)
        goals.append(start * np.array([-1.0, 1.0, 1.0]))
    return np.array(starts), np.array(goals)


def crossing_scenario(
    agents: int,
    *,
    length: float = 30.0,
    altitude: float = 5.0,
    speed: float = 2.0,
    separation: float = DEFAULT_SEPARATION_M,
    plant: str = "point-mass",
) -> dict[str, Any]:
    """Two flows crossing at right angles: ``agents`` vehicles in two groups abreast, one
    starting on the west edge of a square of side ``length`` [m] flying east, the other on
    its south edge flying north, ``3 s`` apart within a group, both groups reaching the
    centre together at ``speed`` [m/s]."""
    if agents < 2:
        raise ConfigError("--agents", agents, "the flows need at least 2 agents")
    half = 0.5 * length
    starts, goals = [], []
    for i in range(agents):
        group, k = i % 2, i // 2
        size = (agents + 1 - group) // 2
        across = (k - 0.5 * (size - 1)) * 3.0 * separation
        if group == 0:
            starts.append([-half, across, altitude])
            goals.append([half, across, altitude])
        else:
            starts.append([across, -half, altitude])
            goals.append([across, half, altitude])
    reach = max(half, 1.5 * separation * agents) + 3.0
    data = _fleet_scenario(
        f"crossing-{agents}",
        plant,
        np.array(starts),
        np.array(goals),
        speed,
        ([-reach, -reach, 0.0], [reach, reach, altitude + 5.0]),
        separation,
        f"crossing flows: {agents} agents in two groups crossing at right angles",
    )
    data["simulation"] = {"max_time": round(5.0 * length / speed + 20.0, 1)}
    return data


def random_fleet_scenario(
    agents: int,
    *,
    seed: int = 0,
    speed: float = 2.0,
    separation: float = DEFAULT_SEPARATION_M,
    plant: str = "point-mass",
    moving: int = 0,
    moving_speed: float = 0.5,
    max_tries: int = 10_000,
) -> dict[str, Any]:
    """``agents`` vehicles in a random static world (``world.random_worlds`` of ``seed``):
    each a start and a goal drawn uniformly in the environment shrunk by 2 m, at least 1.5 m
    from every obstacle, starts and goals each at least ``2 s`` apart, legs at least 10 m.
    ``moving`` > 0 adds that many moving obstacles (``world.random_moving``, their top speed
    ``moving_speed`` times the vehicles' speed, half by default), obstacle ``j`` crossing
    agent ``j mod agents``'s leg (seed ``seed + j``); one that would start within 1.5 m of
    any vehicle is left out."""
    world = random_world(seed, n_waypoints=(2, 2), leg_class="any")
    rng = np.random.default_rng(seed + 1_000_003)
    lower, upper = world.environment.lower + 2.0, world.environment.upper - 2.0
    upper = np.minimum(upper, np.array([np.inf, np.inf, 0.5 * world.environment.upper[2]]))

    def free(point: np.ndarray) -> bool:
        return all(o.distance(point) >= 1.5 for o in world.obstacles)

    starts: list[np.ndarray] = []
    goals: list[np.ndarray] = []
    for _ in range(max_tries):
        if len(starts) == agents:
            break
        a, b = rng.uniform(lower, upper), rng.uniform(lower, upper)
        if np.linalg.norm(a - b) < 10.0 or not (free(a) and free(b)):
            continue
        if any(np.linalg.norm(a - s) < 2 * separation for s in starts):
            continue
        if any(np.linalg.norm(b - g) < 2 * separation for g in goals):
            continue
        starts.append(a)
        goals.append(b)
    if len(starts) < agents:
        raise ConfigError(
            "--agents", agents, f"only {len(starts)} start/goal pairs fit world {seed}"
        )
    data = _fleet_scenario(
        f"random-fleet-{agents}-{seed}",
        plant,
        np.array(starts),
        np.array(goals),
        speed,
        (world.environment.lower.tolist(), world.environment.upper.tolist()),
        separation,
        f"{agents} agents in random world {seed} ({len(world.obstacles)} static obstacles)",
    )
    data["obstacles"] = [
        {"name": o.name, "halfspaces": {"Theta": o.normals.tolist(), "theta": o.offsets.tolist()}}
        for o in world.obstacles
    ]
    if moving > 0:
        data["moving_obstacles"] = _moving_across(
            starts, goals, world.environment, moving, seed, moving_speed * speed
        )
    return data


def _moving_across(
    starts: list[np.ndarray],
    goals: list[np.ndarray],
    environment: Any,
    count: int,
    seed: int,
    top_speed: float,
) -> list[dict[str, object]]:
    """``count`` moving obstacles at up to ``top_speed``, each crossing one agent's leg, clear
    of every start."""
    from waypoint_mpc.world.random_moving import moving_obstacle_sections, random_moving_obstacles

    kept = []
    every_start = np.array(starts)
    for j in range(count):
        i = j % len(starts)
        leg = np.array([starts[i], goals[i]])
        drawn = random_moving_obstacles(
            seed + j, leg, environment, n_moving=(1, 1), top_speed=top_speed
        )
        for obstacle in drawn:
            if float(np.min(obstacle.distances(np.zeros(len(every_start)), every_start))) >= 1.5:
                kept.append(obstacle)
    for j, obstacle in enumerate(kept):
        obstacle_name = f"moving-{j}"
        kept[j] = type(obstacle)(obstacle.shape, obstacle.motion, obstacle_name)
    return moving_obstacle_sections(kept)
