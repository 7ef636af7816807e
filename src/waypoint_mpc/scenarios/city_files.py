"""A synthetic city as the files a user runs: a scenario file (``city.yaml``) beside an NPZ
obstacles file (``city-obstacles.npz``, docs/scenarios.md §4) that it names.

The city itself is :func:`waypoint_mpc.world.city_worlds.city_world`; this module only
writes it down, so that ``waypoint-mpc check``, ``plan`` and ``run`` read it the way they
read any large world::

    from pathlib import Path
    from waypoint_mpc.scenarios.city_files import write_city_scenario
    from waypoint_mpc.world.city_worlds import city_world

    write_city_scenario(Path("."), city_world(5000, 500, seed=1))  # ./city.yaml
"""

from __future__ import annotations

from pathlib import Path

from waypoint_mpc.guidance.avoidance import AvoidanceMode
from waypoint_mpc.scenarios.obstacle_files import save_obstacles_npz
from waypoint_mpc.world.city_worlds import CityWorld

SCENARIO_FILE = "city.yaml"
OBSTACLES_FILE = "city-obstacles.npz"


def city_scenario_text(
    city: CityWorld,
    *,
    name: str = "city",
    avoidance: AvoidanceMode = AvoidanceMode.SEPARATING,
    speed: float = 3.0,
    clearance: float = 1.13,
    obstacles_file: str | None = OBSTACLES_FILE,
) -> str:
    """The scenario of ``city`` flown on the point mass: its mission at ``speed`` [m/s]
    (detection radius 1 m, perception radius 2 m), its flight volume, the planner's
    ``clearance`` [m] (1.13 m is the default at 3 m/s), a 3000 s time limit, and
    ``obstacles_file`` (None: no obstacles; a relative path is relative to the scenario
    file's folder)."""
    waypoints = ", ".join(f"[{x:g}, {y:g}, {z:g}]" for x, y, z in city.waypoints)
    top = ", ".join(f"{x:g}" for x in city.environment.upper)
    lines = [
        f"name: {name}",
        "plant: point-mass",
        f"controller: {{avoidance: {avoidance.value}, perception_radius: 2.0}}",
        f"mission: {{speed: {speed:g}, detection_radius: 1.0, waypoints: [{waypoints}]}}",
        f"environment: {{min: [0, 0, 0], max: [{top}]}}",
        f"planning: {{clearance: {clearance:g}}}",
        "simulation: {max_time: 3000}",
    ]
    if obstacles_file is not None:
        lines.append(f"obstacles_file: {obstacles_file}")
    return "\n".join(lines) + "\n"


def write_city_scenario(folder: Path, city: CityWorld, *, name: str = "city") -> Path:
    """``city`` written into ``folder`` as :data:`SCENARIO_FILE` beside
    :data:`OBSTACLES_FILE` (both replaced if there); the scenario file's path."""
    save_obstacles_npz(folder / OBSTACLES_FILE, city.obstacles)
    path = folder / SCENARIO_FILE
    path.write_text(city_scenario_text(city, name=name))
    return path
