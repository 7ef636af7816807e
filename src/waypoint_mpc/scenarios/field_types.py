"""The field types of scenario files: every number's range (docs/scenarios.md §3), the run
name and the obstacles path, and the strict base of every model."""

from __future__ import annotations

import os
import re
from pathlib import Path
from typing import Annotated, Any

from pydantic import (
    AfterValidator,
    BaseModel,
    ConfigDict,
    Field,
)

# --- ranges ----------------------------------------------------------------------------
#
# Every number has a range (docs/scenarios.md §3 has the table and the reasons): wide
# enough for any multirotor from a 30 g micro drone to a 1 t cargo lifter and for a
# mission across a 1000 km region, narrow enough that no product of two of them leaves
# float64's comfortable range or sizes an array beyond memory. Bounds marked "domain"
# below are stated in the JSON Schema but checked when the scenario is built, so that
# ``waypoint-mpc check`` reports them as ``invalid-value`` findings with the others.

COORDINATE_LIMIT = 1e6
"""[m] |x|, |y|, |z| of every point (waypoints, environment, obstacles, corridors)."""
FORCE_LIMIT = 1e5
"""[N] |component| of every thrust bound and of the disturbance force."""
ACCELERATION_LIMIT = 1000.0
"""[m/s^2] (about 100 g) the largest thrust bound or disturbance per kilogram."""
MIN_SPEED = 0.01
"""[m/s] the slowest reference speed (1 cm/s): slower never arrives within MAX_TIME."""
MAX_HORIZON = 200
"""[steps] N and M: at most 3M = 600 QP variables (docs/scenarios.md, "QP size")."""
MAX_FACE_ROWS = 50_000
"""QP position rows with ``avoidance: face``: N x (6 + obstacles other than axis-aligned
boxes), one face of every perceived such obstacle per stage (a box's face folds into the
environment rows; the dense row block stays under 240 MB at 3M = 600)."""
MAX_TIME = 1e6
"""[s] the time limit, given or computed from the mission (about 11.6 days)."""
MAX_CONTROL_STEPS = 10_000_000
"""Controller periods per run: time limit / T."""
MAX_LOG_SAMPLES = 20_000_000
"""Dense path samples per run: time limit x log_rate (at most 3.2 GB of quadrotor log)."""
MAX_RK4_STEPS = 1_000_000_000
"""Quadrotor integration steps per run: time limit / integration_step."""
MAX_NAME_LENGTH = 100
"""[characters] of ``name`` (it becomes a folder name)."""
MAX_PATH_LENGTH = 4096
"""[characters] of ``obstacles_file``."""
NORMAL_LIMIT = 1e6
"""|entry| of an H-form normal (rows are normalised)."""
OFFSET_LIMIT = 1e13
"""[m] |offset| of an H-form face: a coordinate times a normal's entry."""
OBSTACLE_FILE_SUFFIXES = (".npz", ".yaml", ".yml")
"""The formats of ``obstacles_file``, by the file's suffix (any case)."""


def number_range(
    ge: float | None = None,
    le: float | None = None,
    gt: float | None = None,
    lt: float | None = None,
    domain_gt: float | None = None,
) -> Any:
    """The range of a finite float (``Annotated[float, number_range(...)]``); ``domain_gt`` is an
    exclusive lower bound stated in the schema but enforced when the scenario is built."""
    extra: dict[str, Any] | None = None if domain_gt is None else {"exclusiveMinimum": domain_gt}
    return Field(ge=ge, le=le, gt=gt, lt=lt, allow_inf_nan=False, json_schema_extra=extra)


Finite = Annotated[float, Field(allow_inf_nan=False)]
Coordinate = Annotated[float, number_range(ge=-COORDINATE_LIMIT, le=COORDINATE_LIMIT)]
Vec3 = tuple[Coordinate, Coordinate, Coordinate]
ForceComponent = Annotated[float, number_range(ge=-FORCE_LIMIT, le=FORCE_LIMIT)]
Force3 = tuple[ForceComponent, ForceComponent, ForceComponent]
Speed = Annotated[float, number_range(le=100.0, domain_gt=0.0)]
"""[m/s] (0, 100]; below MIN_SPEED is refused by :func:`budget_problems`."""
NormalComponent = Annotated[float, number_range(ge=-NORMAL_LIMIT, le=NORMAL_LIMIT)]
Offset = Annotated[float, number_range(ge=-OFFSET_LIMIT, le=OFFSET_LIMIT)]
Seconds = Annotated[float, number_range(ge=0.0, le=MAX_TIME)]
InertiaEntry = Annotated[float, number_range(ge=-1e4, le=1e4)]

_NAME_FORBIDDEN = re.compile(r'[/\\:*?"<>|\x00-\x1f\x7f-\x9f]')


def _safe_name(value: str) -> str:
    """``name`` becomes a folder (``runs/NAME``): refuse what is not one plain name."""
    if not value.strip():
        raise ValueError("must not be empty (it names the results folder)")
    if value != value.strip():
        raise ValueError("must not start or end with spaces")
    if value.startswith("."):
        raise ValueError("must not start with '.' (hidden folders, '..')")
    bad = _NAME_FORBIDDEN.search(value)
    if bad is not None:
        raise ValueError(
            f"must not contain {bad.group()!r}: no path separators, control characters or "
            'any of : * ? " < > | (it names the results folder runs/NAME)'
        )
    return value


RunName = Annotated[
    str,
    Field(
        min_length=1,
        max_length=MAX_NAME_LENGTH,
        json_schema_extra={"pattern": r'^[^/\\.\s:*?"<>|\x00-\x1f]([^/\\:*?"<>|\x00-\x1f]*\S)?$'},
    ),
    AfterValidator(_safe_name),
]


def _obstacles_path(value: str) -> str:
    """``obstacles_file`` as an absolute path (a relative one is relative to the working
    folder here: :func:`load_raw` has already made a file's own relative to its folder)."""
    if "\x00" in value:
        raise ValueError("must not contain a NUL character")
    if Path(value).suffix.lower() not in OBSTACLE_FILE_SUFFIXES:
        raise ValueError(
            "must name an NPZ (.npz) or YAML (.yaml, .yml) file of obstacles (docs/scenarios.md §4)"
        )
    return os.path.abspath(value)


ObstaclesPath = Annotated[
    str,
    Field(
        min_length=1,
        max_length=MAX_PATH_LENGTH,
        json_schema_extra={"pattern": r"\.([nN][pP][zZ]|[yY][aA]?[mM][lL])$"},
    ),
    AfterValidator(_obstacles_path),
]


class StrictModel(BaseModel):
    # Attribute docstrings become the field descriptions of `waypoint-mpc schema`.
    model_config = ConfigDict(extra="forbid", frozen=True, use_attribute_docstrings=True)
