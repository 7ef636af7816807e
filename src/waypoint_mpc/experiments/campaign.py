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

The missions fly on the sweep engine (``experiments/sweeps``), the one worker stack: each
is a planned run whose world the worker draws into the campaign's template
(``sweeps.worlds``, where a random world becomes scenario data), with its own draws as
overrides; a local Dask cluster flies them, or this process for one worker.
"""

from __future__ import annotations

import csv
import math
from collections.abc import Callable, Sequence
from dataclasses import asdict, dataclass, fields
from pathlib import Path
from typing import Any

import numpy as np

from waypoint_mpc.errors import ConfigError
from waypoint_mpc.evaluation.runs import RunOutcome
from waypoint_mpc.experiments.sweeps.engine import fly_runs
from waypoint_mpc.experiments.sweeps.executors import (
    Executor,
    SerialExecutor,
    default_workers,
    open_executor,
)
from waypoint_mpc.experiments.sweeps.plan import PlannedRun, Start, yaml_value
from waypoint_mpc.experiments.sweeps.rows import ERROR_COLUMN
from waypoint_mpc.experiments.sweeps.tasks import RunResult
from waypoint_mpc.experiments.sweeps.worlds import mission_template, with_world
from waypoint_mpc.scenarios.loading import scenario_from_dict
from waypoint_mpc.scenarios.schema import Scenario
from waypoint_mpc.world.random_worlds import LegClass, RandomMission

TABLE_A_THRUST: dict[str, Any] = {"min": [-1.0, -1.0, 2.0], "max": [1.0, 1.0, 19.81]}
"""The study's thrust box (Table A), pinned in every campaign mission: campaigns compare
guidance laws with the study's controller, whatever ``controller.thrust``'s default."""


def _campaign_template(**fields: Any) -> dict[str, Any]:
    """``mission_template`` with the study's thrust box pinned."""
    data = mission_template(**fields)
    data["controller"]["thrust"] = TABLE_A_THRUST
    return data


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


MissionKey = tuple[LegClass, str, int]
"""(leg class, plant, seed) of one mission."""

CampaignProgress = Callable[[int, int], None]
"""``progress(done, total)`` after each batch of missions."""

ERROR_CHARS = 300
"""A mission's ``error`` keeps this many characters of the reason."""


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
    """The scenario that flies ``mission`` (obstacles in H-form, exactly as drawn): what
    each worker of :func:`fly_campaign` builds, here in one piece."""
    data = _campaign_template(
        name=f"random-{mission.leg_class}-{mission.seed}",
        plant=plant,
        speed=speed,
        perception_radius=perception_radius,
        wind=wind,
        avoidance=avoidance,
        planning=planning,
    )
    return scenario_from_dict(with_world(data, mission), data["name"])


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


PART = "campaign"
"""The one part of a campaign's runs (the key of its :class:`Start`)."""


@dataclass(frozen=True, slots=True)
class CampaignPlan:
    """A campaign's missions as runs of the sweep engine: one :class:`PlannedRun` per
    (leg class, plant, seed) in that order, each drawing its world
    (``random_world(seed, leg_class=...)``) into the campaign's template, its own draws
    (``v``, ``beta``, wind) and plant as overrides."""

    runs: tuple[PlannedRun, ...]
    starts: dict[str, Start]
    draws: tuple[tuple[float, float, tuple[float, float, float]], ...]
    """``v``, ``beta`` and the wind of each run, by its index."""


def plan_campaign(settings: CampaignSettings, keys: Sequence[MissionKey]) -> CampaignPlan:
    """The runs that fly the missions ``keys`` of ``settings``."""
    template = _campaign_template(
        name="random",
        plant="quadrotor",
        speed=3.0,
        perception_radius=1.0,
        wind=(0.0, 0.0, 0.0),
        avoidance=settings.avoidance,
        planning=settings.planning,
    )
    runs: list[PlannedRun] = []
    draws = []
    for index, (leg_class, plant, seed) in enumerate(keys):
        speed, beta, wind = _draws(settings, seed)
        overrides = (
            f"name={yaml_value(f'random-{leg_class}-{seed}')}",
            f"plant={yaml_value(plant)}",
            f"mission.speed={yaml_value(speed)}",
            f"controller.perception_radius={yaml_value(beta)}",
            f"disturbance.force={yaml_value(list(wind))}",
        )
        label = f"{leg_class}-{plant}-{seed}"
        runs.append(
            PlannedRun(index, label, PART, 0, seed, label, {}, overrides, {"leg_class": leg_class})
        )
        draws.append((speed, beta, wind))
    start = Start(data=template, source="campaign", worlds=True)
    return CampaignPlan(tuple(runs), {PART: start}, tuple(draws))


def mission_figures(outcome: RunOutcome, run_dir: Path | None) -> dict[str, Any]:
    """What a mission's row takes from its flight, computed on the worker (the sweep
    engine's ``collect``)."""
    s = outcome.summary
    return {
        "verdict": s.verdict.value,
        "passed": s.passed,
        "collided": s.collided,
        "waypoints_reached": s.waypoints_reached,
        "stalled": s.stall is not None,
        "left_environment": s.max_environment_excursion_m > 1e-3,
        "max_environment_excursion_m": s.max_environment_excursion_m,
        "max_penetration_m": s.max_penetration_m,
        "min_clearance_m": s.min_clearance_m,
        "max_speed_mps": s.max_speed_mps,
        "softened_steps": s.softened_steps,
        "fallback_steps": s.fallback_steps,
        "via_points": outcome.plan.via_points,
        "planning_time_s": outcome.plan.planning_time_s,
    }


def _mission_row(
    key: MissionKey, draws: tuple[float, float, tuple[float, float, float]], result: RunResult
) -> MissionRow:
    """Mission ``key``'s row from its run's result (a flight's figures, or its error)."""
    leg_class, plant, seed = key
    speed, beta, wind = draws
    row = result.row
    common: dict[str, Any] = {
        "leg_class": leg_class,
        "plant": plant,
        "seed": seed,
        "obstacles": row["world.obstacles"],
        "waypoints": row["world.waypoints"],
        "crossing_legs": row["world.crossing_legs"],
        "speed_mps": speed,
        "perception_radius_m": beta,
        "wind_n": float(np.hypot(wind[0], wind[1])),
    }
    error = row.get(ERROR_COLUMN)
    if error is not None:  # the planner found no route, or the mission was refused
        return MissionRow(
            **common,
            verdict="no-route" if row["verdict"] == "no-route" else "refused",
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
            error=str(error).partition(": ")[2][:ERROR_CHARS],  # "Type: message"
        )
    figures = dict(result.payload)
    max_speed = figures.pop("max_speed_mps")
    return MissionRow(**common, **figures, max_speed_ratio=max_speed / speed, error="")


def _fly(
    settings: CampaignSettings,
    keys: Sequence[MissionKey],
    executor: Executor,
    progress: CampaignProgress | None = None,
) -> list[MissionRow]:
    plan = plan_campaign(settings, keys)
    rows: dict[int, MissionRow] = {}
    for results in fly_runs(executor, plan.runs, plan.starts, collect=mission_figures):
        for result in results:
            rows[result.index] = _mission_row(keys[result.index], plan.draws[result.index], result)
        if progress is not None:
            progress(len(rows), len(keys))
    return [rows[i] for i in range(len(keys))]


def fly_mission(
    settings: CampaignSettings, leg_class: LegClass, plant: str, seed: int
) -> MissionRow:
    """Draw mission ``seed`` of ``leg_class``, fly it on ``plant`` (in this process) and
    judge it."""
    return _fly(settings, [(leg_class, plant, seed)], SerialExecutor())[0]


def fly_campaign(
    settings: CampaignSettings,
    workers: int | None = None,
    progress: CampaignProgress | None = None,
) -> list[MissionRow]:
    """Fly ``settings.missions`` missions of each leg class on each plant on the sweep
    engine: a local Dask cluster of ``workers`` processes (default one per core, at most
    one per mission), or this process for one. Rows come back in a fixed order (class,
    plant, seed), whatever the scheduling."""
    keys: list[MissionKey] = [
        (leg_class, plant, settings.base_seed + i)
        for leg_class in settings.leg_classes
        for plant in settings.plants
        for i in range(settings.missions)
    ]
    if workers is not None and workers < 1:
        raise ConfigError("--workers", workers, "must be at least 1")
    count = max(1, min(workers or default_workers(), len(keys)))
    with open_executor(workers=count, serial_if_one=True) as executor:
        return _fly(settings, keys, executor, progress)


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
