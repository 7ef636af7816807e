"""Pre-flight feasibility checks of a scenario, in the spirit of PX4's mission checker.

:func:`check_scenario` looks at a scenario before it flies and returns a
:class:`CheckReport` holding every problem it finds, never only the first. It works from
the scenario's fields, so a scenario whose mission or controller cannot even be built (a
repeated waypoint, a thrust box that cannot hold hover) is reported, not raised.

Items name what is wrong: a field path as ``--set`` writes it (``mission.waypoints.3``,
``controller.thrust``), a leg ``leg 2->3`` (the straight segment from ``mission.waypoints.2``
to ``mission.waypoints.3``; indices are 0-based like ``--set``'s), an obstacle
``obstacles.0 (name)`` (``obstacles_file.17 (name)`` for one of ``obstacles_file``), or a
leg against an obstacle ``leg 2->3, obstacles.0 (name)``.

Codes (their string values are stable; errors make ``waypoint-mpc check`` exit with 1 and
``waypoint-mpc run`` refuse to fly without ``--force``):

==================================  ========  ================================================
code                                severity  meaning
==================================  ========  ================================================
``invalid-value``                   error     a field the model refuses (speed <= 0, a flat
                                              obstacle, fewer than two waypoints, N < M, ...)
``waypoint-duplicate``              error     a waypoint equals the one before it: that leg
                                              has no direction (``Mission`` refuses it)
``waypoint-outside-environment``    error     a waypoint (the start included) lies outside
                                              the environment box ``r_min <= r <= r_max``
``waypoint-in-obstacle``            error     a waypoint lies in an obstacle or on its boundary
``leg-crosses-obstacle``            error     a leg meets an obstacle (exact clipping of the
                                              segment, boundary included); only when
                                              planning is off: the planner routes around
``no-route``                        error     planning is on and no route keeps the
                                              clearance (a waypoint enclosed, a clearance
                                              too large), or a planned route's corridor
                                              does not hold its leg
``hover-infeasible``                error     ``u = 0`` is outside the acceleration box on an
                                              axis: ``m g`` is not inside the thrust box
``disturbance-uncompensable``       error     the thrust box cannot cancel the constant
                                              disturbance force: no position can be held
``waypoint-repeated``               warning   a waypoint equals an earlier, non-adjacent one
                                              (fine for out-and-back missions; else a slip)
``leg-shorter-than-detection``      warning   a leg is shorter than ``lambda``: reaching one
                                              end may count as reaching the other
``no-exterior-face``                warning   an obstacle near a leg has no face whose
                                              exterior holds both of its waypoints (the
                                              assumption of docs/method.md §4 eq. 4.22)
``braking-distance``                warning   at the reference speed the velocity into the
                                              face the controller will impose cannot be
                                              cancelled within the perception radius
``braking-wind``                    warning   separating and corridor modes with a steady
                                              disturbance: at a waypoint where the vehicle
                                              stops, stopping from the leg's speed with the
                                              authority the wind leaves along the leg takes
                                              more than the room: the leg plus the free
                                              distance beyond the waypoint to the
                                              environment box or the first obstacle; at
                                              one where it turns, cancelling the closing
                                              speed on the face the leg heads into, the
                                              wind blowing into it, takes more than the
                                              distance from the leg's start to that face
``avoidance-off``                   warning   ``beta = 0`` with obstacles: none is avoided
``obstacle-outside-environment``    warning   an obstacle lies wholly outside the environment
``wind-authority``                  warning   with a ``wind`` section: the drag of the mean
                                              wind plus 3 sigma_u of turbulence on the
                                              hovering vehicle needs more lateral thrust
                                              than the thrust box gives (docs/wind.md §6)
``estimator-without-sensors``       error     ``controller.estimator: kalman`` with ideal
                                              sensors: nothing feeds it (method.md §13)
``sensors-unread``                  warning   simulated sensors with ``estimator: exact``:
                                              only logged, the controller reads the truth
``moving-obstacle-at-start``        error     a moving obstacle holds the vehicle's start
                                              position at t = 0 (docs/moving.md)
==================================  ========  ================================================

Decisions:

- **Boundary counts as contact.** A waypoint on an obstacle's surface, or a leg running
  along a face, is reported like one inside: the collision analysis counts time on the
  boundary as time inside, and a real vehicle has a size.
- **A disturbance the thrust cannot cancel is an error**, not a warning: with a constant
  force the vehicle then drifts away from every waypoint and can never settle at the last.
- **"Near a leg"** means within ``beta + lambda`` of the segment: the target passes to
  ``w_{j+1}`` anywhere in the ball ``lambda`` around ``w_j``, the path cuts corners and
  overshoots waypoints by about as much, and an obstacle is perceived within ``beta`` of the
  position. Obstacles farther from a leg are never perceived while it is flown. A leg that
  crosses an obstacle is reported only as ``leg-crosses-obstacle`` for that obstacle.
- **Only near obstacles are visited.** A waypoint is tested against the obstacles whose
  bounding box holds it, a leg against those whose box comes within its search radius
  (``beta + lambda`` for the face rule, else the contact tolerance), found by the
  obstacles' grid (``world.spatial_index``) along the leg piece by piece: the others can
  have no finding, so a city of thousands of buildings costs the few along the mission.
- **Braking** (``braking-distance``, for obstacles near a leg that has an exterior face):
  the constraint of docs/method.md §4 is one half-space, so only the velocity component into its
  face must be cancelled, not the whole speed. The face is the one the controller picks
  (``avoidance.choose_face``) where the leg first comes near the obstacle; the closing
  speed is ``v_c = v max(0, -d . n)`` (``d`` the leg's unit direction, ``n`` the face's
  outward normal); ``a`` is the largest acceleration the thrust box gives along ``n``, the
  disturbance included (:func:`braking_deceleration`). The warning fires when
  ``v_c^2 / (2 a) > beta - margin - v_c T``: the face is first imposed at most ``beta``
  away, perception is sampled every ``T`` so it may come ``v_c T`` later, and the face is
  pushed out by the controller's face margin (``obstacle_margin``, by default
  ``T^2/8 max|u|``). It is a worst case: it assumes the vehicle is still at ``v`` when it
  perceives the obstacle (one slowing for a waypoint just before the face needs less, one
  overshooting a waypoint towards it needs this).
- **Braking against the wind** (``braking-wind``, separating and corridor modes, a nonzero
  ``disturbance.force``): their braking reference and corner speeds plan with the braking
  box, the acceleration box shifted by ``a_d = F_d / m`` (docs/method.md §11.3), so the
  reference stops at a stop waypoint (the last, or one with a hold) with what the wind
  leaves. At a stop waypoint ``b`` of a leg ``a -> b`` flown at ``v``, with ``e`` the
  leg's direction and ``a_net`` the largest net deceleration against ``e``
  (:func:`braking_deceleration` along ``-e``, the disturbance included), the warning fires
  when ``v^2 / (2 a_net) > |b - a| + d_ahead``, ``d_ahead`` the free distance from ``b``
  along ``e`` to the environment box or the first obstacle on that ray: entering the leg
  at ``v``, not even the whole thrust box stops the vehicle before what lies beyond. A
  warning, not an error: the reference slows down from the leg's start, and the check
  assumes the worst case of arriving at ``v``. At a waypoint where the vehicle does not
  stop (it turns onto the next leg) the obstacle met is the one the leg heads into: the
  first face on the same ray, met ``d_ahead`` beyond ``b``, with ``n`` its unit normal
  (outward, towards the leg; a face of the environment box counts too). When the wind
  blows into it (``a_d . n < 0``), the leg closes on it at ``v_c = v (-e . n)``, and
  ``a_n`` is the largest net acceleration along ``n`` (:func:`braking_deceleration`, the
  disturbance included); the warning (item ``leg j->j+1, obstacles.k (name)``, or
  ``leg j->j+1, environment``) fires when ``v_c^2 / (2 a_n) > (|b - a| + d_ahead)(-e . n)``,
  the distance from the leg's start to the face's plane: entering the leg at ``v`` and
  not turning in time, not even the whole thrust box cancels the closing speed before the
  face. Faces the wind does not blow into are left to ``braking-distance`` (face mode) and
  the braking reference. Legs are the mission's as written (with planning on, the route
  bends them around obstacles at ``c``, whose default is sized with the wind).
- ``beta = 0``: only ``avoidance-off`` is reported for the obstacles; the face and braking
  checks concern avoidance and are skipped.
- **Planning.** With ``planning.enabled`` the legs the user wrote are not what flies: the
  planner is run here (exactly as ``run`` will) and its failure is the ``no-route`` error,
  with the planner's item (``mission.waypoints.3``, ``leg 2->3``, ``environment``) and
  reason. The face and braking checks concern the study's face rule and are made only
  with ``controller.avoidance: face``.
"""

from __future__ import annotations

import enum
import functools
import itertools
import math
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from typing import Any, TypeVar

import numpy as np
from numpy.typing import NDArray

from waypoint_mpc.errors import ConfigError, short_repr
from waypoint_mpc.evaluation.sensing_preflight import estimator_without_sensors, sensors_unread
from waypoint_mpc.evaluation.wind_preflight import wind_authority_problem
from waypoint_mpc.guidance.avoidance import AvoidanceMode, FaceRule, choose_face
from waypoint_mpc.guidance.commands import GRAVITY
from waypoint_mpc.guidance.constraints import ThrustLimits, ThrustPyramid
from waypoint_mpc.planning import NoRouteError
from waypoint_mpc.scenarios.budget import budget_problems
from waypoint_mpc.scenarios.moving_section import build_moving_obstacles, start_problems
from waypoint_mpc.scenarios.obstacle_files import FIELD as FILE_FIELD
from waypoint_mpc.scenarios.routes import FlightPlan, flight_plan
from waypoint_mpc.scenarios.schema import Scenario
from waypoint_mpc.scenarios.sections import ThrustSpec
from waypoint_mpc.scenarios.timing import check_timing
from waypoint_mpc.world.environment import EnvironmentBox
from waypoint_mpc.world.obstacle_set import ObstacleSet, as_obstacle_set
from waypoint_mpc.world.polytope import Polytope

FloatArray = NDArray[np.float64]
T = TypeVar("T")

_ON_FACE_TOLERANCE = 1e-9
"""[m] a point this close to a face plane counts as on its exterior side (as in avoidance)."""

_CONTACT_TOLERANCE = 1e-9
"""[m] a leg this close to an obstacle touches it."""

_QUERY_SLACK = 1e-6
"""[m] the spatial queries look this much farther than needed, so that rounding in the
pieces of a leg never drops an obstacle (the exact tests below decide)."""

_PIECE_MIN = 1.0
"""[m] a leg is queried in pieces about as long as the search radius, at least this ..."""

_MAX_PIECES = 100_000
"""... and in at most this many pieces (a leg of hundreds of kilometres)."""


class Severity(enum.Enum):
    ERROR = "error"
    WARNING = "warning"


class CheckCode(enum.Enum):
    """What a finding is about; the values are stable (see the module docstring)."""

    INVALID_VALUE = "invalid-value"
    WAYPOINT_DUPLICATE = "waypoint-duplicate"
    WAYPOINT_OUTSIDE_ENVIRONMENT = "waypoint-outside-environment"
    WAYPOINT_IN_OBSTACLE = "waypoint-in-obstacle"
    LEG_CROSSES_OBSTACLE = "leg-crosses-obstacle"
    HOVER_INFEASIBLE = "hover-infeasible"
    DISTURBANCE_UNCOMPENSABLE = "disturbance-uncompensable"
    WAYPOINT_REPEATED = "waypoint-repeated"
    LEG_SHORTER_THAN_DETECTION = "leg-shorter-than-detection"
    NO_EXTERIOR_FACE = "no-exterior-face"
    BRAKING_DISTANCE = "braking-distance"
    BRAKING_WIND = "braking-wind"
    AVOIDANCE_OFF = "avoidance-off"
    OBSTACLE_OUTSIDE_ENVIRONMENT = "obstacle-outside-environment"
    NO_ROUTE = "no-route"
    WIND_AUTHORITY = "wind-authority"
    ESTIMATOR_WITHOUT_SENSORS = "estimator-without-sensors"
    SENSORS_UNREAD = "sensors-unread"
    # A fleet's own (evaluation.fleet_preflight, docs/fleet.md §7):
    VEHICLE_NAME_REPEATED = "vehicle-name-repeated"
    VEHICLES_TOO_CLOSE = "vehicles-too-close"
    FLEET_INVALID = "fleet-invalid"
    MOVING_OBSTACLE_AT_START = "moving-obstacle-at-start"


@dataclass(frozen=True, slots=True)
class Finding:
    """One problem of a scenario.

    Attributes:
        code: what kind of problem.
        severity: an error stops ``run``; a warning is worth a look.
        item: the offending item (a field path, ``leg j->k``, ``obstacles.i (name)``).
        message: what is wrong, with the numbers, and how to fix it.
    """

    code: CheckCode
    severity: Severity
    item: str
    message: str

    def to_dict(self) -> dict[str, str]:
        return {
            "code": self.code.value,
            "severity": self.severity.value,
            "item": self.item,
            "message": self.message,
        }


@dataclass(frozen=True, slots=True)
class CheckReport:
    """Every finding of :func:`check_scenario`, errors first; ``plan`` is the flight plan
    the check made on the way (planning on and a route found), so that ``run`` flies it
    instead of planning the same route again."""

    findings: tuple[Finding, ...]
    plan: FlightPlan | None = field(default=None, compare=False)

    @property
    def errors(self) -> tuple[Finding, ...]:
        return tuple(f for f in self.findings if f.severity is Severity.ERROR)

    @property
    def warnings(self) -> tuple[Finding, ...]:
        return tuple(f for f in self.findings if f.severity is Severity.WARNING)

    @property
    def ok(self) -> bool:
        """No errors (warnings allowed)."""
        return not self.errors

    def codes(self) -> set[CheckCode]:
        return {f.code for f in self.findings}

    def to_dict(self) -> dict[str, Any]:
        return {
            "ok": self.ok,
            "errors": len(self.errors),
            "warnings": len(self.warnings),
            "findings": [f.to_dict() for f in self.findings],
        }


# --- loading without building ----------------------------------------------------------


# --- physics helpers -------------------------------------------------------------------


def braking_deceleration(
    accel_lower: FloatArray,
    accel_upper: FloatArray,
    direction: FloatArray,
    disturbance_accel: FloatArray,
) -> float:
    """Largest acceleration ``s`` [m/s^2] the plant can sustain along ``direction``.

    The plant accelerates at ``u + a_d`` (``u`` the commanded acceleration inside the box
    ``accel_lower <= u <= accel_upper`` [m/s^2], gravity included, ``a_d = F_d / m`` the
    disturbance's); this is the largest ``s`` with ``s * direction - a_d`` inside the box,
    axis by axis. ``direction`` is a unit 3-vector. Assumes ``-a_d`` lies in the box (the
    disturbance can be cancelled), so the answer is >= 0.
    """
    best = math.inf
    for i in range(3):
        n = float(direction[i])
        if abs(n) < 1e-12:
            continue
        limit = accel_upper[i] if n > 0.0 else accel_lower[i]
        best = min(best, (float(limit) + float(disturbance_accel[i])) / n)
    return max(best, 0.0)


def _segment_distance(obstacle: Polytope, a: FloatArray, b: FloatArray) -> tuple[float, float]:
    """Smallest distance [m] from the segment ``a -> b`` to ``obstacle`` and its parameter t.

    The distance from a point moving on a line to a convex set is convex in t, so a bounded
    scalar search converges to it; every evaluation is exact (``Polytope.distance``).
    """
    from scipy.optimize import minimize_scalar

    def at(t: float) -> float:
        return obstacle.distance(a + t * (b - a))

    candidates = [(at(0.0), 0.0), (at(1.0), 1.0)]
    res = minimize_scalar(at, bounds=(0.0, 1.0), method="bounded", options={"xatol": 1e-10})
    candidates.append((float(res.fun), float(res.x)))
    distance, t = min(candidates)
    return distance, t


def _first_within(
    obstacle: Polytope, a: FloatArray, b: FloatArray, radius: float, t_min: float
) -> float:
    """Smallest t in [0, t_min] with the point of ``a -> b`` within ``radius`` of ``obstacle``
    (the distance is convex in t and within ``radius`` at ``t_min``): bisection."""
    if obstacle.distance(a) <= radius:
        return 0.0
    lo, hi = 0.0, t_min
    for _ in range(60):
        mid = 0.5 * (lo + hi)
        if obstacle.distance(a + mid * (b - a)) <= radius:
            hi = mid
        else:
            lo = mid
    return hi


# --- the checker -----------------------------------------------------------------------


class _Collector:
    def __init__(self) -> None:
        self.findings: list[Finding] = []
        self.plan: FlightPlan | None = None

    def add(self, code: CheckCode, severity: Severity, item: str, message: str) -> None:
        self.findings.append(Finding(code, severity, item, message))

    def error(self, code: CheckCode, item: str, message: str) -> None:
        self.add(code, Severity.ERROR, item, message)

    def warning(self, code: CheckCode, item: str, message: str) -> None:
        self.add(code, Severity.WARNING, item, message)

    def has_errors(self) -> bool:
        return any(f.severity is Severity.ERROR for f in self.findings)

    def build(self, make: Callable[[], T], skip_fields: Sequence[str] = ()) -> T | None:
        """``make()``, or None with an ``invalid-value`` finding if it raises ConfigError."""
        try:
            return make()
        except ConfigError as exc:
            if exc.field not in skip_fields and not any(
                f.code is CheckCode.INVALID_VALUE and f.item == exc.field for f in self.findings
            ):
                self.error(
                    CheckCode.INVALID_VALUE, exc.field, f"{short_repr(exc.value)}: {exc.reason}"
                )
            return None

    def report(self) -> CheckReport:
        ordered = sorted(self.findings, key=lambda f: f.severity is not Severity.ERROR)
        return CheckReport(tuple(ordered), self.plan)


def _fmt(vector: Sequence[float] | FloatArray) -> str:
    return "[" + ", ".join(f"{float(x) + 0.0:.4g}" for x in vector) + "]"  # no "-0"


def _positive(value: float) -> bool:
    return math.isfinite(value) and value > 0.0


def _check_moving_obstacles(out: _Collector, scenario: Scenario, waypoints: FloatArray) -> None:
    """``moving_obstacles`` (docs/moving.md): each must build, none may hold the start
    position at t = 0, and they need the separating mode."""
    if not scenario.moving_obstacles:
        return
    built = out.build(lambda: build_moving_obstacles(scenario.moving_obstacles))
    if built is None:
        return
    if waypoints.shape[0]:
        for item, _, reason in start_problems(built, waypoints[0]):
            out.error(CheckCode.MOVING_OBSTACLE_AT_START, item, reason)
    if scenario.controller.avoidance is not AvoidanceMode.SEPARATING:
        out.error(
            CheckCode.INVALID_VALUE,
            "controller.avoidance",
            f"{scenario.controller.avoidance.value}: moving_obstacles need separating",
        )


def check_scenario(scenario: Scenario) -> CheckReport:
    """Every feasibility problem of ``scenario`` (see the module docstring for the codes).

    Pure: builds nothing it keeps and flies nothing. Never raises for a scenario that passed
    schema validation (``Scenario.model_validate``); what cannot be built is a finding.
    """
    out = _Collector()
    # The run's size (time limit, steps, samples, acceleration per kg): the loader refuses
    # these, but a Scenario validated directly may still carry them.
    try:
        budget = budget_problems(scenario)
    except ConfigError as exc:  # an obstacles file that cannot be read: nothing to size
        out.error(CheckCode.INVALID_VALUE, exc.field, f"{short_repr(exc.value)}: {exc.reason}")
        return out.report()
    for path, value, reason in budget:
        out.error(CheckCode.INVALID_VALUE, path, f"{short_repr(value)}: {reason}")
    if budget:
        return out.report()
    _check_sensing(out, scenario)
    mission = scenario.mission
    waypoints = np.array(mission.waypoints, dtype=float).reshape(-1, 3)

    # Values the model refuses, each reported once (the checks below skip what is missing).
    environment = out.build(
        lambda: EnvironmentBox(
            np.array(scenario.environment.min), np.array(scenario.environment.max)
        )
    )
    thrust = out.build(scenario.controller.thrust.build)
    obstacles, labels = _build_obstacles(out, scenario)
    if waypoints.shape[0] < 2:
        out.error(
            CheckCode.INVALID_VALUE,
            "mission.waypoints",
            f"{waypoints.shape[0]} waypoint(s): a mission needs at least two",
        )
    speed_ok = _positive(mission.speed)
    if not speed_ok:
        out.error(
            CheckCode.INVALID_VALUE,
            "mission.speed",
            f"{mission.speed!r}: the reference speed must be > 0 [m/s]",
        )
    lam_ok = _positive(mission.detection_radius)
    if not lam_ok:
        out.error(
            CheckCode.INVALID_VALUE,
            "mission.detection_radius",
            f"{mission.detection_radius!r}: lambda must be > 0 [m]",
        )
    mass = scenario.vehicle.resolved_mass
    # The remaining controller fields, validated with a stand-in thrust box (and
    # environment) that holds hover, so that the thrust checks below report the thrust.
    standin = scenario.model_copy(
        update={
            "controller": scenario.controller.model_copy(
                update={
                    "thrust": ThrustSpec(
                        min=(-1.0, -1.0, 0.5 * abs(mass) * GRAVITY),
                        max=(1.0, 1.0, 2.0 * abs(mass) * GRAVITY + 1.0),
                    )
                }
            ),
            "environment": scenario.environment
            if environment is not None
            else scenario.environment.model_copy(update={"min": (-1, -1, -1), "max": (1, 1, 1)}),
        }
    )
    out.build(standin.build_controller_config)
    route = scenario.planning.route
    out.build(
        lambda: check_timing(
            mission.leg_speeds,
            mission.holds_s,
            len(route.user_waypoints) if route is not None else waypoints.shape[0],
        )
    )
    out.build(scenario.build_simulation_config)
    out.build(scenario.build_plant)
    # The real configuration, for the face margin; None if the thrust cannot hold hover.
    config = out.build(scenario.build_controller_config, skip_fields=("controller.thrust",))

    beta = scenario.controller.perception_radius
    beta_ok = math.isfinite(beta) and beta >= 0.0

    _check_waypoints(
        out, waypoints, environment, obstacles, labels, mission.detection_radius, lam_ok
    )
    accel = _check_thrust(out, thrust, mass, np.array(scenario.disturbance.force, dtype=float))
    n_obstacles = len(scenario.obstacles) + sum(
        label.startswith(f"{FILE_FIELD}.") for label in labels
    )
    if beta_ok and beta == 0.0 and n_obstacles:
        out.warning(
            CheckCode.AVOIDANCE_OFF,
            "controller.perception_radius",
            f"beta = 0 switches obstacle avoidance off: none of the {n_obstacles} "
            "obstacle(s) will be avoided; set controller.perception_radius > 0 [m] to avoid them",
        )
    planning = scenario.planning.enabled
    _check_legs(
        out,
        waypoints,
        obstacles,
        labels,
        crossing_is_error=not planning,
        face_rule=scenario.controller.avoidance is AvoidanceMode.FACE,
        beta=beta if beta_ok else 0.0,
        lam=mission.detection_radius if lam_ok else 0.0,
        speed=mission.speed if speed_ok else None,
        period=scenario.controller.period,
        margin=config.face_margin if config is not None else None,
        accel=accel,
    )
    if (
        accel is not None
        and environment is not None
        and speed_ok
        and scenario.controller.avoidance is not AvoidanceMode.FACE
    ):
        _check_wind_braking(out, scenario, waypoints, environment, obstacles, labels, accel)
    if thrust is not None and not out.has_errors():
        problem = wind_authority_problem(scenario, thrust)
        if problem is not None:
            out.warning(CheckCode.WIND_AUTHORITY, "wind", problem)
    if planning and environment is not None and not out.has_errors():
        _check_route(out, scenario)
    _check_planned_route(out, scenario, waypoints)
    _check_moving_obstacles(out, scenario, waypoints)
    if environment is not None and len(obstacles):
        # Every obstacle's vertex extremes at once (as each one's vertices.min/max).
        heads = obstacles.vertex_starts[:-1]
        lows = np.minimum.reduceat(obstacles.vertices, heads, axis=0)
        highs = np.maximum.reduceat(obstacles.vertices, heads, axis=0)
        outside = np.any(lows > environment.upper, axis=1) | np.any(
            highs < environment.lower, axis=1
        )
        for k in np.flatnonzero(outside).tolist():
            out.warning(
                CheckCode.OBSTACLE_OUTSIDE_ENVIRONMENT,
                labels[k],
                f"spans {_fmt(lows[k])} to {_fmt(highs[k])} m, wholly outside the environment "
                f"{_fmt(environment.lower)} to {_fmt(environment.upper)} m: it can never "
                "be met; check its coordinates (or remove it)",
            )
    return out.report()


def _check_sensing(out: _Collector, scenario: Scenario) -> None:
    """``estimator-without-sensors`` and ``sensors-unread`` (docs/method.md §13)."""
    unfed = estimator_without_sensors(scenario)
    if unfed is not None:
        out.error(CheckCode.ESTIMATOR_WITHOUT_SENSORS, "controller.estimator", unfed)
    unread = sensors_unread(scenario)
    if unread is not None:
        out.warning(CheckCode.SENSORS_UNREAD, "sensors", unread)


def _build_obstacles(out: _Collector, scenario: Scenario) -> tuple[ObstacleSet, list[str]]:
    """The obstacles that can be built, stacked, and their labels (same order):
    ``obstacles.3 (name)`` for ``obstacles``, then ``obstacles_file.17 (name)`` for the
    file's. All at once when every one builds (the common case: the scenario stacks them
    without per-obstacle work); otherwise one by one, so that each inline obstacle that
    cannot be built is an ``invalid-value`` finding of its own (the file is one)."""
    inline = [
        f"obstacles.{i}" + (f" ({spec.name})" if spec.name else "")
        for i, spec in enumerate(scenario.obstacles)
    ]
    try:
        world = as_obstacle_set(scenario.build_obstacles())
    except ConfigError:
        built: list[Polytope] = []
        labels: list[str] = []
        for i, spec in enumerate(scenario.obstacles):
            polytope = out.build(functools.partial(spec.build, i))
            if polytope is not None:
                built.append(polytope)
                labels.append(inline[i])
        parts = [ObstacleSet.from_polytopes(built)]
        from_file = out.build(scenario.file_obstacles)
        if from_file is not None:
            parts.append(from_file)
            labels += _file_labels(from_file.names)
        return ObstacleSet.concatenate(parts), labels
    return world, inline + _file_labels(world.names[len(inline) :])


def _file_labels(names: Sequence[str]) -> list[str]:
    """Labels of the obstacles of ``obstacles_file``, ``obstacles_file.j (name)`` (an
    unnamed entry is named ``obstacles_file.j`` already: the label is that alone)."""
    out = []
    for j, name in enumerate(names):
        item = f"{FILE_FIELD}.{j}"
        out.append(item if name == item else f"{item} ({name})")
    return out


def _check_waypoints(
    out: _Collector,
    waypoints: FloatArray,
    environment: EnvironmentBox | None,
    obstacles: ObstacleSet,
    labels: Sequence[str],
    lam: float,
    lam_ok: bool,
) -> None:
    first_seen: dict[tuple[float, ...], int] = {}
    for j, w in enumerate(waypoints):
        item = f"mission.waypoints.{j}"
        where = "the start (the vehicle starts there)" if j == 0 else "it"
        key = tuple(w.tolist())
        if j > 0 and np.array_equal(w, waypoints[j - 1]):
            out.error(
                CheckCode.WAYPOINT_DUPLICATE,
                item,
                f"{_fmt(w)} repeats waypoint {j - 1}: consecutive waypoints must differ "
                "(remove the duplicate)",
            )
        elif key in first_seen:
            out.warning(
                CheckCode.WAYPOINT_REPEATED,
                item,
                f"{_fmt(w)} repeats waypoint {first_seen[key]}: fine for an out-and-back or "
                "a loop, otherwise a copy-paste slip",
            )
        length = float(np.linalg.norm(w - waypoints[j - 1])) if j > 0 else math.inf
        if lam_ok and 0.0 < length < lam:
            out.warning(
                CheckCode.LEG_SHORTER_THAN_DETECTION,
                f"leg {j - 1}->{j}",
                f"is {length:.3g} m long, shorter than the detection radius lambda = "
                f"{lam:.3g} m: the vehicle may count waypoint {j} as reached while still near "
                f"waypoint {j - 1} and skip the leg; space the waypoints or lower "
                "mission.detection_radius",
            )
        first_seen.setdefault(key, j)
        if environment is not None and not environment.contains(w):
            out.error(
                CheckCode.WAYPOINT_OUTSIDE_ENVIRONMENT,
                item,
                f"{_fmt(w)} m: {where} lies outside the environment {_fmt(environment.lower)} "
                f"to {_fmt(environment.upper)} m; move it inside or widen environment.min/max",
            )
        # Only an obstacle whose box holds the waypoint can hold it.
        for k in obstacles.near_box(w, w).tolist():
            obstacle = obstacles[k]
            if obstacle.contains(w):
                depth = obstacle.penetration(w)
                how = f"{depth:.3g} m deep inside" if depth > 0.0 else "on the boundary of"
                out.error(
                    CheckCode.WAYPOINT_IN_OBSTACLE,
                    item,
                    f"{_fmt(w)} m: {where} lies {how} {labels[k]}; move it outside the obstacle",
                )


def _check_pyramid_thrust(
    out: _Collector, thrust: ThrustPyramid, mass: float, force: FloatArray
) -> tuple[FloatArray, FloatArray, FloatArray] | None:
    """``_check_thrust`` for the tilt pyramid (docs/method.md §8.2). Holding position
    against ``F_d`` needs ``F = m g e3 - F_d`` inside the pyramid. The braking checks then
    plan with the box of the pyramid's lateral authority at hover thrust, ``+-k m g`` on x
    and y, and its whole vertical range (the authority the braking reference has in level
    flight)."""
    gravity = np.array([0.0, 0.0, -GRAVITY])
    weight = mass * GRAVITY
    if not (thrust.min_thrust <= weight <= thrust.top):
        out.error(
            CheckCode.HOVER_INFEASIBLE,
            "controller.thrust",
            f"the tilt pyramid's vertical thrust [{thrust.min_thrust:.4g}, {thrust.top:.4g}] N "
            f"(F_lo to F_hi cos(phi_max)) excludes the hover thrust m g = {weight:.4g} N (mass "
            f"{mass:.4g} kg): the vehicle cannot hold hover; widen controller.thrust",
        )
        return None
    needed = np.array([0.0, 0.0, weight]) - force
    k = thrust.lateral_slope
    lateral = max(abs(float(needed[0])), abs(float(needed[1])))
    if not (thrust.min_thrust <= needed[2] <= thrust.top and lateral <= k * needed[2]):
        out.error(
            CheckCode.DISTURBANCE_UNCOMPENSABLE,
            "disturbance.force",
            f"holding position against F_d = {_fmt(force)} N needs thrust {_fmt(needed)} N, "
            f"outside the tilt pyramid (F_z in [{thrust.min_thrust:.4g}, {thrust.top:.4g}] N, "
            f"|F_x|, |F_y| <= {k:.4g} F_z): the vehicle drifts with the disturbance and can "
            "hold no waypoint; widen controller.thrust or lower the disturbance",
        )
        return None
    h = thrust.lateral_authority(weight)
    lower = np.array([-h, -h, thrust.min_thrust]) / mass + gravity
    upper = np.array([h, h, thrust.top]) / mass + gravity
    return lower, upper, force / mass


def _check_thrust(
    out: _Collector, thrust: ThrustLimits | None, mass: float, force: FloatArray
) -> tuple[FloatArray, FloatArray, FloatArray] | None:
    """Hover and disturbance checks; the acceleration box and disturbance acceleration
    ``(u_min, u_max, a_d)`` [m/s^2] if both hold on every axis, else None."""
    if thrust is None or not _positive(mass):
        return None
    if isinstance(thrust, ThrustPyramid):
        # Hover inside the pyramid is checked where it is built (controller.thrust).
        return _check_pyramid_thrust(out, thrust, mass, force)
    # u = F/m + g (docs/method.md §3, eq. 4.19): hover is u = 0, tested exactly as the controller
    # does (ThrustBox.acceleration_box), so that check and run agree.
    gravity = np.array([0.0, 0.0, -GRAVITY])
    lower = thrust.lower / mass + gravity
    upper = thrust.upper / mass + gravity
    disturbance = force / mass
    ok = True
    hover_thrust = np.array([0.0, 0.0, mass * GRAVITY])
    for i, axis in enumerate("xyz"):
        if lower[i] > 0.0 or upper[i] < 0.0:
            ok = False
            out.error(
                CheckCode.HOVER_INFEASIBLE,
                "controller.thrust",
                f"{axis}: thrust range [{thrust.lower[i]:.4g}, {thrust.upper[i]:.4g}] N excludes "
                f"the hover thrust m g = {hover_thrust[i]:.4g} N (mass {mass:.4g} kg): the "
                "vehicle cannot hold hover; widen controller.thrust",
            )
            continue
        # In thrust [N], not acceleration: F_c = m g e3 - F_d exactly, no rounding at a bound.
        needed = hover_thrust[i] - force[i]
        if not (thrust.lower[i] <= needed <= thrust.upper[i]):
            ok = False
            out.error(
                CheckCode.DISTURBANCE_UNCOMPENSABLE,
                "disturbance.force",
                f"{axis}: holding position against F_d = {force[i]:.4g} N needs thrust "
                f"{needed:.4g} N, outside the thrust range [{thrust.lower[i]:.4g}, "
                f"{thrust.upper[i]:.4g}] N: the vehicle drifts with the disturbance and can "
                "hold no waypoint; widen controller.thrust or lower the disturbance",
            )
    return (lower, upper, disturbance) if ok else None


def _check_route(out: _Collector, scenario: Scenario) -> None:
    """Run the planner as ``run`` will; its failure is a ``no-route`` error."""
    try:
        out.plan = flight_plan(scenario)
    except NoRouteError as exc:
        out.error(CheckCode.NO_ROUTE, exc.item, str(exc))
    except ConfigError as exc:
        out.error(CheckCode.INVALID_VALUE, exc.field, f"{exc.value!r}: {exc.reason}")


def _check_planned_route(out: _Collector, scenario: Scenario, waypoints: FloatArray) -> None:
    """A route written by ``waypoint-mpc plan``: its user waypoints and corridors must fit
    ``mission.waypoints``; corridor mode needs corridors from somewhere."""
    route = scenario.planning.route
    corridor_mode = scenario.controller.avoidance is AvoidanceMode.CORRIDOR
    if corridor_mode and not scenario.planning.enabled and (route is None or not route.corridors):
        out.error(
            CheckCode.INVALID_VALUE,
            "controller.avoidance",
            "corridor: the stages fly inside the planner's corridors, and there are none: "
            "set planning.enabled: true, or fly a file written by `waypoint-mpc plan`",
        )
    if route is None:
        return
    k = waypoints.shape[0]
    rows = route.user_waypoints
    if (
        len(rows) < 2
        or rows[0] != 0
        or rows[-1] != k - 1
        or any(b <= a for a, b in itertools.pairwise(rows))
    ):
        out.error(
            CheckCode.INVALID_VALUE,
            "planning.route.user_waypoints",
            f"{rows}: must increase from 0 to {k - 1}, the rows of mission.waypoints",
        )
    if route.corridors and len(route.corridors) != k - 1:
        out.error(
            CheckCode.INVALID_VALUE,
            "planning.route.corridors",
            f"{len(route.corridors)} corridors for {k - 1} legs: give one per leg",
        )
        return
    for i, corridor in enumerate(route.corridors):
        A = np.array(corridor.Theta, dtype=float).reshape(-1, 3)
        b = np.array(corridor.theta, dtype=float)
        if A.shape[0] != b.shape[0]:
            out.error(
                CheckCode.INVALID_VALUE,
                f"planning.route.corridors.{i}",
                f"{A.shape[0]} rows of Theta but {b.shape[0]} of theta",
            )
            continue
        worst = float(np.max(A @ waypoints[i : i + 2].T - b[:, None]))
        if worst > _CONTACT_TOLERANCE:
            out.error(
                CheckCode.NO_ROUTE,
                f"planning.route.corridors.{i}",
                f"the corridor of leg {i}->{i + 1} does not hold the leg (an end lies "
                f"{worst:.3g} m outside it): plan the route again with `waypoint-mpc plan`",
            )


def _near_leg(obstacles: ObstacleSet, a: FloatArray, b: FloatArray, radius: float) -> list[int]:
    """The obstacles whose boxes come within ``radius`` [m] of the segment ``a -> b``,
    ascending: the leg is queried in pieces about ``radius`` long, so that a long diagonal
    leg does not collect every obstacle of the box it spans."""
    length = float(np.linalg.norm(b - a))
    pieces = min(max(1, math.ceil(length / max(radius, _PIECE_MIN))), _MAX_PIECES)
    ends = a + np.linspace(0.0, 1.0, pieces + 1)[:, None] * (b - a)
    grow = radius + _QUERY_SLACK
    lower = np.minimum(ends[:-1], ends[1:]) - grow
    upper = np.maximum(ends[:-1], ends[1:]) + grow
    _, near = obstacles.grid.near_boxes(lower, upper)
    return [int(k) for k in np.unique(near)]


def _check_legs(
    out: _Collector,
    waypoints: FloatArray,
    obstacles: ObstacleSet,
    labels: Sequence[str],
    crossing_is_error: bool,
    face_rule: bool,
    beta: float,
    lam: float,
    speed: float | None,
    period: float,
    margin: float | None,
    accel: tuple[FloatArray, FloatArray, FloatArray] | None,
) -> None:
    """Each leg against the obstacles near it: contact within ``_CONTACT_TOLERANCE``, and
    (the face rule with ``beta > 0``) the face and braking checks within ``beta + lambda``.
    Farther obstacles can have no finding, so the spatial index leaves them out."""
    if not crossing_is_error:
        return  # the planner routes around obstacles; its failure is no-route
    radius = _CONTACT_TOLERANCE + (beta + lam if face_rule and beta > 0.0 else 0.0)
    for j in range(waypoints.shape[0] - 1):
        a, b = waypoints[j], waypoints[j + 1]
        length = float(np.linalg.norm(b - a))
        if length == 0.0:  # reported as waypoint-duplicate
            continue
        leg = f"leg {j}->{j + 1}"
        for k in _near_leg(obstacles, a, b, radius):
            obstacle = obstacles[k]
            item = f"{leg}, {labels[k]}"
            inside = float(obstacle.segment_overlap(a, b)[0]) * length
            distance, t_min = _segment_distance(obstacle, a, b)
            if inside > 0.0 or distance <= _CONTACT_TOLERANCE:
                # A crossing shorter than the contact tolerance is a touch (a corner or an
                # edge met exactly), not a length worth printing.
                how = (
                    f"crosses it for {inside:.3g} m"
                    if inside > _CONTACT_TOLERANCE
                    else "touches it"
                )
                out.error(
                    CheckCode.LEG_CROSSES_OBSTACLE,
                    item,
                    f"the straight path from waypoint {j} to {j + 1} {how}; move or add "
                    "waypoints so that every leg passes outside the obstacle",
                )
                continue
            if not face_rule or beta <= 0.0 or distance > beta + lam:
                continue  # never perceived on this leg, or not the face rule's concern
            sd_a = obstacle.face_signed_distances(a)
            sd_b = obstacle.face_signed_distances(b)
            shared = (sd_a >= -_ON_FACE_TOLERANCE) & (sd_b >= -_ON_FACE_TOLERANCE)
            if not np.any(shared):
                out.warning(
                    CheckCode.NO_EXTERIOR_FACE,
                    item,
                    f"the leg passes {distance:.3g} m from the obstacle (within beta + lambda "
                    f"= {beta + lam:.3g} m) but no face has both waypoints {j} and {j + 1} on "
                    "its outer side (the face rule assumes one): the controller slides along the "
                    "face the target violates least and may leave the leg; add a waypoint "
                    "past the obstacle's corner",
                )
                continue
            if speed is None or margin is None or accel is None:
                continue
            _check_braking(
                out, item, obstacle, a, b, beta, lam, speed, period, margin, accel, t_min
            )


def _check_braking(
    out: _Collector,
    item: str,
    obstacle: Polytope,
    a: FloatArray,
    b: FloatArray,
    beta: float,
    lam: float,
    speed: float,
    period: float,
    margin: float,
    accel: tuple[FloatArray, FloatArray, FloatArray],
    t_min: float,
) -> None:
    """``braking-distance`` for one leg and one obstacle near it (within ``beta + lambda``)."""
    t_seen = _first_within(obstacle, a, b, beta + lam, t_min)
    seen_at = a + t_seen * (b - a)
    face, rule = choose_face(obstacle, seen_at, b)
    if rule is not FaceRule.POSITION_AND_TARGET:
        return
    normal = obstacle.normals[face]
    direction = (b - a) / float(np.linalg.norm(b - a))
    closing = speed * max(0.0, -float(direction @ normal))
    if closing == 0.0:
        return
    decel = braking_deceleration(accel[0], accel[1], normal, accel[2])
    available = beta - margin - closing * period
    needed = math.inf if decel == 0.0 else closing**2 / (2.0 * decel)
    if needed <= available:
        return
    # Largest closing speed x with x^2/(2a) + x T <= beta - margin, as a reference speed.
    room = beta - margin
    if decel > 0.0 and room > 0.0:
        x = decel * (-period + math.sqrt(period**2 + 2.0 * room / decel))
        slower = f"lower mission.speed to <= {x * speed / closing:.3g} m/s or "
    else:
        slower = ""
    beta_needed = needed + closing * period + margin
    out.warning(
        CheckCode.BRAKING_DISTANCE,
        item,
        f"flying at {speed:.3g} m/s the vehicle closes on face {face} (normal "
        f"{_fmt(normal)}) at {closing:.3g} m/s; cancelling that at {decel:.3g} m/s^2 (thrust "
        f"box and disturbance) takes {needed:.3g} m, but only beta - margin - v_c T = "
        f"{available:.3g} m remain once it is perceived: the path may enter the obstacle; "
        f"{slower}raise controller.perception_radius to >= {beta_needed:.3g} m",
    )


def _ray_room(
    origin: FloatArray,
    direction: FloatArray,
    environment: EnvironmentBox,
    obstacles: ObstacleSet,
) -> tuple[float, str, FloatArray]:
    """Free distance [m] from ``origin`` along the unit ``direction`` to the environment box's
    boundary or the first obstacle on the ray, what it meets there, and the unit normal of
    the face it meets, pointing back into free space (3,)."""
    ahead, what = math.inf, "the environment box"
    normal = -np.asarray(direction, dtype=float)
    for i in range(3):
        d = float(direction[i])
        if d > 1e-12:
            wall = (float(environment.upper[i]) - float(origin[i])) / d
        elif d < -1e-12:
            wall = (float(environment.lower[i]) - float(origin[i])) / d
        else:
            continue
        if wall < ahead:
            ahead = wall
            normal = np.zeros(3)
            normal[i] = -1.0 if d > 0.0 else 1.0
    ahead = max(ahead, 0.0)
    end = origin + ahead * direction
    lo, hi = np.minimum(origin, end), np.maximum(origin, end)
    near = np.flatnonzero(
        np.all(obstacles.lower <= hi, axis=1) & np.all(obstacles.upper >= lo, axis=1)
    )
    for k in near.tolist():
        # Cyrus-Beck: the ray's parameter interval inside obstacle k, and its entry face.
        t0, t1 = 0.0, ahead
        entry, entry_t = -1, -math.inf
        start, stop = int(obstacles.face_starts[k]), int(obstacles.face_starts[k + 1])
        for r in range(start, stop):
            n, h = obstacles.normals[r], float(obstacles.offsets[r])
            rate = float(n @ direction)
            slack = h - float(n @ origin)
            if abs(rate) < 1e-15:
                if slack < 0.0:
                    t0, t1 = 1.0, 0.0
                    break
                continue
            t = slack / rate
            if rate > 0.0:
                t1 = min(t1, t)
            else:
                t0 = max(t0, t)
                if t > entry_t:
                    entry, entry_t = r, t
        if t0 <= t1 and t0 < ahead:
            ahead, what = t0, f"obstacle {k}"
            normal = np.array(obstacles.normals[entry], dtype=float)
    return ahead, what, normal


def _check_wind_braking(
    out: _Collector,
    scenario: Scenario,
    waypoints: FloatArray,
    environment: EnvironmentBox,
    obstacles: ObstacleSet,
    labels: list[str],
    accel: tuple[FloatArray, FloatArray, FloatArray],
) -> None:
    """``braking-wind`` (module docstring): stop waypoints the wind leaves too little room,
    and faces a leg heads into downwind at a waypoint where the vehicle does not stop."""
    wind = accel[2]
    if not np.any(wind):
        return
    mission = scenario.mission
    holds = mission.holds_s or []
    speeds = mission.leg_speeds or []
    last = waypoints.shape[0] - 1
    for j in range(last):
        a, b = waypoints[j], waypoints[j + 1]
        length = float(np.linalg.norm(b - a))
        if length == 0.0:
            continue
        e = (b - a) / length
        leg_speed = speeds[j] if j < len(speeds) else None
        v = float(leg_speed if leg_speed is not None else mission.speed)
        ahead, what, normal = _ray_room(b, e, environment, obstacles)
        if what.startswith("obstacle "):
            what = labels[int(what.split()[1])]
        leg = _LegAhead(j, v, length, e, ahead, what, normal)
        stop = j + 1 == last or (j + 1 < len(holds) and holds[j + 1] > 0.0)
        if stop:
            _check_stop_braking(out, leg, accel)
        else:
            _check_face_ahead(out, leg, accel)


@dataclass(frozen=True, slots=True)
class _LegAhead:
    """Leg ``j -> j+1`` as the wind checks see it: flown at ``v`` [m/s] along the unit
    ``e`` (3,), ``length`` [m] long; ``what`` lies ``ahead`` [m] beyond its end on that ray,
    met through a face of unit ``normal`` (3,) pointing back at the leg."""

    j: int
    v: float
    length: float
    e: FloatArray
    ahead: float
    what: str
    normal: FloatArray


def _check_stop_braking(
    out: _Collector, leg: _LegAhead, accel: tuple[FloatArray, FloatArray, FloatArray]
) -> None:
    """``braking-wind`` at the stop waypoint ending ``leg``."""
    j, v, length, e, ahead, what = leg.j, leg.v, leg.length, leg.e, leg.ahead, leg.what
    lower, upper, wind = accel
    decel = braking_deceleration(lower, upper, -e, wind)
    if decel <= 0.0:
        return  # disturbance-uncompensable says why
    needed = v * v / (2.0 * decel)
    if needed <= length + ahead:
        return
    slower = math.sqrt(2.0 * decel * (length + ahead))
    out.warning(
        CheckCode.BRAKING_WIND,
        f"mission.waypoints.{j + 1}",
        f"stopping here from {v:.3g} m/s against the disturbance takes {needed:.3g} m at "
        f"the {decel:.3g} m/s^2 the wind leaves along leg {j}->{j + 1}, but the leg is "
        f"{length:.3g} m and {what} lies {ahead:.3g} m beyond the waypoint: arriving at "
        f"speed the vehicle cannot stop before it; lower the leg's speed to <= "
        f"{slower:.3g} m/s or move the waypoint away from it",
    )


def _check_face_ahead(
    out: _Collector, leg: _LegAhead, accel: tuple[FloatArray, FloatArray, FloatArray]
) -> None:
    """``braking-wind`` for the face ``leg`` heads into beyond a waypoint where the vehicle
    turns (module docstring)."""
    j, v, length, e, ahead, what = leg.j, leg.v, leg.length, leg.e, leg.ahead, leg.what
    normal = leg.normal
    lower, upper, wind = accel
    cosine = -float(e @ normal)  # > 0: the leg closes on the face
    if cosine <= 1e-12 or float(wind @ normal) >= 0.0:
        return  # the wind does not blow into the face: braking-wind is not the concern
    decel = braking_deceleration(lower, upper, normal, wind)
    if decel <= 0.0:
        return  # disturbance-uncompensable says why
    closing = v * cosine
    needed = closing * closing / (2.0 * decel)
    room = (length + ahead) * cosine  # the face's plane from the leg's start
    if needed <= room:
        return
    slower = math.sqrt(2.0 * decel * room) / cosine
    where = "environment" if what == "the environment box" else what
    out.warning(
        CheckCode.BRAKING_WIND,
        f"leg {j}->{j + 1}, {where}",
        f"the leg heads into a face of {what} (normal {_fmt(normal)}) {ahead:.3g} m beyond "
        f"waypoint {j + 1}, with the wind blowing into it: closing on it at {closing:.3g} m/s "
        f"(at {v:.3g} m/s), cancelling that at the {decel:.3g} m/s^2 the wind leaves along "
        f"the normal takes {needed:.3g} m, but the face is {room:.3g} m from the leg's start: "
        f"arriving at speed and not turning in time the vehicle meets it; lower the leg's "
        f"speed to <= {slower:.3g} m/s or move the waypoint away from it",
    )
