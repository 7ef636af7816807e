"""The results folder of a fleet (docs/fleet.md §5, docs/results.md):

    summary.json             the fleet's summary (FleetOutcome.summary)
    scenario.yaml            the fleet scenario, every default filled in
    run.png                  every path from above and the least distance over time
    run.html                 with --html: the animated 3-D page, a slider over time
    vehicles/<name>/         per vehicle: summary.json (a single run's), path.csv,
                             timeseries.csv

written as a single run's folder is: staged, then moved into place (``run_folder``).
"""

from __future__ import annotations

import json
from pathlib import Path
from typing import TYPE_CHECKING

from waypoint_mpc.evaluation.fleet_runs import FleetOutcome
from waypoint_mpc.reports.run_folder import (
    check_out_dir,
    claim_results_folder,
    package_version,
    path_columns,
    visible_entries,
    write_csv,
)

if TYPE_CHECKING:
    from waypoint_mpc.reports.animation import Track


def write_fleet_outputs(
    outcome: FleetOutcome,
    out_dir: Path,
    overwrite: bool = False,
    figure: bool = True,
    html: bool = False,
) -> list[Path]:
    """Write the fleet's results folder (module docstring) and list what it holds."""
    out_dir = Path(out_dir)
    with claim_results_folder(out_dir, overwrite) as claim, claim.staging() as staging:
        check_out_dir(out_dir, overwrite)
        summary = outcome.summary()
        summary["version"] = package_version()
        (staging / "summary.json").write_text(json.dumps(summary, indent=2) + "\n")
        (staging / "scenario.yaml").write_text(outcome.scenario.to_yaml())
        for name, v in zip(outcome.result.names, outcome.vehicles, strict=True):
            folder = staging / "vehicles" / name
            folder.mkdir(parents=True)
            one = v.summary.to_dict()
            one["version"] = package_version()
            one["wall_time_s"] = v.wall_time_s
            (folder / "summary.json").write_text(json.dumps(one, indent=2) + "\n")
            write_csv(folder / "timeseries.csv", v.result.table())
            write_csv(folder / "path.csv", path_columns(v.result))
        if figure:
            from waypoint_mpc.reports.fleet_figure import fleet_figure

            fleet_figure(outcome, staging / "run.png")
        if html:
            write_fleet_html(outcome, staging / "run.html")
    return visible_entries(out_dir)


def fleet_tracks(outcome: FleetOutcome) -> list[Track]:
    """What run.html animates: every vehicle's dense path, then every moving obstacle's
    reference point at the same samples, with its shape (outlined at the slider's time)."""
    from waypoint_mpc.reports.animation import Track

    tracks = [
        Track(name, v.result.path_times, v.result.path_positions)
        for name, v in zip(outcome.result.names, outcome.vehicles, strict=True)
    ]
    times = outcome.vehicles[0].result.path_times
    for obstacle in outcome.scenario.build_moving_obstacles():
        where = obstacle.motion.translation(times)
        tracks.append(
            Track(obstacle.name, times, where, colour="#455a64", size=4.0, shape=obstacle.shape)
        )
    return tracks


def write_fleet_html(outcome: FleetOutcome, path: Path) -> Path:
    """The animated page of every vehicle and every moving obstacle: its reference point's
    path, and its outline at the slider's time (``animation``)."""
    from waypoint_mpc.reports.animation import animated_tracks_figure, write_animated_html

    s = outcome.summary()["fleet"]
    title = (
        f"{outcome.scenario.name}: {s['vehicles']} vehicles, min separation "
        f"{s['min_separation_m']} m, {len(s['collisions'])} collision(s)"
    )
    fig = animated_tracks_figure(fleet_tracks(outcome), outcome.vehicles[0].obstacles, title)
    return write_animated_html(fig, path)
