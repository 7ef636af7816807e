"""Per-leg speeds and per-waypoint holds of a mission, and how they map onto a route.

``mission.leg_speeds`` gives one speed [m/s] per leg between the user's waypoints (null
entries: the mission speed) and ``mission.holds_s`` one hold time [s] per user waypoint
(the target stays there this long after the waypoint is first reached). A planned route
inserts via-points: a user leg's speed applies to every route leg it became, and a hold to
the route row of its user waypoint (via-points hold nothing).
"""

from __future__ import annotations

import itertools
from collections.abc import Sequence

import numpy as np

from waypoint_mpc.errors import ConfigError


def check_timing(
    leg_speeds: Sequence[float | None] | None, holds_s: Sequence[float] | None, n_user: int
) -> None:
    """``ConfigError`` naming ``mission.leg_speeds`` or ``mission.holds_s`` when its length
    is not one per user leg (``n_user - 1``) or one per user waypoint (``n_user``)."""
    if leg_speeds is not None and len(leg_speeds) != n_user - 1:
        raise ConfigError(
            "mission.leg_speeds",
            list(leg_speeds),
            f"{len(leg_speeds)} entries: give one per leg between the user's waypoints "
            f"({n_user - 1}), null for the mission speed",
        )
    if holds_s is not None and len(holds_s) != n_user:
        raise ConfigError(
            "mission.holds_s",
            list(holds_s),
            f"{len(holds_s)} entries: give one per user waypoint ({n_user}), 0 for no hold",
        )


def route_timing(
    leg_speeds: Sequence[float | None] | None,
    holds_s: Sequence[float] | None,
    user_index: Sequence[int] | np.ndarray,
    n_rows: int,
) -> tuple[list[float | None] | None, list[float] | None]:
    """The user's speeds and holds on a route of ``n_rows`` rows whose user waypoint ``i``
    is row ``user_index[i]``: (one speed or None per route leg, one hold per row), each None
    when the user gave none."""
    index = [int(i) for i in user_index]
    check_timing(leg_speeds, holds_s, len(index))
    if (leg_speeds is not None or holds_s is not None) and (
        any(b <= a for a, b in itertools.pairwise(index))
        or (index and (index[0] < 0 or index[-1] >= n_rows))
    ):
        raise ConfigError(
            "planning.route.user_waypoints",
            index,
            f"must increase within the {n_rows} rows of mission.waypoints",
        )
    speeds: list[float | None] | None = None
    if leg_speeds is not None:
        speeds = [None] * (n_rows - 1)
        for leg, speed in enumerate(leg_speeds):
            for row in range(index[leg], index[leg + 1]):
                speeds[row] = speed
    holds: list[float] | None = None
    if holds_s is not None:
        holds = [0.0] * n_rows
        for i, hold in enumerate(holds_s):
            holds[index[i]] = float(hold)
    return speeds, holds


def flying_time_limit(
    waypoints: Sequence[Sequence[float]] | np.ndarray,
    speed: float,
    leg_speeds: Sequence[float | None] | None,
    holds_s: Sequence[float] | None,
) -> float:
    """The default time limit [s] from a scenario's own fields, as the simulator's
    ``default_time_limit`` computes it from the mission: 3 x the sum of each leg's length
    over its speed (null entries, or a list of the wrong length: ``speed``), plus the
    holds, plus 20 s."""
    lengths = np.linalg.norm(np.diff(np.asarray(waypoints, dtype=float), axis=0), axis=1)
    speeds = np.full(lengths.shape, speed)
    if leg_speeds is not None and len(leg_speeds) == lengths.size:
        speeds = np.array([speed if v is None else v for v in leg_speeds], dtype=float)
    holds = float(sum(holds_s)) if holds_s is not None else 0.0
    with np.errstate(divide="ignore", invalid="ignore", over="ignore"):
        return 3.0 * float(np.sum(lengths / speeds)) + holds + 20.0


def time_limit(
    waypoints: Sequence[Sequence[float]],
    speed: float,
    leg_speeds: Sequence[float | None] | None,
    holds_s: Sequence[float] | None,
) -> float | None:
    """A ``simulation.max_time`` [s] to write into an imported scenario: the
    :func:`flying_time_limit`, or None when the mission speed alone gives it (no leg slower
    than ``speed``, no hold)."""
    slower = any(v is not None and v < speed for v in leg_speeds or ())
    if not slower and not any(holds_s or ()):
        return None
    return flying_time_limit(waypoints, speed, leg_speeds, holds_s)
