"""Scenario files: one validated description of a whole run (vehicle, plant, controller,
mission, obstacles, environment, disturbance, simulation limits).

The YAML structure is the pydantic model below; ``--set key.path=value`` overrides follow
the same structure (list items by index, e.g. ``obstacles.0.box.max=[4, 11, 12]``). Every
error names the field path and the offending value. Numbers must be finite everywhere.

A large world keeps its obstacles in a file beside the scenario (``obstacles_file``: NPZ,
read by ``scenarios.obstacle_files``, or YAML, a list of ``obstacles`` entries read here).
A scenario builds its obstacles once (:meth:`Scenario.build_obstacles`), as one
:class:`ObstacleSet`: every run of boxes in one vectorised step, the other obstacles one by
one, inline ones first, in file order.
"""

from __future__ import annotations

import enum
import functools
import itertools
import math
import os
import re
from collections.abc import Sequence
from importlib import resources
from pathlib import Path
from typing import Annotated, Any

import numpy as np
import yaml
from pydantic import (
    AfterValidator,
    BaseModel,
    ConfigDict,
    Field,
    PrivateAttr,
    TypeAdapter,
    ValidationError,
    model_validator,
)

from waypoint_mpc.errors import ConfigError, short_repr, short_text
from waypoint_mpc.guidance.avoidance import AvoidanceMode
from waypoint_mpc.guidance.constraints import ThrustBox
from waypoint_mpc.guidance.controller import ControllerConfig, GuidanceController
from waypoint_mpc.guidance.mission import Mission
from waypoint_mpc.guidance.solver import SofteningSettings
from waypoint_mpc.scenarios.obstacle_files import (
    FIELD as OBSTACLES_FILE_FIELD,
)
from waypoint_mpc.scenarios.obstacle_files import (
    MAX_GENERAL_OBSTACLES,
    MAX_OBSTACLES,
    EntryRanges,
    ObstacleFileError,
    file_size_problem,
    read_npz_obstacles,
)
from waypoint_mpc.scenarios.timing import flying_time_limit, route_timing
from waypoint_mpc.simulation import SimulationConfig
from waypoint_mpc.vehicles.disturbances import ConstantForce
from waypoint_mpc.world.environment import EnvironmentBox
from waypoint_mpc.world.obstacle_set import ObstacleSet
from waypoint_mpc.world.polytope import Polytope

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


def _range(
    ge: float | None = None,
    le: float | None = None,
    gt: float | None = None,
    lt: float | None = None,
    domain_gt: float | None = None,
) -> Any:
    """The range of a finite float (``Annotated[float, _range(...)]``); ``domain_gt`` is an
    exclusive lower bound stated in the schema but enforced when the scenario is built."""
    extra: dict[str, Any] | None = None if domain_gt is None else {"exclusiveMinimum": domain_gt}
    return Field(ge=ge, le=le, gt=gt, lt=lt, allow_inf_nan=False, json_schema_extra=extra)


Finite = Annotated[float, Field(allow_inf_nan=False)]
Coordinate = Annotated[float, _range(ge=-COORDINATE_LIMIT, le=COORDINATE_LIMIT)]
Vec3 = tuple[Coordinate, Coordinate, Coordinate]
ForceComponent = Annotated[float, _range(ge=-FORCE_LIMIT, le=FORCE_LIMIT)]
Force3 = tuple[ForceComponent, ForceComponent, ForceComponent]
Speed = Annotated[float, _range(le=100.0, domain_gt=0.0)]
"""[m/s] (0, 100]; below MIN_SPEED is refused by :func:`budget_problems`."""
NormalComponent = Annotated[float, _range(ge=-NORMAL_LIMIT, le=NORMAL_LIMIT)]
Offset = Annotated[float, _range(ge=-OFFSET_LIMIT, le=OFFSET_LIMIT)]
Seconds = Annotated[float, _range(ge=0.0, le=MAX_TIME)]
InertiaEntry = Annotated[float, _range(ge=-1e4, le=1e4)]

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


class _Missing:
    """The value of a required field that is not given (instead of echoing its section)."""

    def __repr__(self) -> str:
        return "(not given)"


MISSING = _Missing()

MAX_PROBLEMS_SHOWN = 100
"""A ScenarioError's message lists this many problems, then counts the rest."""


class ScenarioError(ConfigError):
    """A scenario file or override is invalid; ``problems`` lists (field path, value, reason).

    The message lists every problem (up to :data:`MAX_PROBLEMS_SHOWN`), each value cut by
    :func:`short_repr`.
    """

    def __init__(self, problems: list[tuple[str, object, str]], source: str = "scenario") -> None:
        self.problems = problems
        self.source = source
        lines = [
            f"  {short_text(path)} = {short_repr(value)}: {short_text(reason, 2000)}"
            for path, value, reason in problems[:MAX_PROBLEMS_SHOWN]
        ]
        if len(problems) > MAX_PROBLEMS_SHOWN:
            lines.append(f"  ... and {len(problems) - MAX_PROBLEMS_SHOWN} more problems")
        Exception.__init__(self, f"{short_text(source)} is invalid:\n" + "\n".join(lines))
        self.field = problems[0][0] if problems else ""
        self.value = problems[0][1] if problems else None
        self.reason = problems[0][2] if problems else ""


class PlantKind(enum.Enum):
    POINT_MASS = "point-mass"
    QUADROTOR = "quadrotor"


class _Strict(BaseModel):
    # Attribute docstrings become the field descriptions of `waypoint-mpc schema`.
    model_config = ConfigDict(extra="forbid", frozen=True, use_attribute_docstrings=True)


class VehiclePreset(enum.Enum):
    TABLE_V = "table-v"


class Layout(enum.Enum):
    X = "x"
    PLUS = "plus"


class VehicleSpec(_Strict):
    """The vehicle: a preset with optional overrides (SCENARIOS.md Table V by default).

    ``mass`` [kg] is used by the controller (thrust to acceleration) and by both plants;
    the other fields only by the quadrotor. ``inertia`` is a diagonal (3 numbers) or a full
    3x3 matrix [kg m^2]; ``max_rotor_speed_rpm`` [rpm]; ``k_f`` [N/(rad/s)^2]; ``k_t``
    [N m/(rad/s)^2]; ``layout`` ``x`` or ``plus``.
    """

    preset: VehiclePreset = VehiclePreset.TABLE_V
    """Base parameter set; the fields below override it (table-v: SCENARIOS.md Table V)."""
    mass: Annotated[float, _range(ge=0.001, le=1000.0)] | None = None
    """Vehicle mass [kg] (controller and both plants); the preset's 1 kg if omitted."""
    inertia: (
        Annotated[list[InertiaEntry], Field(min_length=3, max_length=3)]
        | Annotated[
            list[tuple[InertiaEntry, InertiaEntry, InertiaEntry]],
            Field(min_length=3, max_length=3),
        ]
        | None
    ) = None
    """Inertia [kg m^2]: a diagonal (3 numbers) or a full 3x3 matrix (quadrotor only)."""
    arm_length: Annotated[float, _range(gt=0.0, le=10.0)] | None = None
    """Centre-to-rotor distance l [m] (quadrotor only)."""
    motor_time_constant: Annotated[float, _range(gt=0.0, le=1.0)] | None = None
    """Motor-drive time constant tau [s] (quadrotor only)."""
    max_rotor_speed_rpm: Annotated[float, _range(gt=0.0, le=1e6)] | None = None
    """Maximum rotor speed [rpm] (quadrotor only)."""
    k_f: Annotated[float, _range(gt=0.0, le=1.0)] | None = None
    """Rotor force constant [N/(rad/s)^2] (quadrotor only)."""
    k_t: Annotated[float, _range(gt=0.0, le=1.0)] | None = None
    """Rotor moment constant [N m/(rad/s)^2] (quadrotor only)."""
    layout: Layout | None = None
    """Rotor layout, x or plus (quadrotor only)."""

    @property
    def resolved_mass(self) -> float:
        return self.mass if self.mass is not None else 1.0

    def build_quadrotor(self) -> Any:
        import dataclasses

        from waypoint_mpc.vehicles.quadrotor import QuadrotorParams, RotorLayout
        from waypoint_mpc.vehicles.quadrotor.params import RPM_TO_RAD_PER_S

        base = QuadrotorParams.table_v()
        changes: dict[str, Any] = {}
        for name in ("mass", "arm_length", "motor_time_constant", "k_f", "k_t"):
            if getattr(self, name) is not None:
                changes[name] = getattr(self, name)
        if self.inertia is not None:
            inertia = np.array(self.inertia, dtype=float)
            changes["inertia"] = (
                np.diag(inertia) if inertia.ndim == 1 and inertia.size == 3 else inertia
            )
        if self.max_rotor_speed_rpm is not None:
            changes["max_rotor_speed"] = self.max_rotor_speed_rpm * RPM_TO_RAD_PER_S
        if self.layout is not None:
            changes["layout"] = RotorLayout.X if self.layout is Layout.X else RotorLayout.PLUS
        try:
            return dataclasses.replace(base, **changes)
        except ConfigError as exc:
            name = exc.field.removeprefix("quadrotor.")
            if name == "max_rotor_speed":
                # Report the value the user wrote [rpm], not its conversion [rad/s].
                raise ConfigError(
                    "vehicle.max_rotor_speed_rpm", self.max_rotor_speed_rpm, exc.reason
                ) from None
            raise ConfigError(f"vehicle.{name}", exc.value, exc.reason) from None


class ThrustSpec(_Strict):
    """Thrust limits: a ground-frame box ``min``/``max`` [N], or tilt and magnitude (docs/method.md
    §8)."""

    min: Force3 | None = None
    """Box form: lower thrust bound F_min [N], ground frame (docs/method.md §3)."""
    max: Force3 | None = None
    """Box form: upper thrust bound F_max [N], ground frame."""
    max_tilt_deg: Annotated[float, _range(gt=0.0, lt=90.0)] | None = None
    """Envelope form: tilt limit phi_max [deg] (docs/method.md §8)."""
    min_thrust: Annotated[float, _range(gt=0.0, le=FORCE_LIMIT)] | None = None
    """Envelope form: least thrust magnitude [N]."""
    max_thrust: Annotated[float, _range(gt=0.0, le=FORCE_LIMIT)] | None = None
    """Envelope form: greatest thrust magnitude [N]."""

    @model_validator(mode="after")
    def _one_form(self) -> ThrustSpec:
        box = self.min is not None or self.max is not None
        envelope = any(v is not None for v in (self.max_tilt_deg, self.min_thrust, self.max_thrust))
        if box == envelope:
            raise ValueError(
                "give either min and max (a box, N) or max_tilt_deg, min_thrust and max_thrust"
            )
        if box and (self.min is None or self.max is None):
            raise ValueError("a thrust box needs both min and max")
        if envelope and None in (self.max_tilt_deg, self.min_thrust, self.max_thrust):
            raise ValueError("the tilt form needs max_tilt_deg, min_thrust and max_thrust")
        return self

    def build(self) -> ThrustBox:
        if self.min is not None and self.max is not None:
            return ThrustBox(np.array(self.min), np.array(self.max))
        assert (
            self.max_tilt_deg is not None
            and self.min_thrust is not None
            and self.max_thrust is not None
        )
        try:
            return ThrustBox.from_envelope(
                math.radians(self.max_tilt_deg), self.min_thrust, self.max_thrust
            )
        except ConfigError as exc:
            if exc.field == "controller.thrust.max_tilt":
                # Name the scenario's field and its value in degrees, not radians.
                raise ConfigError(
                    "controller.thrust.max_tilt_deg", self.max_tilt_deg, exc.reason
                ) from None
            raise


class ControllerSpec(_Strict):
    """MPC parameters (docs/method.md §2-§6); names as in ``ControllerConfig``."""

    horizon: Annotated[int, Field(ge=1, le=MAX_HORIZON)] = 20
    """Prediction horizon N [steps]."""
    control_horizon: Annotated[int, Field(ge=1, le=MAX_HORIZON)] = 20
    """Control horizon M <= N [steps]."""
    period: Annotated[float, _range(ge=0.001, le=5.0)] = 0.1
    """Sampling period T [s]."""
    control_weight: Annotated[float, _range(ge=1e-6, le=1e6)] = 20.0
    """Weight rho on the input increments (docs/method.md §3)."""
    perception_radius: Annotated[float, _range(ge=0.0, le=1000.0)] = 1.0
    """Obstacle perception radius beta [m]; 0 turns avoidance off (docs/method.md §4)."""
    obstacle_margin: Annotated[float, _range(ge=0.0, le=100.0)] | None = None
    """Faces pushed out by this much [m]; null: T^2/8 max|u| (the inter-sample bound);
    0: docs/method.md §4 exactly."""
    slack_penalty: Annotated[float, _range(ge=1e-3, le=1e9)] = 1e5
    """Exact L1 penalty on the slack of softened position rows (used only when the hard QP
    is infeasible)."""
    avoidance: AvoidanceMode = AvoidanceMode.SEPARATING
    """How obstacles enter the QP: face (the study's rule: one face per perceived obstacle,
    docs/method.md §4), separating (per predicted stage, the half-space through the obstacle's point
    closest to the previous plan; brakes for corners and obstacles; the default) or corridor
    (per stage, a convex free region given per mission leg, e.g. by a route planner)."""
    thrust: ThrustSpec = ThrustSpec(min=(-1.0, -1.0, 2.0), max=(1.0, 1.0, 19.81))
    """Thrust limits, as a box or as tilt + magnitude."""


class MissionSpec(_Strict):
    """Waypoints [m], reference speed [m/s], detection radius [m], heading [deg]."""

    waypoints: list[Vec3]
    """Waypoints w_1..w_n [m]; the run starts at rest at w_1."""
    speed: Speed
    """Reference speed v [m/s]."""
    detection_radius: Annotated[float, _range(le=1000.0, domain_gt=0.0)] = 1.0
    """Waypoint detection radius lambda [m]: the target switches inside this ball."""
    heading_deg: Annotated[float, _range(ge=-360.0, le=360.0)] = 0.0
    """Heading (yaw) command [deg] of the attitude command (docs/method.md §7)."""
    leg_speeds: list[Annotated[float, _range(ge=MIN_SPEED, le=100.0)] | None] | None = None
    """Reference speed [m/s] of each leg between the user's waypoints (one per leg, > 0);
    null entries, or null, fly at speed. On a planned route a leg's speed applies to all
    the route legs it became."""
    holds_s: list[Annotated[float, _range(ge=0.0, le=86400.0)]] | None = None
    """Hold time [s] at each user waypoint (one per waypoint, >= 0): the target stays at
    the waypoint this long after it is first reached; null: no holds."""


class BoxSpec(_Strict):
    min: Vec3
    """Lower corner [m]."""
    max: Vec3
    """Upper corner [m]."""


class HalfspaceSpec(_Strict):
    Theta: list[tuple[NormalComponent, NormalComponent, NormalComponent]]
    """Face normals, one row per face: the obstacle is Theta r <= theta."""
    theta: list[Offset]
    """Face offsets [m], one per row of Theta."""


class ObstacleSpec(_Strict):
    """One convex obstacle: exactly one of ``box``, ``vertices`` or ``halfspaces``."""

    name: Annotated[str, Field(max_length=MAX_NAME_LENGTH)] | None = None
    """Label used in reports; obstacles.<index> if omitted."""
    box: BoxSpec | None = None
    """An axis-aligned box."""
    vertices: list[Vec3] | None = None
    """Vertices [m]; the obstacle is their convex hull."""
    halfspaces: HalfspaceSpec | None = None
    """H-form Theta r <= theta."""

    @model_validator(mode="after")
    def _one_form(self) -> ObstacleSpec:
        given = [k for k in ("box", "vertices", "halfspaces") if getattr(self, k) is not None]
        if len(given) != 1:
            raise ValueError(
                f"give exactly one of box, vertices, halfspaces (got {given or 'none'})"
            )
        return self

    def build(self, index: int, path: str = "obstacles") -> Polytope:
        """The obstacle, item ``index`` of the list at ``path`` (``obstacles``, or
        ``obstacles_file`` for the entries of a YAML obstacles file); named ``name``, else
        ``path.index``; errors name ``path.index.box.max`` and the like."""
        name = self.name or f"{path}.{index}"
        try:
            if self.box is not None:
                return Polytope.from_box(self.box.min, self.box.max, name=name)
            if self.vertices is not None:
                return Polytope.from_vertices(self.vertices, name=name)
            assert self.halfspaces is not None
            return Polytope.from_halfspaces(self.halfspaces.Theta, self.halfspaces.theta, name=name)
        except ConfigError as exc:
            raise type(exc)(
                self._scenario_path(index, name, exc.field, path), exc.value, exc.reason
            ) from None

    def _scenario_path(self, index: int, name: str, field: str, path: str = "obstacles") -> str:
        """The scenario path of a geometry error, which the geometry names after the
        obstacle (``building-1.max``) rather than after its place in the file."""
        suffix = field.removeprefix(name)
        if self.box is not None:
            form = "box" + (suffix if suffix in (".min", ".max") else "")
        elif self.vertices is not None:
            form = "vertices"
        else:
            form = "halfspaces" + (
                _dotted(suffix) if suffix.startswith((".Theta", ".theta")) else ""
            )
        return f"{path}.{index}.{form}"


def build_obstacle_specs(specs: Sequence[ObstacleSpec], path: str = "obstacles") -> ObstacleSet:
    """The obstacles ``specs`` (items of the list at ``path``), stacked in their order: each
    run of consecutive boxes in one vectorised step, the other obstacles one by one.

    The same obstacles as ``[spec.build(i, path) for i, spec in enumerate(specs)]`` (the
    reference), and the same error: when the fast path meets a bad obstacle, the reference
    runs, so that the first bad one in file order raises its own error.
    """
    try:
        return _stack_specs(specs, path)
    except ConfigError:
        for i, spec in enumerate(specs):
            spec.build(i, path)
        raise


def _stack_specs(specs: Sequence[ObstacleSpec], path: str) -> ObstacleSet:
    parts: list[ObstacleSet] = []
    runs = itertools.groupby(enumerate(specs), key=lambda item: item[1].box is not None)
    for is_box, run in runs:
        items = list(run)
        if not is_box:
            parts.append(ObstacleSet.from_polytopes([spec.build(i, path) for i, spec in items]))
            continue
        boxes = [spec.box for _, spec in items if spec.box is not None]
        parts.append(
            ObstacleSet.from_boxes(
                np.array([box.min for box in boxes], dtype=float),
                np.array([box.max for box in boxes], dtype=float),
                names=[spec.name or f"{path}.{i}" for i, spec in items],
            )
        )
    return ObstacleSet.concatenate(parts)


class EnvironmentSpec(_Strict):
    min: Vec3
    """Lower corner r_min of the flight volume [m]."""
    max: Vec3
    """Upper corner r_max of the flight volume [m]."""


class DisturbanceSpec(_Strict):
    """Constant disturbance force ``F_d`` [N], ground frame."""

    force: Force3 = (0.0, 0.0, 0.0)
    """Constant force F_d [N], ground frame."""


class SimulationSpec(_Strict):
    """Run limits; see ``SimulationConfig``. ``log_rate`` [Hz] of the plant's dense path
    (for the quadrotor it must divide ``inner_rate``); ``inner_rate`` [Hz] of the quadrotor's
    attitude loop and ``integration_step`` [s] of its RK4 integrator."""

    max_time: Annotated[float, _range(gt=0.0, le=MAX_TIME)] | None = None
    """Time limit [s]; null: from the mission length and speed."""
    settle_time: Seconds = 1.0
    """Time [s] the vehicle must stay at the last waypoint, slow, to complete."""
    settle_speed: Annotated[float, _range(ge=0.0, le=100.0)] = 0.1
    """Speed [m/s] below which the vehicle counts as settled."""
    environment_margin: Annotated[float, _range(ge=0.0, le=COORDINATE_LIMIT)] = 5.0
    """The run aborts this far [m] outside the environment box."""
    log_rate: Annotated[float, _range(ge=0.1, le=10_000.0)] = 100.0
    """Rate [Hz] of the dense path log."""
    inner_rate: Annotated[float, _range(ge=10.0, le=100_000.0)] = 500.0
    """Quadrotor attitude-loop rate [Hz]."""
    integration_step: Annotated[float, _range(ge=1e-6, le=0.1)] = 1e-3
    """Quadrotor RK4 step [s]."""


class PlannedRouteSpec(_Strict):
    """A route already planned (what ``waypoint-mpc plan`` writes): ``mission.waypoints``
    then hold the route, the user's waypoints with via-points between them."""

    user_waypoints: list[Annotated[int, Field(ge=0, le=10_000_000)]]
    """Index in mission.waypoints of each of the user's waypoints, increasing, first 0 and
    last the final waypoint (the others are via-points)."""
    corridors: list[HalfspaceSpec] = []
    """One safe flight corridor per leg of mission.waypoints, A x <= b as Theta, theta
    (used by controller.avoidance: corridor); empty when none were built."""
    clearance: Annotated[float, _range(ge=0.0, le=1000.0)] | None = None
    """The clearance [m] the route was planned with (for reports)."""


class PlanningSpec(_Strict):
    """Route planning before the flight: via-points that keep a clearance from every
    obstacle and the environment's walls and ground (docs/planning.md)."""

    enabled: bool = True
    """Plan a route through the waypoints before flying (true by default; the study's
    built-ins say false, so they fly their waypoints as given)."""
    clearance: Annotated[float, _range(ge=0.0, le=1000.0)] | None = None
    """Clearance [m] every planned leg keeps; null: sized from the vehicle's braking at the
    reference speed (docs/planning.md)."""
    route: PlannedRouteSpec | None = None
    """A route planned earlier (written by waypoint-mpc plan); requires enabled: false."""

    @model_validator(mode="after")
    def _route_is_final(self) -> PlanningSpec:
        if self.route is not None and self.enabled:
            raise ValueError("a planned route is flown as it is: set planning.enabled: false")
        return self


class GeodeticOriginSpec(_Strict):
    """The geodetic point at the origin of the local ENU frame (docs/missions.md)."""

    lat: Annotated[float, Field(ge=-90, le=90, allow_inf_nan=False)]
    """Latitude [deg], WGS-84."""
    lon: Annotated[float, Field(ge=-180, le=180, allow_inf_nan=False)]
    """Longitude [deg], WGS-84."""
    alt: Annotated[float, _range(ge=-11_000.0, le=100_000.0)] = 0.0
    """Altitude [m] AMSL of the origin (the ground, z = 0)."""


class _Built:
    """What a scenario built once and keeps (its obstacles), with what it was built from.

    Not part of the scenario's value: every two compare equal, and a copy or a pickle
    starts empty (a worker builds again rather than receive the arrays). A new one replaces
    the old whenever something is built, so that copies (``model_copy``, which shares it)
    never see each other's work; ``model_copy(update=...)`` with new obstacles or another
    file finds its sources changed and builds again.
    """

    __slots__ = ("file", "file_obstacles", "inline", "obstacles")

    def __init__(
        self,
        inline: list[ObstacleSpec] | None = None,
        file: str | None = None,
        obstacles: ObstacleSet | None = None,
        file_obstacles: ObstacleSet | None = None,
    ) -> None:
        self.inline = inline
        """The ``obstacles`` list ``obstacles`` was built from (held, compared by identity)."""
        self.file = file
        """The ``obstacles_file`` that ``file_obstacles`` (and ``obstacles``) came from."""
        self.obstacles = obstacles
        self.file_obstacles = file_obstacles

    def __eq__(self, other: object) -> bool:
        return isinstance(other, _Built)

    __hash__ = None  # type: ignore[assignment]

    def __reduce__(self) -> tuple[type[_Built], tuple[()]]:
        return (_Built, ())


class Scenario(_Strict):
    """A whole run. See the README for the file format."""

    name: RunName = "scenario"
    """Run name (results go to runs/<name> by default)."""
    description: Annotated[str, Field(max_length=100_000)] = ""
    """Free text."""
    plant: PlantKind = PlantKind.QUADROTOR
    """What flies: the full quadrotor or the point mass."""
    vehicle: VehicleSpec = VehicleSpec()
    """The vehicle: a preset with optional parameter overrides."""
    controller: ControllerSpec = ControllerSpec()
    """MPC parameters and thrust limits."""
    mission: MissionSpec
    """Waypoints, reference speed, detection radius, heading."""
    environment: EnvironmentSpec
    """The flight volume r_min <= r <= r_max [m]."""
    obstacles: list[ObstacleSpec] = []
    """Convex obstacles: boxes, vertex sets or H-form."""
    obstacles_file: ObstaclesPath | None = None
    """A file of more obstacles, NPZ or YAML (docs/scenarios.md §4), which follow those of
    obstacles; a relative path is relative to the scenario file's folder, and the loaded
    scenario holds it absolute. null: none."""
    disturbance: DisturbanceSpec = DisturbanceSpec()
    """Constant disturbance (wind) force."""
    simulation: SimulationSpec = SimulationSpec()
    """Run limits and plant integration settings."""
    planning: PlanningSpec = PlanningSpec()
    """Route planning around the obstacles before the flight."""
    geodetic_origin: GeodeticOriginSpec | None = None
    """Latitude, longitude and altitude of the ENU origin (x east, y north, z up), for
    missions imported from or exported to ground-station files; null: none."""

    _built: _Built = PrivateAttr(default_factory=_Built)

    # --- building the run's objects ------------------------------------------------------

    def build_mission(self) -> Mission:
        route = self.planning.route
        n_rows = len(self.mission.waypoints)
        speeds, holds = route_timing(
            self.mission.leg_speeds,
            self.mission.holds_s,
            route.user_waypoints if route is not None else range(n_rows),
            n_rows,
        )
        try:
            return Mission(
                np.array(self.mission.waypoints),
                self.mission.speed,
                self.mission.detection_radius,
                None
                if speeds is None
                else np.array([self.mission.speed if v is None else v for v in speeds]),
                None if holds is None else np.array(holds),
            )
        except ConfigError as exc:
            # mission.waypoints[2] -> mission.waypoints.2, the form --set accepts.
            raise type(exc)(_dotted(exc.field), exc.value, exc.reason) from None

    def build_obstacles(self) -> ObstacleSet:
        """Every obstacle, as one :class:`ObstacleSet`: ``obstacles`` (index ``i`` is
        ``obstacles.<i>``), then those of ``obstacles_file``. Built on the first call, then
        kept; an obstacle that cannot be built raises its ConfigError (``obstacles.3.box.max``,
        or ``obstacles_file`` for the file), and nothing is kept."""
        built = self._built
        if (
            built.obstacles is None
            or built.inline is not self.obstacles
            or built.file != self.obstacles_file
        ):
            inline = build_obstacle_specs(self.obstacles)
            from_file = self.file_obstacles()
            obstacles = ObstacleSet.concatenate([inline, from_file]) if from_file else inline
            self._built = built = _Built(self.obstacles, self.obstacles_file, obstacles, from_file)
        assert built.obstacles is not None
        return built.obstacles

    def file_obstacles(self) -> ObstacleSet:
        """The obstacles of ``obstacles_file`` (none without one), read and built on the
        first call, then kept; a file that cannot be used raises an ObstacleFileError
        naming it and its first bad entry."""
        path = self.obstacles_file
        if path is None:
            return ObstacleSet.empty()
        built = self._built
        if built.file == path and built.file_obstacles is not None:
            return built.file_obstacles
        from_file = load_obstacles_file(Path(path))
        self._built = _Built(file=path, file_obstacles=from_file)
        return from_file

    @property
    def n_obstacles(self) -> int:
        """How many obstacles the scenario has: ``obstacles`` and those of
        ``obstacles_file`` (which is read for it, once)."""
        return len(self.obstacles) + len(self.file_obstacles())

    def build_controller_config(self) -> ControllerConfig:
        c = self.controller
        return ControllerConfig(
            environment=EnvironmentBox(
                np.array(self.environment.min), np.array(self.environment.max)
            ),
            thrust=c.thrust.build(),
            horizon=c.horizon,
            control_horizon=c.control_horizon,
            period=c.period,
            control_weight=c.control_weight,
            perception_radius=c.perception_radius,
            mass=self.vehicle.resolved_mass,
            heading=math.radians(self.mission.heading_deg),
            softening=SofteningSettings(penalty=c.slack_penalty),
            obstacle_margin=c.obstacle_margin,
            avoidance=c.avoidance,
            known_disturbance=(
                float(self.disturbance.force[0]),
                float(self.disturbance.force[1]),
                float(self.disturbance.force[2]),
            ),
        )

    def build_controller(self) -> GuidanceController:
        return GuidanceController(
            self.build_controller_config(), self.build_mission(), self.build_obstacles()
        )

    def build_simulation_config(self) -> SimulationConfig:
        s = self.simulation
        return SimulationConfig(
            max_time=s.max_time,
            settle_time=s.settle_time,
            settle_speed=s.settle_speed,
            environment_margin=s.environment_margin,
        )

    def build_disturbance(self) -> ConstantForce:
        return ConstantForce(np.array(self.disturbance.force))

    def build_plant(self) -> Any:
        """The plant this scenario flies."""
        from waypoint_mpc.vehicles.point_mass import PointMassPlant

        if self.plant is PlantKind.POINT_MASS:
            return PointMassPlant(
                self.vehicle.resolved_mass,
                self.build_disturbance(),
                log_rate=self.simulation.log_rate,
            )
        from waypoint_mpc.vehicles.quadrotor import QuadrotorPlant

        try:
            return QuadrotorPlant(
                params=self.vehicle.build_quadrotor(),
                disturbance=self.build_disturbance(),
                inner_rate=self.simulation.inner_rate,
                integration_step=self.simulation.integration_step,
                log_rate=self.simulation.log_rate,
            )
        except ConfigError as exc:
            if exc.field.startswith("quadrotor."):
                raise ConfigError(
                    f"simulation.{exc.field.removeprefix('quadrotor.')}", exc.value, exc.reason
                ) from None
            raise

    def validate_run(self) -> None:
        """Build every object once so that domain errors surface before anything runs.
        (In corridor mode the controller needs the planner's corridors, which exist only
        once the route is planned; its parts are built here, the whole at flight time.)"""
        if self.controller.avoidance is AvoidanceMode.CORRIDOR:
            self.build_controller_config()
            self.build_mission()
            self.build_obstacles()
        else:
            self.build_controller()
        self.build_simulation_config()
        self.build_plant()

    def to_yaml(self) -> str:
        """The scenario as YAML, every default filled in; ``obstacles_file`` stays a path
        (absolute), its obstacles are not copied in."""
        return yaml.safe_dump(
            self.model_dump(mode="json"), sort_keys=False, default_flow_style=None
        )


def scenario_json_schema() -> dict[str, Any]:
    """The JSON Schema (draft 2020-12) of a scenario file, for editors and other tools.

    It states the structure, types and units; the checks that need the whole scenario (a
    thrust box that holds hover, obstacles with an interior, ...) happen on loading.
    """
    schema = Scenario.model_json_schema()
    return {
        "$schema": "https://json-schema.org/draft/2020-12/schema",
        "title": "waypoint-mpc scenario",
        **{k: v for k, v in schema.items() if k != "title"},
    }


# --- loading ---------------------------------------------------------------------------


def _dotted(path: str) -> str:
    """``a.b[2]`` -> ``a.b.2``: field paths in the form ``--set`` accepts."""
    return re.sub(r"\[(\d+)\]", r".\1", path)


def _problems(error: ValidationError) -> list[tuple[str, object, str]]:
    out: list[tuple[str, object, str]] = []
    for item in error.errors():
        path = ".".join(str(p) for p in item["loc"]) or "(top level)"
        # A missing field's "input" is its whole section: say it is missing instead.
        value = item.get("input")
        if item["type"] == "missing" and isinstance(value, dict):
            value = MISSING
        out.append((path, value, item["msg"]))
    return out


def _time_limit(scenario: Scenario) -> float:
    """The run's time limit [s]: ``simulation.max_time``, else as ``default_time_limit``
    computes it from the mission (3 x the flying time + holds + 20 s)."""
    if scenario.simulation.max_time is not None:
        return scenario.simulation.max_time
    mission = scenario.mission
    points = np.array(mission.waypoints, dtype=float).reshape(-1, 3)
    speed = mission.speed if mission.speed > 0.0 else math.inf  # refused elsewhere
    return flying_time_limit(points, speed, mission.leg_speeds, mission.holds_s)


def budget_problems(scenario: Scenario) -> list[tuple[str, object, str]]:
    """The limits that bound a run's size, over several fields (docs/scenarios.md §3,
    "Run size"): the time limit, the controller steps, log samples and integration steps
    it implies, and the acceleration each thrust bound and the disturbance give per kg.
    Every field is in range already (the schema); this finds what no single field shows."""
    out: list[tuple[str, object, str]] = []
    speed = scenario.mission.speed
    if 0.0 < speed < MIN_SPEED:
        out.append(("mission.speed", speed, f"must be >= {MIN_SPEED} m/s (1 cm/s)"))
        return out
    controller = scenario.controller
    if controller.avoidance is AvoidanceMode.FACE:
        # An axis-aligned box's face folds into the environment rows; any other obstacle
        # may add a row per stage (docs/method.md §10.1).
        inline = sum(spec.box is None for spec in scenario.obstacles)
        n_general = inline + int(np.count_nonzero(~scenario.file_obstacles().is_box))
        rows = controller.horizon * (6 + n_general)
        if rows > MAX_FACE_ROWS:
            out.append(
                (
                    "controller.horizon",
                    controller.horizon,
                    f"with avoidance: face and {n_general} obstacles other than axis-aligned "
                    f"boxes the QP could have N x (6 + those obstacles) = {rows} rows, more "
                    f"than {MAX_FACE_ROWS}; shorten the horizon, use fewer such obstacles "
                    "or separating avoidance",
                )
            )
    sim = scenario.simulation
    field = "simulation.max_time"
    limit = _time_limit(scenario)
    given = sim.max_time is not None
    what = "" if given else " (null: computed from the mission's length and speeds)"
    if not math.isfinite(limit) or limit > MAX_TIME:
        out.append(
            (
                field,
                sim.max_time if given else short_repr(limit),
                f"the time limit{what} exceeds {MAX_TIME:g} s; give a shorter simulation.max_time",
            )
        )
        return out
    counts = [
        (
            "controller.period",
            scenario.controller.period,
            limit / scenario.controller.period,
            MAX_CONTROL_STEPS,
            "controller steps (time limit / period)",
        ),
        (
            "simulation.log_rate",
            sim.log_rate,
            limit * sim.log_rate,
            MAX_LOG_SAMPLES,
            "log samples (time limit x log_rate)",
        ),
    ]
    if scenario.plant is PlantKind.QUADROTOR:
        counts.append(
            (
                "simulation.integration_step",
                sim.integration_step,
                limit / sim.integration_step,
                MAX_RK4_STEPS,
                "RK4 steps (time limit / integration_step)",
            )
        )
    for path, value, count, most, label in counts:
        if count > most:
            out.append(
                (
                    path,
                    value,
                    f"with a time limit of {limit:g} s{what} the run would take "
                    f"{count:.3g} {label}, more than {most:.3g}; shorten simulation.max_time "
                    f"or change {path}",
                )
            )
    mass = scenario.vehicle.resolved_mass
    thrust = scenario.controller.thrust
    bounds: list[tuple[str, float]] = []
    for name in ("min", "max"):
        vector = getattr(thrust, name)
        if vector is not None:
            bounds += [(f"controller.thrust.{name}.{i}", v) for i, v in enumerate(vector)]
    for name in ("min_thrust", "max_thrust"):
        if getattr(thrust, name) is not None:
            bounds.append((f"controller.thrust.{name}", getattr(thrust, name)))
    bounds += [(f"disturbance.force.{i}", v) for i, v in enumerate(scenario.disturbance.force)]
    for path, force in bounds:
        if abs(force) / mass > ACCELERATION_LIMIT:
            out.append(
                (
                    path,
                    force,
                    f"{abs(force) / mass:.4g} m/s^2 on the {mass:g} kg vehicle "
                    f"(vehicle.mass), more than {ACCELERATION_LIMIT:g} m/s^2 (about 100 g)",
                )
            )
    return out


def scenario_from_dict(data: object, source: str = "scenario", build: bool = True) -> Scenario:
    """Validate raw data (from YAML) into a :class:`Scenario`, then build it once.

    Every field is checked against its range and the run's size against its budget
    (:func:`budget_problems`), each error with its field path, all in one
    :class:`ScenarioError`. ``build=False`` stops there: domain problems (a repeated
    waypoint, a thrust box that cannot hold hover) then stay in the scenario for
    ``check_scenario`` to report, all at once, instead of raising. An ``obstacles_file``
    is read, checked and built here either way: a file that cannot be used is refused (a
    ScenarioError naming ``obstacles_file``, the file and its first bad entry).
    """
    if not isinstance(data, dict):
        raise ScenarioError(
            [("(top level)", type(data).__name__, "a scenario is a mapping of sections")], source
        )
    try:
        scenario = Scenario.model_validate(data)
    except ValidationError as exc:
        raise ScenarioError(_problems(exc), source) from None
    except RecursionError:
        raise ScenarioError(
            [("(top level)", MISSING, "nested too deeply to be a scenario")], source
        ) from None
    try:
        scenario.file_obstacles()  # read, checked and built once, before anything else
    except ConfigError as exc:
        raise ScenarioError([(exc.field, exc.value, exc.reason)], source) from None
    budget = budget_problems(scenario)
    if budget:
        raise ScenarioError(budget, source)
    if not build:
        return scenario
    try:
        scenario.validate_run()
    except ConfigError as exc:
        if isinstance(exc, ScenarioError):
            raise
        raise ScenarioError([(exc.field, exc.value, exc.reason)], source) from None
    return scenario


def builtin_names() -> list[str]:
    folder = resources.files("waypoint_mpc.scenarios") / "data"
    return sorted(
        p.name.removesuffix(".yaml") for p in folder.iterdir() if p.name.endswith(".yaml")
    )


def builtin_text(name: str) -> str:
    if name not in builtin_names():
        raise ScenarioError(
            [("scenario", name, f"no such built-in; choose one of {builtin_names()}")]
        )
    return (resources.files("waypoint_mpc.scenarios") / "data" / f"{name}.yaml").read_text()


# --- reading files and YAML, within limits -----------------------------------------------

MAX_FILE_BYTES = 16 * 1024 * 1024
"""A scenario file is read only if it holds at most this many bytes (16 MiB)."""
MAX_ALIASES = 100
"""YAML aliases (``*name``) a document may use."""
MAX_ALIAS_NODES = 100_000
"""YAML nodes the aliases of a document may expand to, together (their targets' sizes)."""
MAX_DEPTH = 64
"""Nesting depth of YAML collections (a scenario needs 5)."""
FAST_YAML_CHARS = 64 * 1024
"""Documents longer than this are scanned and parsed by libyaml (when PyYAML has it): five
times faster than PyYAML's own scanner, under the same budget (:class:`_FastBoundedLoader`)."""


class _Budget(yaml.composer.Composer):
    """PyYAML's Python composer under a budget: at most :data:`MAX_ALIASES` aliases,
    expanding to at most :data:`MAX_ALIAS_NODES` nodes together, no recursive alias, at
    most :data:`MAX_DEPTH` levels. Aliases share their target in the composed graph; it is
    the consumers (validation, copies, messages) that would expand a "billion laughs"
    document, so the budget is counted here, on the graph, before anything expands it. A
    loader puts it before its parser (which gives the events) and calls
    :meth:`_start_budget` once built."""

    def _start_budget(self) -> None:
        self._aliases = 0
        self._alias_nodes = 0
        self._depth = 0
        self._sizes: dict[int, int] = {}

    def _size(self, node: yaml.Node) -> int:
        key = id(node)
        if key not in self._sizes:
            if isinstance(node, yaml.SequenceNode):
                self._sizes[key] = 1 + sum(self._size(child) for child in node.value)
            elif isinstance(node, yaml.MappingNode):
                self._sizes[key] = 1 + sum(self._size(k) + self._size(v) for k, v in node.value)
            else:
                self._sizes[key] = 1
        return self._sizes[key]

    def compose_node(self, parent: yaml.Node | None, index: int) -> yaml.Node | None:
        events: Any = self  # the parser's events, Python's or libyaml's
        if events.check_event(yaml.AliasEvent):
            event = events.peek_event()
            target = self.anchors.get(event.anchor) if event.anchor is not None else None
            if target is not None:
                mark = event.start_mark
                # A collection gets its end mark once composed: without one, the alias
                # is inside its own target.
                if target.end_mark is None:
                    raise yaml.composer.ComposerError(
                        None, None, f"alias *{event.anchor} refers to itself", mark
                    )
                self._aliases += 1
                self._alias_nodes += self._size(target)
                if self._aliases > MAX_ALIASES or self._alias_nodes > MAX_ALIAS_NODES:
                    raise yaml.composer.ComposerError(
                        None,
                        None,
                        f"too many YAML aliases: a scenario may use {MAX_ALIASES} aliases "
                        f"expanding to {MAX_ALIAS_NODES} nodes in all",
                        mark,
                    )
            return super().compose_node(parent, index)
        self._depth += 1
        try:
            if self._depth > MAX_DEPTH:
                event = events.peek_event()
                raise yaml.composer.ComposerError(
                    None, None, f"nested more than {MAX_DEPTH} levels deep", event.start_mark
                )
            node = super().compose_node(parent, index)
        finally:
            self._depth -= 1
        return node


class _BoundedLoader(_Budget, yaml.SafeLoader):
    """``yaml.SafeLoader`` (PyYAML's Python scanner and parser) under :class:`_Budget`: the
    reference loader, used for every document up to :data:`FAST_YAML_CHARS`."""

    def __init__(self, stream: str) -> None:
        yaml.SafeLoader.__init__(self, stream)
        self._start_budget()


_FastBoundedLoader: Any = None
"""libyaml's loader under the budget, or None where PyYAML was built without libyaml."""
if getattr(yaml, "__with_libyaml__", False):
    from yaml._yaml import CParser
    from yaml.constructor import SafeConstructor
    from yaml.resolver import Resolver

    class _CBoundedLoader(_Budget, CParser, SafeConstructor, Resolver):
        """libyaml's scanner and parser (``CParser``, for the events) under
        :class:`_Budget` (PyYAML's Python composer), so the budget, its messages and the
        data are those of :class:`_BoundedLoader`, about five times faster; its marks
        name no line snippet. libyaml's parser keeps its state on the heap and stops at
        1000 levels, so a deep document never recurses in C: the composer refuses it at
        :data:`MAX_DEPTH`."""

        def __init__(self, stream: str) -> None:
            CParser.__init__(self, stream)  # UnicodeEncodeError: a lone surrogate
            _Budget.__init__(self)
            SafeConstructor.__init__(self)
            Resolver.__init__(self)
            self._start_budget()

    _FastBoundedLoader = _CBoundedLoader


def safe_load(text: str, source: str, field: str = "(file)", fast: bool | None = None) -> Any:
    """``yaml.safe_load`` within the budget of :class:`_Budget`; every failure is a
    :class:`ScenarioError` naming ``field`` (never a traceback). ``fast``: read with
    libyaml (:class:`_FastBoundedLoader`), or not; None: for texts over
    :data:`FAST_YAML_CHARS`, where PyYAML has libyaml."""
    if fast is None:
        fast = len(text) > FAST_YAML_CHARS
    loader: Any = None
    try:
        try:
            # Either reads (and checks) the first characters already.
            loader = _FastBoundedLoader(text) if fast and _FastBoundedLoader else None
        except UnicodeEncodeError:  # a lone surrogate (from a --set): PyYAML's reader says
            loader = None
        if loader is None:
            loader = _BoundedLoader(text)
            loader.name = source  # marks read "in <source>, line 3, column 5"
        return loader.get_single_data()
    except yaml.YAMLError as exc:
        reason = "not valid YAML: " + str(exc).replace('"<unicode string>"', repr(source))
    except (ValueError, OverflowError) as exc:  # e.g. a date 2024-13-45, a 5000-digit int
        reason = f"not valid YAML: a value cannot be read ({short_text(str(exc))})"
    except RecursionError:
        reason = "not valid YAML: nested too deeply"
    finally:
        if loader is not None:
            loader.dispose()
    raise ScenarioError([(field, source if field == "(file)" else text, reason)], source)


def read_text_file(path: Path, what: str = "scenario", kind: str = "a scenario file") -> str:
    """The text of a regular file of at most :data:`MAX_FILE_BYTES`, decoded as UTF-8 (a
    leading byte-order mark is dropped); anything else is a :class:`ScenarioError` naming
    the file (as the field ``what``, a ``kind`` of file): not found, a directory, not a
    regular file (a FIFO or a device would block or never end), too large, unreadable, or
    not UTF-8 (with the byte offset)."""
    label = str(path)

    def refuse(reason: str) -> ScenarioError:
        return ScenarioError([(what, label, reason)], label)

    problem = file_size_problem(path, MAX_FILE_BYTES, kind)
    if problem is not None:
        raise refuse(problem)
    try:
        with path.open("rb") as handle:
            raw = handle.read(MAX_FILE_BYTES + 1)
    except OSError as exc:
        raise refuse(f"cannot be read: {exc.strerror or exc}") from None
    if len(raw) > MAX_FILE_BYTES:
        raise refuse(f"holds more than {MAX_FILE_BYTES} bytes (16 MiB)")
    try:
        text = raw.decode("utf-8")
    except UnicodeDecodeError as exc:
        line = raw.count(b"\n", 0, exc.start) + 1
        raise refuse(
            f"is not UTF-8 text: byte 0x{raw[exc.start]:02x} at offset {exc.start} (line "
            f"{line}) cannot be decoded; save the file as UTF-8"
        ) from None
    return text.removeprefix("\ufeff")


def load_raw(name_or_path: str) -> tuple[dict[str, Any], str]:
    """Raw scenario data and its source label, from a built-in name or a YAML path (read
    by :func:`read_text_file` and :func:`safe_load`, within their limits)."""
    path = Path(name_or_path)
    from_file = path.suffix in (".yaml", ".yml") or os.path.lexists(path)
    if from_file:
        text, source = read_text_file(path), str(path)
    else:
        text, source = builtin_text(name_or_path), name_or_path
    data = safe_load(text, source)
    if not isinstance(data, dict):
        raise ScenarioError(
            [("(top level)", type(data).__name__, "a scenario is a mapping of sections")], source
        )
    if from_file:
        _resolve_obstacles_file(data, path)
    return data, source


def _resolve_obstacles_file(data: dict[str, Any], scenario_path: Path) -> None:
    """A relative ``obstacles_file`` of the file ``scenario_path`` made absolute, against
    that file's folder (so a copy of the scenario, a sweep's worker or a run folder's
    ``scenario.yaml`` still finds it); anything else is left for validation to judge."""
    value = data.get(OBSTACLES_FILE_FIELD)
    if isinstance(value, str) and value and "\x00" not in value and not os.path.isabs(value):
        folder = os.path.dirname(os.path.abspath(scenario_path))
        data[OBSTACLES_FILE_FIELD] = os.path.join(folder, value)


# --- obstacles files ---------------------------------------------------------------------

ENTRY_RANGES = EntryRanges(
    coordinate=COORDINATE_LIMIT,
    normal=NORMAL_LIMIT,
    offset=OFFSET_LIMIT,
    name_length=MAX_NAME_LENGTH,
)
"""The ranges of an NPZ obstacles file's numbers: those of ``obstacles`` entries."""

_OBSTACLE_ENTRIES = TypeAdapter(list[ObstacleSpec])


def load_obstacles_file(path: Path) -> ObstacleSet:
    """The obstacles of an obstacles file, NPZ or YAML by its suffix (docs/scenarios.md
    §4), in its order; any problem raises an :class:`ObstacleFileError` naming the file
    and its first bad entry, and nothing is returned.

    The last few files read are kept, by path, size and modification time, so that the
    runs of a sweep (each its own scenario, in one worker) read a city once; an
    ObstacleSet is immutable, so they may share it."""
    try:
        info = path.stat()
    except (OSError, ValueError):
        return _read_obstacles_file(path)  # which says what is wrong
    return _kept_obstacles_file(str(path.absolute()), info.st_size, info.st_mtime_ns)


@functools.lru_cache(maxsize=2)
def _kept_obstacles_file(path: str, size: int, mtime_ns: int) -> ObstacleSet:
    return _read_obstacles_file(Path(path))


def _read_obstacles_file(path: Path) -> ObstacleSet:
    if path.suffix.lower() == ".npz":
        return read_npz_obstacles(path, ENTRY_RANGES)
    return read_yaml_obstacles(path)


def read_yaml_obstacles(path: Path) -> ObstacleSet:
    """The obstacles of a YAML obstacles file: a list of entries exactly like the items of
    ``obstacles`` (``{name, box}``, ``{name, vertices}``, ``{name, halfspaces}``), read
    under the scenario's limits (:func:`read_text_file`, :func:`safe_load`) and named
    ``name``, else ``obstacles_file.<index>``."""
    label = str(path)

    def refuse(reason: str) -> ObstacleFileError:
        return ObstacleFileError(label, reason)

    try:
        data = safe_load(read_text_file(path, OBSTACLES_FILE_FIELD, "a YAML obstacles file"), label)
    except ScenarioError as exc:
        raise refuse(exc.reason) from None
    if not isinstance(data, list):
        raise refuse(
            f"holds a {type(data).__name__} at its top level; a YAML obstacles file is a list "
            "of obstacle entries, each like an item of obstacles: ({name, box}, ...)"
        )
    if len(data) > MAX_OBSTACLES:
        raise refuse(
            f"holds {len(data)} obstacles; an obstacles file may hold at most {MAX_OBSTACLES}"
        )
    general = sum(1 for entry in data if not (isinstance(entry, dict) and "box" in entry))
    if general > MAX_GENERAL_OBSTACLES:
        raise refuse(
            f"holds {general} obstacles other than boxes; an obstacles file may hold at most "
            f"{MAX_GENERAL_OBSTACLES} (boxes, built all at once, up to {MAX_OBSTACLES})"
        )
    try:
        specs = _OBSTACLE_ENTRIES.validate_python(data)
    except ValidationError as exc:
        raise refuse(_first_entry_problem(exc)) from None
    except RecursionError:
        raise refuse("nested too deeply to be a list of obstacles") from None
    try:
        return build_obstacle_specs(specs, OBSTACLES_FILE_FIELD)
    except ConfigError as exc:
        index, _, part = exc.field.removeprefix(f"{OBSTACLES_FILE_FIELD}.").partition(".")
        raise refuse(f"entry {index}: {part} = {short_repr(exc.value)}: {exc.reason}") from None


def _first_entry_problem(error: ValidationError) -> str:
    """``entry 3: box.max = [1, 2]: reason``, the first problem of a list of entries."""
    item = error.errors()[0]
    index, *rest = item["loc"] or ("?",)
    value = item.get("input")
    if item["type"] == "missing" and isinstance(value, dict):
        value = MISSING
    where = ".".join(str(p) for p in rest)
    return f"entry {index}{': ' + where if where else ''} = {short_repr(value)}: {item['msg']}"


def apply_override(data: dict[str, Any], assignment: str) -> dict[str, Any]:
    """Apply one ``key.path=value`` (value in YAML syntax) to raw data; returns a new dict."""
    import copy

    if "=" not in assignment:
        raise ScenarioError([("--set", assignment, "expected key.path=value")], "--set")
    key, _, raw_value = assignment.partition("=")
    key = key.strip()
    value = safe_load(raw_value, "--set", key or "--set")
    out = copy.deepcopy(data)
    parts = key.split(".")
    if not key or any(not p for p in parts):
        raise ScenarioError([("--set", assignment, "empty key path")], "--set")
    node: Any = out
    for depth, part in enumerate(parts):
        last = depth == len(parts) - 1
        where = ".".join(parts[: depth + 1])
        if isinstance(node, list):
            if not part.isdigit() or int(part) >= len(node):
                raise ScenarioError(
                    [(where, part, f"list index out of range (length {len(node)})")], "--set"
                )
            if last:
                node[int(part)] = value
            else:
                node = node[int(part)]
            continue
        if not isinstance(node, dict):
            raise ScenarioError(
                [(where, node, "is not a section: cannot set a field inside it")], "--set"
            )
        model_fields = _fields_at(parts[:depth])
        if part not in node and model_fields is not None and part not in model_fields:
            raise ScenarioError(
                [(where, raw_value, f"unknown field; known here: {sorted(model_fields)}")], "--set"
            )
        if last:
            node[part] = value
        else:
            if node.get(part) is None:
                node[part] = {}
            node = node[part]
    return out


def _fields_at(parts: list[str]) -> set[str] | None:
    """Field names of the model at a (list-index-free part of a) path, None if unknown."""
    model: Any = Scenario
    for part in parts:
        if part.isdigit():
            continue
        field = model.model_fields.get(part)
        if field is None:
            return None
        annotation = field.annotation
        candidates = [annotation, *getattr(annotation, "__args__", ())]
        nested = [c for c in candidates if isinstance(c, type) and issubclass(c, BaseModel)]
        for c in candidates:
            nested += [
                a
                for a in getattr(c, "__args__", ())
                if isinstance(a, type) and issubclass(a, BaseModel)
            ]
        if not nested:
            return None
        model = nested[0]
    return set(model.model_fields)


def load_scenario(name_or_path: str, overrides: Sequence[str] = (), build: bool = True) -> Scenario:
    """Load a built-in (by name) or a YAML file, apply ``--set`` overrides, validate
    (``build``: see :func:`scenario_from_dict`)."""
    data, source = load_raw(name_or_path)
    for assignment in overrides:
        data = apply_override(data, assignment)
    return scenario_from_dict(data, source, build)
