"""A sweep's ``REPORT.md`` and its figures, from the rows of ``results.parquet``.

- Overall: runs, passed, success rate with its 95 % Wilson interval, collisions and errors,
  per part; the verdicts counted.
- Per parameter (each grid and random key, and with worlds the obstacles, waypoints and
  crossing legs drawn): the same per value (grid keys, choices, world counts) or per bin
  (uniform and normal draws, up to :data:`BINS` equal-width bins), a table and a figure
  ``figures/success-KEY.png`` (success rate against the parameter, one line per part,
  the Wilson interval as error bars).
- Per part and pair of grid keys with two values or more each: a heatmap of the success
  rate, ``figures/heatmap-PART-KEY1-KEY2.png``.
- The first errors, if runs raised.

A run **passed** when its verdict is ``complete`` (every waypoint, no collision, inside the
environment, no divergence: ``waypoint-mpc run`` exits 0); a run that raised did not pass.
Figures are drawn on matplotlib ``Figure`` objects with the Agg canvas (no pyplot state).
"""

from __future__ import annotations

import datetime
import itertools
import math
import re
import secrets
import shutil
import statistics
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass
from functools import partial
from pathlib import Path
from typing import Any

from waypoint_mpc.experiments.sweeps.plan import SweepPlan, column_value
from waypoint_mpc.experiments.sweeps.rows import WORLD_COLUMNS
from waypoint_mpc.experiments.sweeps.store import write_text

BINS = 5
MAX_HEATMAPS = 12
MAX_ERRORS_SHOWN = 20
Z_95 = 1.959963984540054


@dataclass(frozen=True, slots=True)
class ReportInfo:
    """How the sweep went, for the report's header.

    Attributes:
        flown: runs flown by this invocation.
        reused: runs taken from earlier results (``--resume``).
        dropped: earlier runs not in this spec, left out of the results.
        wall_time_s: wall time up to the report [s].
        where: where the runs were flown (the executor's description).
        version: the package version.
        kept_runs: whether ``runs/RUN/`` folders were written.
    """

    flown: int
    reused: int
    dropped: int
    wall_time_s: float
    where: str
    version: str
    kept_runs: bool


@dataclass(frozen=True, slots=True)
class Rate:
    """Counts of a group of runs."""

    runs: int
    passed: int
    collided: int
    errors: int

    @property
    def rate(self) -> float:
        return self.passed / self.runs if self.runs else math.nan

    @property
    def interval(self) -> tuple[float, float]:
        return wilson(self.passed, self.runs)


def wilson(successes: int, n: int, z: float = Z_95) -> tuple[float, float]:
    """The Wilson score interval of a proportion (95 % by default)."""
    if n == 0:
        return (math.nan, math.nan)
    p = successes / n
    denominator = 1.0 + z * z / n
    centre = (p + z * z / (2 * n)) / denominator
    half = z * math.sqrt(p * (1 - p) / n + z * z / (4 * n * n)) / denominator
    return (max(0.0, centre - half), min(1.0, centre + half))


def rate_of(rows: Sequence[Mapping[str, Any]]) -> Rate:
    return Rate(
        runs=len(rows),
        passed=sum(1 for r in rows if r.get("passed") is True),
        collided=sum(1 for r in rows if r.get("collided") is True),
        errors=sum(1 for r in rows if r.get("error") is not None),
    )


# --- grouping --------------------------------------------------------------------------------


def _is_number(value: Any) -> bool:
    return isinstance(value, int | float) and not isinstance(value, bool)


def _label(value: Any) -> str:
    if value is None:
        return "null"
    if isinstance(value, float):
        return f"{value:.4g}"
    return str(value)


@dataclass(frozen=True, slots=True)
class Group:
    """Runs sharing a parameter value (or bin): its label, its position on a numeric axis
    (None: categorical) and its counts."""

    label: str
    x: float | None
    rate: Rate


def groups(rows: Sequence[Mapping[str, Any]], key: str, continuous: bool) -> list[Group]:
    """``rows`` grouped by the value of ``key`` (binned when ``continuous``)."""
    values: list[Any] = [r.get(key) for r in rows]
    numbers = [float(v) for v in values if _is_number(v)]
    if continuous and len(set(numbers)) > BINS:
        lo, hi = min(numbers), max(numbers)
        width = (hi - lo) / BINS
        bins: list[list[Mapping[str, Any]]] = [[] for _ in range(BINS)]
        for row, v in zip(rows, values, strict=True):
            if _is_number(v):
                bins[min(BINS - 1, int((float(v) - lo) / width))].append(row)
        out = []
        for i, members in enumerate(bins):
            a, b = lo + i * width, lo + (i + 1) * width
            label = f"[{a:.3g}, {b:.3g}" + ("]" if i == BINS - 1 else ")")
            out.append(Group(label, (a + b) / 2, rate_of(members)))
        return out
    by_value: dict[Any, list[Mapping[str, Any]]] = {}
    for row, v in zip(rows, values, strict=True):
        by_value.setdefault(v, []).append(row)
    numeric = all(_is_number(v) for v in by_value)
    keys = sorted(by_value, key=lambda v: (float(v) if numeric else 0.0, _label(v)))
    return [Group(_label(v), float(v) if numeric else None, rate_of(by_value[v])) for v in keys]


# --- markdown -----------------------------------------------------------------------------------


def _percent(rate: Rate) -> str:
    if not rate.runs:
        return "\N{EN DASH}"
    lo, hi = rate.interval
    return f"{100 * rate.rate:.1f} % ({100 * lo:.1f}\N{EN DASH}{100 * hi:.1f})"


def _rate_cells(rate: Rate) -> str:
    return f"{rate.runs} | {rate.passed} | {_percent(rate)} | {rate.collided} | {rate.errors}"


RATE_HEADER = "runs | passed | success rate (95 % CI) | collided | errors"


def _table(first: Sequence[str], lines: Sequence[tuple[Sequence[str], Rate]]) -> list[str]:
    head = "| " + " | ".join([*first, RATE_HEADER]) + " |"
    out = [head, "|" + "---|" * (len(first) + 5)]
    out += ["| " + " | ".join([*cells, _rate_cells(rate)]) + " |" for cells, rate in lines]
    return out


def _safe(text: str) -> str:
    return re.sub(r"[^A-Za-z0-9_.+-]", "_", text)


def _part_keys(plan: SweepPlan) -> dict[str, set[str]]:
    """The parameters of each part (its grid and random keys; with worlds, the world's)."""
    return {
        p.name: {*p.grid, *p.random, *(WORLD_COLUMNS if p.worlds is not None else ())}
        for p in plan.parts
    }


def _parameters(plan: SweepPlan, rows: Sequence[Mapping[str, Any]]) -> list[tuple[str, str, bool]]:
    """(key, what it is, continuous) of every parameter the report breaks down by."""
    out = []
    continuous = {
        k for p in plan.parts for k, d in p.random.items() if d.uniform or d.normal is not None
    }
    grid = {k for p in plan.parts for k in p.grid}
    for key in plan.parameters:
        what = "grid" if key in grid else "random"
        out.append((key, what, key in continuous))
    present = {k for r in rows for k, v in r.items() if v is not None}
    out += [(k, "world drawn", False) for k in WORLD_COLUMNS if k in present]
    return out


# --- figures ----------------------------------------------------------------------------------


def _figure(width: float, height: float) -> tuple[Any, Any]:
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.figure import Figure

    figure = Figure(figsize=(width, height), dpi=110, layout="constrained")
    FigureCanvasAgg(figure)
    return figure, figure.add_subplot()


def success_figure(
    key: str, series: Mapping[str, Sequence[Group]], path: Path, continuous: bool
) -> Path:
    """Success rate against ``key``: a line (numeric) or bars (categorical) per part."""
    figure, ax = _figure(6.4, 3.8)
    numeric = all(g.x is not None for gs in series.values() for g in gs)
    labels = list(dict.fromkeys(g.label for gs in series.values() for g in gs))
    width = 0.8 / max(1, len(series))
    for i, (part, gs) in enumerate(series.items()):
        shown = [g for g in gs if g.rate.runs]
        rates = [g.rate.rate for g in shown]
        lows = [max(0.0, g.rate.rate - g.rate.interval[0]) for g in shown]
        highs = [max(0.0, g.rate.interval[1] - g.rate.rate) for g in shown]
        name = part if len(series) > 1 else None
        if numeric:
            xs = [g.x for g in shown]
            ax.errorbar(xs, rates, yerr=[lows, highs], marker="o", capsize=3, label=name)
        else:
            xs = [labels.index(g.label) + (i - (len(series) - 1) / 2) * width for g in shown]
            ax.bar(xs, rates, width=width, yerr=[lows, highs], capsize=3, label=name)
    if not numeric:
        ax.set_xticks(range(len(labels)), labels, rotation=30 if len(labels) > 4 else 0)
    ax.set_ylim(-0.02, 1.02)
    ax.set_xlabel(key + (" (binned)" if continuous and numeric else ""))
    ax.set_ylabel("success rate")
    ax.grid(True, alpha=0.3)
    if len(series) > 1:
        ax.legend(fontsize="small")
    ax.set_title(f"success rate against {key} (95 % Wilson interval)", fontsize="medium")
    figure.savefig(path)
    return path


def heatmap_figure(
    part: str,
    keys: tuple[str, str],
    axes: tuple[Sequence[Any], Sequence[Any]],
    rows: Sequence[Mapping[str, Any]],
    path: Path,
) -> Path:
    """Success rate over two grid keys (rows: ``keys[0]``, columns: ``keys[1]``)."""
    import numpy as np

    first, second = axes
    rates = np.full((len(first), len(second)), np.nan)
    counts = np.zeros((len(first), len(second)), dtype=int)
    cells: dict[tuple[Any, Any], list[Mapping[str, Any]]] = {}
    for row in rows:
        cells.setdefault((row.get(keys[0]), row.get(keys[1])), []).append(row)
    for (i, a), (j, b) in itertools.product(enumerate(first), enumerate(second)):
        rate = rate_of(cells.get((a, b), []))
        counts[i, j] = rate.runs
        if rate.runs:
            rates[i, j] = rate.rate
    figure, ax = _figure(max(4.0, 1.1 * len(second) + 2.5), max(3.0, 0.7 * len(first) + 2.0))
    image = ax.imshow(rates, vmin=0.0, vmax=1.0, cmap="RdYlGn", aspect="auto", origin="lower")
    for i, j in itertools.product(range(len(first)), range(len(second))):
        text = "\N{EN DASH}" if counts[i, j] == 0 else f"{rates[i, j]:.2f}\nn={counts[i, j]}"
        ax.text(j, i, text, ha="center", va="center", fontsize="small")
    ax.set_xticks(range(len(second)), [_label(v) for v in second])
    ax.set_yticks(range(len(first)), [_label(v) for v in first])
    ax.set_xlabel(keys[1])
    ax.set_ylabel(keys[0])
    ax.set_title(f"{part}: success rate", fontsize="medium")
    figure.colorbar(image, ax=ax, label="success rate")
    figure.savefig(path)
    return path


# --- the report ---------------------------------------------------------------------------------


ERROR_COLUMNS = (
    ("tracking_error_rms_m", "tracking error RMS [m]"),
    ("estimation_error_rms_m", "estimation error RMS [m]"),
)
"""Summary figures a sweep with sensors reports the median of, per parameter value."""


def _median_cell(rows: Sequence[Mapping[str, Any]], column: str) -> str:
    values = sorted(float(r[column]) for r in rows if _is_number(r.get(column)))
    if not values:
        return "-"
    n = len(values)
    median = values[n // 2] if n % 2 else 0.5 * (values[n // 2 - 1] + values[n // 2])
    return f"{median:.3g}"


def _error_lines(
    plan: SweepPlan,
    rows: Sequence[Mapping[str, Any]],
    parameters: Sequence[tuple[str, str, bool]],
    own: Mapping[str, set[str]],
    by_part: Mapping[str, Sequence[Mapping[str, Any]]],
) -> list[str]:
    """A sweep whose runs read sensors (``estimation_error_rms_m`` given): the success rate
    beside the median tracking and estimation errors, per part and parameter value."""
    if not any(_is_number(r.get("estimation_error_rms_m")) for r in rows):
        return []
    parts = [p.name for p in plan.parts]
    header = ["part", "value", "runs", "success rate", *(label for _, label in ERROR_COLUMNS)]
    lines = ["## Tracking and estimation error by parameter", ""]
    lines += ["Medians over the runs of each group (failed runs included).", ""]
    for key, _, continuous in parameters:
        if continuous:  # binned draws: the success tables above give their bins
            continue
        lines += [f"### `{key}`", "", "| " + " | ".join(header) + " |"]
        lines.append("|" + "---|" * len(header))
        for part in parts:
            present = by_part[part] if key in own[part] else []
            labels: dict[str, list[Mapping[str, Any]]] = {}
            for row in present:
                labels.setdefault(_label(row.get(key)), []).append(row)
            for label, members in labels.items():
                rate = rate_of(members)
                cells = [f"`{part}`", label, str(rate.runs), _percent(rate)]
                cells += [_median_cell(members, column) for column, _ in ERROR_COLUMNS]
                lines.append("| " + " | ".join(cells) + " |")
        lines.append("")
    return lines


def sweep_report_markdown(
    plan: SweepPlan,
    rows: Sequence[Mapping[str, Any]],
    info: ReportInfo,
    figures: Mapping[str, Path],
    not_drawn: Mapping[str, str] | None = None,
) -> str:
    """``REPORT.md`` (``figures``: figure id -> path relative to the sweep's folder;
    ``not_drawn``: figure id -> why it could not be drawn)."""
    now = datetime.datetime.now(datetime.UTC).strftime("%Y-%m-%d %H:%M UTC")
    reused = f", {info.reused} taken from earlier results" if info.reused else ""
    dropped = (
        f"; {info.dropped} earlier runs not in this spec were left out" if info.dropped else ""
    )
    lines = [f"# Sweep `{plan.name}`", ""]
    if plan.spec.description:
        lines += [plan.spec.description.strip(), ""]
    lines += [
        f"- generated {now} by `waypoint-mpc sweep`, waypoint-mpc {info.version}",
        f"- {len(rows)} runs ({info.flown} flown now{reused}{dropped}) on {info.where}",
        f"- wall time {info.wall_time_s:.1f} s (up to this report)",
        "- every run's row is in `results.parquet`; the spec as run is `spec.yaml`"
        + ("; each run's results folder is `runs/RUN/`" if info.kept_runs else ""),
        "",
        "## Overall",
        "",
    ]
    parts = [p.name for p in plan.parts]
    by_part = {p: [r for r in rows if r.get("part") == p] for p in parts}
    table = [((f"`{p}`",), rate_of(by_part[p])) for p in parts]
    if len(parts) > 1:
        table.append((("**all**",), rate_of(rows)))
    lines += _table(["part"], table)
    verdicts: dict[str, int] = {}
    for row in rows:
        verdicts[str(row.get("verdict"))] = verdicts.get(str(row.get("verdict")), 0) + 1
    counted = ", ".join(f"`{v}` {n}" for v, n in sorted(verdicts.items(), key=lambda x: -x[1]))
    lines += ["", f"Verdicts: {counted}.", ""]
    lines += ["## Success rate by parameter", ""]
    own = _part_keys(plan)
    parameters = _parameters(plan, rows)
    if not parameters:
        lines += ["The spec has no grid or random keys.", ""]
    for key, what, continuous in parameters:
        lines += [f"### `{key}` ({what}{', binned' if continuous else ''})", ""]
        if f"success:{key}" in figures:
            lines += [f"![success rate against {key}]({figures[f'success:{key}'].as_posix()})", ""]
        entries: list[tuple[Sequence[str], Rate]] = []
        for part in parts:
            present = by_part[part] if key in own[part] else []
            if not present:
                continue
            for g in groups(present, key, continuous):
                entries.append(((f"`{part}`", g.label) if len(parts) > 1 else (g.label,), g.rate))
        lines += [*_table(["part", key] if len(parts) > 1 else [key], entries), ""]
    lines += _error_lines(plan, rows, parameters, own, by_part)
    lines += _outcome_tables(plan, rows, parameters, by_part)
    heatmaps = [k for k in figures if k.startswith("heatmap:")]
    if heatmaps:
        lines += ["## Heatmaps", ""]
        for k in heatmaps:
            _, part, first, second = k.split(":", 3)
            lines += [
                f"### `{part}`: `{first}` \N{MULTIPLICATION SIGN} `{second}`",
                "",
                f"![success rate over {first} and {second}]({figures[k].as_posix()})",
                "",
            ]
    failed = [r for r in rows if r.get("error") is not None]
    if failed:
        lines += ["## Errors", "", f"{len(failed)} runs raised; the first ones:", ""]
        lines += ["| run | error |", "|---|---|"]
        for row in failed[:MAX_ERRORS_SHOWN]:
            message = str(row["error"]).replace("|", "\\|").replace("\n", " ")
            lines.append(f"| `{row['run']}` | {message[:300]} |")
        lines.append("")
    if not_drawn:
        lines += ["## Figures not drawn", ""]
        lines += [f"- `{k}`: {why}" for k, why in not_drawn.items()]
        lines.append("")
    lines += [
        "## Definitions",
        "",
        "- **passed**: verdict `complete`: every waypoint reached, no collision, inside the "
        "environment, no divergence (`waypoint-mpc run` exits 0); a run that raised has "
        "verdict `error` (`no-route` when the route planner found none) and did not pass.",
        "- **success rate (95 % CI)**: passed / runs, with the 95 % Wilson score interval.",
        "- **collided**: runs whose dense path entered an obstacle.",
        "- **binned**: uniform and normal draws are grouped in equal-width bins.",
        "",
    ]
    return "\n".join(lines)


OUTCOME_MARKER = "wind.cross_track_rms_m"
"""A sweep whose rows carry this column (runs with a ``wind`` section) gets the outcome
tables of :func:`_outcome_tables`."""


def _median(values: Sequence[Any]) -> str:
    numbers = [float(v) for v in values if _is_number(v) and math.isfinite(float(v))]
    return f"{statistics.median(numbers):.3g}" if numbers else "\N{EN DASH}"


def _outcome_tables(
    plan: SweepPlan,
    rows: Sequence[Mapping[str, Any]],
    parameters: Sequence[tuple[str, str, bool]],
    by_part: Mapping[str, Sequence[Mapping[str, Any]]],
) -> list[str]:
    """With wind: per grid key (and part), runs, success rate, collisions (runs that
    collided), the median of the minimum clearance and of the RMS and largest cross-track
    error (docs/wind.md §8)."""
    if not any(OUTCOME_MARKER in r for r in rows):
        return []
    lines = ["## Outcomes by parameter", ""]
    own = _part_keys(plan)
    for key, what, continuous in parameters:
        if continuous or what != "grid":
            continue  # draws and worlds: the success-rate tables above have them
        head = "| part | " if len(by_part) > 1 else "| "
        lines += [
            f"### `{key}`",
            "",
            head + f"{key} | runs | passed | collided | min clearance [m] (median) | "
            "cross-track RMS [m] (median) | cross-track max [m] (median) |",
            "|---" * (8 if len(by_part) > 1 else 7) + "|",
        ]
        for part, members in by_part.items():
            if key not in own[part] or not members:
                continue
            for g in groups(members, key, False):
                chosen = [r for r in members if _label(r.get(key)) == g.label]
                cells = [
                    g.label,
                    str(g.rate.runs),
                    _percent(g.rate),
                    str(g.rate.collided),
                    _median([r.get("min_clearance_m") for r in chosen]),
                    _median([r.get("wind.cross_track_rms_m") for r in chosen]),
                    _median([r.get("wind.cross_track_max_m") for r in chosen]),
                ]
                prefix = f"| `{part}` | " if len(by_part) > 1 else "| "
                lines.append(prefix + " | ".join(cells) + " |")
        lines.append("")
    return lines


def _draw_figures(
    plan: SweepPlan, rows: Sequence[Mapping[str, Any]], folder: Path
) -> tuple[dict[str, Path], dict[str, str]]:
    """The figures drawn (id -> path) and those that could not be (id -> why): a figure
    that fails is reported, never the end of a sweep whose results are written."""
    figures: dict[str, Path] = {}
    failed: dict[str, str] = {}

    def draw(key: str, figure: Callable[[], Path]) -> None:
        try:
            figures[key] = figure()
        except Exception as exc:
            failed[key] = f"{type(exc).__name__}: {exc}"

    own = _part_keys(plan)
    for key, _, continuous in _parameters(plan, rows):
        series = {
            part: groups(present, key, continuous)
            for part, keys in own.items()
            if key in keys and (present := [r for r in rows if r.get("part") == part])
        }
        if series:
            path = folder / f"success-{_safe(key)}.png"
            draw(f"success:{key}", partial(success_figure, key, series, path, continuous))
    for part in plan.parts:
        keys = [k for k, v in part.grid.items() if len(v) >= 2]
        members = [r for r in rows if r.get("part") == part.name]
        for first, second in itertools.combinations(keys, 2):
            if sum(1 for k in figures if k.startswith("heatmap:")) >= MAX_HEATMAPS:
                break
            axes = (
                [column_value(plan.kinds[first], v) for v in part.grid[first]],
                [column_value(plan.kinds[second], v) for v in part.grid[second]],
            )
            path = folder / f"heatmap-{_safe(part.name)}-{_safe(first)}-{_safe(second)}.png"
            draw(
                f"heatmap:{part.name}:{first}:{second}",
                partial(heatmap_figure, part.name, (first, second), axes, members, path),
            )
    return figures, failed


def write_report(
    out_dir: Path, plan: SweepPlan, rows: Sequence[Mapping[str, Any]], info: ReportInfo
) -> Path:
    """Draw the figures into ``out_dir/figures/`` and write ``out_dir/REPORT.md``."""
    staging = out_dir / f".figures-{secrets.token_hex(4)}"
    staging.mkdir()
    try:
        drawn, not_drawn = _draw_figures(plan, rows, staging)
        target = out_dir / "figures"
        if target.exists():
            shutil.rmtree(target)
        staging.rename(target)
    except BaseException:
        shutil.rmtree(staging, ignore_errors=True)
        raise
    figures = {k: Path("figures") / p.name for k, p in drawn.items()}
    path = out_dir / "REPORT.md"
    write_text(path, sweep_report_markdown(plan, rows, info, figures, not_drawn))
    return path
