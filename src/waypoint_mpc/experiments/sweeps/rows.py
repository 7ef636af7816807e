"""A run's row of ``results.parquet``: its identity, its parameters and its ``summary.json``
flattened to scalar columns.

- ``run``, ``part``, ``repeat``, ``seed``, ``fingerprint``: who the run is (plan.py);
- one column per grid and random key, named by its key path (``mission.speed``);
- with ``worlds``: ``world.obstacles``, ``world.waypoints``, ``world.crossing_legs``, the
  world drawn;
- ``error``: null, or ``Type: message`` when the run raised (then ``verdict`` is ``error``,
  or ``no-route`` when the route planner found none, ``passed`` is false and the summary's
  columns are null);
- every field of ``summary.json``: scalars as they are; a mapping flattened into dotted
  columns (``planning.via_points``); ``axes`` by axis (``axes.x.saturated_time_s``); any
  other list JSON-encoded (``waypoint_times_s``, ``obstacles``, ``legs``, ``failures``);
  a summary field whose name a parameter column already uses gets the prefix ``summary.``;
- ``wall_time_s``: the flight's wall time [s] on its worker.
"""

from __future__ import annotations

import json
from collections.abc import Mapping
from typing import Any

IDENTITY_COLUMNS = ("run", "part", "repeat", "seed", "fingerprint")
WORLD_COLUMNS = ("world.obstacles", "world.waypoints", "world.crossing_legs")
ERROR_COLUMN = "error"
TIMING_COLUMNS = frozenset(
    {"wall_time_s", "step_us_median", "step_us_p99", "solve_us_median", "planning.planning_time_s"}
)
"""Columns that measure time on the machine that flew the run (they vary between runs of
the same sweep; every other column is reproducible)."""

ERROR_MESSAGE_CHARS = 2000


def _flatten(prefix: str, value: Any, out: dict[str, Any]) -> None:
    if isinstance(value, Mapping):
        if not value:
            return
        for key, item in value.items():
            _flatten(f"{prefix}.{key}", item, out)
    elif isinstance(value, list | tuple):
        out[prefix] = json.dumps(value)
    else:
        out[prefix] = value


def flatten_summary(summary: Mapping[str, Any]) -> dict[str, Any]:
    """``summary.json`` as scalar columns (see the module docstring)."""
    out: dict[str, Any] = {}
    for key, value in summary.items():
        axes = isinstance(value, list) and all(
            isinstance(a, Mapping) and "axis" in a for a in value
        )
        if key == "axes" and axes and value:
            for axis in value:
                for field, item in axis.items():
                    if field != "axis":
                        _flatten(f"axes.{axis['axis']}.{field}", item, out)
        else:
            _flatten(key, value, out)
    return out


def identity(
    run: str, part: str, repeat: int, seed: int, fingerprint: str, params: Mapping[str, Any]
) -> dict[str, Any]:
    return {
        "run": run,
        "part": part,
        "repeat": repeat,
        "seed": seed,
        "fingerprint": fingerprint,
        **params,
    }


def result_row(
    head: Mapping[str, Any], summary: Mapping[str, Any], wall_time_s: float
) -> dict[str, Any]:
    """A flown run's row: ``head`` (identity, parameters, world) and its summary."""
    row = {**head, ERROR_COLUMN: None}
    for key, value in flatten_summary(summary).items():
        row[f"summary.{key}" if key in head else key] = value
    row["wall_time_s"] = wall_time_s
    return row


def error_row(head: Mapping[str, Any], exc: BaseException) -> dict[str, Any]:
    """The row of a run that raised: its error, ``passed`` false, ``verdict`` ``error``
    (``no-route`` when the route planner found none)."""
    message = f"{type(exc).__name__}: {exc}"
    verdict = "no-route" if type(exc).__name__ == "NoRouteError" else "error"
    return {
        **head,
        ERROR_COLUMN: message[:ERROR_MESSAGE_CHARS],
        "verdict": verdict,
        "passed": False,
    }
