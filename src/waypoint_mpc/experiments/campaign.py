"""Random-mission campaigns: how often any mission through any world flies clean.

Each mission is a random world and waypoints from :func:`waypoint_mpc.world.random_worlds.
random_world` (seed ``base_seed + i``), flown with a reference speed ``v``, a perception
radius ``beta`` and a constant horizontal wind drawn per mission from the same seed:

- ``v`` uniform in ``speed`` (default 2..4 m/s), ``beta`` uniform in ``perception_radius``
  (default 1..3 m);
- the wind's heading uniform in ``[0, 2 pi)``, its magnitude uniform in ``[0, wind]`` [N]
  (default 0.3 N);
- the study's controller otherwise (N = M = 20, T = 0.1 s, rho = 20, lambda = 1 m, the
  thrust box of Table A), on the point mass or the quadrotor.

Every mission of a campaign is flown with the same ``avoidance`` mode and planning switch,
so two campaigns with the same seeds compare guidance laws on identical missions. The
result is one :class:`MissionRow` per mission and a table of rates per leg class and plant
(:func:`campaign_table`). ``waypoint-mpc campaign`` runs it from the command line.
"""

from __future__ import annotations

import csv
import math
import os
from collections.abc import Callable, Sequence
from dataclasses import asdict, dataclass, fields
from pathlib import Path
from typing import Any

import numpy as np

from waypoint_mpc.errors import ConfigError, WaypointMPCError
from waypoint_mpc.evaluation.runs import run_scenario
from waypoint_mpc.experiments.workers import WorkerPool
from waypoint_mpc.scenarios.loading import scenario_from_dict
from waypoint_mpc.scenarios.schema import Scenario
from waypoint_mpc.world.random_worlds import LegClass, RandomMission, random_world


@dataclass(frozen=True, slots=True)
class CampaignSettings:
    """What a campaign flies (see the module docstring for the distributions)."""

    missions: int = 500
    leg_classes: tuple[LegClass, ...] = ("clear", "crossing")
    plants: tuple[str, ...] = ("point-mass", "quadrotor")
    base_seed: int = 0
    speed: tuple[float, float] = (2.0, 4.0)
    perception_radius: tuple[float, float] = (1.0, 3.0)
    wind: float = 0.3
    avoidance: str = "separating"
    planning: bool = True

    def __post_init__(self) -> None:
        if self.missions < 1:
            raise ConfigError("--missions", self.missions, "must be at least 1")
        for name in ("speed", "perception_radius"):
            lo, hi = getattr(self, name)
            if not (math.isfinite(lo) and math.isfinite(hi) and 0.0 <= lo <= hi):
                raise ConfigError(name, (lo, hi), "must be finite bounds 0 <= lo <= hi")
        if not (math.isfinite(self.wind) and self.wind >= 0.0):
            raise ConfigError("wind", self.wind, "must be a finite force >= 0 [N]")


@dataclass(frozen=True, slots=True)
class MissionRow:
    """One flown mission: what it was and how it went (``verdict`` as ``run`` judges it,
    or ``no-route`` when the planner found none; ``error`` holds that reason)."""

    leg_class: str
    plant: str
    seed: int
    obstacles: int
    waypoints: int
    crossing_legs: int
    speed_mps: float
    perception_radius_m: float
    wind_n: float
    verdict: str
    passed: bool
    collided: bool
    waypoints_reached: int
    stalled: bool
    left_environment: bool
    max_environment_excursion_m: float
    max_penetration_m: float
    min_clearance_m: float | None
    max_speed_ratio: float
    softened_steps: int
    fallback_steps: int
    via_points: int
    planning_time_s: float
    error: str


def mission_scenario(
    mission: RandomMission,
    *,
    plant: str,
    speed: float,
    perception_radius: float,
    wind: tuple[float, float, float],
    avoidance: str,
    planning: bool,
) -> Scenario:
    """The scenario that flies ``mission`` (obstacles in H-form, exactly as drawn)."""
    data: dict[str, Any] = {
        "name": f"random-{mission.leg_class}-{mission.seed}",
        "plant": plant,
        "controller": {"perception_radius": perception_radius, "avoidance": avoidance},
        "planning": {"enabled": planning},
        "mission": {
            "waypoints": mission.waypoints.tolist(),
            "speed": speed,
            "detection_radius": 1.0,
        },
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
        "disturbance": {"force": list(wind)},
    }
    return scenario_from_dict(data, data["name"])


def _draws(
    settings: CampaignSettings, seed: int
) -> tuple[float, float, tuple[float, float, float]]:
    """``v``, ``beta`` and the wind force of mission ``seed`` (independent of the world)."""
    rng = np.random.default_rng([seed, 0x5EED])
    speed = float(rng.uniform(*settings.speed))
    beta = float(rng.uniform(*settings.perception_radius))
    heading = float(rng.uniform(0.0, 2.0 * math.pi))
    magnitude = float(rng.uniform(0.0, settings.wind))
    return speed, beta, (magnitude * math.cos(heading), magnitude * math.sin(heading), 0.0)


def fly_mission(
    settings: CampaignSettings, leg_class: LegClass, plant: str, seed: int
) -> MissionRow:
    """Draw mission ``seed`` of ``leg_class``, fly it on ``plant`` and judge it."""
    mission = random_world(seed, leg_class=leg_class)
    speed, beta, wind = _draws(settings, seed)
    common: dict[str, Any] = {
        "leg_class": leg_class,
        "plant": plant,
        "seed": seed,
        "obstacles": len(mission.obstacles),
        "waypoints": len(mission.waypoints),
        "crossing_legs": len(mission.crossing_legs),
        "speed_mps": speed,
        "perception_radius_m": beta,
        "wind_n": float(np.hypot(wind[0], wind[1])),
    }
    scenario = mission_scenario(
        mission,
        plant=plant,
        speed=speed,
        perception_radius=beta,
        wind=wind,
        avoidance=settings.avoidance,
        planning=settings.planning,
    )
    try:
        outcome = run_scenario(scenario)
    except WaypointMPCError as exc:  # the planner found no route (or the mission is refused)
        return MissionRow(
            **common,
            verdict="no-route" if type(exc).__name__ == "NoRouteError" else "refused",
            passed=False,
            collided=False,
            waypoints_reached=0,
            stalled=False,
            left_environment=False,
            max_environment_excursion_m=0.0,
            max_penetration_m=0.0,
            min_clearance_m=None,
            max_speed_ratio=0.0,
            softened_steps=0,
            fallback_steps=0,
            via_points=0,
            planning_time_s=0.0,
            error=str(exc)[:300],
        )
    s = outcome.summary
    plan = outcome.plan
    return MissionRow(
        **common,
        verdict=s.verdict.value,
        passed=s.passed,
        collided=s.collided,
        waypoints_reached=s.waypoints_reached,
        stalled=s.stall is not None,
        left_environment=s.max_environment_excursion_m > 1e-3,
        max_environment_excursion_m=s.max_environment_excursion_m,
        max_penetration_m=s.max_penetration_m,
        min_clearance_m=s.min_clearance_m,
        max_speed_ratio=s.max_speed_mps / speed,
        softened_steps=s.softened_steps,
        fallback_steps=s.fallback_steps,
        via_points=plan.via_points,
        planning_time_s=plan.planning_time_s,
        error="",
    )


CampaignProgress = Callable[[int, int], None]
"""``progress(done, total)`` after each mission."""


def fly_campaign(
    settings: CampaignSettings,
    workers: int | None = None,
    progress: CampaignProgress | None = None,
) -> list[MissionRow]:
    """Fly ``settings.missions`` missions of each leg class on each plant, in parallel.
    Rows come back in a fixed order (class, plant, seed), whatever the scheduling."""
    keys = [
        (leg_class, plant, settings.base_seed + i)
        for leg_class in settings.leg_classes
        for plant in settings.plants
        for i in range(settings.missions)
    ]
    if workers is not None and workers < 1:
        raise ConfigError("--workers", workers, "must be at least 1")
    count = max(1, min(workers or os.cpu_count() or 1, len(keys)))
    pool = WorkerPool(count)
    rows: dict[str, MissionRow] = {}
    try:
        tasks = [(f"{c}/{p}/{s}", fly_mission, (settings, c, p, s)) for c, p, s in keys]
        for label, row in pool.submit(tasks):
            rows[label] = row
            if progress is not None:
                progress(len(rows), len(keys))
    except BaseException:  # an interrupt or a failed mission: no worker stays behind
        pool.terminate()
        raise
    pool.close()
    return [rows[f"{c}/{p}/{s}"] for c, p, s in keys]


CSV_COLUMNS = tuple(f.name for f in fields(MissionRow))


def write_campaign_csv(rows: Sequence[MissionRow], path: Path) -> Path:
    with path.open("w", newline="") as fh:
        writer = csv.DictWriter(fh, fieldnames=CSV_COLUMNS)
        writer.writeheader()
        for row in rows:
            writer.writerow(asdict(row))
    return path


def campaign_table(rows: Sequence[MissionRow]) -> str:
    """Rates per leg class and plant, as Markdown: every waypoint without a collision
    (``passed``), collided, stalled, left the environment, no route; and the worst cases."""
    header = (
        "| legs | plant | missions | passed | collided | stalled | left environment "
        "| no route | deepest [m] | max speed / v |"
    )
    lines = [header, "|" + "---|" * header.count(" | ") + "---|"]
    groups: dict[tuple[str, str], list[MissionRow]] = {}
    for row in rows:
        groups.setdefault((row.leg_class, row.plant), []).append(row)
    for (leg_class, plant), group in groups.items():

        def rate(flag: Callable[[MissionRow], bool], group: list[MissionRow] = group) -> str:
            k = sum(1 for r in group if flag(r))
            return f"{k} ({100.0 * k / len(group):.1f} %)"

        lines.append(
            f"| {leg_class} | {plant} | {len(group)} | {rate(lambda r: r.passed)} "
            f"| {rate(lambda r: r.collided)} | {rate(lambda r: r.stalled)} "
            f"| {rate(lambda r: r.left_environment)} | {rate(lambda r: r.verdict == 'no-route')} "
            f"| {max(r.max_penetration_m for r in group):.3f} "
            f"| {max(r.max_speed_ratio for r in group):.2f} |"
        )
    return "\n".join(lines) + "\n"
