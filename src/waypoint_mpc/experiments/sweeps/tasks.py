"""What a worker does: fly a batch of planned runs and hand back one row per run.

A worker gets a :class:`Batch` (its runs, where each part's runs start, what to write) and
returns one :class:`RunResult` per run: the run's row (rows.py) and, when the caller asked
for one, a payload computed from the flight in the worker (the study's figures need the
dense path, which never goes into a row). A run that raises becomes an error row and the
batch goes on, unless ``catch`` is false (the study's reproduction: any error stops it).
"""

from __future__ import annotations

from collections.abc import Callable, Mapping
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from waypoint_mpc.evaluation.runs import RunOutcome, run_scenario
from waypoint_mpc.experiments.sweeps.plan import PlannedRun, Start
from waypoint_mpc.experiments.sweeps.rows import error_row, identity, result_row
from waypoint_mpc.experiments.sweeps.worlds import draw_world, with_world, with_world_seeds
from waypoint_mpc.reports.run_folder import write_outputs
from waypoint_mpc.scenarios.loading import apply_override, scenario_from_dict
from waypoint_mpc.world.random_worlds import RandomMission

Collect = Callable[[RunOutcome, Path | None], Any]
"""``collect(outcome, run_dir)``: a payload computed in the worker from a flown run
(``run_dir`` is its results folder, or None); a module-level function, so it pickles."""


@dataclass(frozen=True, slots=True)
class Batch:
    """Runs a worker flies in one task.

    Attributes:
        label: the batch's name (``batch-<index of its first run>``).
        runs: its runs, in plan order.
        starts: where each of their parts starts, by part name.
        runs_dir: write each run's results folder to ``runs_dir/RUN`` (write_outputs), or not.
        html: with ``runs_dir``, also write ``run.html``.
        collect: see :data:`Collect`; None: no payload.
        catch: record a run that raises as an error row (True) or let it raise (False).
    """

    label: str
    runs: tuple[PlannedRun, ...]
    starts: Mapping[str, Start]
    runs_dir: str | None = None
    html: bool = False
    collect: Collect | None = None
    catch: bool = True


@dataclass(frozen=True, slots=True)
class RunResult:
    """A run's row, its plan ``index`` and the payload of ``Batch.collect`` (or None)."""

    index: int
    row: dict[str, Any]
    payload: Any = None


def scenario_data(run: PlannedRun, start: Start) -> tuple[dict[str, Any], RandomMission | None]:
    """``run``'s scenario data (its world, then its overrides) and its world, if any. A
    ``wind`` or ``sensors`` section without a seed takes the world's after the overrides,
    which may be what made it (docs/wind.md §4, docs/sweeps.md §2)."""
    data = start.data
    mission = None
    if start.worlds and run.worlds is not None:
        mission = draw_world(run.seed, run.worlds)
        data = with_world(data, mission)
    for assignment in run.overrides:
        data = apply_override(data, assignment)
    if mission is not None:
        data = with_world_seeds(data, mission.seed)
    return data, mission


def fly(run: PlannedRun, start: Start, batch: Batch) -> RunResult:
    """Build ``run``'s scenario (world, overrides), fly it, write and collect what was asked."""
    head = identity(run.run, run.part, run.repeat, run.seed, run.fingerprint, run.params)
    try:
        data, mission = scenario_data(run, start)
        if mission is not None:
            head["world.obstacles"] = len(mission.obstacles)
            head["world.waypoints"] = len(mission.waypoints)
            head["world.crossing_legs"] = len(mission.crossing_legs)
        # Schema only: run_scenario builds (and so checks) every object it flies.
        scenario = scenario_from_dict(data, start.source, build=False)
        if scenario.vehicles is not None:  # a fleet: docs/fleet.md
            return _fly_fleet(run, head, data, start, batch)
        outcome = run_scenario(scenario)
    except Exception as exc:
        if not batch.catch:
            raise
        return RunResult(run.index, error_row(head, exc))
    row = result_row(head, outcome.summary.to_dict(), outcome.wall_time_s)
    run_dir = None
    if batch.runs_dir is not None:
        run_dir = Path(batch.runs_dir) / run.run
        write_outputs(outcome, run_dir, overwrite=True, html=batch.html)
    payload = batch.collect(outcome, run_dir) if batch.collect is not None else None
    return RunResult(run.index, row, payload)


def fleet_row_summary(summary: Mapping[str, Any]) -> dict[str, Any]:
    """A fleet's ``summary.json`` as a sweep row's summary: ``passed``, ``verdict``
    (``complete`` or ``fleet-failed``), ``collided`` (vehicles closer than the separation)
    and the ``fleet.*`` figures; the per-vehicle list and the collision list stay out."""
    fleet = {
        k: v for k, v in summary["fleet"].items() if k not in ("collisions", "completion_times_s")
    }
    fleet["n_collisions"] = len(summary["fleet"]["collisions"])
    return {
        "passed": summary["passed"],
        "verdict": "complete" if summary["passed"] else "fleet-failed",
        "collided": not summary["fleet"]["collision_free"],
        "fleet": fleet,
    }


def _fly_fleet(
    run: PlannedRun, head: dict[str, Any], data: dict[str, Any], start: Start, batch: Batch
) -> RunResult:
    """A fleet run's row (``fleet_row_summary``); its folder with ``runs_dir``."""
    from waypoint_mpc.evaluation.fleet_runs import run_fleet_scenario
    from waypoint_mpc.reports.fleet_folder import write_fleet_outputs

    try:
        outcome = run_fleet_scenario(scenario_from_dict(data, start.source))
    except Exception as exc:
        if not batch.catch:
            raise
        return RunResult(run.index, error_row(head, exc))
    row = result_row(head, fleet_row_summary(outcome.summary()), outcome.wall_time_s)
    if batch.runs_dir is not None:
        write_fleet_outputs(
            outcome, Path(batch.runs_dir) / run.run, overwrite=True, html=batch.html
        )
    return RunResult(run.index, row)


def run_batch(batch: Batch) -> list[RunResult]:
    """Fly every run of ``batch`` in order (the function each task runs on a worker)."""
    return [fly(run, batch.starts[run.part], batch) for run in batch.runs]
