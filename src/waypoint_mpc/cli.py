"""Command line: ``waypoint-mpc scenarios | run | bench``."""

from __future__ import annotations

import json
import sys
from pathlib import Path
from typing import Annotated

import typer
from rich.console import Console
from rich.table import Table

from waypoint_mpc.errors import ConfigError

app = typer.Typer(
    add_completion=False,
    no_args_is_help=True,
    help="Waypoint MPC guidance with polytopic obstacle avoidance for multirotors.",
)
console = Console()
errors = Console(stderr=True)

EXIT_BAD_INPUT = 2


def _fail(exc: ConfigError) -> typer.Exit:
    errors.print(f"[bold red]error:[/] {exc}", highlight=False, markup=True)
    return typer.Exit(EXIT_BAD_INPUT)


@app.command()
def scenarios(
    show: Annotated[
        str | None, typer.Option("--show", help="Print one built-in scenario as YAML.")
    ] = None,
) -> None:
    """List the built-in scenarios (or print one with --show NAME)."""
    from waypoint_mpc.scenario import builtin_names, builtin_text, load_scenario

    if show is not None:
        try:
            sys.stdout.write(builtin_text(show))
        except ConfigError as exc:
            raise _fail(exc) from None
        return
    table = Table("name", "plant", "waypoints", "obstacles", "description")
    for name in builtin_names():
        s = load_scenario(name)
        table.add_row(
            name,
            s.plant.value,
            str(len(s.mission.waypoints)),
            str(len(s.obstacles)),
            s.description.split(": ")[0],  # the headline; --show prints the whole scenario
        )
    console.print(table)


@app.command()
def run(
    scenario: Annotated[
        str, typer.Argument(help="A built-in name (see `scenarios`) or a YAML file.")
    ],
    out: Annotated[
        Path | None, typer.Option("--out", help="Results directory (default: a new runs/NAME[-n]).")
    ] = None,
    set_: Annotated[
        list[str] | None,
        typer.Option("--set", help="Override a field: key.path=value (YAML value). Repeatable."),
    ] = None,
    plant: Annotated[
        str | None, typer.Option("--plant", help="point-mass or quadrotor (overrides the file).")
    ] = None,
    overwrite: Annotated[
        bool, typer.Option("--overwrite", help="Replace the results already in --out.")
    ] = False,
    figure: Annotated[bool, typer.Option("--figure/--no-figure", help="Write run.png.")] = True,
) -> None:
    """Fly a scenario, print a summary and write its results."""
    from waypoint_mpc.runner import (
        check_out_dir,
        default_run_directory,
        run_scenario,
        write_outputs,
    )
    from waypoint_mpc.scenario import load_scenario

    overrides = list(set_ or [])
    if plant is not None:
        overrides.append(f"plant={plant}")
    try:
        loaded = load_scenario(scenario, overrides)
        target = out if out is not None else default_run_directory(loaded.name)
        check_out_dir(target, overwrite)  # refuse before flying, not after
        outcome = run_scenario(loaded)
        files = write_outputs(outcome, target, overwrite=overwrite, figure=figure)
    except ConfigError as exc:
        raise _fail(exc) from None
    _print_summary(outcome.summary.to_dict(), outcome.wall_time_s)
    console.print(f"results in [bold]{target}[/]: " + ", ".join(f.name for f in files))


def _print_summary(s: dict[str, object], wall: float) -> None:
    ok = s["exit_status"] == "completed" and not s["collided"]
    colour = "green" if ok else "red"
    console.print(f"[bold]{s['scenario']}[/] on {s['plant']}: [{colour}]{s['exit_message']}[/]")
    clearance = s["min_clearance_m"]
    lines = [
        f"waypoints reached   {s['waypoints_reached']}/{s['waypoints_total']}, "
        + (
            f"mission time {s['mission_time_s']:.1f} s"
            if s["mission_time_s"] is not None
            else "mission not finished"
        ),
        f"collided            {s['collided']} (time inside {s['time_inside_s']:.2f} s, "
        f"deepest {s['max_penetration_m']:.3f} m)",
        f"min clearance       {clearance if clearance is None else f'{clearance:.3f} m'}",
        f"max speed           {s['max_speed_mps']:.2f} m/s "
        f"(reference {s['reference_speed_mps']} m/s)",
        f"softened / fallback {s['softened_steps']} / {s['fallback_steps']} of {s['steps']} steps",
        f"command violation   {s['command_violation']}",
        f"controller step     median {s['step_us_median']:.0f} us, "
        f"p99 {s['step_us_p99']:.0f} us; run {wall:.2f} s wall",
    ]
    for line in lines:
        console.print("  " + line, highlight=False)


@app.command()
def bench(
    as_json: Annotated[
        bool, typer.Option("--json", help="Print the figures as one JSON object.")
    ] = False,
) -> None:
    """Benchmark the controller step and the closed loop (figures, not pass/fail)."""
    from waypoint_mpc.bench import run_benchmarks

    figures = run_benchmarks()
    if as_json:
        sys.stdout.write(json.dumps(figures) + "\n")
        return
    table = Table("figure", "value")
    for key, value in figures.items():
        table.add_row(key, f"{value:.4g}" if isinstance(value, float) else str(value))
    console.print(table)


def main() -> None:  # pragma: no cover - console entry point
    app()
