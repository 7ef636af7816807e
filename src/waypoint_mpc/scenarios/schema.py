"""Scenario files: one validated description of a whole run (vehicle, plant, controller,
mission, obstacles, environment, disturbance, simulation limits).

The YAML structure is the pydantic model below (its field types and ranges in
``scenarios.field_types``, the ``obstacles`` entries in ``scenarios.obstacle_specs``);
``scenarios.loading`` reads files and applies ``--set`` overrides. Every error names the
field path and the offending value. Numbers must be finite everywhere.

A large world keeps its obstacles in a file beside the scenario (``obstacles_file``: NPZ or
YAML, read by ``scenarios.obstacle_files``). A scenario builds its obstacles once
(:meth:`Scenario.build_obstacles`), as one :class:`ObstacleSet`: every run of boxes in one
vectorised step, the other obstacles one by one, inline ones first, in file order."""

from __future__ import annotations

import enum
import math
from pathlib import Path
from typing import Annotated, Any

import numpy as np
import yaml
from pydantic import (
    Field,
    PrivateAttr,
    model_validator,
)

from waypoint_mpc.errors import ConfigError
from waypoint_mpc.guidance.avoidance import AvoidanceMode
from waypoint_mpc.guidance.constraints import ThrustBox
from waypoint_mpc.guidance.controller import ControllerConfig, GuidanceController
from waypoint_mpc.guidance.mission import Mission
from waypoint_mpc.guidance.solver import SofteningSettings
from waypoint_mpc.scenarios.field_types import (
    COORDINATE_LIMIT,
    FORCE_LIMIT,
    MAX_HORIZON,
    MAX_TIME,
    MIN_SPEED,
    Force3,
    InertiaEntry,
    ObstaclesPath,
    RunName,
    Seconds,
    Speed,
    StrictModel,
    Vec3,
    number_range,
)
from waypoint_mpc.scenarios.obstacle_files import (
    load_obstacles_file,
)
from waypoint_mpc.scenarios.obstacle_specs import HalfspaceSpec, ObstacleSpec, build_obstacle_specs
from waypoint_mpc.scenarios.problems import dotted_path
from waypoint_mpc.scenarios.timing import route_timing
from waypoint_mpc.simulation import SimulationConfig
from waypoint_mpc.vehicles.disturbances import ConstantForce
from waypoint_mpc.world.environment import EnvironmentBox
from waypoint_mpc.world.obstacle_set import ObstacleSet


class PlantKind(enum.Enum):
    POINT_MASS = "point-mass"
    QUADROTOR = "quadrotor"


class VehiclePreset(enum.Enum):
    TABLE_V = "table-v"


class Layout(enum.Enum):
    X = "x"
    PLUS = "plus"


class VehicleSpec(StrictModel):
    """The vehicle: a preset with optional overrides (SCENARIOS.md Table V by default).

    ``mass`` [kg] is used by the controller (thrust to acceleration) and by both plants;
    the other fields only by the quadrotor. ``inertia`` is a diagonal (3 numbers) or a full
    3x3 matrix [kg m^2]; ``max_rotor_speed_rpm`` [rpm]; ``k_f`` [N/(rad/s)^2]; ``k_t``
    [N m/(rad/s)^2]; ``layout`` ``x`` or ``plus``.
    """

    preset: VehiclePreset = VehiclePreset.TABLE_V
    """Base parameter set; the fields below override it (table-v: SCENARIOS.md Table V)."""
    mass: Annotated[float, number_range(ge=0.001, le=1000.0)] | None = None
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
    arm_length: Annotated[float, number_range(gt=0.0, le=10.0)] | None = None
    """Centre-to-rotor distance l [m] (quadrotor only)."""
    motor_time_constant: Annotated[float, number_range(gt=0.0, le=1.0)] | None = None
    """Motor-drive time constant tau [s] (quadrotor only)."""
    max_rotor_speed_rpm: Annotated[float, number_range(gt=0.0, le=1e6)] | None = None
    """Maximum rotor speed [rpm] (quadrotor only)."""
    k_f: Annotated[float, number_range(gt=0.0, le=1.0)] | None = None
    """Rotor force constant [N/(rad/s)^2] (quadrotor only)."""
    k_t: Annotated[float, number_range(gt=0.0, le=1.0)] | None = None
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


class ThrustSpec(StrictModel):
    """Thrust limits: a ground-frame box ``min``/``max`` [N], or tilt + magnitude (METHOD §8)."""

    min: Force3 | None = None
    """Box form: lower thrust bound F_min [N], ground frame (METHOD §3)."""
    max: Force3 | None = None
    """Box form: upper thrust bound F_max [N], ground frame."""
    max_tilt_deg: Annotated[float, number_range(gt=0.0, lt=90.0)] | None = None
    """Envelope form: tilt limit phi_max [deg] (METHOD §8)."""
    min_thrust: Annotated[float, number_range(gt=0.0, le=FORCE_LIMIT)] | None = None
    """Envelope form: least thrust magnitude [N]."""
    max_thrust: Annotated[float, number_range(gt=0.0, le=FORCE_LIMIT)] | None = None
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


class ControllerSpec(StrictModel):
    """MPC parameters (METHOD §2-§6); names as in ``ControllerConfig``."""

    horizon: Annotated[int, Field(ge=1, le=MAX_HORIZON)] = 20
    """Prediction horizon N [steps]."""
    control_horizon: Annotated[int, Field(ge=1, le=MAX_HORIZON)] = 20
    """Control horizon M <= N [steps]."""
    period: Annotated[float, number_range(ge=0.001, le=5.0)] = 0.1
    """Sampling period T [s]."""
    control_weight: Annotated[float, number_range(ge=1e-6, le=1e6)] = 20.0
    """Weight rho on the input increments (METHOD §3)."""
    perception_radius: Annotated[float, number_range(ge=0.0, le=1000.0)] = 1.0
    """Obstacle perception radius beta [m]; 0 turns avoidance off (METHOD §4)."""
    obstacle_margin: Annotated[float, number_range(ge=0.0, le=100.0)] | None = None
    """Faces pushed out by this much [m]; null: T^2/8 max|u| (the inter-sample bound);
    0: METHOD §4 exactly."""
    slack_penalty: Annotated[float, number_range(ge=1e-3, le=1e9)] = 1e5
    """Exact L1 penalty on the slack of softened position rows (used only when the hard QP
    is infeasible)."""
    avoidance: AvoidanceMode = AvoidanceMode.SEPARATING
    """How obstacles enter the QP: face (the study's rule: one face per perceived obstacle,
    METHOD §4), separating (per predicted stage, the half-space through the obstacle's point
    closest to the previous plan; brakes for corners and obstacles; the default) or corridor
    (per stage, a convex free region given per mission leg, e.g. by a route planner)."""
    thrust: ThrustSpec = ThrustSpec(min=(-1.0, -1.0, 2.0), max=(1.0, 1.0, 19.81))
    """Thrust limits, as a box or as tilt + magnitude."""


class MissionSpec(StrictModel):
    """Waypoints [m], reference speed [m/s], detection radius [m], heading [deg]."""

    waypoints: list[Vec3]
    """Waypoints w_1..w_n [m]; the run starts at rest at w_1."""
    speed: Speed
    """Reference speed v [m/s]."""
    detection_radius: Annotated[float, number_range(le=1000.0, domain_gt=0.0)] = 1.0
    """Waypoint detection radius lambda [m]: the target switches inside this ball."""
    heading_deg: Annotated[float, number_range(ge=-360.0, le=360.0)] = 0.0
    """Heading (yaw) command [deg] of the attitude command (METHOD §7)."""
    leg_speeds: list[Annotated[float, number_range(ge=MIN_SPEED, le=100.0)] | None] | None = None
    """Reference speed [m/s] of each leg between the user's waypoints (one per leg, > 0);
    null entries, or null, fly at speed. On a planned route a leg's speed applies to all
    the route legs it became."""
    holds_s: list[Annotated[float, number_range(ge=0.0, le=86400.0)]] | None = None
    """Hold time [s] at each user waypoint (one per waypoint, >= 0): the target stays at
    the waypoint this long after it is first reached; null: no holds."""


class EnvironmentSpec(StrictModel):
    min: Vec3
    """Lower corner r_min of the flight volume [m]."""
    max: Vec3
    """Upper corner r_max of the flight volume [m]."""


class DisturbanceSpec(StrictModel):
    """Constant disturbance force ``F_d`` [N], ground frame."""

    force: Force3 = (0.0, 0.0, 0.0)
    """Constant force F_d [N], ground frame."""


class SimulationSpec(StrictModel):
    """Run limits; see ``SimulationConfig``. ``log_rate`` [Hz] of the plant's dense path
    (for the quadrotor it must divide ``inner_rate``); ``inner_rate`` [Hz] of the quadrotor's
    attitude loop and ``integration_step`` [s] of its RK4 integrator."""

    max_time: Annotated[float, number_range(gt=0.0, le=MAX_TIME)] | None = None
    """Time limit [s]; null: from the mission length and speed."""
    settle_time: Seconds = 1.0
    """Time [s] the vehicle must stay at the last waypoint, slow, to complete."""
    settle_speed: Annotated[float, number_range(ge=0.0, le=100.0)] = 0.1
    """Speed [m/s] below which the vehicle counts as settled."""
    environment_margin: Annotated[float, number_range(ge=0.0, le=COORDINATE_LIMIT)] = 5.0
    """The run aborts this far [m] outside the environment box."""
    log_rate: Annotated[float, number_range(ge=0.1, le=10_000.0)] = 100.0
    """Rate [Hz] of the dense path log."""
    inner_rate: Annotated[float, number_range(ge=10.0, le=100_000.0)] = 500.0
    """Quadrotor attitude-loop rate [Hz]."""
    integration_step: Annotated[float, number_range(ge=1e-6, le=0.1)] = 1e-3
    """Quadrotor RK4 step [s]."""


class PlannedRouteSpec(StrictModel):
    """A route already planned (what ``waypoint-mpc plan`` writes): ``mission.waypoints``
    then hold the route, the user's waypoints with via-points between them."""

    user_waypoints: list[Annotated[int, Field(ge=0, le=10_000_000)]]
    """Index in mission.waypoints of each of the user's waypoints, increasing, first 0 and
    last the final waypoint (the others are via-points)."""
    corridors: list[HalfspaceSpec] = []  # noqa: RUF012 (pydantic copies defaults)
    """One safe flight corridor per leg of mission.waypoints, A x <= b as Theta, theta
    (used by controller.avoidance: corridor); empty when none were built."""
    clearance: Annotated[float, number_range(ge=0.0, le=1000.0)] | None = None
    """The clearance [m] the route was planned with (for reports)."""


class PlanningSpec(StrictModel):
    """Route planning before the flight: via-points that keep a clearance from every
    obstacle and the environment's walls and ground (docs/planning.md)."""

    enabled: bool = True
    """Plan a route through the waypoints before flying (true by default; the study's
    built-ins say false, so they fly their waypoints as given)."""
    clearance: Annotated[float, number_range(ge=0.0, le=1000.0)] | None = None
    """Clearance [m] every planned leg keeps; null: sized from the vehicle's braking at the
    reference speed (docs/planning.md)."""
    route: PlannedRouteSpec | None = None
    """A route planned earlier (written by waypoint-mpc plan); requires enabled: false."""

    @model_validator(mode="after")
    def _route_is_final(self) -> PlanningSpec:
        if self.route is not None and self.enabled:
            raise ValueError("a planned route is flown as it is: set planning.enabled: false")
        return self


class GeodeticOriginSpec(StrictModel):
    """The geodetic point at the origin of the local ENU frame (docs/missions.md)."""

    lat: Annotated[float, Field(ge=-90, le=90, allow_inf_nan=False)]
    """Latitude [deg], WGS-84."""
    lon: Annotated[float, Field(ge=-180, le=180, allow_inf_nan=False)]
    """Longitude [deg], WGS-84."""
    alt: Annotated[float, number_range(ge=-11_000.0, le=100_000.0)] = 0.0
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


class Scenario(StrictModel):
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
    obstacles: list[ObstacleSpec] = []  # noqa: RUF012 (pydantic copies defaults)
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
            raise type(exc)(dotted_path(exc.field), exc.value, exc.reason) from None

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
