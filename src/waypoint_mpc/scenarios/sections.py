"""The sections of a scenario file, one pydantic model each: the vehicle (a preset with
overrides), thrust limits, controller, mission, environment, disturbance, simulation limits,
planning (and a route planned earlier) and the geodetic origin. Each field's docstring is
its description in ``waypoint-mpc schema``; ``scenarios.schema`` puts them together."""

from __future__ import annotations

import enum
import math
from typing import Annotated, Any

import numpy as np
from pydantic import (
    Field,
    model_validator,
)

from waypoint_mpc.errors import ConfigError
from waypoint_mpc.guidance.avoidance import AvoidanceMode
from waypoint_mpc.guidance.constraints import ThrustBox, ThrustLimits, ThrustPyramid
from waypoint_mpc.scenarios.field_types import (
    COORDINATE_LIMIT,
    FORCE_LIMIT,
    MAX_HORIZON,
    MAX_TIME,
    MIN_SPEED,
    Force3,
    InertiaEntry,
    Seconds,
    Speed,
    StrictModel,
    Vec3,
    number_range,
)
from waypoint_mpc.scenarios.obstacle_specs import HalfspaceSpec
from waypoint_mpc.simulation import DisturbanceModel, EstimatorKind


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
    body_drag: (
        tuple[
            Annotated[float, number_range(ge=0.0, le=100.0)],
            Annotated[float, number_range(ge=0.0, le=100.0)],
            Annotated[float, number_range(ge=0.0, le=100.0)],
        ]
        | None
    ) = None
    """Parasitic drag c per body axis [N/(m/s)^2] (both plants, docs/wind.md §5); null: (0.005,
    0.005, 0.01) with a wind section, none without one."""
    rotor_drag: Annotated[float, number_range(ge=0.0, le=10.0)] | None = None
    """Rotor drag k_r [s/m]: force per newton of thrust per m/s of in-plane airspeed (both
    plants); null: 0.045 with a wind section, none without one."""

    def resolved_drag(self, wind: bool) -> Any:
        """The drag coefficients (``DragCoefficients``), or None: still air without drag
        (no wind section and neither coefficient set: the plants as they always were)."""
        from waypoint_mpc.vehicles.aerodynamics import (
            PUBLISHED_BODY_DRAG,
            PUBLISHED_ROTOR_DRAG,
            DragCoefficients,
        )

        if not wind and self.body_drag is None and self.rotor_drag is None:
            return None
        unset_body = PUBLISHED_BODY_DRAG if wind else (0.0, 0.0, 0.0)
        unset_rotor = PUBLISHED_ROTOR_DRAG if wind else 0.0
        return DragCoefficients(
            np.array(self.body_drag if self.body_drag is not None else unset_body, dtype=float),
            self.rotor_drag if self.rotor_drag is not None else unset_rotor,
        )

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


class ThrustShape(enum.Enum):
    """What the tilt form of ``controller.thrust`` inscribes in the tilt cone and the
    magnitude limits (docs/method.md §8)."""

    PRISM = "prism"
    """The study's right square prism, a box: ``F_lo tan(phi) / sqrt(2)`` sideways at every
    thrust (§8.1)."""
    PYRAMID = "pyramid"
    """The tilt pyramid: ``F_z tan(phi) / sqrt(2)`` sideways at the vertical thrust ``F_z``
    (§8.2)."""


DEFAULT_MAX_TILT_DEG = 35.0
"""[deg] The default thrust limit's tilt (docs/method.md §8.3: the measured choice)."""

DEFAULT_MIN_THRUST = 2.0
"""[N] The default least thrust (Table A's F_lo)."""

DEFAULT_MAX_THRUST = 19.81
"""[N] The default greatest thrust: Table A's largest (under the Table V quadrotor's
4 k_f w_max^2 = 19.86 N)."""


class ThrustSpec(StrictModel):
    """Thrust limits: a ground-frame box ``min``/``max`` [N], or tilt and magnitude with a
    ``shape`` (docs/method.md §8)."""

    min: Force3 | None = None
    """Box form: lower thrust bound F_min [N], ground frame (docs/method.md §3)."""
    max: Force3 | None = None
    """Box form: upper thrust bound F_max [N], ground frame."""
    max_tilt_deg: Annotated[float, number_range(gt=0.0, lt=90.0)] | None = None
    """Envelope form: tilt limit phi_max [deg] (docs/method.md §8)."""
    min_thrust: Annotated[float, number_range(gt=0.0, le=FORCE_LIMIT)] | None = None
    """Envelope form: least thrust magnitude [N]."""
    max_thrust: Annotated[float, number_range(gt=0.0, le=FORCE_LIMIT)] | None = None
    """Envelope form: greatest thrust magnitude [N]."""
    shape: ThrustShape | None = None
    """Envelope form: prism (the study's box, the default) or pyramid (the tilt pyramid,
    lateral thrust growing with the vertical thrust; docs/method.md §8)."""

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
        if box and self.shape is not None:
            raise ValueError("shape belongs to the tilt form (max_tilt_deg, ...), not to a box")
        if envelope and None in (self.max_tilt_deg, self.min_thrust, self.max_thrust):
            raise ValueError("the tilt form needs max_tilt_deg, min_thrust and max_thrust")
        return self

    def build(self) -> ThrustLimits:
        if self.min is not None and self.max is not None:
            return ThrustBox(np.array(self.min), np.array(self.max))
        assert (
            self.max_tilt_deg is not None
            and self.min_thrust is not None
            and self.max_thrust is not None
        )
        try:
            if self.shape is ThrustShape.PYRAMID:
                return ThrustPyramid(
                    math.radians(self.max_tilt_deg), self.min_thrust, self.max_thrust
                )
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
    """MPC parameters (docs/method.md §2-§6); names as in ``ControllerConfig``."""

    horizon: Annotated[int, Field(ge=1, le=MAX_HORIZON)] = 20
    """Prediction horizon N [steps]."""
    control_horizon: Annotated[int, Field(ge=1, le=MAX_HORIZON)] = 20
    """Control horizon M <= N [steps]."""
    period: Annotated[float, number_range(ge=0.001, le=5.0)] = 0.1
    """Sampling period T [s]."""
    control_weight: Annotated[float, number_range(ge=1e-6, le=1e6)] = 20.0
    """Weight rho on the input increments (docs/method.md §3)."""
    perception_radius: Annotated[float, number_range(ge=0.0, le=1000.0)] = 1.0
    """Obstacle perception radius beta [m]; 0 turns avoidance off (docs/method.md §4)."""
    obstacle_margin: Annotated[float, number_range(ge=0.0, le=100.0)] | None = None
    """Faces pushed out by this much [m]; null: T^2/8 max|u| (the inter-sample bound);
    0: docs/method.md §4 exactly."""
    slack_penalty: Annotated[float, number_range(ge=1e-3, le=1e9)] = 1e5
    """Exact L1 penalty on the slack of softened position rows (used only when the hard QP
    is infeasible)."""
    avoidance: AvoidanceMode = AvoidanceMode.SEPARATING
    """How obstacles enter the QP: face (the study's rule: one face per perceived obstacle,
    docs/method.md §4), separating (per predicted stage, the half-space through the obstacle's point
    closest to the previous plan; brakes for corners and obstacles; the default) or corridor
    (per stage, a convex free region given per mission leg, e.g. by a route planner)."""
    thrust: ThrustSpec = ThrustSpec(
        shape=ThrustShape.PYRAMID,
        max_tilt_deg=DEFAULT_MAX_TILT_DEG,
        min_thrust=DEFAULT_MIN_THRUST,
        max_thrust=DEFAULT_MAX_THRUST,
    )
    """Thrust limits, as a box or as tilt + magnitude; by default the tilt pyramid of 35 deg,
    2 to 19.81 N (docs/method.md §8.3; the study's files give Table A's box)."""
    estimator: EstimatorKind = EstimatorKind.EXACT
    """What the controller reads: exact (the plant's state) or kalman (the Kalman filter on
    the simulated sensors, docs/method.md §13; needs sensors)."""
    disturbance_model: DisturbanceModel = DisturbanceModel.NONE
    """none, or estimated: the MPC is handed the estimated disturbance acceleration (the
    filter's, or a disturbance observer's on the exact state) for its prediction and its
    braking, in place of the scenario's disturbance.force (docs/method.md §13.4)."""


class MissionSpec(StrictModel):
    """Waypoints [m], reference speed [m/s], detection radius [m], heading [deg]."""

    waypoints: list[Vec3]
    """Waypoints w_1..w_n [m]; the run starts at rest at w_1."""
    speed: Speed
    """Reference speed v [m/s]."""
    detection_radius: Annotated[float, number_range(le=1000.0, domain_gt=0.0)] = 1.0
    """Waypoint detection radius lambda [m]: the target switches inside this ball."""
    heading_deg: Annotated[float, number_range(ge=-360.0, le=360.0)] = 0.0
    """Heading (yaw) command [deg] of the attitude command (docs/method.md §7)."""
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
    command_delay_s: Annotated[float, number_range(ge=0.0, le=10.0)] = 0.0
    """The plant flies each command this long [s] after it was issued: a whole number of
    controller periods (a FIFO of commands; other values are refused)."""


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
