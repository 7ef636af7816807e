"""``waypoint-mpc export``: the route a scenario flies, as a QGroundControl ``.plan`` or a
``QGC WPL 110`` file (docs/missions.md).

The route is the planned one: from a run folder, ``summary.json``'s
``planning.planned_waypoints`` (with ``user_waypoints``) next to its ``scenario.yaml``; from
a scenario, :func:`waypoint_mpc.scenarios.routes.flight_plan` (planned now, or as given when
planning is off). Each user leg's speed goes to every route leg it became, each hold to its
user waypoint's row (:mod:`waypoint_mpc.scenarios.timing`). Local ENU becomes geodetic about
the origin: ``--origin``, else the scenario's ``geodetic_origin`` (what ``import`` records).
A ``.plan`` also gets the environment's horizontal rectangle as its inclusion geofence.
"""

from __future__ import annotations

import json
from dataclasses import dataclass
from pathlib import Path

import numpy as np
from numpy.typing import NDArray

from waypoint_mpc.errors import ConfigError
from waypoint_mpc.missions.geodetic import GeodeticOrigin, ground_to_geodetic
from waypoint_mpc.missions.interchange_limits import (
    MAX_MISSION_FILE_BYTES,
    MAX_MISSION_ITEMS,
    check_file_size,
)
from waypoint_mpc.missions.mavlink_mission import RouteToWrite
from waypoint_mpc.missions.qgc_plan import plan_text
from waypoint_mpc.missions.wpl import wpl_text
from waypoint_mpc.scenarios.loading import load_scenario
from waypoint_mpc.scenarios.problems import ScenarioError
from waypoint_mpc.scenarios.routes import flight_plan
from waypoint_mpc.scenarios.schema import Scenario
from waypoint_mpc.scenarios.timing import route_timing

FloatArray = NDArray[np.float64]
FORMATS = ("plan", "wpl")


@dataclass(frozen=True, slots=True)
class ExportResult:
    """The file's text, the scenario it came from and warnings."""

    text: str
    scenario: Scenario
    rows: int
    warnings: tuple[str, ...]


def route_of(target: str) -> tuple[Scenario, FloatArray, list[int]]:
    """The scenario, the route flown (K, 3) [m] and the row of each user waypoint, from a
    run folder or a scenario (module docstring).

    Raises:
        ScenarioError: unreadable input. NoRouteError: planning finds no route.
    """
    folder = Path(target)
    if folder.is_dir():
        scenario_file = folder / "scenario.yaml"
        if not scenario_file.is_file():
            raise ScenarioError(
                [(target, "scenario.yaml", "not a run folder: it holds no scenario.yaml")],
                target,
            )
        scenario = load_scenario(str(scenario_file))
        summary_file = folder / "summary.json"
        if summary_file.is_file():
            try:
                check_file_size(summary_file, MAX_MISSION_FILE_BYTES, "a summary.json", target)
                summary = json.loads(summary_file.read_text())
            except ConfigError as exc:
                raise ScenarioError([(exc.field, exc.value, exc.reason)], target) from None
            except (json.JSONDecodeError, UnicodeDecodeError, OSError):
                raise ScenarioError(
                    [(str(summary_file), "summary.json", "not valid JSON")], target
                ) from None
            planning = summary.get("planning") if isinstance(summary, dict) else None
            if isinstance(planning, dict) and "planned_waypoints" in planning:
                try:
                    waypoints = np.array(planning["planned_waypoints"], dtype=float).reshape(-1, 3)
                    rows = [int(i) for i in planning["user_waypoints"]]
                except (KeyError, TypeError, ValueError):
                    raise ScenarioError(
                        [
                            (
                                str(summary_file),
                                "planning.planned_waypoints",
                                "not a list of [x, y, z] rows with their user_waypoints",
                            )
                        ],
                        target,
                    ) from None
                return scenario, waypoints, rows
    else:
        scenario = load_scenario(target)
    plan = flight_plan(scenario)
    return scenario, np.array(plan.waypoints), [int(i) for i in plan.user_index]


def export_route(target: str, fmt: str, origin: GeodeticOrigin | None = None) -> ExportResult:
    """The ``fmt`` (``plan`` or ``wpl``) file of ``target``'s route (module docstring)."""
    if fmt not in FORMATS:
        raise ConfigError("--format", fmt, f"choose one of {list(FORMATS)}")
    scenario, waypoints, rows = route_of(target)
    if waypoints.shape[0] > MAX_MISSION_ITEMS or not np.all(np.isfinite(waypoints)):
        raise ConfigError(
            "RUN_OR_SCENARIO",
            f"{waypoints.shape[0]} waypoints",
            f"a route to export must be finite and at most {MAX_MISSION_ITEMS} waypoints",
        )
    if origin is None:
        spec = scenario.geodetic_origin
        if spec is None:
            raise ConfigError(
                "--origin",
                None,
                f"{scenario.name} has no geodetic_origin (it was not imported): pass "
                "--origin lat,lon,alt, the geodetic point of its ENU origin",
            )
        origin = GeodeticOrigin(spec.lat, spec.lon, spec.alt)
    mission = scenario.mission
    speeds, holds = route_timing(mission.leg_speeds, mission.holds_s, rows, waypoints.shape[0])
    k = waypoints.shape[0]
    flown = [mission.speed] * (k - 1) if speeds is None else speeds
    route = RouteToWrite(
        origin=origin,
        waypoints=waypoints,
        leg_speeds=tuple(float(mission.speed if s is None else s) for s in flown),
        holds_s=tuple(holds) if holds is not None else (0.0,) * k,
        speed=float(mission.speed),
        heading_deg=float(mission.heading_deg),
    )
    if fmt == "plan":
        lo, hi = scenario.environment.min, scenario.environment.max
        corners = [(lo[0], lo[1]), (lo[0], hi[1]), (hi[0], hi[1]), (hi[0], lo[1])]  # clockwise
        fence = tuple((float(a), float(b)) for a, b in ground_to_geodetic(origin, corners))
        text, warnings = plan_text(route, fence)
    else:
        text, warnings = wpl_text(route)
    return ExportResult(text, scenario, k, tuple(warnings))
