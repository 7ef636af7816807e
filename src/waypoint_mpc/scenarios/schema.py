"""Scenario files: one validated description of a whole run (vehicle, plant, controller,
mission, obstacles, environment, disturbance, simulation limits).

The YAML structure is the pydantic model below: its sections in ``scenarios.sections``,
their field types and ranges in ``scenarios.field_types``, the ``obstacles`` entries in
``scenarios.obstacle_specs``; ``scenarios.loading`` reads files and applies ``--set``
overrides. Every error names the field path and the offending value. Numbers must be finite
everywhere.

A large world keeps its obstacles in a file beside the scenario (``obstacles_file``: NPZ or
YAML, read by ``scenarios.obstacle_files``). A scenario builds its obstacles once
(:meth:`Scenario.build_obstacles`), as one :class:`ObstacleSet`: every run of boxes in one
vectorised step, the other obstacles one by one, inline ones first, in file order."""

from __future__ import annotations

import math
from pathlib import Path
from typing import Annotated, Any

import numpy as np
import yaml
from pydantic import (
    Field,
    PrivateAttr,
    SerializerFunctionWrapHandler,
    ValidationError,
    model_serializer,
    model_validator,
)

from waypoint_mpc.errors import ConfigError
from waypoint_mpc.guidance.avoidance import AvoidanceMode
from waypoint_mpc.guidance.controller import ControllerConfig, GuidanceController
from waypoint_mpc.guidance.mission import Mission
from waypoint_mpc.guidance.solver import SofteningSettings
from waypoint_mpc.mapping.degraded import degraded_map
from waypoint_mpc.mapping.occupancy import VoxelMap
from waypoint_mpc.mapping.online import MapMode, OnlineMapper
from waypoint_mpc.scenarios.field_types import (
    ObstaclesPath,
    RunName,
    StrictModel,
)
from waypoint_mpc.scenarios.fleet_section import (
    FLEET_INVALID,
    MAX_VEHICLES,
    VEHICLE_NAME_REPEATED,
    VEHICLES_TOO_CLOSE,
    FleetSpec,
    FleetVehicleSpec,
)
from waypoint_mpc.scenarios.map_section import MapSpec, build_range_model, build_sensor_mount
from waypoint_mpc.scenarios.moving_section import (
    MAX_MOVING_OBSTACLES,
    MovingObstacleSpec,
    build_moving_obstacles,
    start_problems,
)
from waypoint_mpc.scenarios.obstacle_files import (
    load_obstacles_file,
)
from waypoint_mpc.scenarios.obstacle_specs import ObstacleSpec, build_obstacle_specs
from waypoint_mpc.scenarios.problems import dotted_path
from waypoint_mpc.scenarios.sections import (
    ControllerSpec,
    DisturbanceSpec,
    EnvironmentSpec,
    GeodeticOriginSpec,
    MissionSpec,
    PlanningSpec,
    PlantKind,
    SimulationSpec,
    VehicleSpec,
)
from waypoint_mpc.scenarios.sensor_specs import SensorsSpec
from waypoint_mpc.scenarios.timing import route_timing
from waypoint_mpc.scenarios.wind_section import WindSpec
from waypoint_mpc.simulation import (
    DisturbanceModel,
    EstimatorKind,
    SensingConfig,
    SimulationConfig,
    command_delay_steps,
)
from waypoint_mpc.vehicles.disturbances import ConstantForce
from waypoint_mpc.world.environment import EnvironmentBox
from waypoint_mpc.world.motion import MovingObstacle
from waypoint_mpc.world.obstacle_set import ObstacleSet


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
    sensors: SensorsSpec = SensorsSpec()
    """Simulated GNSS and IMU (docs/method.md §13); ideal by default: the exact state."""
    planning: PlanningSpec = PlanningSpec()
    """Route planning around the obstacles before the flight."""
    geodetic_origin: GeodeticOriginSpec | None = None
    """Latitude, longitude and altitude of the ENU origin (x east, y north, z up), for
    missions imported from or exported to ground-station files; null: none."""

    wind: WindSpec | None = None
    """The air: mean wind, shear, turbulence, gusts (docs/wind.md); with it drag acts on the
    vehicle. null: still air (and no drag unless vehicle.body_drag or rotor_drag is set)."""

    vehicles: (
        Annotated[list[FleetVehicleSpec], Field(min_length=1, max_length=MAX_VEHICLES)] | None
    ) = None
    """Many vehicles in one world on one clock (docs/fleet.md): each with its name, plant,
    vehicle, mission and controller overrides; null: the one vehicle of the sections above.
    With vehicles, mission may be left out (it is then the first vehicle's)."""
    fleet: FleetSpec | None = None
    """How the vehicles share the air: separation, communication period and delay, the
    right-hand rule (docs/fleet.md); needs vehicles. null: the defaults."""
    moving_obstacles: Annotated[
        list[MovingObstacleSpec], Field(max_length=MAX_MOVING_OBSTACLES)
    ] = []  # noqa: RUF012 (pydantic copies defaults)
    """Convex shapes carried by a motion (constant velocity, a timed path, an orbit),
    avoided per predicted stage in separating mode (docs/moving.md); none by default."""
    map: MapSpec | None = None
    """What the vehicle knows before take-off (docs/unknown.md): known (null: every
    obstacle), unknown or partial, with an online map from ``sensors.range``."""

    _built: _Built = PrivateAttr(default_factory=_Built)

    @model_validator(mode="before")
    @classmethod
    def _fleet_mission(cls, data: Any) -> Any:
        """A fleet scenario may leave the top-level mission out: it is its first vehicle's."""
        if isinstance(data, dict) and "mission" not in data:
            vehicles = data.get("vehicles")
            first = vehicles[0] if isinstance(vehicles, list) and vehicles else None
            if isinstance(first, dict) and "mission" in first:
                return {**data, "mission": first["mission"]}
        return data

    @model_validator(mode="after")
    def _fleet_needs_vehicles(self) -> Scenario:
        if self.fleet is not None and self.vehicles is None:
            raise ValueError("a fleet section needs vehicles: list the vehicles that fly")
        return self

    @model_serializer(mode="wrap")
    def _without_unset_air(self, handler: SerializerFunctionWrapHandler) -> dict[str, Any]:
        """A scenario without wind or drag writes exactly the fields it always wrote."""
        data: dict[str, Any] = handler(self)
        if data.get("wind", 0) is None:
            del data["wind"]
        for section in ("vehicles", "fleet"):  # a single-vehicle scenario writes as before
            if data.get(section, 0) is None:
                del data[section]
        if data.get("moving_obstacles", 0) == []:
            del data["moving_obstacles"]
        if data.get("map", 0) is None:
            del data["map"]
        sensors = data.get("sensors")
        if isinstance(sensors, dict) and sensors.get("range", 0) is None:
            del sensors["range"]
        vehicle = data.get("vehicle")
        if isinstance(vehicle, dict):
            for name in ("body_drag", "rotor_drag"):
                if name in vehicle and vehicle[name] is None:
                    del vehicle[name]
        return data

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

    def build_moving_obstacles(self) -> tuple[MovingObstacle, ...]:
        """The ``moving_obstacles``, built (ConfigError naming the entry's field); one that
        holds the vehicle's start position at t = 0 is refused."""
        built = build_moving_obstacles(self.moving_obstacles)
        problems = start_problems(built, self.mission.waypoints[0]) if built else []
        if problems:
            raise ConfigError(*problems[0])
        if built and self.controller.avoidance is not AvoidanceMode.SEPARATING:
            raise ConfigError(
                "controller.avoidance",
                self.controller.avoidance.value,
                "moving_obstacles need controller.avoidance: separating (the default)",
            )
        return built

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
            known_disturbance=self._known_disturbance(),
        )

    def _known_disturbance(self) -> tuple[float, float, float]:
        """The steady force the braking plans against: the scenario's, unless the MPC
        estimates the disturbance itself (then it is not told it, docs/method.md §13.4)."""
        if self.controller.disturbance_model is DisturbanceModel.ESTIMATED:
            return (0.0, 0.0, 0.0)
        f = self.disturbance.force
        return (float(f[0]), float(f[1]), float(f[2]))

    def build_sensing(self) -> SensingConfig | None:
        """Sensors, estimator and disturbance model; ``None`` when all are off (ideal
        sensors, exact state, no disturbance model): the loop the study flies."""
        sensors = self.sensors.build()
        c = self.controller
        if (
            sensors is None
            and c.estimator is EstimatorKind.EXACT
            and c.disturbance_model is DisturbanceModel.NONE
        ):
            return None
        if sensors is not None:
            sensors.check_rates(self.simulation.log_rate, c.period)
        return SensingConfig(sensors, c.estimator, c.disturbance_model)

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
            command_delay_s=s.command_delay_s,
        )

    def build_disturbance(self) -> ConstantForce:
        return ConstantForce(np.array(self.disturbance.force))

    def build_wind(self) -> Any:
        """The wind field (``atmosphere.field.WindField``), or None in still air."""
        return None if self.wind is None else self.wind.build()

    def build_plant(self) -> Any:
        """The plant this scenario flies."""
        from waypoint_mpc.vehicles.point_mass import PointMassPlant

        wind = self.build_wind()
        drag = self.vehicle.resolved_drag(wind is not None)
        if wind is not None:
            self._check_mean_wind_drag(wind, drag)
        if self.plant is PlantKind.POINT_MASS:
            return PointMassPlant(
                self.vehicle.resolved_mass,
                self.build_disturbance(),
                log_rate=self.simulation.log_rate,
                wind=wind,
                drag=drag,
            )
        from waypoint_mpc.vehicles.quadrotor import QuadrotorPlant

        try:
            return QuadrotorPlant(
                params=self.vehicle.build_quadrotor(),
                disturbance=self.build_disturbance(),
                inner_rate=self.simulation.inner_rate,
                integration_step=self.simulation.integration_step,
                log_rate=self.simulation.log_rate,
                wind=wind,
                drag=drag,
            )
        except ConfigError as exc:
            if exc.field.startswith("quadrotor."):
                raise ConfigError(
                    f"simulation.{exc.field.removeprefix('quadrotor.')}", exc.value, exc.reason
                ) from None
            raise

    def _check_mean_wind_drag(self, wind: Any, drag: Any) -> None:
        """Refuse a mean wind whose drag on the hovering vehicle, where the mission flies
        highest, exceeds the vehicle's greatest thrust (docs/wind.md §6)."""
        from waypoint_mpc.scenarios.wind_section import check_drag_within_thrust, hover_drag

        height = max(float(w[2]) for w in self.mission.waypoints)
        weight = self.vehicle.resolved_mass * 9.81
        force = hover_drag(wind, drag.body, drag.rotor, weight, height)
        if self.plant is PlantKind.QUADROTOR:
            most = float(self.vehicle.build_quadrotor().max_thrust)
        else:
            # The largest corner of the box, or of the tilt pyramid's bounding box: its top
            # corners, |F| = F_hi (docs/method.md §8.2).
            box = self.controller.thrust.build()
            most = float(np.linalg.norm(np.maximum(np.abs(box.lower), np.abs(box.upper))))
        check_drag_within_thrust(wind, force, most, height)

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
        config = self.build_simulation_config()
        self.build_moving_obstacles()
        command_delay_steps(config.command_delay_s, self.controller.period)
        self.build_sensing()
        self.build_plant()
        self.build_mapping()
        if self.vehicles is not None:
            self._validate_fleet()

    def _validate_fleet(self) -> None:
        """Every vehicle's scenario builds, and the fleet can fly (:meth:`fleet_problems`)."""
        from waypoint_mpc.scenarios.problems import ScenarioError

        problems = self.fleet_problems()
        if problems:
            raise ScenarioError([problem[1:] for problem in problems])
        for i in range(len(self.vehicles or ())):
            try:
                self.vehicle_scenario(i).validate_run()
            except ConfigError as exc:
                if isinstance(exc, ScenarioError):
                    raise
                raise ConfigError(f"vehicles.{i}: {exc.field}", exc.value, exc.reason) from None

    def vehicle_scenario(self, index: int) -> Scenario:
        """Vehicle ``index`` of ``self.vehicles`` as a single-vehicle scenario: its name,
        plant, vehicle, mission and controller overrides on the scenario's other sections.

        Raises:
            ConfigError: the merged controller section is invalid (field
                ``vehicles.<index>.controller.<field>``).
        """
        from waypoint_mpc.scenarios.problems import ScenarioError, validation_problems

        assert self.vehicles is not None
        entry = self.vehicles[index]
        controller = self.controller
        if entry.controller:
            merged = {**self.controller.model_dump(), **entry.controller}
            try:
                controller = ControllerSpec.model_validate(merged)
            except ValidationError as exc:
                problems = [
                    (f"vehicles.{index}.controller.{path}", value, reason)
                    for path, value, reason in validation_problems(exc)
                ]
                raise ScenarioError(problems) from None
        return self.model_copy(
            update={
                "name": entry.name,
                "plant": entry.plant or self.plant,
                "vehicle": entry.vehicle or self.vehicle,
                "mission": entry.mission,
                "controller": controller,
                "vehicles": None,
                "fleet": None,
            }
        )

    def fleet_problems(self) -> list[tuple[str, str, object, str]]:
        """What makes this scenario's fleet unflyable, each as ``(kind, field, value, reason)``:
        two vehicles with one name, vehicles starting closer than the separation, a vehicle
        whose controller cannot separate (not ``separating``, or ``perception_radius`` 0),
        or controllers that do not share one clock (period) and horizon."""
        from waypoint_mpc.scenarios.problems import ScenarioError

        vehicles = self.vehicles or []
        fleet = self.fleet or FleetSpec()
        out: list[tuple[str, str, object, str]] = []
        seen: dict[str, int] = {}
        for i, v in enumerate(vehicles):
            if v.name in seen:
                out.append(
                    (
                        VEHICLE_NAME_REPEATED,
                        f"vehicles.{i}.name",
                        v.name,
                        f"vehicles {seen[v.name]} and {i} have one name: "
                        "give every vehicle its own",
                    )
                )
            else:
                seen[v.name] = i
        starts = np.array(
            [v.mission.waypoints[0] if v.mission.waypoints else (np.nan,) * 3 for v in vehicles],
            dtype=float,
        )
        s = fleet.separation_m
        for i in range(len(vehicles)):
            for j in range(i + 1, len(vehicles)):
                gap = float(np.linalg.norm(starts[i] - starts[j]))
                if gap < s:
                    out.append(
                        (
                            VEHICLES_TOO_CLOSE,
                            f"vehicles.{j}.mission.waypoints.0",
                            [float(x) for x in starts[j]],
                            f"starts {gap:.3g} m from vehicle {i} ({vehicles[i].name}), closer "
                            f"than fleet.separation_m = {s:g} m",
                        )
                    )
        periods, horizons = set(), set()
        for i in range(len(vehicles)):
            try:
                flown = self.vehicle_scenario(i)
            except ScenarioError as exc:  # the merged controller section
                out += [(FLEET_INVALID, *problem) for problem in exc.problems]
                continue
            c = flown.controller
            periods.add(c.period)
            horizons.add(c.horizon)
            if len(vehicles) > 1 and c.avoidance.value != "separating":
                out.append(
                    (
                        FLEET_INVALID,
                        f"vehicles.{i}.controller.avoidance",
                        c.avoidance.value,
                        "a fleet's vehicles separate with per-stage half-spaces: use separating",
                    )
                )
            sensed = (
                flown.sensors.preset.value != "ideal"
                or c.estimator.value != "exact"
                or c.disturbance_model.value != "none"
                or flown.simulation.command_delay_s > 0.0
            )
            if sensed:
                out.append(
                    (
                        FLEET_INVALID,
                        f"vehicles.{i}",
                        flown.name,
                        "a fleet flies the exact state: sensors, estimators, disturbance models "
                        "and command delays are not flown in fleets (docs/fleet.md §7)",
                    )
                )
            if len(vehicles) > 1 and c.perception_radius <= 0.0:
                out.append(
                    (
                        FLEET_INVALID,
                        f"vehicles.{i}.controller.perception_radius",
                        c.perception_radius,
                        "0 switches avoidance off, the other vehicles included: give it > 0",
                    )
                )
        if len(periods) > 1:
            out.append(
                (
                    FLEET_INVALID,
                    "vehicles",
                    sorted(periods),
                    "every vehicle steps on one clock: give them one controller.period",
                )
            )
        if len(horizons) > 1:
            out.append(
                (
                    FLEET_INVALID,
                    "vehicles",
                    sorted(horizons),
                    "the plans are exchanged stage by stage: "
                    "give every vehicle one controller.horizon",
                )
            )
        return out

    def vehicle_scenarios(self) -> list[Scenario]:
        """Each vehicle of ``vehicles`` as a single-vehicle scenario (:meth:`vehicle_scenario`);
        ``[self]`` without vehicles."""
        if self.vehicles is None:
            return [self]
        return [self.vehicle_scenario(i) for i in range(len(self.vehicles))]

    # --- the online map (docs/unknown.md) ---------------------------------------------

    @property
    def mapped(self) -> bool:
        """The vehicle maps the world as it flies (``map.mode`` unknown or partial)."""
        return self.map is not None and self.map.mode is not MapMode.KNOWN

    def build_known_obstacles(self) -> ObstacleSet:
        """What the vehicle knows before take-off: every obstacle (known), none (unknown),
        or ``map.known_obstacles`` (partial; ``map.known_obstacles.<i>`` in errors)."""
        if not self.mapped:
            return self.build_obstacles()
        assert self.map is not None
        if self.map.mode is MapMode.UNKNOWN:
            return ObstacleSet.empty()
        m = self.map
        if m.missing_fraction > 0 or m.displaced_fraction > 0:
            return degraded_map(
                self.build_obstacles(),
                m.missing_fraction,
                m.displaced_fraction,
                m.displacement_m,
                m.degrade_seed,
            )
        return build_obstacle_specs(self.map.known_obstacles, "map.known_obstacles")

    def build_mapping(self) -> OnlineMapper | None:
        """The range sensor and the online map of a mapped flight; ``None`` when known.
        Refuses (ConfigError naming the field) a mapped flight without a range sensor, a
        corridor controller (its corridors would be planned on the known map only),
        known obstacles outside ``partial``, and a sensor or known obstacle that cannot be
        built."""
        m = self.map
        if m is not None and m.known_obstacles and m.mode is not MapMode.PARTIAL:
            raise ConfigError(
                "map.known_obstacles",
                len(m.known_obstacles),
                f"are the user's map of a partial flight: map.mode is {m.mode.value} "
                "(set map.mode: partial, or remove them)",
            )
        degraded = m is not None and (m.missing_fraction > 0 or m.displaced_fraction > 0)
        if degraded and m is not None and (m.mode is not MapMode.PARTIAL or m.known_obstacles):
            raise ConfigError(
                "map.missing_fraction",
                m.missing_fraction,
                "a map made from the true obstacles is a partial map without "
                "known_obstacles (set map.mode: partial and remove map.known_obstacles, "
                "or set both fractions to 0)",
            )
        rng = self.sensors.range
        model = build_range_model(rng) if rng is not None else None
        mount = build_sensor_mount(rng) if rng is not None else None
        if not self.mapped:
            return None
        assert m is not None
        if model is None or rng is None:
            raise ConfigError(
                "sensors.range",
                None,
                f"map.mode {m.mode.value} maps the world with a range sensor: set "
                "sensors.range (e.g. preset: velodyne-vlp16)",
            )
        if self.controller.avoidance is AvoidanceMode.CORRIDOR:
            raise ConfigError(
                "controller.avoidance",
                "corridor",
                f"the planner's corridors know only the map before take-off (map.mode "
                f"{m.mode.value}): use separating or face",
            )
        env = self.build_controller_config().environment
        return OnlineMapper(
            world=self.build_obstacles(),
            known=self.build_known_obstacles(),
            model=model,
            voxel_map=VoxelMap(env, m.resolution_m),
            seed=self.sensors.seed or 0,
            mode=m.mode,
            unknown_space=m.unknown_space,
            sensor_name=rng.preset.value if rng.preset is not None else "custom",
            scan_rate_hz=m.scan_rate_hz,
            angular_step_deg=m.angular_step_deg,
            mount=mount,
        )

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
