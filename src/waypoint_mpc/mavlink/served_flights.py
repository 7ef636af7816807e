"""The flights a served vehicle flies, each a scenario of its own (docs/mavlink.md).

A flight's scenario is the served scenario with the flight's waypoints (from where the
vehicle is), route planning on (through the scenario's obstacles), and a time limit from
the flight's length; it passes the pre-flight check or is refused. A mission's waypoints
are its items read as ``import`` reads them, from the item the mission starts at; the
flight reports each item whose waypoint it reaches.
"""

from __future__ import annotations

import math
import re
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
import shapely
from numpy.typing import NDArray

from waypoint_mpc.errors import ConfigError
from waypoint_mpc.guidance.controller import ControlOutput, GuidanceController
from waypoint_mpc.mavlink.mission_transfer import (
    FENCE_VERTEX_EXCLUSION,
    RawItem,
    read_items,
)
from waypoint_mpc.missions.geodetic import GeodeticOrigin, ground_to_geodetic
from waypoint_mpc.missions.mavlink_mission import NAV_LAND, NAV_RETURN_TO_LAUNCH
from waypoint_mpc.scenarios.loading import scenario_from_dict
from waypoint_mpc.scenarios.schema import Scenario
from waypoint_mpc.scenarios.timing import flying_time_limit
from waypoint_mpc.simulation import ExitStatus, SimulationConfig, SimulationResult

FloatArray = NDArray[np.float64]

BRAKE_DECELERATION = 2.0
"""A hold brakes to the point this deceleration [m/s^2] would stop at."""
HOVER_SPEED = 0.3
"""A hold below this speed [m/s] hovers at once."""
_ITEM_LABEL = re.compile(r"item (\d+)")


@dataclass(slots=True)
class PreparedFlight:
    """What the flight engine flies: a controller and its limits, or (offboard) a setpoint
    source; ``observe`` turns a step into (items reached, current item), ``finish`` a
    result into the flight's outcome (``completed``, ``landed`` or ``failed``)."""

    controller: GuidanceController | None
    config: SimulationConfig | None
    observe: Callable[[ControlOutput], tuple[list[int], int | None]]
    finish: Callable[[SimulationResult | None], tuple[str, str]]
    setpoints: Callable[[], FloatArray | None] | None = None
    period: float = 0.1
    """[s] the setpoint flight's period (the scenario controller's)."""
    heading: float = 0.0
    """[rad] the setpoint flight's heading (ENU)."""


def _no_items(out: ControlOutput) -> tuple[list[int], int | None]:
    return [], None


class FlightBuilder:
    """Builds the served vehicle's flights from its scenario."""

    def __init__(
        self, scenario: Scenario, origin: GeodeticOrigin, start: FloatArray, results: Path | None
    ):
        self.scenario = scenario
        self.origin = origin
        self.start = start
        self.results = results
        self.flights = 0

    def flight_scenario(
        self,
        waypoints: Sequence[Sequence[float]] | Sequence[FloatArray],
        speed: float,
        leg_speeds: Sequence[float | None] | None = None,
        holds_s: Sequence[float] | None = None,
    ) -> Scenario:
        data = self.scenario.model_dump(mode="json")
        speeds = (
            None if leg_speeds is None or all(v is None for v in leg_speeds) else list(leg_speeds)
        )
        holds = None if holds_s is None or not any(holds_s) else list(holds_s)
        data["mission"] = {
            **data["mission"],
            "waypoints": [[float(c) for c in w] for w in waypoints],
            "speed": float(speed),
            "leg_speeds": speeds,
            "holds_s": holds,
        }
        data["planning"] = {**data["planning"], "enabled": True, "route": None}
        data["simulation"] = {
            **data["simulation"],
            "max_time": flying_time_limit(np.asarray(waypoints, dtype=float), speed, speeds, holds),
        }
        return scenario_from_dict(data, f"{self.scenario.name} (served flight)")

    def prepare(
        self,
        scenario: Scenario,
        observe: Callable[[ControlOutput], tuple[list[int], int | None]] | None = None,
        landing: bool = False,
        user_rows: Callable[[Any], None] | None = None,
    ) -> PreparedFlight:
        """Check and plan ``scenario``'s flight (ConfigError, NoRouteError: refused)."""
        from waypoint_mpc.evaluation.preflight import check_scenario
        from waypoint_mpc.scenarios.routes import flight_plan

        report = check_scenario(scenario)
        if not report.ok:
            first = report.errors[0]
            raise ConfigError(first.item, first.code, first.message)
        plan = report.plan if report.plan is not None else flight_plan(scenario)
        if user_rows is not None:
            user_rows(plan)
        controller = plan.build_controller(scenario)

        def finish(result: SimulationResult | None) -> tuple[str, str]:
            if result is None:
                return "interrupted", ""
            self._write(scenario, plan, controller, result)
            if result.exit_status is not ExitStatus.COMPLETED:
                return "failed", result.exit_status.message
            return ("landed" if landing else "completed"), ""

        return PreparedFlight(
            controller, scenario.build_simulation_config(), observe or _no_items, finish
        )

    def mission(
        self, items: tuple[RawItem, ...], first: int, speed: float | None, position: FloatArray
    ) -> PreparedFlight:
        mission = read_items(
            items,
            self.origin,
            speed or self.scenario.mission.speed,
            first,
            [float(c) for c in position],
        )
        scenario = self.flight_scenario(
            mission.waypoints, mission.speed, mission.leg_speeds, mission.holds_s
        )
        seqs = [_seq(source) for source in mission.sources]
        tracker = _ItemTracker(seqs)
        last = items[-1].command if items else 0
        landing = last in (NAV_LAND, NAV_RETURN_TO_LAUNCH)
        return self.prepare(scenario, tracker.observe, landing, tracker.set_plan)

    def check_mission(self, items: tuple[RawItem, ...]) -> None:
        """ConfigError when the mission, flown from the start, leaves the environment or
        starts inside an obstacle (what the schema and the model refuse)."""
        mission = read_items(items, self.origin, self.scenario.mission.speed, 0, list(self.start))
        low = np.array(self.scenario.environment.min, dtype=float)
        high = np.array(self.scenario.environment.max, dtype=float)
        for point, source in zip(mission.waypoints, mission.sources, strict=True):
            p = np.array(point)
            if np.any(p < low) or np.any(p > high):
                raise ConfigError(
                    source,
                    [round(float(c), 3) for c in p],
                    f"outside the environment box {low.tolist()} .. {high.tolist()} m (ENU)",
                )
        self.flight_scenario(mission.waypoints, mission.speed, mission.leg_speeds, mission.holds_s)

    def goto(
        self, position: FloatArray, targets: Sequence[FloatArray], landing: bool = False
    ) -> PreparedFlight:
        """Fly from ``position`` through ``targets`` (planned), then hover (or land)."""
        points = [np.asarray(position, dtype=float)]
        for target in targets:
            if float(np.linalg.norm(target - points[-1])) > 1e-3:
                points.append(np.asarray(target, dtype=float))
        if len(points) < 2:
            outcome = "landed" if landing else "completed"
            return PreparedFlight(None, None, _no_items, lambda result: (outcome, ""))
        scenario = self.flight_scenario(points, self.scenario.mission.speed)
        return self.prepare(scenario, landing=landing)

    def brake(self, position: FloatArray, velocity: FloatArray) -> PreparedFlight:
        """A hold: to the point braking at :data:`BRAKE_DECELERATION` stops at."""
        speed = float(np.linalg.norm(velocity))
        if speed < HOVER_SPEED:
            return self.goto(position, [])
        stop = position + velocity * speed / (2.0 * BRAKE_DECELERATION)
        return self.goto(position, [stop])

    def setpoints(self, source: Callable[[], FloatArray | None]) -> PreparedFlight:
        return PreparedFlight(
            None,
            None,
            _no_items,
            lambda result: ("completed", ""),
            setpoints=source,
            period=self.scenario.controller.period,
            heading=math.radians(self.scenario.mission.heading_deg),
        )

    def fence_items(self) -> tuple[RawItem, ...]:
        """Every obstacle's footprint (its convex hull on the ground) as an exclusion polygon
        (``MAV_CMD_NAV_FENCE_POLYGON_VERTEX_EXCLUSION``, frame GLOBAL), for the geofence."""
        items: list[RawItem] = []
        obstacles = self.scenario.build_obstacles()
        for polytope in obstacles:
            vertices = np.asarray(polytope.vertices, dtype=float)
            hull = shapely.MultiPoint([tuple(v) for v in vertices[:, :2]]).convex_hull
            if hull.geom_type != "Polygon":
                continue
            corners = np.array(hull.exterior.coords)[:-1]
            geo = ground_to_geodetic(self.origin, corners)
            for lat, lon in geo:
                items.append(
                    RawItem(
                        len(items),
                        0,
                        FENCE_VERTEX_EXCLUSION,
                        0,
                        1,
                        (float(len(corners)), 0.0, 0.0, 0.0),
                        round(lat * 1e7),
                        round(lon * 1e7),
                        0.0,
                    )
                )
        return tuple(items)

    def _write(
        self,
        scenario: Scenario,
        plan: Any,
        controller: GuidanceController,
        result: SimulationResult,
    ) -> None:
        """The flight as a results folder under ``results`` (when asked for)."""
        if self.results is None:
            return
        from waypoint_mpc.evaluation.runs import RunOutcome, summarize_flight
        from waypoint_mpc.reports.run_folder import write_outputs

        self.flights += 1
        outcome = RunOutcome(
            scenario=scenario,
            plan=plan,
            mission=controller.mission,
            obstacles=controller.obstacles.obstacles,
            acceleration_box=controller.acceleration_box,
            result=result,
            summary=summarize_flight(scenario, plan, controller, result),
            wall_time_s=0.0,
        )
        folder = self.results / f"flight-{self.flights:03d}"
        folder.mkdir(parents=True, exist_ok=True)
        write_outputs(outcome, folder, overwrite=True, figure=False)


def _seq(source: str) -> int | None:
    match = _ITEM_LABEL.fullmatch(source)
    return int(match.group(1)) if match else None


class _ItemTracker:
    """Route rows passed -> the items whose waypoints they are (MISSION_ITEM_REACHED)."""

    def __init__(self, seqs: list[int | None]):
        self.seqs = seqs  # per user waypoint, its item (None: the start)
        self.user_of_row: dict[int, int] = {}
        self.passed = 1

    def set_plan(self, plan: Any) -> None:
        self.user_of_row = {int(row): j for j, row in enumerate(plan.user_index)}

    def observe(self, out: ControlOutput) -> tuple[list[int], int | None]:
        d = out.diagnostics
        passed = d.target + (1 if d.finished else 0)
        reached: list[int] = []
        for row in range(self.passed, passed):
            j = self.user_of_row.get(row)
            seq = self.seqs[j] if j is not None else None
            if seq is not None:
                reached.append(seq)
        self.passed = max(self.passed, passed)
        current = next(
            (
                self.seqs[j]
                for row, j in sorted(self.user_of_row.items())
                if row >= d.target and self.seqs[j] is not None
            ),
            None,
        )
        return reached, current
