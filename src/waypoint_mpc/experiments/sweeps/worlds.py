"""A random world as scenario data: the one place a :class:`RandomMission` becomes the
sections of a scenario file, for the sweeps' ``worlds`` and for ``campaign``.

The world's environment, obstacles (H-form, exactly as drawn) and waypoints replace those
of any scenario data (:func:`with_world`); :func:`mission_template` is the rest of a
random mission's scenario: the study's controller (N = M = 20, T = 0.1 s, rho = 20, the
thrust box of Table A), lambda = 1 m, a reference speed, a perception radius, a constant
wind, an avoidance mode and the planning switch.
"""

from __future__ import annotations

import dataclasses
from collections.abc import Mapping
from typing import Any

from waypoint_mpc.scenarios.loading import scenario_from_dict
from waypoint_mpc.world.random_moving import moving_obstacle_sections, random_moving_obstacles
from waypoint_mpc.world.random_worlds import RandomMission, random_world


def world_sections(mission: RandomMission) -> dict[str, Any]:
    """The environment, obstacles (H-form, exactly as drawn) and waypoints of a random
    world, in the scenario file's form."""
    return {
        "environment": {
            "min": mission.environment.lower.tolist(),
            "max": mission.environment.upper.tolist(),
        },
        "obstacles": [
            {
                "name": o.name,
                "halfspaces": {"Theta": o.normals.tolist(), "theta": o.offsets.tolist()},
            }
            for o in mission.obstacles
        ],
        "waypoints": mission.waypoints.tolist(),
    }


def draw_world(seed: int, arguments: Mapping[str, Any]) -> RandomMission:
    """The random world of ``WorldsSpec.arguments()``: ``random_world``, with its moving
    obstacles (``random_moving_obstacles``, own stream) in ``moving`` when asked for."""
    plain = {k: v for k, v in arguments.items() if k != "moving"}
    mission = random_world(seed, **plain)
    moving = arguments.get("moving")
    if not moving:
        return mission
    margin = float(plain.get("margin", 1.5))
    drawn = random_moving_obstacles(
        seed, mission.waypoints, mission.environment, margin=margin, **moving
    )
    return dataclasses.replace(mission, moving=drawn)


def with_world(data: Mapping[str, Any], mission: RandomMission) -> dict[str, Any]:
    """``data`` with its environment, obstacles, waypoints and moving obstacles replaced by
    ``mission``'s (none unless it has some); a ``wind`` or ``sensors`` section without a
    seed gets the world's."""
    sections = world_sections(mission)
    out = dict(data)
    out.pop("moving_obstacles", None)  # they crossed another world's legs
    if mission.moving:
        out["moving_obstacles"] = moving_obstacle_sections(mission.moving)
    out["environment"] = sections["environment"]
    out["obstacles"] = sections["obstacles"]
    mission_data = out.get("mission")
    out["mission"] = {**(mission_data if isinstance(mission_data, dict) else {})}
    out["mission"]["waypoints"] = sections["waypoints"]
    return with_world_seeds(out, mission.seed)


def with_world_seeds(data: Mapping[str, Any], seed: int) -> dict[str, Any]:
    """``data`` with the world's ``seed`` in a ``wind`` or ``sensors`` section that has
    none, so every run's air and sensor noise are its own, and paired runs share them
    (docs/wind.md §4, docs/sweeps.md §2). A sweep applies it again after its overrides,
    which may be what made the section (``set: [wind.turbulence.intensity=light]``,
    ``set: [sensors.preset=px4-defaults]``)."""
    out = dict(data)
    for section in ("wind", "sensors"):
        value = out.get(section)
        if isinstance(value, dict) and value.get("seed") is None:
            out[section] = {**value, "seed": seed}
    return out


def mission_template(
    *,
    name: str,
    plant: str,
    speed: float,
    perception_radius: float,
    wind: tuple[float, float, float],
    avoidance: str,
    planning: bool,
) -> dict[str, Any]:
    """A random mission's scenario data without its world (:func:`with_world` adds it):
    ``speed`` [m/s], ``perception_radius`` [m], ``wind`` [N] in the ground frame."""
    return {
        "name": name,
        "plant": plant,
        "controller": {"perception_radius": perception_radius, "avoidance": avoidance},
        "planning": {"enabled": planning},
        "mission": {"speed": speed, "detection_radius": 1.0},
        "disturbance": {"force": list(wind)},
    }


def world_template(mission: RandomMission) -> dict[str, Any]:
    """A world-only part's base: the quadrotor, v = 3 m/s, lambda = beta = 1 m, no wind,
    separating avoidance, route planning on, in ``mission``'s world, every field filled in."""
    data = mission_template(
        name=f"random-{mission.leg_class}-{mission.seed}",
        plant="quadrotor",
        speed=3.0,
        perception_radius=1.0,
        wind=(0.0, 0.0, 0.0),
        avoidance="separating",
        planning=True,
    )
    scenario = scenario_from_dict(with_world(data, mission), data["name"])
    return scenario.model_dump(mode="json")
