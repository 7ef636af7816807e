"""A run's results folder: ``summary.json``, the CSV logs, the scenario as run, ``run.png``
and, on request, ``run.html``, written through a staging folder so nothing is half-written."""

from __future__ import annotations

import contextlib
import csv
import json
import os
import secrets
import shutil
from collections.abc import Iterator
from importlib.metadata import PackageNotFoundError, version
from pathlib import Path
from typing import Any

from waypoint_mpc.errors import ConfigError
from waypoint_mpc.evaluation.runs import RunOutcome
from waypoint_mpc.simulation import SimulationResult


def package_version() -> str:
    try:
        return version("waypoint-mpc")
    except PackageNotFoundError:  # running from a source tree
        return "0+unknown"


def _write_csv(path: Path, columns: dict[str, Any]) -> None:
    names = list(columns)
    rows = zip(*(columns[n] for n in names), strict=True)
    with path.open("w", newline="") as fh:
        writer = csv.writer(fh)
        writer.writerow(names)
        for row in rows:
            writer.writerow(
                [
                    f"{v:.9g}" if isinstance(v, float) else v
                    for v in (x.item() if hasattr(x, "item") else x for x in row)
                ]
            )


def _path_columns(result: SimulationResult) -> dict[str, Any]:
    cols: dict[str, Any] = {"t_s": result.path_times}
    for i, axis in enumerate("xyz"):
        cols[f"{axis}_m"] = result.path_positions[:, i]
    for i, axis in enumerate("xyz"):
        cols[f"v{axis}_mps"] = result.path_velocities[:, i]
    return cols


RESULT_FILES = frozenset(
    {"summary.json", "timeseries.csv", "path.csv", "scenario.yaml", "run.png", "run.html"}
)
"""The files :func:`write_outputs` writes; ``overwrite`` replaces only a folder of these."""


def check_out_dir(out_dir: Path, overwrite: bool = False) -> None:
    """Refuse an ``out_dir`` that would lose data: one that already holds results (unless
    ``overwrite``), and, even with ``overwrite``, a file or a folder holding anything other
    than a run's results (``--overwrite`` must never delete unrelated files)."""
    out_dir = Path(out_dir)
    if not out_dir.exists() and not out_dir.is_symlink():
        return
    if not out_dir.is_dir():
        raise ConfigError("--out", str(out_dir), "is a file, not a results directory")
    entries = sorted(p.name for p in out_dir.iterdir())
    if not entries:
        return
    if not overwrite:
        raise ConfigError(
            "--out",
            str(out_dir),
            "already holds results; choose a new directory or pass --overwrite",
        )
    foreign = [name for name in entries if name not in RESULT_FILES]
    if foreign or out_dir.is_symlink():
        raise ConfigError(
            "--out",
            str(out_dir),
            f"holds files that are not a run's results ({', '.join(foreign) or 'a link'}); "
            "--overwrite only replaces an earlier run's results: choose a new directory",
        )


def default_run_directory(name: str, root: Path = Path("runs")) -> Path:
    """``runs/NAME``, or ``runs/NAME-2``, ``-3``... so that no earlier run is touched."""
    candidate = root / name
    n = 2
    while candidate.exists():
        candidate = root / f"{name}-{n}"
        n += 1
    return candidate


def _new_staging_folder(out_dir: Path) -> Path:
    """A new empty folder beside ``out_dir``. Unlike ``tempfile.mkdtemp`` (always 0700) it
    gets the permissions the user's umask gives any new folder, so the results folder it
    becomes is as readable as any other."""
    for _ in range(100):
        candidate = out_dir.parent / f".{out_dir.name}-{secrets.token_hex(4)}"
        try:
            candidate.mkdir()
        except FileExistsError:
            continue
        return candidate
    raise FileExistsError(f"no free staging folder name beside {out_dir}")


@contextlib.contextmanager
def staged_results(out_dir: Path) -> Iterator[Path]:
    """Write results into the folder this yields; on success it replaces ``out_dir``.

    If the body raises, the staging folder and any parents of ``out_dir`` created here are
    removed again, and an existing ``out_dir`` is left as it was: a failed write leaves no
    partial result behind. The caller has already refused an ``out_dir`` it must not
    replace (:func:`check_out_dir`).
    """
    created = [p for p in reversed(out_dir.parents) if not p.exists()]
    out_dir.parent.mkdir(parents=True, exist_ok=True)
    try:
        staging = _new_staging_folder(out_dir)
    except BaseException:
        _remove_empty(created)
        raise
    try:
        yield staging
        if out_dir.exists():
            shutil.rmtree(out_dir)
        os.replace(staging, out_dir)
    except BaseException:
        shutil.rmtree(staging, ignore_errors=True)
        _remove_empty(created)
        raise


def write_outputs(
    outcome: RunOutcome,
    out_dir: Path,
    overwrite: bool = False,
    figure: bool = True,
    html: bool = False,
) -> list[Path]:
    """Write ``summary.json``, ``timeseries.csv``, ``path.csv``, ``scenario.yaml``, ``run.png``
    and, with ``html``, the interactive page ``run.html`` (needs the ``html`` extra).

    Files are written to a temporary folder and moved into place at the end, so a failed
    write leaves no partial result behind. An existing non-empty ``out_dir`` is refused
    unless ``overwrite`` (results of a different run are never replaced silently).
    """
    out_dir = Path(out_dir)
    check_out_dir(out_dir, overwrite)
    with staged_results(out_dir) as staging:
        summary = outcome.summary.to_dict()
        summary["version"] = package_version()
        summary["wall_time_s"] = outcome.wall_time_s
        (staging / "summary.json").write_text(json.dumps(summary, indent=2) + "\n")
        _write_csv(staging / "timeseries.csv", outcome.result.table())
        _write_csv(staging / "path.csv", _path_columns(outcome.result))
        (staging / "scenario.yaml").write_text(outcome.scenario.to_yaml())
        if figure:
            from waypoint_mpc.reports.run_figure import run_figure

            run_figure(
                outcome.result,
                outcome.mission,
                outcome.obstacles,
                outcome.acceleration_box,
                f"{outcome.scenario.name} ({outcome.result.plant})",
                staging / "run.png",
                outcome.summary,
                outcome.plan.corridors,
            )
        if html:
            from waypoint_mpc.reports.interactive import write_run_html

            write_run_html(outcome, staging / "run.html")
    return sorted(out_dir.iterdir())


def _remove_empty(folders: list[Path]) -> None:
    for folder in reversed(folders):
        try:
            folder.rmdir()
        except OSError:  # not empty (someone else wrote there) or already gone
            break
