"""The study reproduced: its run list, the runs flown in parallel, the
results table, and ``REPORT.md`` that puts the figures and the table together.

``reproduce(out_dir)`` flies every run of the study's sweep spec (``specs/study.yaml``;
family A: sequences A1 and A2 x speeds x perception radii, 24 runs; scenario B with avoidance
off and on, 2 runs) with the sweep engine (``experiments.sweeps``): one run per task on a
local Dask cluster (or in this process for one worker), each run flown with
:func:`run_scenario` and written with :func:`write_outputs` into ``out_dir/runs/NAME/`` by its
worker. A worker hands back only what a :class:`RunRecord` holds (``summary.json`` as
written, the dense path and the commands, a few hundred kB), never the whole
``RunOutcome``. The figures are drawn on the same workers. Then the parent writes::

    out_dir/REPORT.md          parameters, figures, table, definitions
    out_dir/results.md|csv     one row per run (see ResultRow)
    out_dir/figures/*.png|svg  the study's figures (see study_figures)
    out_dir/runs/NAME/         each run's results, as ``waypoint-mpc run`` writes them

Everything is written to a staging folder beside ``out_dir`` and moved into place at the
end, so a failed reproduction leaves nothing behind.
"""

from __future__ import annotations

import csv
import datetime
import json
import time
from collections.abc import Sequence
from dataclasses import dataclass, fields
from pathlib import Path
from typing import Any, Protocol

import numpy as np
from numpy.typing import NDArray

from waypoint_mpc.errors import ConfigError
from waypoint_mpc.evaluation.runs import RunOutcome
from waypoint_mpc.experiments import study_figures
from waypoint_mpc.experiments.study_runs import (
    Family,
    RunRecord,
    StudyRun,
    planned_run,
    study_plan,
    study_runs,
)
from waypoint_mpc.experiments.sweeps.engine import fly_runs
from waypoint_mpc.experiments.sweeps.executors import Executor, default_workers, open_executor
from waypoint_mpc.reports.run_folder import RESULT_FILES, package_version, staged_results
from waypoint_mpc.scenarios.schema import Scenario
from waypoint_mpc.scenarios.sections import PlantKind

FloatArray = NDArray[np.float64]

# --- the results table -------------------------------------------------------------------


@dataclass(frozen=True, slots=True)
class ResultRow:
    """One row of the results table, from a run's ``summary.json`` only.

    ``mean_speed_mps`` is the summary's run-level mean speed: the path length flown over the
    legs completed divided by their total duration (``analysis.summarize``); for a run that
    reached every waypoint it is the path length from ``w_1`` to ``w_q`` over the mission
    time. Take-off from rest and the slow-down at each waypoint count, so it sits below
    ``v`` even for a perfect tracker.
    ``speed_ratio`` is ``mean_speed_mps / v``. Saturation times [s] count controller
    periods with the command within 1e-6 m/s^2 of a bound of the acceleration box.
    """

    run: str
    family: str
    speed_mps: float
    perception_radius_m: float
    exit_status: str
    collided: bool
    time_inside_s: float
    max_penetration_m: float
    min_clearance_m: float | None
    waypoints_reached: int
    waypoints_total: int
    mission_time_s: float | None
    mean_speed_mps: float | None
    speed_ratio: float | None
    saturated_x_s: float
    saturated_y_s: float
    saturated_z_s: float
    softened_steps: int
    fallback_steps: int
    verdict: str

    @classmethod
    def from_summary(cls, run: StudyRun, summary: dict[str, Any]) -> ResultRow:
        mean = summary["mean_speed_mps"]
        speed = float(summary["reference_speed_mps"])
        saturated = {axis["axis"]: float(axis["saturated_time_s"]) for axis in summary["axes"]}
        return cls(
            run=run.name,
            family=run.family.value,
            speed_mps=speed,
            perception_radius_m=run.perception_radius,
            exit_status=summary["exit_status"],
            collided=bool(summary["collided"]),
            time_inside_s=float(summary["time_inside_s"]),
            max_penetration_m=float(summary["max_penetration_m"]),
            min_clearance_m=summary["min_clearance_m"],
            waypoints_reached=int(summary["waypoints_reached"]),
            waypoints_total=int(summary["waypoints_total"]),
            mission_time_s=summary["mission_time_s"],
            mean_speed_mps=mean,
            speed_ratio=summary["mean_speed_ratio"],
            saturated_x_s=saturated["x"],
            saturated_y_s=saturated["y"],
            saturated_z_s=saturated["z"],
            softened_steps=int(summary["softened_steps"]),
            fallback_steps=int(summary["fallback_steps"]),
            verdict=summary["verdict"],
        )


CSV_COLUMNS = tuple(f.name for f in fields(ResultRow))
"""Header of ``results.csv``: the :class:`ResultRow` field names, units in the suffixes."""


def _csv_value(value: object) -> str:
    """Booleans ``true``/``false``, missing values empty, floats to full precision."""
    if value is None:
        return ""
    if isinstance(value, bool):
        return "true" if value else "false"
    return repr(value) if isinstance(value, float) else str(value)


def write_results_csv(rows: Sequence[ResultRow], path: Path) -> Path:
    with path.open("w", newline="") as fh:
        writer = csv.writer(fh)
        writer.writerow(CSV_COLUMNS)
        for row in rows:
            writer.writerow([_csv_value(getattr(row, name)) for name in CSV_COLUMNS])
    return path


def _fixed(value: float | None, digits: int) -> str:
    return "\N{EN DASH}" if value is None else f"{value:.{digits}f}"


def results_markdown(rows: Sequence[ResultRow]) -> str:
    """The results table as Markdown (rounded; ``results.csv`` has full precision)."""
    header = (
        "| run | v [m/s] | β [m] | exit | collided | time inside [s] | deepest [m] "
        "| min clearance [m] | waypoints | mission time [s] | mean speed [m/s] (÷ v) "
        "| saturated x / y / z [s] | softened steps | verdict |"
    )
    lines = [header, "|" + "---|" * header.count(" | ") + "---|"]
    for r in rows:
        mean = (
            "\N{EN DASH}"
            if r.mean_speed_mps is None
            else f"{r.mean_speed_mps:.2f} ({r.speed_ratio:.2f})"
        )
        lines.append(
            "| "
            + " | ".join(
                [
                    f"`{r.run}`",
                    f"{r.speed_mps:g}",
                    f"{r.perception_radius_m:g}" + (" (off)" if r.perception_radius_m == 0 else ""),
                    r.exit_status,
                    "**yes**" if r.collided else "no",
                    _fixed(r.time_inside_s, 2),
                    _fixed(r.max_penetration_m, 3),
                    _fixed(r.min_clearance_m, 3),
                    f"{r.waypoints_reached}/{r.waypoints_total}",
                    _fixed(r.mission_time_s, 1),
                    mean,
                    f"{r.saturated_x_s:.1f} / {r.saturated_y_s:.1f} / {r.saturated_z_s:.1f}",
                    str(r.softened_steps),
                    r.verdict if r.verdict == "complete" else f"**{r.verdict}**",
                ]
            )
            + " |"
        )
    return "\n".join(lines) + "\n"


# --- the results directory ---------------------------------------------------------------

STUDY_ENTRIES = frozenset({"REPORT.md", "results.md", "results.csv", "figures", "runs"})
"""What :func:`reproduce` writes at the top of its directory."""


def _foreign_entries(out_dir: Path) -> list[str]:
    """Entries of ``out_dir`` that an earlier reproduction did not write (relative paths)."""
    foreign = []
    for entry in sorted(out_dir.iterdir()):
        if (
            entry.name not in STUDY_ENTRIES
            or entry.is_symlink()
            or (entry.name in ("figures", "runs") and not entry.is_dir())
        ):
            foreign.append(entry.name)
        elif entry.name == "figures":
            foreign += [
                f"figures/{p.name}"
                for p in sorted(entry.iterdir())
                if p.suffix not in (".png", ".svg") or not p.is_file()
            ]
        elif entry.name == "runs":
            for run_dir in sorted(entry.iterdir()):
                if not run_dir.is_dir() or run_dir.is_symlink():
                    foreign.append(f"runs/{run_dir.name}")
                    continue
                foreign += [
                    f"runs/{run_dir.name}/{p.name}"
                    for p in sorted(run_dir.iterdir())
                    if p.name not in RESULT_FILES
                ]
        elif not entry.is_file():
            foreign.append(entry.name)
    return foreign


def check_study_dir(out_dir: Path, overwrite: bool = False) -> None:
    """Refuse an ``out_dir`` that would lose data, as :func:`runner.check_out_dir` does for a
    run: one that already holds anything (unless ``overwrite``), and, even with
    ``overwrite``, a file or a folder holding anything an earlier reproduction did not write."""
    out_dir = Path(out_dir)
    if not out_dir.exists() and not out_dir.is_symlink():
        return
    if not out_dir.is_dir():
        raise ConfigError("--out", str(out_dir), "is a file, not a results directory")
    if not any(out_dir.iterdir()):
        return
    if not overwrite:
        raise ConfigError(
            "--out",
            str(out_dir),
            "already holds results; choose a new directory or pass --overwrite",
        )
    foreign = _foreign_entries(out_dir)
    if foreign or out_dir.is_symlink():
        shown = ", ".join(foreign[:5]) + (", ..." if len(foreign) > 5 else "")
        raise ConfigError(
            "--out",
            str(out_dir),
            f"holds files that are not an earlier reproduction's results ({shown or 'a link'}); "
            "--overwrite only replaces an earlier reproduction: choose a new directory",
        )


# --- progress ------------------------------------------------------------------------------


class StudyProgress(Protocol):
    """Receives progress: ``begin`` once per phase, ``advance`` once per item done."""

    def begin(self, phase: str, total: int) -> None: ...

    def advance(self, phase: str, item: str) -> None: ...


class RichProgress:
    """A rich progress bar per phase (flying the runs, drawing the figures)."""

    def __init__(self, console: Any | None = None) -> None:
        from rich.progress import (
            BarColumn,
            MofNCompleteColumn,
            Progress,
            TextColumn,
            TimeElapsedColumn,
        )

        self._bar = Progress(
            TextColumn("{task.description:<8}"),
            BarColumn(),
            MofNCompleteColumn(),
            TimeElapsedColumn(),
            TextColumn("{task.fields[item]}"),
            console=console,
        )
        self._tasks: dict[str, Any] = {}

    def __enter__(self) -> RichProgress:
        return self

    def __exit__(self, *exc: object) -> None:
        if self._tasks:
            self._bar.stop()

    def begin(self, phase: str, total: int) -> None:
        # The bar (and its refresh thread) starts with the first phase, after the workers
        # have been forked.
        if not self._tasks:
            self._bar.start()
        self._tasks[phase] = self._bar.add_task(phase, total=total, item="")

    def advance(self, phase: str, item: str) -> None:
        self._bar.update(self._tasks[phase], advance=1, item=item)


# --- flying the runs -----------------------------------------------------------------------


def _collect(outcome: RunOutcome, run_dir: Path | None) -> dict[str, Any]:
    """Worker: after the run's results are written, what its :class:`RunRecord` holds."""
    assert run_dir is not None
    result = outcome.result
    return {
        "summary": json.loads((run_dir / "summary.json").read_text()),
        "path_positions": np.array(result.path_positions),
        "command_times": np.array(result.times[:-1]),
        "accelerations": np.array(result.accelerations),
        "acceleration_lower": np.array(outcome.acceleration_box.lower),
        "acceleration_upper": np.array(outcome.acceleration_box.upper),
        "waypoints": np.array(outcome.mission.waypoints),
        "obstacles": tuple(outcome.obstacles),
    }


# --- the study -----------------------------------------------------------------------------


@dataclass(frozen=True, slots=True)
class StudyReport:
    """A finished reproduction: where it is, its runs (in study order), its table rows and
    figure files (relative to ``out_dir``), and how long it took [s]."""

    out_dir: Path
    records: tuple[RunRecord, ...]
    rows: tuple[ResultRow, ...]
    figures: tuple[Path, ...]
    wall_time_s: float
    workers: int
    html: bool = False


def reproduce(
    out_dir: Path,
    plant: PlantKind | None = None,
    runs: Sequence[StudyRun] | None = None,
    overwrite: bool = False,
    workers: int | None = None,
    html: bool = False,
    progress: StudyProgress | None = None,
) -> StudyReport:
    """Fly the study's runs and write their results, figures, table and ``REPORT.md``.

    Args:
        out_dir: results directory; refused if it already holds anything, unless
            ``overwrite`` and it holds an earlier reproduction only (:func:`check_study_dir`).
        plant: fly every run on this plant; ``None`` keeps each scenario's own (quadrotor).
        runs: the runs to fly (default :func:`study_runs`, all 26); names must be unique.
        workers: worker processes of the local Dask cluster; default one per core, at most
            one per run; 1 flies the runs in this process.
        html: also write each run's interactive ``run.html`` (``write_outputs(html=True)``;
            needs the ``html`` extra, checked before anything flies).
        progress: receives progress (e.g. :class:`RichProgress`).
    """
    started = time.perf_counter()
    out_dir = Path(out_dir)
    selected = tuple(study_runs() if runs is None else runs)
    if not selected:
        raise ConfigError("runs", [], "give at least one run (see study_runs())")
    names = [r.name for r in selected]
    duplicates = sorted({n for n in names if names.count(n) > 1})
    if duplicates:
        raise ConfigError("runs", duplicates, "run names must be unique")
    if workers is not None and workers < 1:
        raise ConfigError("--workers", workers, "must be at least 1")
    n_workers = max(1, min(workers if workers is not None else default_workers(), len(selected)))
    if html:
        from waypoint_mpc.reports.interactive import require_plotly

        require_plotly()  # a missing extra is refused before anything flies
    check_study_dir(out_dir, overwrite)
    planned = [planned_run(run, i, plant) for i, run in enumerate(selected)]
    with staged_results(out_dir) as staging:
        (staging / "runs").mkdir()
        # Closed before a failure removes the folder the workers write in.
        with open_executor(workers=n_workers, serial_if_one=True) as executor:
            # While the workers start: load every scenario before anything flies, so a
            # bad one fails fast (and the staging folder goes: nothing is written).
            scenarios = [run.load(plant) for run in selected]
            if progress is not None:
                progress.begin("runs", len(planned))
            by_index: dict[int, RunRecord] = {}
            for results in fly_runs(
                executor,
                planned,
                study_plan().starts,
                size=1,
                runs_dir=staging / "runs",
                html=html,
                collect=_collect,
                catch=False,  # a run that raises stops the reproduction
            ):
                for result in results:
                    by_index[result.index] = RunRecord(run=selected[result.index], **result.payload)
                    if progress is not None:
                        progress.advance("runs", selected[result.index].name)
            records = tuple(by_index[i] for i in range(len(selected)))
            rows = tuple(ResultRow.from_summary(r.run, r.summary) for r in records)
            write_results_csv(rows, staging / "results.csv")
            (staging / "results.md").write_text(results_markdown(rows))
            figures = _write_figures(records, staging / "figures", executor, progress)
        report = StudyReport(
            out_dir=out_dir,
            records=records,
            rows=rows,
            figures=tuple(f.relative_to(staging) for f in figures),
            wall_time_s=time.perf_counter() - started,
            workers=n_workers,
            html=html,
        )
        (staging / "REPORT.md").write_text(
            study_report_markdown(
                report, {run.family: s for run, s in zip(selected, scenarios, strict=True)}
            )
        )
    return report


def _write_figures(
    records: Sequence[RunRecord],
    folder: Path,
    executor: Executor,
    progress: StudyProgress | None,
) -> list[Path]:
    """The study's figures, drawn in parallel (one figure per task)."""
    folder.mkdir()
    tasks = study_figures.figure_tasks(records, folder)
    if progress is not None:
        progress.begin("figures", len(tasks))
    written: list[Path] = []
    for name, paths in executor.submit(tasks):
        written += paths
        if progress is not None:
            progress.advance("figures", name)
    order = {label: i for i, (label, _, _) in enumerate(tasks)}
    return sorted(written, key=lambda p: (order.get(p.stem, len(order)), p.suffix))


# --- REPORT.md -----------------------------------------------------------------------------


def _vec(values: Sequence[float] | NDArray[np.float64]) -> str:
    return "[" + ", ".join(f"{float(v):g}" for v in values) + "]"


def _parameter_table(scenario: Scenario, family_runs: Sequence[StudyRun]) -> list[str]:
    c, m, s = scenario.controller, scenario.mission, scenario.simulation
    config = scenario.build_controller_config()
    box = config.acceleration_box
    thrust = config.thrust
    speeds = sorted({r.speed for r in family_runs})
    radii = sorted({r.perception_radius for r in family_runs})
    rows = [
        ("plant", scenario.plant.value),
        ("vehicle mass m [kg]", f"{scenario.vehicle.resolved_mass:g}"),
        ("prediction / control horizon N / M", f"{c.horizon} / {c.control_horizon}"),
        ("sampling period T [s]", f"{c.period:g}"),
        ("control weight \N{GREEK SMALL LETTER RHO}", f"{c.control_weight:g}"),
        ("reference speed v [m/s]", ", ".join(f"{v:g}" for v in speeds)),
        ("perception radius β [m] (0 = avoidance off)", ", ".join(f"{b:g}" for b in radii)),
        ("waypoint detection radius λ [m]", f"{m.detection_radius:g}"),
        (
            "r_min / r_max [m]",
            f"{_vec(scenario.environment.min)} / {_vec(scenario.environment.max)}",
        ),
        ("F_min / F_max [N]", f"{_vec(thrust.lower)} / {_vec(thrust.upper)}"),
        ("u_min / u_max [m/s²] (gravity included)", f"{_vec(box.lower)} / {_vec(box.upper)}"),
        ("obstacle face margin [m]", f"{config.face_margin:.4g}"),
        ("slack penalty (softened steps)", f"{c.slack_penalty:g}"),
        ("disturbance force F_d [N]", _vec(scenario.disturbance.force)),
        ("heading ψ [deg]", f"{m.heading_deg:g}"),
        ("time limit [s]", "3x path length / v + 20" if s.max_time is None else f"{s.max_time:g}"),
        ("settle (time [s], speed [m/s])", f"{s.settle_time:g}, {s.settle_speed:g}"),
        ("dense path log rate [Hz]", f"{s.log_rate:g}"),
    ]
    if scenario.plant is PlantKind.QUADROTOR:
        rows += [
            (
                "quadrotor inner loop [Hz] / RK4 step [s]",
                f"{s.inner_rate:g} / {s.integration_step:g}",
            )
        ]
    for o in scenario.build_obstacles():
        if o.box_bounds is not None:
            rows.append(
                (
                    f"obstacle `{o.name}` [m]",
                    f"box {_vec(o.box_bounds[0])} to {_vec(o.box_bounds[1])}",
                )
            )
        else:
            rows.append((f"obstacle `{o.name}`", f"{o.n_faces} faces, {len(o.vertices)} vertices"))
    extra = sorted({o for r in family_runs for o in r.overrides})
    if extra:
        rows.append(("further overrides", ", ".join(f"`{o}`" for o in extra)))
    lines = ["| parameter | value |", "|---|---|"]
    lines += [f"| {k} | {v} |" for k, v in rows]
    return lines


def _waypoint_line(family: Family, scenario: Scenario) -> str:
    points = ", ".join(f"w{i + 1} {_vec(w)}" for i, w in enumerate(scenario.mission.waypoints))
    return f"Waypoints of {family.title} [m]: {points}."


def study_report_markdown(report: StudyReport, scenarios: dict[Family, Scenario]) -> str:
    """``REPORT.md``: provenance, parameters per family, figures, table and definitions."""
    records = report.records
    families = [f for f in Family if any(r.run.family is f for r in records)]
    plants = sorted({r.summary["plant"] for r in records})
    now = datetime.datetime.now(datetime.UTC).strftime("%Y-%m-%d %H:%M UTC")
    lines = [
        "# The study reproduced",
        "",
        f"- generated {now} by `waypoint-mpc reproduce`, waypoint-mpc {package_version()}",
        f"- plant: {', '.join(plants)}",
        f"- {len(records)} runs on {report.workers} worker process"
        + ("es" if report.workers > 1 else ""),
        f"- wall time {report.wall_time_s:.1f} s (flying, writing, figures; up to this report)",
        "- each run's full results (summary.json, timeseries.csv, path.csv, scenario.yaml, "
        f"run.png{', run.html' if report.html else ''}) are in `runs/NAME/`; the table is "
        "also in `results.csv` (full precision) and `results.md`",
        "",
        "## Parameters",
        "",
    ]
    a_families = [f for f in families if f is not Family.B]
    if a_families:
        first = a_families[0]
        a_runs = [r.run for r in records if r.run.family in a_families]
        lines += [
            "### Family A (single obstacle; " + ", ".join(f.title for f in a_families) + ")",
            "",
            *_parameter_table(scenarios[first], a_runs),
            "",
        ]
        lines += [_waypoint_line(f, scenarios[f]) for f in a_families]
        lines.append("")
    if Family.B in families:
        b_runs = [r.run for r in records if r.run.family is Family.B]
        lines += [
            "### Scenario B (roof inspection, three buildings)",
            "",
            *_parameter_table(scenarios[Family.B], b_runs),
            "",
            _waypoint_line(Family.B, scenarios[Family.B]),
            "",
        ]
    lines += ["## Figures", ""]
    for path in report.figures:
        if path.suffix != ".png":
            continue
        title, caption = study_figures.FIGURE_CAPTIONS[path.stem]
        svg = path.with_suffix(".svg")
        lines += [
            f"### {title}",
            "",
            f"![{title}]({path.as_posix()})",
            "",
            f"{caption} ([SVG]({svg.as_posix()}))",
            "",
        ]
    lines += [
        "## Results",
        "",
        results_markdown(report.rows),
        "Definitions:",
        "",
        "- **collided**, **time inside**, **deepest**: judged on the plant's dense path, "
        "segment by segment with exact clipping against each obstacle (time inside summed "
        "over obstacles; deepest = largest distance to the obstacle's boundary from inside).",
        "- **min clearance**: smallest distance from the dense path to any obstacle "
        "(0 once the path touches one).",
        "- **waypoints**: reached / total (the start w1 counts as reached).",
        "- **mission time**: time at which the last waypoint was reached.",
        "- **mean speed**: path length flown over the completed legs divided by their total "
        "duration (= path length w1 to wq over the mission time when all waypoints are "
        "reached); (÷ v) is its ratio to the reference speed. Take-off from rest and the "
        "slow-down at each waypoint are included, so it sits below v.",
        "- **saturated x / y / z**: controller time with the commanded acceleration on a bound "
        "of the acceleration box on that axis.",
        "- **softened steps**: controller steps whose hard QP was infeasible and was re-solved "
        "with slack on the position rows (the vehicle could not meet a face in time).",
        "- **verdict**: `complete` (every waypoint, no collision, inside the environment, no "
        "divergence), else the worst failure: `diverged`, `left-environment`, `collided` or "
        "`waypoints-missed`, as `waypoint-mpc run` judges a mission (exit code 3).",
        "",
    ]
    return "\n".join(lines)
