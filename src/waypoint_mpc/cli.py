"""Command line: ``waypoint-mpc COMMAND`` (docs/cli.md). The commands:

    scenarios  list the built-in scenarios, or print one as YAML (``--show NAME``)
    schema     print the JSON Schema of scenario files, for editors
    check      the pre-flight check: every feasibility problem of a scenario, without flying
    run        fly a scenario, print its summary and write its results folder
    plan       plan a scenario's route and corridors, written as a scenario file
    generate   write a fleet scenario: the antipodal swap, crossing flows, a random world
    import     turn a ground-station mission (QGroundControl .plan, WPL) into a scenario
    export     write the route a run flew, or a scenario flies, for QGroundControl
    inspect    plan a roof-inspection tour over GeoJSON buildings, written as a scenario
    reproduce  fly every run of the study and write its figures, table and REPORT.md
    sweep      fly a parameter sweep or Monte Carlo study on Dask: results.parquet, REPORT.md
    campaign   fly random missions through random worlds and tabulate how they went
    bench      benchmark the controller step and the closed loop (figures, not pass/fail)
    serve      the scenario as a MAVLink vehicle for ground stations and scripts (extra: mavlink)
    offboard   fly a scenario's mission on a MAVLink vehicle (PX4 offboard; extra: mavlink)

Exit codes (the same for every command; docs/cli.md):

    0    done; for ``run``: flown, and the mission completed without collision
    1    refused by the pre-flight check (``run``), or ``check`` found errors
    2    unreadable input or bad options (file, YAML, schema, ``--set``): nothing written
    3    ``run`` flew, but the mission failed: collided, waypoints missed, left the
         environment or diverged (the results are written all the same)
    130  interrupted by SIGINT (Ctrl-C); 143: by SIGTERM. Nothing half-written is left.
"""

from __future__ import annotations

import contextlib
import json
import math
import os
import signal
import sys
import threading
import time
from collections.abc import Callable, Iterator
from pathlib import Path
from types import FrameType
from typing import Annotated, Any, TypeVar

import typer
from rich.console import Console
from rich.markup import escape
from rich.table import Table

from waypoint_mpc.errors import ConfigError, exception_chain
from waypoint_mpc.missions.interchange_limits import (
    MAX_BUFFER_M,
    MAX_HOLD_S,
    MAX_SPEED_MPS,
    MAX_STANDOFF_M,
)

app = typer.Typer(
    add_completion=False,
    rich_markup_mode="markdown",
    no_args_is_help=True,
    help="Waypoint MPC guidance with polytopic obstacle avoidance for multirotors.",
)
console = Console()
errors = Console(stderr=True)

EXIT_CHECK_FAILED = 1
EXIT_BAD_INPUT = 2
EXIT_MISSION_FAILED = 3
EXIT_SIGINT = 130
EXIT_SIGTERM = 143

COMPILE_NOTICE_AFTER_S = 0.5
"""Loading the compiled kernels from numba's cache takes well under this; compiling them
(first use after an install) takes several seconds, so a slower warm-up gets a notice."""


OPTION_RANGES: dict[str, tuple[float, float, str]] = {
    "--speed": (0.01, MAX_SPEED_MPS, "m/s"),
    "--buffer": (0.0, MAX_BUFFER_M, "m"),
    "--standoff": (0.01, MAX_STANDOFF_M, "m"),
    "--hold": (0.0, MAX_HOLD_S, "s"),
    "--workers": (1, 1024, "processes"),
    "--batch": (1, 10_000, "runs per task"),
    "--missions": (1, 100_000, "missions"),
    "--seed": (0, 2**32 - 1, ""),
    "--max-runs": (1, 10_000_000, "runs"),
    "--speed-up": (0.01, 1000.0, "x real time"),
    "--agents": (2, 256, "vehicles"),
    "--radius": (0.5, 100_000.0, "m"),
    "--altitude": (0.5, 10_000.0, "m"),
    "--separation": (0.01, 100.0, "m"),
    "--moving": (0, 100, "moving obstacles"),
    "--moving-speed": (0.01, 10.0, "x the reference speed"),
}
"""Every numeric option's range (docs/cli.md §3): checked before a command does any work.
(``--origin``'s latitude, longitude and altitude have theirs in ``GeodeticOrigin``.)"""


def _check_options(*given: tuple[str, float | None]) -> None:
    """Refuse (``ConfigError``, exit 2) an option outside :data:`OPTION_RANGES`; None is
    an option left out."""
    for option, value in given:
        if value is None:
            continue
        low, high, unit = OPTION_RANGES[option]
        finite = not isinstance(value, float) or math.isfinite(value)
        if isinstance(value, bool) or not finite or not low <= value <= high:
            raise ConfigError(
                option,
                value,
                f"must be a number in [{low:g}, {high:g}]{' ' + unit if unit else ''}",
            )


Result = TypeVar("Result")

WAIT_POLL_S = 0.05
"""How often the main thread looks up from waiting on :func:`_off_main_thread` [s]."""


SERVE_STOP_S = 10.0
"""How long a stopped ``serve`` waits [s] for its flight thread to end (a results folder
being written is finished first)."""

_WORK_THREAD = "waypoint-mpc-work"
"""The name of :func:`_off_main_thread`'s worker thread."""


def _off_main_thread(work: Callable[[], Result]) -> Result:
    """``work()``, computed in a daemon thread while the main thread waits for it.

    A signal is handled by the main thread only, between Python instructions: a long call
    into C (GEOS, Qhull, a compiled planner kernel) on the main thread would hold SIGINT and
    SIGTERM until it returns. Here the main thread only waits, so the signal's exception
    (KeyboardInterrupt, Terminated) is raised within :data:`WAIT_POLL_S`, the command exits,
    and the thread ends with the process. ``work`` must write nothing: its caller writes."""
    if threading.current_thread() is not threading.main_thread():
        return work()
    outcome: dict[str, Any] = {}

    def target() -> None:
        try:
            outcome["value"] = work()
        except BaseException as exc:  # re-raised in the main thread
            outcome["error"] = exc

    worker = threading.Thread(target=target, name=_WORK_THREAD, daemon=True)
    worker.start()
    while worker.is_alive():
        worker.join(WAIT_POLL_S)
    if "error" in outcome:
        raise outcome["error"]
    return outcome["value"]


def _exit_now(code: int) -> None:
    """Flush and exit at once with ``code``, skipping interpreter shutdown.

    Shutting the interpreter down after a signal, with a worker thread of
    :func:`_off_main_thread` (or a native library's thread) still inside C++ code (GEOS,
    Qhull), can abort the process ("terminate called without an active exception",
    SIGABRT) instead of exiting with ``code``. Used where nothing is left to clean up: the
    interchange commands' workers write nothing, and their staged writes have removed any
    partial file before the signal's exception arrives."""
    sys.stdout.flush()
    sys.stderr.flush()
    os._exit(code)


class Terminated(BaseException):
    """SIGTERM, raised in the main thread like KeyboardInterrupt is for SIGINT, so that
    every ``finally`` and staging-folder clean-up runs before the process exits."""


_SIGNALLED: list[type[BaseException]] = []
"""What this module's signal handlers raised since the outermost :func:`_interruptible`
began: a signal's exception that native code turned into another one (an extension
module whose import it interrupted raises ``ImportError: initialization failed``, with
no trace of it) is still known for what it was."""


def _raise_terminated(signum: int, frame: FrameType | None) -> None:
    _SIGNALLED.append(Terminated)
    raise Terminated


def _raise_interrupted(signum: int, frame: FrameType | None) -> None:
    _SIGNALLED.append(KeyboardInterrupt)
    raise KeyboardInterrupt


def _signal_behind(exc: BaseException) -> type[BaseException] | None:
    """KeyboardInterrupt or Terminated, raised directly or wrapped in the SystemError a
    compiled (numba) call turns an exception raised by a signal handler into."""
    for seen in exception_chain(exc):
        if isinstance(seen, KeyboardInterrupt | Terminated):
            return type(seen)
    return None


class _SignalsHeldWhileCompiling:
    """SIGINT and SIGTERM that arrive while numba holds its compiler lock in the main
    thread (compiling a kernel, or loading one from its cache) are caught, and raised again
    as soon as it lets go of it (numba's ``numba:compiler_lock`` events call
    :meth:`start` and :meth:`end`).

    The exception a signal handler raises would otherwise surface at an arbitrary point
    inside numba and llvmlite (LLVM's object finalisation, say), which are not safe against
    it: seen under load, the exception was lost and the run flew on, or the command
    printed its message and then never exited (tests/test_cli_signals.py; tests/test_cli.py
    checks this hold). The lock is held for milliseconds per kernel loaded from the cache,
    for seconds when one is compiled on first use."""

    def __init__(self) -> None:
        self._depth = 0
        self._previous: dict[int, Any] = {}
        self._caught: list[int] = []

    def start(self) -> None:
        if threading.current_thread() is not threading.main_thread():
            return  # signals are handled in the main thread only
        self._depth += 1
        if self._depth == 1:
            self._previous = {
                int(sig): signal.signal(sig, self._catch) for sig in (signal.SIGINT, signal.SIGTERM)
            }

    def end(self) -> None:
        if threading.current_thread() is not threading.main_thread():
            return
        self._depth -= 1
        if self._depth == 0:
            for sig, handler in self._previous.items():
                signal.signal(sig, handler)
            if self._caught:
                signum, self._caught = self._caught[0], []
                signal.raise_signal(signum)  # handled now, by the handler just put back

    def _catch(self, signum: int, frame: FrameType | None) -> None:
        self._caught.append(signum)


_HOLDING: list[bool] = []
"""Set while :func:`_signals_held_while_compiling` is in force (nested commands share it)."""


@contextlib.contextmanager
def _signals_held_while_compiling() -> Iterator[None]:
    """:class:`_SignalsHeldWhileCompiling` for the block (main thread only, installed once)."""
    if _HOLDING or threading.current_thread() is not threading.main_thread():
        yield
        return
    import importlib

    numba_events: Any = importlib.import_module("numba.core.event")  # untyped
    holder = _SignalsHeldWhileCompiling()

    class Listener(numba_events.Listener):  # type: ignore[misc]
        def on_start(self, event: object) -> None:
            holder.start()

        def on_end(self, event: object) -> None:
            holder.end()

    listener = Listener()
    numba_events.register("numba:compiler_lock", listener)
    _HOLDING.append(True)
    try:
        yield
    finally:
        _HOLDING.clear()
        numba_events.unregister("numba:compiler_lock", listener)


@contextlib.contextmanager
def _interruptible(exit_at_once: bool = False) -> Iterator[None]:
    """SIGINT exits 130 and SIGTERM 143 with one line, no traceback; the staged writes
    have removed their partial results by the time the exception arrives here. With
    ``exit_at_once`` (commands with no clean-up of their own above this) the process then
    exits without interpreter shutdown (:func:`_exit_now`). A signal that arrives while
    numba compiles or loads a kernel is handled once it is done
    (:class:`_SignalsHeldWhileCompiling`)."""
    previous = previous_sigint = None
    if threading.current_thread() is threading.main_thread():
        if signal.getsignal(signal.SIGTERM) is not _raise_terminated:
            _SIGNALLED.clear()  # the outermost
        previous = signal.signal(signal.SIGTERM, _raise_terminated)
        if signal.getsignal(signal.SIGINT) is signal.default_int_handler:
            previous_sigint = signal.signal(signal.SIGINT, _raise_interrupted)
    try:
        with _signals_held_while_compiling():
            yield
    except BaseException as exc:
        if isinstance(exc, typer.Exit):  # an inner command's, signal or not
            raise
        behind = _signal_behind(exc) or (_SIGNALLED[-1] if _SIGNALLED else None)
        if behind is None:
            raise
        if behind is Terminated:
            code, message = EXIT_SIGTERM, "terminated (SIGTERM): stopped"
        else:
            code, message = EXIT_SIGINT, "interrupted (Ctrl-C): stopped"
        errors.print(f"{message}; no partial results were left")
        if exit_at_once:
            _exit_now(code)
        raise typer.Exit(code) from None
    finally:
        if previous is not None:
            signal.signal(signal.SIGTERM, previous)
        if previous_sigint is not None:
            signal.signal(signal.SIGINT, previous_sigint)


@contextlib.contextmanager
def _compile_notice(what: str) -> Iterator[None]:
    """Say so, once, when ``what`` takes long enough to be numba compiling on first use."""
    started = time.perf_counter()
    timer = threading.Timer(
        COMPILE_NOTICE_AFTER_S,
        lambda: errors.print(
            f"compiling the {what} kernels (first use only; numba caches them on disk)...",
            highlight=False,
        ),
    )
    timer.daemon = True
    timer.start()
    try:
        yield
    finally:
        timer.cancel()
    if time.perf_counter() - started > COMPILE_NOTICE_AFTER_S:
        errors.print(f"compiled in {time.perf_counter() - started:.1f} s", highlight=False)


# The scenario and its overrides, as `run` and `check` both take them.
ScenarioArgument = Annotated[
    str, typer.Argument(help="A built-in name (see `scenarios`) or a YAML file.")
]
SetOption = Annotated[
    list[str] | None,
    typer.Option("--set", help="Override a field: key.path=value (YAML value). Repeatable."),
]
PlantOption = Annotated[
    str | None, typer.Option("--plant", help="point-mass or quadrotor (overrides the file).")
]


def _overrides(set_: list[str] | None, plant: str | None) -> list[str]:
    """The ``--set`` assignments, with ``--plant`` as one more (it overrides the file)."""
    return [*(set_ or []), *([f"plant={plant}"] if plant is not None else [])]


def _fail(exc: ConfigError) -> typer.Exit:
    # escape: a message may hold brackets (`[html]`, `[0, 1]`) that are not rich markup.
    errors.print(f"[bold red]error:[/] {escape(str(exc))}", highlight=False, markup=True)
    return typer.Exit(EXIT_BAD_INPUT)


@app.command()
def scenarios(
    show: Annotated[
        str | None, typer.Option("--show", help="Print one built-in scenario as YAML.")
    ] = None,
) -> None:
    """List the built-in scenarios (or print one with --show NAME)."""
    from waypoint_mpc.scenarios.loading import builtin_names, builtin_text, load_scenario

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
            str(s.n_obstacles),
            s.description.split(": ")[0],  # the headline; --show prints the whole scenario
        )
    console.print(table)


@app.command()
def schema() -> None:
    """Print the JSON Schema of scenario files (for editors: yaml-language-server etc.)."""
    from waypoint_mpc.scenarios.schema import scenario_json_schema

    sys.stdout.write(json.dumps(scenario_json_schema(), indent=2) + "\n")


@app.command()
def plan(
    scenario: ScenarioArgument,
    out: Annotated[
        Path | None,
        typer.Option("--out", help="Write the planned scenario here (default: print it)."),
    ] = None,
    set_: SetOption = None,
    plant: PlantOption = None,
    overwrite: Annotated[
        bool, typer.Option("--overwrite", help="Replace an existing --out file.")
    ] = False,
) -> None:
    """Plan a scenario's route and write it as a scenario file (route and corridors).

    The file flies exactly that route: its mission.waypoints are the route, planning is
    off, and planning.route keeps the user's waypoints among them and the corridors. Exit
    code 1 when no route exists (the reason is printed), 2 for unreadable input.
    """
    from waypoint_mpc.scenarios.loading import load_scenario
    from waypoint_mpc.scenarios.routes import planned_scenario

    try:
        with _interruptible(exit_at_once=True):
            loaded = _off_main_thread(lambda: load_scenario(scenario, _overrides(set_, plant)))
        if not loaded.planning.enabled:
            raise ConfigError(
                "planning.enabled",
                False,
                "this scenario flies its waypoints as given; pass --set planning.enabled=true",
            )
        _refuse_existing(out, overwrite)
        with _interruptible(exit_at_once=True):
            flight = _plan_or_refuse(loaded, background=True)
            text = _off_main_thread(lambda: planned_scenario(loaded, flight).to_yaml())
    except ConfigError as exc:
        raise _fail(exc) from None
    _write_out(out, text, "planned scenario")


def _refuse_existing(out: Path | None, overwrite: bool) -> None:
    """Before any work: an existing ``--out`` is refused unless ``overwrite``; so are a
    directory, a missing folder and one this process cannot write in."""
    import os

    if out is None:
        return
    if out.is_dir():
        raise ConfigError("--out", str(out), "is a directory; name a file")
    if (out.exists() or out.is_symlink()) and not overwrite:
        raise ConfigError("--out", str(out), "already exists; pass --overwrite to replace it")
    if not out.parent.is_dir():
        raise ConfigError("--out", str(out), "its folder does not exist")
    if not os.access(out.parent, os.W_OK | os.X_OK):
        raise ConfigError("--out", str(out), "its folder is not writable")


def _write_out(out: Path | None, text: str, what: str) -> None:
    """``text`` to standard output, or whole (or not at all) to ``out``: written beside it
    and renamed into place; a failed or interrupted write leaves no partial file."""
    if out is None:
        sys.stdout.write(text)
        return
    staging = out.with_name(f".{out.name}.partial")
    try:
        with _interruptible(exit_at_once=True):
            try:
                staging.write_text(text)
                staging.replace(out)
            except BaseException:
                staging.unlink(missing_ok=True)
                raise
    except OSError as exc:
        raise _fail(ConfigError("--out", str(out), f"cannot be written: {exc.strerror}")) from None
    console.print(f"{what} in [bold]{escape(str(out))}[/]")


def _warn(lines: tuple[str, ...]) -> None:
    for line in lines:
        errors.print(f"warning: {line}", highlight=False, markup=False)


OverwriteOption = Annotated[
    bool, typer.Option("--overwrite", help="Replace an existing --out file.")
]


@app.command("import")
def import_(
    file: Annotated[
        str,
        typer.Argument(
            help="A QGroundControl .plan or QGC WPL 110 file, or example:NAME (shipped)."
        ),
    ],
    buildings: Annotated[
        str | None,
        typer.Option("--buildings", help="GeoJSON building footprints to avoid (obstacles)."),
    ] = None,
    out: Annotated[
        Path | None,
        typer.Option("--out", help="Write the scenario here (default: print it)."),
    ] = None,
    overwrite: OverwriteOption = False,
    speed: Annotated[
        float | None,
        typer.Option("--speed", help="Mission speed [m/s] (default: the plan's hoverSpeed, 5)."),
    ] = None,
    buffer: Annotated[
        float, typer.Option("--buffer", help="Grow every building footprint by this much [m].")
    ] = 0.0,
    terrain: Annotated[
        str | None,
        typer.Option(
            "--terrain",
            help="Read items above terrain (QGC AltitudeMode 3, MAV frames 10, 11) over this "
            "terrain: flat (the ground at the planned home's altitude).",
        ),
    ] = None,
) -> None:
    """Turn a ground-station mission into a scenario (docs/missions.md).

    The home position becomes the origin of the local ENU frame (recorded as
    geodetic_origin). Items that cannot be flown faithfully are refused with exit code 2,
    naming the item; items that do not change the path are skipped with a warning.
    """
    from waypoint_mpc.missions.mission_import import import_mission

    try:
        _check_options(("--speed", speed), ("--buffer", buffer))
        _refuse_existing(out, overwrite)
        with _interruptible(exit_at_once=True):
            result = _off_main_thread(
                lambda: import_mission(file, buildings, speed, buffer, terrain)
            )
            text = result.scenario.to_yaml()
    except ConfigError as exc:
        raise _fail(exc) from None
    _warn(result.warnings)
    s = result.scenario
    errors.print(
        f"imported {result.kind}: {len(s.mission.waypoints)} waypoints, "
        f"{s.n_obstacles} obstacle(s)",
        highlight=False,
        markup=False,
    )
    _write_out(out, text, "scenario")


@app.command()
def export(
    target: Annotated[
        str, typer.Argument(help="A run folder (runs/NAME), a built-in name or a YAML file.")
    ],
    format_: Annotated[
        str, typer.Option("--format", help="plan (QGroundControl JSON) or wpl (QGC WPL 110).")
    ],
    origin: Annotated[
        str | None,
        typer.Option(
            "--origin", help="lat,lon,alt of the ENU origin (default: the scenario's own)."
        ),
    ] = None,
    out: Annotated[
        Path | None, typer.Option("--out", help="Write the file here (default: print it).")
    ] = None,
    overwrite: OverwriteOption = False,
) -> None:
    """Write the route a run flew, or a scenario flies (planned now), for QGroundControl.

    Exit code 1 when no route exists (the reason is printed), 2 for unreadable input or a
    scenario without a geodetic origin and no --origin.
    """
    from waypoint_mpc.missions.geodetic import parse_origin
    from waypoint_mpc.missions.mission_export import export_route
    from waypoint_mpc.planning import NoRouteError

    try:
        geodetic = parse_origin(origin) if origin is not None else None
        _refuse_existing(out, overwrite)
        with _interruptible(exit_at_once=True):
            result = _off_main_thread(lambda: export_route(target, format_, geodetic))
    except NoRouteError as exc:
        errors.print(f"[bold red]no route:[/] {escape(str(exc))}", highlight=False)
        raise typer.Exit(EXIT_CHECK_FAILED) from None
    except ConfigError as exc:
        raise _fail(exc) from None
    _warn(result.warnings)
    _write_out(out, result.text, f"{result.rows} waypoints of {escape(result.scenario.name)}")


@app.command("inspect")
def inspect_(
    buildings: Annotated[
        str, typer.Argument(help="GeoJSON building footprints, or example:NAME (shipped).")
    ],
    standoff: Annotated[
        float, typer.Option("--standoff", help="Height [m] of the inspection points over roofs.")
    ],
    out: Annotated[Path, typer.Option("--out", help="Write the scenario here.")],
    speed: Annotated[float, typer.Option("--speed", help="Mission speed [m/s].")] = 3.0,
    origin: Annotated[
        str | None,
        typer.Option(
            "--origin", help="lat,lon,alt of home (default: just south-west of the buildings)."
        ),
    ] = None,
    buffer: Annotated[
        float, typer.Option("--buffer", help="Grow every building footprint by this much [m].")
    ] = 0.0,
    hold: Annotated[
        float, typer.Option("--hold", help="Hold this long [s] over each roof point.")
    ] = 0.0,
    overwrite: OverwriteOption = False,
) -> None:
    """Plan a roof-inspection tour over buildings and write it as a scenario (planning on,
    so the planner routes between the roofs; docs/missions.md)."""
    from waypoint_mpc.missions.geodetic import parse_origin
    from waypoint_mpc.missions.inspection import inspection_scenario

    try:
        _check_options(
            ("--standoff", standoff), ("--speed", speed), ("--buffer", buffer), ("--hold", hold)
        )
        geodetic = parse_origin(origin) if origin is not None else None
        _refuse_existing(out, overwrite)
        with _interruptible(exit_at_once=True):
            result = _off_main_thread(
                lambda: inspection_scenario(buildings, standoff, speed, geodetic, buffer, hold)
            )
            text = result.scenario.to_yaml()
    except ConfigError as exc:
        raise _fail(exc) from None
    _warn(result.warnings)
    errors.print(
        f"{len(result.roof_points)} roof point(s), tour {result.tour_length_m:.0f} m "
        f"(straight legs)",
        highlight=False,
        markup=False,
    )
    _write_out(out, text, "scenario")


@app.command()
def run(
    scenario: ScenarioArgument,
    out: Annotated[
        Path | None, typer.Option("--out", help="Results directory (default: a new runs/NAME[-n]).")
    ] = None,
    set_: SetOption = None,
    plant: PlantOption = None,
    overwrite: Annotated[
        bool, typer.Option("--overwrite", help="Replace the results already in --out.")
    ] = False,
    figure: Annotated[bool, typer.Option("--figure/--no-figure", help="Write run.png.")] = True,
    html: Annotated[
        bool,
        typer.Option(
            "--html", help="Also write run.html, an interactive offline page (extra: html)."
        ),
    ] = False,
    force: Annotated[
        bool, typer.Option("--force", help="Fly even if the pre-flight check finds errors.")
    ] = False,
) -> None:
    """Fly a scenario, print a summary and write its results.

    The scenario is checked first (see `check`): one with errors is refused with exit code 1
    before anything flies or is written, unless --force. Exit code 0 when the mission was
    completed without collision, 3 when it failed (results are written either way).
    """
    from waypoint_mpc.evaluation.preflight import check_scenario
    from waypoint_mpc.evaluation.runs import run_scenario, warm_up
    from waypoint_mpc.reports.run_folder import (
        claim_new_folder,
        claim_results_folder,
        write_outputs,
    )
    from waypoint_mpc.scenarios.loading import load_scenario

    overrides = _overrides(set_, plant)
    try:
        loaded = load_scenario(scenario, overrides)
        if html:
            from waypoint_mpc.reports.interactive import require_plotly

            require_plotly()  # a missing extra is refused before flying
        # The results folder is claimed before anything flies (exit 2 if it cannot be, or
        # is held by a live run) and given up again, with whatever this run made, if the
        # run is refused, fails or is interrupted: docs/results.md, "The claim".
        with (
            _interruptible(),
            (
                claim_results_folder(out, overwrite)
                if out is not None
                else claim_new_folder(loaded.name)
            ) as claim,
        ):
            target = claim.path
            if loaded.vehicles is not None:  # a fleet (docs/fleet.md)
                fleet_passed = _run_fleet(loaded, target, overwrite, figure, html, force)
            else:
                # A scenario whose pre-flight check has errors never flies.
                report = check_scenario(loaded)
                _preflight(loaded.name, report.to_dict(), force)
                plan = _plan_or_refuse(loaded, report.plan)
                with _compile_notice(f"controller and {loaded.plant.value}"):
                    warm_up(loaded, plan)
                outcome = run_scenario(loaded, plan)
                files = write_outputs(
                    outcome, target, overwrite=overwrite, figure=figure, html=html
                )
    except ConfigError as exc:
        raise _fail(exc) from None
    if loaded.vehicles is not None:
        if not fleet_passed:
            raise typer.Exit(EXIT_MISSION_FAILED)
        return
    _print_summary(outcome.summary.to_dict(), outcome.wall_time_s)
    console.print(f"results in [bold]{escape(str(target))}[/]: " + ", ".join(f.name for f in files))
    if not outcome.summary.passed:
        raise typer.Exit(EXIT_MISSION_FAILED)


def _run_fleet(
    loaded: Any, target: Path, overwrite: bool, figure: bool, html: bool, force: bool
) -> bool:
    """``run`` for a scenario with ``vehicles`` (docs/fleet.md): the fleet's check, every
    vehicle's route, the flight, the fleet's results folder; True when it passed."""
    from waypoint_mpc.evaluation.fleet_preflight import check_fleet
    from waypoint_mpc.evaluation.fleet_runs import fleet_plans, run_fleet_scenario
    from waypoint_mpc.evaluation.runs import warm_up
    from waypoint_mpc.planning import NoRouteError
    from waypoint_mpc.reports.fleet_folder import write_fleet_outputs

    _preflight(loaded.name, check_fleet(loaded).to_dict(), force)
    try:
        plans = fleet_plans(loaded)
    except NoRouteError as exc:
        errors.print(f"[bold red]no route:[/] {escape(str(exc))}", highlight=False)
        raise typer.Exit(EXIT_CHECK_FAILED) from None
    first = loaded.vehicle_scenarios()[0]
    with _compile_notice(f"controller and {first.plant.value}"):
        warm_up(first, plans[0])
    outcome = run_fleet_scenario(loaded, plans)
    files = write_fleet_outputs(outcome, target, overwrite=overwrite, figure=figure, html=html)
    s = outcome.summary()
    f = s["fleet"]
    colour = "green" if s["passed"] else "red"
    least = f["min_separation_m"]
    console.print(
        f"[bold]{escape(loaded.name)}[/]: {f['vehicles']} vehicles, "
        f"[{colour}]{'passed' if s['passed'] else 'FAILED'}[/]"
    )
    for line in (
        f"completed           {f['vehicles_completed']}/{f['vehicles']}, mission time "
        + ("-" if f["mission_time_s"] is None else f"{f['mission_time_s']:.1f} s"),
        f"min separation      {'-' if least is None else f'{least:.3f} m'} "
        f"(separation {f['separation_m']:g} m), {len(f['collisions'])} collision(s)",
        f"per-agent step      median {f['agent_step_us_median']:.0f} us, "
        f"p99 {f['agent_step_us_p99']:.0f} us; run {outcome.wall_time_s:.2f} s wall",
        f"stopped             {f['stop_reason']}",
    ):
        console.print("  " + line, highlight=False)
    console.print(f"results in [bold]{escape(str(target))}[/]: " + ", ".join(p.name for p in files))
    return bool(s["passed"])


def _plan_or_refuse(loaded: Any, planned: Any = None, background: bool = False) -> Any:
    """The scenario's flight plan (``planned``, when the pre-flight check already made it;
    computed by :func:`_off_main_thread` when ``background``); a planner failure exits 1
    with its reason (even with --force: no half route is ever flown)."""
    from waypoint_mpc.planning import NoRouteError
    from waypoint_mpc.scenarios.routes import flight_plan

    try:
        if planned is not None:
            plan = planned
        elif background:
            plan = _off_main_thread(lambda: flight_plan(loaded))
        else:
            plan = flight_plan(loaded)
    except NoRouteError as exc:
        errors.print(f"[bold red]no route:[/] {escape(str(exc))}", highlight=False)
        raise typer.Exit(EXIT_CHECK_FAILED) from None
    if plan.route is not None:
        errors.print(
            f"planned route: {plan.via_points} via-point(s), clearance {plan.clearance_m:.2f} m, "
            f"{plan.route.length_m:.1f} m, in {plan.planning_time_s:.2f} s",
            highlight=False,
        )
    return plan


def _print_summary(s: dict[str, Any], wall: float) -> None:
    colour = "green" if s["passed"] else "red"
    console.print(
        f"[bold]{escape(s['scenario'])}[/] on {s['plant']}: "
        f"[{colour}]{'' if s['passed'] else 'FAILED: '}{escape(s['verdict_message'])}[/]"
    )
    clearance = s["min_clearance_m"]
    lines = [
        f"simulation          {s['exit_message']} after {s['duration_s']:.1f} s",
        f"waypoints reached   {s['waypoints_reached']}/{s['waypoints_total']}, "
        + (
            f"mission time {s['mission_time_s']:.1f} s"
            if s["mission_time_s"] is not None
            else "mission not finished"
        ),
        f"collided            {s['collided']} (time inside {s['time_inside_s']:.2f} s, "
        f"deepest {s['max_penetration_m']:.3f} m)",
        f"min clearance       {clearance if clearance is None else f'{clearance:.3f} m'}",
        f"speed               max {s['max_speed_mps']:.2f} m/s, mean "
        + ("-" if s["mean_speed_mps"] is None else f"{s['mean_speed_mps']:.2f}")
        + f" m/s (reference {s['reference_speed_mps']} m/s)",
        f"softened / fallback {s['softened_steps']} / {s['fallback_steps']} of {s['steps']} steps",
        f"command violation   {s['command_violation']}",
        f"controller step     median {s['step_us_median']:.0f} us, "
        f"p99 {s['step_us_p99']:.0f} us; run {wall:.2f} s wall",
    ]
    if s.get("estimation_error_rms_m") is not None:  # sensors or an estimator (method.md §13)
        nis = s.get("nis_mean")
        lines.append(
            f"estimation error    {s['estimation_error_rms_m']:.3f} m, "
            f"{s['estimation_error_rms_mps']:.3f} m/s RMS; NIS mean "
            + ("-" if nis is None else f"{nis:.2f} (6 if consistent)")
        )
    for line in lines:
        console.print("  " + line, highlight=False)


GENERATED = ("swap", "crossing", "corridor", "random")


@app.command()
def generate(
    kind: Annotated[str, typer.Argument(help="swap, crossing, corridor or random.")],
    agents: Annotated[int, typer.Option("--agents", help="How many vehicles (2..256).")] = 8,
    out: Annotated[
        Path | None, typer.Option("--out", help="Write the scenario here (default: print it).")
    ] = None,
    radius: Annotated[
        float | None,
        typer.Option(
            "--radius", help="swap: the circle's radius [m] (default: sized from the agents)."
        ),
    ] = None,
    altitude: Annotated[float, typer.Option("--altitude", help="swap, corridor: [m].")] = 5.0,
    speed: Annotated[float, typer.Option("--speed", help="Reference speed [m/s].")] = 2.0,
    separation: Annotated[
        float, typer.Option("--separation", help="fleet.separation_m [m].")
    ] = 1.0,
    plant: Annotated[str, typer.Option("--plant", help="point-mass or quadrotor.")] = "point-mass",
    seed: Annotated[int, typer.Option("--seed", help="random: the world's seed.")] = 0,
    moving: Annotated[
        int, typer.Option("--moving", help="random: moving obstacles across the legs (0..100).")
    ] = 0,
    moving_speed: Annotated[
        float,
        typer.Option(
            "--moving-speed",
            help="random: the moving obstacles' top speed, times --speed (0.01..10).",
        ),
    ] = 0.5,
    overwrite: OverwriteOption = False,
) -> None:
    """Write a fleet scenario: the antipodal swap (agents on a circle, each to the opposite
    point), two flows crossing at right angles, opposite flows in a corridor, or agents in a
    random static world (docs/fleet.md §6). Exit code 2 for bad options; nothing is written
    then."""
    import yaml

    from waypoint_mpc.scenarios import fleet_generators as gen
    from waypoint_mpc.scenarios.loading import scenario_from_dict

    try:
        _check_options(
            ("--speed", speed),
            ("--seed", seed),
            ("--agents", agents),
            ("--radius", radius),
            ("--altitude", altitude),
            ("--separation", separation),
            ("--moving", moving),
            ("--moving-speed", moving_speed),
        )
        if kind not in GENERATED:
            raise ConfigError("KIND", kind, f"choose one of {', '.join(GENERATED)}")
        if plant not in ("point-mass", "quadrotor"):
            raise ConfigError("--plant", plant, "choose point-mass or quadrotor")
        _refuse_existing(out, overwrite)
        if kind == "swap":
            data = gen.swap_scenario(
                agents,
                radius=radius,
                altitude=altitude,
                speed=speed,
                separation=separation,
                plant=plant,
            )
        elif kind == "crossing":
            data = gen.crossing_scenario(
                agents, altitude=altitude, speed=speed, separation=separation, plant=plant
            )
        elif kind == "corridor":
            data = gen.corridor_scenario(
                agents, altitude=altitude, speed=speed, separation=separation, plant=plant
            )
        else:
            data = gen.random_fleet_scenario(
                agents,
                seed=seed,
                speed=speed,
                separation=separation,
                plant=plant,
                moving=moving,
                moving_speed=moving_speed,
            )
        scenario_from_dict(data, str(data["name"]), build=False)  # what it writes loads
    except ConfigError as exc:
        raise _fail(exc) from None
    text = yaml.safe_dump(data, sort_keys=False, default_flow_style=None)
    _write_out(out, text, f"{kind} scenario ({agents} agents)")


@app.command()
def reproduce(
    out: Annotated[
        Path | None,
        typer.Option("--out", help="Results directory (default: a new runs/reproduce[-n])."),
    ] = None,
    plant: Annotated[
        str | None,
        typer.Option("--plant", help="point-mass or quadrotor (default: the scenarios' own)."),
    ] = None,
    overwrite: Annotated[
        bool, typer.Option("--overwrite", help="Replace an earlier reproduction in --out.")
    ] = False,
    workers: Annotated[
        int | None, typer.Option("--workers", help="Worker processes (default: one per core).")
    ] = None,
    only: Annotated[
        list[str] | None,
        typer.Option("--only", help="Fly only this run (e.g. a2-v5-beta0.1). Repeatable."),
    ] = None,
    html: Annotated[
        bool,
        typer.Option("--html", help="Also write each run's run.html page (extra: html)."),
    ] = False,
) -> None:
    """Fly every run of the study (docs/scenarios.md) and write figures, table and REPORT.md."""
    if workers != 1 and (not only or len(only) > 1):
        # The fork server the local workers come from imports while this process does
        # (docs/sweeps.md §5).
        from waypoint_mpc.experiments.sweeps.executors import start_worker_server

        start_worker_server()
    from waypoint_mpc.experiments.study import RichProgress
    from waypoint_mpc.experiments.study import reproduce as reproduce_study
    from waypoint_mpc.experiments.study_runs import select_runs
    from waypoint_mpc.reports.run_folder import reserve_new_folder
    from waypoint_mpc.scenarios.sections import PlantKind

    try:
        _check_options(("--workers", workers))
        kind = None
        if plant is not None:
            choices = [k.value for k in PlantKind]
            if plant not in choices:
                raise ConfigError("--plant", plant, f"choose one of {choices}")
            kind = PlantKind(plant)
        runs = select_runs(only) if only else None
        with contextlib.ExitStack() as stack:
            stack.enter_context(_interruptible())
            # The default name is taken by exclusive mkdir (runs/reproduce, -2, ...); the
            # folder is claimed, locked, before anything flies (docs/results.md).
            target = (
                out if out is not None else stack.enter_context(reserve_new_folder("reproduce"))
            )
            progress = stack.enter_context(RichProgress(console))
            report = reproduce_study(
                target,
                plant=kind,
                runs=runs,
                overwrite=overwrite,
                workers=workers,
                html=html,
                progress=progress,
            )
    except ConfigError as exc:
        raise _fail(exc) from None
    failed = [f"{row.run} ({row.verdict})" for row in report.rows if row.verdict != "complete"]
    console.print(
        f"{len(report.rows)} runs flown in {report.wall_time_s:.1f} s on {report.workers} "
        f"workers; missions failed: {', '.join(failed) or 'none'}",
        highlight=False,
    )
    console.print(f"report in [bold]{target / 'REPORT.md'}[/]")


@app.command()
def sweep(
    spec: Annotated[str, typer.Argument(help="A sweep spec (YAML, docs/sweeps.md), or `study`.")],
    out: Annotated[
        Path | None,
        typer.Option("--out", help="Sweep folder (default: a new runs/NAME[-n])."),
    ] = None,
    scheduler: Annotated[
        str | None,
        typer.Option(
            "--scheduler", help="A running Dask scheduler (tcp://host:port); default: local."
        ),
    ] = None,
    workers: Annotated[
        int | None,
        typer.Option("--workers", help="Local worker processes (default: one per core)."),
    ] = None,
    resume: Annotated[
        bool,
        typer.Option("--resume", help="Continue or extend the sweep in --out (skip its runs)."),
    ] = False,
    keep_runs: Annotated[
        bool, typer.Option("--keep-runs", help="Also write each run's folder to DIR/runs/RUN/.")
    ] = False,
    batch: Annotated[
        int | None,
        typer.Option("--batch", help="Runs per Dask task (default: ~16 tasks per worker)."),
    ] = None,
    max_runs: Annotated[
        int | None,
        typer.Option(
            "--max-runs",
            help="Refuse a spec of more runs than this (default: 100000; docs/sweeps.md).",
        ),
    ] = None,
) -> None:
    """Fly a parameter sweep / Monte Carlo study on Dask: results.parquet and REPORT.md
    (an experiment: exit 0 whatever the success rate; docs/sweeps.md)."""
    from waypoint_mpc.experiments.sweeps.plan import MAX_SWEEP_RUNS, load_plan
    from waypoint_mpc.experiments.sweeps.progress import RichSweepProgress
    from waypoint_mpc.experiments.sweeps.runner import run_sweep
    from waypoint_mpc.experiments.sweeps.store import kept_runs
    from waypoint_mpc.reports.run_folder import default_run_directory

    previous = None
    if threading.current_thread() is threading.main_thread():
        previous = signal.signal(signal.SIGTERM, _raise_terminated)
    target = out
    try:
        _check_options(("--workers", workers), ("--batch", batch), ("--max-runs", max_runs))
        if resume and out is None:
            raise ConfigError("--resume", True, "name the sweep's folder to continue with --out")
        plan = load_plan(spec, max_runs=max_runs if max_runs is not None else MAX_SWEEP_RUNS)
        target = out if out is not None else default_run_directory(plan.name)
        with RichSweepProgress(errors) as progress:
            summary = run_sweep(
                plan,
                target,
                scheduler=scheduler,
                workers=workers,
                resume=resume,
                keep_runs=keep_runs,
                batch=batch,
                progress=progress,
            )
    except ConfigError as exc:
        raise _fail(exc) from None
    except (KeyboardInterrupt, Terminated, SystemError) as exc:
        behind = _signal_behind(exc)
        if behind is None:
            raise
        what = "terminated (SIGTERM)" if behind is Terminated else "interrupted (Ctrl-C)"
        kept = kept_runs(target) if target is not None else 0
        errors.print(
            f"{what}: stopped, no worker left; "
            + (
                f"{kept} finished runs are kept in {escape(str(target))}: run again with "
                f"--out {escape(str(target))} --resume to fly the rest"
                if kept
                else "no partial results were left"
            ),
            highlight=False,
        )
        raise typer.Exit(EXIT_SIGTERM if behind is Terminated else EXIT_SIGINT) from None
    finally:
        if previous is not None:
            signal.signal(signal.SIGTERM, previous)
    reused = f", {summary.reused} from earlier results" if summary.reused else ""
    console.print(
        f"{summary.runs} runs ({summary.flown} flown{reused}) in {summary.wall_time_s:.1f} s "
        f"on {summary.where}: {summary.passed} passed, {summary.failed} missions failed, "
        f"{summary.errors} raised",
        highlight=False,
    )
    console.print(
        f"results in [bold]{escape(str(target / 'results.parquet'))}[/], "
        f"report in [bold]{escape(str(target / 'REPORT.md'))}[/]"
    )


@app.command()
def campaign(
    out: Annotated[
        Path | None,
        typer.Option("--out", help="Write campaign.csv and CAMPAIGN.md here (a new folder)."),
    ] = None,
    missions: Annotated[
        int, typer.Option("--missions", help="Random missions per leg class and plant.")
    ] = 100,
    plant: Annotated[
        list[str] | None,
        typer.Option("--plant", help="point-mass and/or quadrotor (default: both). Repeatable."),
    ] = None,
    legs: Annotated[
        list[str] | None,
        typer.Option("--legs", help="clear and/or crossing (default: both). Repeatable."),
    ] = None,
    avoidance: Annotated[
        str, typer.Option("--avoidance", help="face, separating or corridor.")
    ] = "separating",
    planning: Annotated[
        bool, typer.Option("--planning/--no-planning", help="Plan routes before flying.")
    ] = True,
    seed: Annotated[int, typer.Option("--seed", help="Seed of the first mission.")] = 0,
    workers: Annotated[
        int | None, typer.Option("--workers", help="Worker processes (default: one per core).")
    ] = None,
) -> None:
    """Fly random missions through random worlds and tabulate how they went (an experiment:
    exit 0 whatever the rates; docs/planning.md describes the worlds)."""
    from rich.progress import BarColumn, MofNCompleteColumn, Progress, TimeElapsedColumn

    from waypoint_mpc.experiments.campaign import (
        CampaignSettings,
        campaign_table,
        fly_campaign,
        write_campaign_csv,
    )
    from waypoint_mpc.guidance.avoidance import AvoidanceMode
    from waypoint_mpc.reports.run_folder import claim_results_folder

    try:
        _check_options(("--missions", missions), ("--seed", seed), ("--workers", workers))
        modes = [m.value for m in AvoidanceMode]
        if avoidance not in modes:
            raise ConfigError("--avoidance", avoidance, f"choose one of {modes}")
        plants = tuple(plant or ("point-mass", "quadrotor"))
        for name in plants:
            if name not in ("point-mass", "quadrotor"):
                raise ConfigError("--plant", name, "choose point-mass or quadrotor")
        classes = tuple(legs or ("clear", "crossing"))
        for name in classes:
            if name not in ("clear", "crossing"):
                raise ConfigError("--legs", name, "choose clear or crossing")
        settings = CampaignSettings(
            missions=missions,
            leg_classes=classes,  # type: ignore[arg-type]
            plants=plants,
            base_seed=seed,
            avoidance=avoidance,
            planning=planning,
        )
        with _interruptible(), contextlib.ExitStack() as stack:
            # --out is claimed before anything flies (a new or empty folder only).
            claim = (
                stack.enter_context(claim_results_folder(out, check=_refuse_nonempty))
                if out is not None
                else None
            )
            total = missions * len(plants) * len(classes)
            with Progress(
                "[progress.description]{task.description}",
                BarColumn(),
                MofNCompleteColumn(),
                TimeElapsedColumn(),
                console=errors,
            ) as bar:
                task = bar.add_task("missions", total=total)
                rows = fly_campaign(
                    settings, workers, lambda done, _: bar.update(task, completed=done)
                )
            table = campaign_table(rows)
            sys.stdout.write(table)
            if claim is not None:
                with claim.staging() as staging:
                    write_campaign_csv(rows, staging / "campaign.csv")
                    (staging / "CAMPAIGN.md").write_text(
                        f"# Random-mission campaign\n\n{missions} missions per leg class and "
                        f"plant, seeds {seed}..{seed + missions - 1}, avoidance `{avoidance}`, "
                        f"planning {'on' if planning else 'off'}.\n\n{table}"
                    )
    except ConfigError as exc:
        raise _fail(exc) from None
    if out is not None:
        console.print(f"campaign in [bold]{escape(str(out))}[/]")


def _refuse_nonempty(out_dir: Path, overwrite: bool) -> None:
    """A campaign's ``--out`` must be new or empty (its claim's own entries aside)."""
    from waypoint_mpc.reports.run_folder import visible_entries

    if visible_entries(out_dir):
        raise ConfigError("--out", str(out_dir), "already exists: choose a new folder")


@app.command()
def bench(
    as_json: Annotated[
        bool, typer.Option("--json", help="Print the figures as one JSON object.")
    ] = False,
) -> None:
    """Benchmark the controller step and the closed loop (figures, not pass/fail)."""
    from waypoint_mpc.experiments.bench.suite import run_benchmarks

    def progress(step: int, total: int, what: str) -> None:
        errors.print(f"bench [{step}/{total}] {what}...", highlight=False)

    with _interruptible():
        figures = run_benchmarks(progress)
    if as_json:
        sys.stdout.write(json.dumps(figures) + "\n")
        return
    table = Table("figure", "value")
    for key, value in figures.items():
        rows = value.items() if isinstance(value, dict) else [("", value)]
        for part, item in rows:  # a figure per world size, say, gets a row each
            name = f"{key}[{part}]" if part else key
            table.add_row(name, f"{item:.4g}" if isinstance(item, float) else str(item))
    console.print(table)


@app.command()
def check(
    scenario: ScenarioArgument,
    set_: SetOption = None,
    plant: PlantOption = None,
    as_json: Annotated[
        bool, typer.Option("--json", help="Print the report as one JSON object.")
    ] = False,
) -> None:
    """Pre-flight check: report every feasibility problem of a scenario, without flying.

    Exit code 0 without errors (warnings allowed), 1 with errors, 2 if the scenario cannot
    be read (file, YAML, schema or --set). Values the model refuses are findings, so that
    all of them are reported at once.
    """
    from waypoint_mpc.evaluation.preflight import check_scenario
    from waypoint_mpc.scenarios.loading import load_scenario

    overrides = _overrides(set_, plant)
    try:
        loaded = load_scenario(scenario, overrides, build=False)
    except ConfigError as exc:
        raise _fail(exc) from None
    if loaded.vehicles is not None:  # a fleet: every vehicle's check and the fleet's
        from waypoint_mpc.evaluation.fleet_preflight import check_fleet

        report = check_fleet(loaded).to_dict()
    else:
        report = check_scenario(loaded).to_dict()
    if as_json:
        sys.stdout.write(json.dumps({"scenario": loaded.name, **report}) + "\n")
    else:
        _print_findings(console, loaded.name, report)
    if not report["ok"]:
        raise typer.Exit(EXIT_CHECK_FAILED)


def _preflight(name: str, report: dict[str, Any], force: bool) -> None:
    """Refuse (exit 1) a scenario whose check (``CheckReport.to_dict()``) has errors unless
    ``force``; mention its warnings."""
    if not report["ok"]:
        _print_findings(errors, name, report)
        if not force:
            errors.print("refusing to fly: fix the errors above, or pass --force to fly anyway")
            raise typer.Exit(EXIT_CHECK_FAILED)
        errors.print("flying anyway (--force)")
    elif report["warnings"]:
        errors.print(
            f"pre-flight check: {report['warnings']} warning(s); "
            "see `waypoint-mpc check SCENARIO` for them",
            highlight=False,
            markup=False,
        )


def _print_findings(out: Console, name: str, report: dict[str, Any]) -> None:
    """The findings of ``CheckReport.to_dict()`` as a table, then a one-line verdict."""
    from rich.text import Text

    colours = {"error": "bold red", "warning": "yellow"}
    if report["findings"]:
        table = Table()
        table.add_column("code", no_wrap=True)
        table.add_column("severity", no_wrap=True)
        table.add_column("item", overflow="fold")  # wrap long paths, never cut them
        table.add_column("message", overflow="fold")
        for f in report["findings"]:
            table.add_row(
                f["code"],
                Text(f["severity"], style=colours[f["severity"]]),
                Text(f["item"]),  # Text: items and messages hold brackets, not markup
                Text(f["message"]),
            )
        out.print(table)
    n_err, n_warn = report["errors"], report["warnings"]
    if n_err:
        verdict = "[bold red]not ready to fly[/]: fix the errors (or run --force)"
    elif n_warn:
        verdict = "[yellow]ready to fly[/], but review the warnings"
    else:
        verdict = "[green]ready to fly[/]"
    out.print(f"{escape(name)}: {n_err} error(s), {n_warn} warning(s): {verdict}", highlight=False)


@app.command()
def serve(
    scenario: ScenarioArgument,
    mavlink: Annotated[
        str,
        typer.Option(
            "--mavlink",
            help="The link, as pymavlink writes it: udpout:HOST:PORT (send to a ground "
            "station), udpin:HOST:PORT, tcpin:HOST:PORT.",
        ),
    ] = "udpout:127.0.0.1:14550",
    speed_up: Annotated[
        float, typer.Option("--speed-up", help="Simulated seconds per wall-clock second.")
    ] = 1.0,
    origin: Annotated[
        str | None,
        typer.Option(
            "--origin",
            help="lat,lon,alt of the ENU origin (default: the scenario's geodetic_origin, "
            "else PX4 SITL's home).",
        ),
    ] = None,
    out: Annotated[
        Path | None,
        typer.Option("--out", help="Write every flight as a results folder in this folder."),
    ] = None,
    set_: SetOption = None,
    plant: PlantOption = None,
) -> None:
    """Serve the scenario as a MAVLink vehicle until stopped (docs/mavlink.md).

    Ground stations (QGroundControl, MAVSDK, pymavlink) upload missions, arm, start, hold,
    return and land it; the missions are planned through the scenario's obstacles and flown
    by the MPC, in real time or --speed-up times faster. Needs the extra mavlink (pymavlink).
    Stops with exit code 130 (SIGINT) or 143 (SIGTERM).
    """
    from waypoint_mpc.mavlink.codec import dialect
    from waypoint_mpc.mavlink.endpoint import EndpointAddress
    from waypoint_mpc.mavlink.vehicle import ServerSettings, VehicleServer
    from waypoint_mpc.missions.geodetic import parse_origin
    from waypoint_mpc.scenarios.loading import load_scenario

    try:
        _check_options(("--speed-up", speed_up))
        address = EndpointAddress.parse(mavlink)
        geo = parse_origin(origin) if origin is not None else None
        dialect()
        if out is not None and out.is_dir():
            _refuse_nonempty(out, False)  # flights are never written over other results
        elif out is not None and out.exists():
            raise ConfigError("--out", str(out), "is a file; name a folder")
        loaded = load_scenario(scenario, _overrides(set_, plant))
        settings = ServerSettings(
            address,
            speed_up,
            geo,
            out,
            report=lambda line: errors.print(f"serve: {line}", highlight=False, markup=False),
        )
        with _interruptible(exit_at_once=True):
            server = VehicleServer(loaded, settings)
            with _compile_notice(f"controller and {loaded.plant.value}"):
                server.warm_up()
            errors.print(
                f"serving {loaded.name} ({loaded.plant.value}) on {address} at "
                f"{speed_up:g}x; stop with Ctrl-C",
                highlight=False,
                soft_wrap=True,  # one line, whatever the terminal's width
            )
            stop = threading.Event()
            worker = threading.Thread(target=server.serve_forever, args=(stop,), daemon=True)
            worker.start()
            try:
                while worker.is_alive():
                    worker.join(WAIT_POLL_S)
            finally:
                # the flight stops between two periods, a results folder being written is
                # finished (written whole: staged, then moved), the link closes
                stop.set()
                worker.join(SERVE_STOP_S)
    except ConfigError as exc:
        raise _fail(exc) from None


@app.command()
def offboard(
    scenario: ScenarioArgument,
    mavlink: Annotated[
        str,
        typer.Option(
            "--mavlink",
            help="The vehicle's link: udpin:HOST:PORT (listen where the vehicle sends: PX4 "
            "SITL sends to 14540), udpout:HOST:PORT (a `serve` on udpin), tcp:HOST:PORT.",
        ),
    ] = "udpin:0.0.0.0:14540",
    speed_up: Annotated[
        float,
        typer.Option("--speed-up", help="The vehicle's simulated seconds per wall second."),
    ] = 1.0,
    set_: SetOption = None,
    plant: PlantOption = None,
) -> None:
    """Fly the scenario's mission on a MAVLink vehicle with our controller (docs/mavlink.md).

    Streams acceleration setpoints (SET_POSITION_TARGET_LOCAL_NED) before arming and
    switching to offboard, as PX4 requires, one per state the vehicle reports; holds at the
    end. Exit code 0 when the mission completed, 3 when it did not.
    """
    from waypoint_mpc.mavlink.codec import dialect
    from waypoint_mpc.mavlink.endpoint import EndpointAddress
    from waypoint_mpc.mavlink.offboard import fly_offboard
    from waypoint_mpc.scenarios.loading import load_scenario

    try:
        _check_options(("--speed-up", speed_up))
        address = EndpointAddress.parse(mavlink)
        dialect()
        loaded = load_scenario(scenario, _overrides(set_, plant))
        with _interruptible(exit_at_once=True):
            result = fly_offboard(loaded, address, speed_up)
    except ConfigError as exc:
        raise _fail(exc) from None
    console.print(
        f"offboard {loaded.name}: {result.message}, {result.waypoints_reached}/"
        f"{result.waypoints_total} waypoints, {result.duration_s:.1f} s",
        highlight=False,
    )
    if not result.completed:
        raise typer.Exit(EXIT_MISSION_FAILED)


def main() -> None:  # pragma: no cover - console entry point
    app()
