"""Closed-loop simulation: the only place that owns the clock and the logs.

Each controller period the simulator hands the measured position and velocity to the
controller, holds its command for one period on the plant (zero-order hold) and logs both
the controller samples and the plant's dense path. It stops when the mission is complete
(last waypoint reached and the vehicle settled there), at the time limit, or when the
plant diverges or leaves the environment by far.

Events: waypoints reached, softened steps (with the slack of each kind: obstacles, ground,
walls), fallbacks, plant problems, and **overspeed**: the plant's speed above
:func:`speed_bound`, ``1.5 v + 0.5 m/s`` (``v`` the mission's reference speed), is one event
per episode, at the time it began, with the episode's peak speed as its value. The guidance
never plans above ``v``, so such a speed means the vehicle is not under control (pushed by
a disturbance, or thrown by a softened step).
"""

from __future__ import annotations

import dataclasses
import enum
import math
import time
from collections import deque
from collections.abc import Sequence
from dataclasses import dataclass, field
from typing import Any

import numpy as np
from numpy.typing import ArrayLike, NDArray

from waypoint_mpc.errors import ConfigError
from waypoint_mpc.estimation.kalman import NIS_GATE, EstimatorSettings, FixBatch, KalmanEstimator
from waypoint_mpc.guidance import compiled_step
from waypoint_mpc.guidance.commands import ThrustCommand, command_from_acceleration
from waypoint_mpc.guidance.compiled_solver import failure_message
from waypoint_mpc.guidance.controller import ControlOutput, GuidanceController, StepDiagnostics
from waypoint_mpc.guidance.moving import StageObstacles
from waypoint_mpc.mapping.online import OnlineMapper
from waypoint_mpc.vehicles.base import FlightSegment, Plant, PlantStatus, VehicleState
from waypoint_mpc.vehicles.quadrotor import closed_loop
from waypoint_mpc.vehicles.quadrotor.closed_loop import plain_closed_loop
from waypoint_mpc.vehicles.quadrotor.flight_loop import LOG_POSITION, LOG_TIME, LOG_VELOCITY
from waypoint_mpc.vehicles.quadrotor.plant import log_channels
from waypoint_mpc.vehicles.sensors import SensorSimulator, SensorSuite
from waypoint_mpc.world.environment import EnvironmentBox
from waypoint_mpc.world.motion import MovingObstacle, told_state

FloatArray = NDArray[np.float64]


class ExitStatus(enum.Enum):
    """Why a simulation stopped."""

    COMPLETED = "completed"
    TIME_LIMIT = "time-limit"
    PLANT_DIVERGED = "plant-diverged"
    LEFT_ENVIRONMENT = "left-environment"
    ESTIMATOR_DIVERGED = "estimator-diverged"

    @property
    def message(self) -> str:
        return {
            ExitStatus.COMPLETED: "mission complete: last waypoint reached and settled",
            ExitStatus.TIME_LIMIT: "time limit reached before the mission was complete",
            ExitStatus.PLANT_DIVERGED: "the plant diverged (see the events)",
            ExitStatus.LEFT_ENVIRONMENT: "the vehicle left the environment box beyond the margin",
            ExitStatus.ESTIMATOR_DIVERGED: (
                "the state estimator diverged: its state is not finite, or its GNSS "
                "innovations stayed far beyond its noise model (see the events)"
            ),
        }[self]


class EventKind(enum.Enum):
    WAYPOINT_REACHED = "waypoint-reached"
    SOFTENED = "softened"
    FALLBACK = "fallback"
    PLANT = "plant"
    OVERSPEED = "overspeed"
    ESTIMATOR = "estimator"


OVERSPEED_FACTOR = 1.5
"""The overspeed bound is ``OVERSPEED_FACTOR v + OVERSPEED_MARGIN`` (:func:`speed_bound`)."""

OVERSPEED_MARGIN = 0.5
"""[m/s], see :data:`OVERSPEED_FACTOR`."""


def speed_bound(reference_speed: float) -> float:
    """The speed [m/s] above which a run records an overspeed event: ``1.5 v + 0.5 m/s``."""
    return OVERSPEED_FACTOR * reference_speed + OVERSPEED_MARGIN


@dataclass(frozen=True, slots=True)
class Event:
    """Something worth a line in a report, at ``time`` [s]."""

    time: float
    kind: EventKind
    message: str
    value: float = 0.0


@dataclass(frozen=True, slots=True)
class SimulationConfig:
    """Limits of a run.

    Attributes:
        max_time: simulated time limit [s]; ``None`` = 3x the mission's length at the
            reference speed plus 20 s.
        settle_time: the vehicle must stay within the last waypoint's detection ball, slower
            than ``settle_speed``, this long [s] for the mission to count as complete.
        settle_speed: [m/s].
        environment_margin: a run stops once the vehicle is this far outside the
            environment box [m] (the box is a soft constraint, so small excursions are
            possible and are reported, not stopped).
        command_delay_s: the plant flies each command this long [s] after the controller
            issued it: a FIFO of whole controller periods (a delay that is not a whole
            number of periods is refused by :func:`simulate`); 0: none.
        compiled_loop: fly the plain configuration, quadrotor or point mass
            (``vehicles.quadrotor.closed_loop.plain_closed_loop``, with no sensing, command
            delay, moving obstacles or mapper) in the compiled closed loop, with the same
            result as the general loop's (docs/method.md §10.8); ``False``: the general
            loop always (the reference the compiled loop is tested against).
    """

    max_time: float | None = None
    settle_time: float = 1.0
    settle_speed: float = 0.1
    environment_margin: float = 5.0
    command_delay_s: float = 0.0
    compiled_loop: bool = True

    def __post_init__(self) -> None:
        if self.max_time is not None and not (np.isfinite(self.max_time) and self.max_time > 0.0):
            raise ConfigError(
                "simulation.max_time", self.max_time, "must be a finite number > 0 [s] or null"
            )
        for name in ("settle_time", "settle_speed", "environment_margin", "command_delay_s"):
            value = getattr(self, name)
            if not (np.isfinite(value) and value >= 0.0):
                raise ConfigError(f"simulation.{name}", value, "must be a finite number >= 0")


@dataclass(frozen=True, slots=True, eq=False)
class SimulationResult:
    """Everything needed to judge a run (arrays are read-only).

    Controller samples (K steps, K + 1 instants):
        times (K+1,) [s]; positions, velocities (K+1, 3) [m], [m/s];
        accelerations (K, 3) commanded ``u`` [m/s^2]; thrust_vectors (K, 3) [N];
        tilt_commands (K,) [rad]; targets (K,) target waypoint index;
        softened (K,) bool; max_slack (K,) [m]; fallback (K,) bool; exitflags (K,);
        iterations (K,); solve_times, step_times (K,) [s]; n_perceived (K,);
        predictions (K, N, 3) predicted positions [m]; slack_obstacles, slack_ground,
        slack_walls (K,) [m]: each kind's slack of a softened step (``QPSolution``; zeros
        when not given).
    Dense plant path (L samples, from the plant's log):
        path_times (L,) [s]; path_positions, path_velocities (L, 3); channels: plant-specific
        series aligned with ``path_times[1:]`` (the plant logs from the first segment on).
    """

    plant: str
    times: FloatArray
    positions: FloatArray
    velocities: FloatArray
    accelerations: FloatArray
    thrust_vectors: FloatArray
    tilt_commands: FloatArray
    targets: NDArray[np.int64]
    softened: NDArray[np.bool_]
    max_slack: FloatArray
    fallback: NDArray[np.bool_]
    exitflags: NDArray[np.int64]
    iterations: NDArray[np.int64]
    solve_times: FloatArray
    step_times: FloatArray
    n_perceived: NDArray[np.int64]
    predictions: FloatArray
    path_times: FloatArray
    path_positions: FloatArray
    path_velocities: FloatArray
    channels: dict[str, FloatArray]
    events: tuple[Event, ...]
    exit_status: ExitStatus
    waypoint_times: dict[int, float] = field(default_factory=dict)
    slack_obstacles: FloatArray | None = None
    slack_ground: FloatArray | None = None
    slack_walls: FloatArray | None = None
    estimation: EstimationLog | None = None
    """Sensors and estimator: what the controller was fed (``None``: the exact state)."""
    sensed_points: FloatArray | None = None
    """A mapped flight (docs/unknown.md): the range sensor's returns [m] (thinned, (m, 3));
    ``None`` otherwise."""
    sensed_times: FloatArray | None = None
    """A mapped flight: the time [s] of the scan that sensed each of ``sensed_points`` (m,)
    (row for row); ``None`` otherwise."""
    mapped_voxels: FloatArray | None = None
    """A mapped flight: the map's occupied voxels as they grew, ``[x, y, z, t]`` (m, 4):
    each voxel's centre [m] and the time it became occupied [s] (thinned); ``None``
    otherwise."""

    @property
    def n_steps(self) -> int:
        return int(self.accelerations.shape[0])

    def slack_of(self, kind: str) -> FloatArray:
        """``slack_obstacles``, ``slack_ground`` or ``slack_walls`` (zeros if not given)."""
        values: FloatArray | None = getattr(self, f"slack_{kind}")
        return np.zeros(self.n_steps) if values is None else values

    @property
    def duration(self) -> float:
        return float(self.times[-1])

    def table(self) -> dict[str, Any]:
        """Controller-sample time series as named columns (K rows), for CSV or pandas."""
        cols: dict[str, Any] = {"t_s": self.times[:-1]}
        for i, axis in enumerate("xyz"):
            cols[f"{axis}_m"] = self.positions[:-1, i]
        for i, axis in enumerate("xyz"):
            cols[f"v{axis}_mps"] = self.velocities[:-1, i]
        for i, axis in enumerate("xyz"):
            cols[f"u{axis}_mps2"] = self.accelerations[:, i]
        for i, axis in enumerate("xyz"):
            cols[f"F{axis}_N"] = self.thrust_vectors[:, i]
        cols["tilt_cmd_rad"] = self.tilt_commands
        cols["target"] = self.targets
        cols["perceived"] = self.n_perceived
        cols["softened"] = self.softened.astype(int)
        cols["max_slack_m"] = self.max_slack
        for kind in ("obstacles", "ground", "walls"):
            cols[f"slack_{kind}_m"] = self.slack_of(kind)
        cols["fallback"] = self.fallback.astype(int)
        cols["qp_exitflag"] = self.exitflags
        cols["qp_iterations"] = self.iterations
        cols["solve_us"] = self.solve_times * 1e6
        cols["step_us"] = self.step_times * 1e6
        if self.estimation is not None:
            cols.update(self.estimation.columns())
        cols.update(self.air_columns(self.times[:-1]))
        return cols

    def air_columns(self, times: FloatArray) -> dict[str, Any]:
        """With wind (a plant that logs ``wind`` and ``aero_force``): the wind at the vehicle
        ``wind_{x,y,z}_mps`` [m/s] and the drag ``aero_{x,y,z}_N`` [N], ground frame, at
        ``times`` [s] (the last dense sample at or before each; the first before any);
        empty without wind (docs/wind.md §7)."""
        if "wind" not in self.channels:
            return {}
        rows = np.searchsorted(self.path_times[1:], np.asarray(times) + 1e-9, side="right") - 1
        rows = np.clip(rows, 0, len(self.channels["wind"]) - 1)
        cols: dict[str, Any] = {}
        for name, key, unit in (("wind", "wind", "mps"), ("aero", "aero_force", "N")):
            for i, axis in enumerate("xyz"):
                cols[f"{name}_{axis}_{unit}"] = self.channels[key][rows, i]
        return cols


def default_time_limit(controller: GuidanceController) -> float:
    """3 x the time to fly the mission at its reference speeds, plus its holds, plus 20 s."""
    mission = controller.mission
    if mission.leg_speeds is None and mission.holds is None:
        return 3.0 * float(mission.leg_lengths.sum()) / mission.speed + 20.0
    speeds = mission.speed if mission.leg_speeds is None else mission.leg_speeds
    holds = 0.0 if mission.holds is None else float(mission.holds.sum())
    return 3.0 * float(np.sum(mission.leg_lengths / speeds)) + holds + 20.0


def simulate(
    controller: GuidanceController,
    plant: Plant[Any],
    config: SimulationConfig | None = None,
    initial_position: ArrayLike | None = None,
    initial_velocity: ArrayLike | None = None,
    sensing: SensingConfig | None = None,
    moving: Sequence[MovingObstacle] = (),
    mapper: OnlineMapper | None = None,
) -> SimulationResult:
    """Fly ``controller.mission`` on ``plant`` in closed loop.

    Each period: a controller step, the plant flying its command for one period, then the
    exit checks in order (plant diverged, left the environment, settled at the last
    waypoint); the time limit ends the loop otherwise.

    Args:
        controller: the guidance law (reset here to the initial state).
        plant: the simulated vehicle.
        config: limits; defaults to :class:`SimulationConfig`.
        initial_position: [m] (3,); defaults to the first waypoint.
        initial_velocity: [m/s] (3,); defaults to rest.
        sensing: sensors, estimator and disturbance model (docs/method.md §13); ``None``
            (and no command delay): the controller reads the plant's exact state.
        moving: moving obstacles (docs/moving.md): each step the controller is told each
            one's true current pose and velocity (no sensor noise on them) and predicts it
            over the horizon (:func:`stage_obstacles_at`); none: the loop without them.
        mapper: range sensing and an online map (docs/unknown.md): called after each
            period with the plant's state, it may hand the controller new obstacles;
            ``None``: the controller keeps the obstacles it was built with.
    """
    cfg = config or SimulationConfig()
    if sensing is not None or cfg.command_delay_s > 0.0:
        return _simulate_sensed(
            controller,
            plant,
            cfg,
            sensing or SensingConfig(),
            initial_position,
            initial_velocity,
            moving,
            mapper,
        )
    if cfg.compiled_loop and not moving and mapper is None and plain_closed_loop(controller, plant):
        return _simulate_compiled(controller, plant, cfg, initial_position, initial_velocity)
    mission = controller.mission
    period = controller.config.period
    _, _, state, max_steps = _start(controller, plant, cfg, initial_position, initial_velocity)
    env = controller.config.environment

    log = _FlightLog.starting_at(state.position, state.velocity)
    overspeed = _OverspeedWatch(speed_bound(mission.speed))
    settle = _SettleWatch(mission.waypoints[mission.n_waypoints - 1], mission.detection_radius, cfg)
    shapes, horizon = tuple(o.shape for o in moving), controller.model.horizon
    stop: ExitStatus | None = None
    for k in range(max_steps):
        # k T without float noise in reports (50.9, not 50.900000000000006)
        t = round(k * period, 12)
        if moving:
            stage = stage_obstacles_at(moving, shapes, t, period, horizon)
            out = controller.step(state.position, state.velocity, stage_obstacles=stage)
        else:
            out = controller.step(state.position, state.velocity)
        log.record_step(t, out)
        start_speed = float(np.linalg.norm(state.velocity))
        segment = plant.fly(state, out.command, t, period)
        state = segment.state
        if mapper is not None:
            mapper.observe(t + period, state.position, state.velocity, controller)
        log.record_segment(t, period, segment)
        log.add(overspeed.observe(t, start_speed, segment))
        stop = (
            _plant_exit(segment, t + period, log)
            or _environment_exit(state.position, env, cfg.environment_margin)
            or settle.exit(t + period, out.diagnostics.finished, state)
        )
        if stop is not None:
            break
    log.add(overspeed.close())
    return log.result(plant.name, stop or ExitStatus.TIME_LIMIT, controller.model.horizon)


def stage_obstacles_at(
    moving: Sequence[MovingObstacle],
    shapes: tuple[Any, ...],
    t: float,
    period: float,
    horizon: int,
) -> StageObstacles:
    """What the controller gets at ``t``: each moving obstacle's current pose and velocity
    (``world.motion.told_state``: 0 for a stationary prediction) extrapolated at constant
    velocity over the ``horizon`` stages of ``period`` (``shapes``: the obstacles' shapes,
    one tuple for the whole flight so that the controller keeps its record)."""
    translations, velocities = told_state(moving, t)
    return StageObstacles.constant_velocity(shapes, translations, velocities, period, horizon)


def _start(
    controller: GuidanceController,
    plant: Plant[Any],
    cfg: SimulationConfig,
    initial_position: ArrayLike | None,
    initial_velocity: ArrayLike | None,
) -> tuple[FloatArray, FloatArray, Any, int]:
    """The initial position and velocity (the first waypoint, at rest, by default), the
    controller reset to them, the plant's initial state, and the number of steps allowed."""
    p0, v0, max_steps = _initial(controller, cfg, initial_position, initial_velocity)
    controller.reset(p0, v0)
    state = plant.initial_state(p0, v0)
    return p0, v0, state, max_steps


def _initial(
    controller: GuidanceController,
    cfg: SimulationConfig,
    initial_position: ArrayLike | None,
    initial_velocity: ArrayLike | None,
) -> tuple[FloatArray, FloatArray, int]:
    """The initial position and velocity and the number of steps allowed (:func:`_start`)."""
    mission = controller.mission
    p0 = (
        mission.waypoints[0]
        if initial_position is None
        else np.asarray(initial_position, dtype=float)
    )
    v0 = np.zeros(3) if initial_velocity is None else np.asarray(initial_velocity, dtype=float)
    max_time = cfg.max_time if cfg.max_time is not None else default_time_limit(controller)
    return p0, v0, int(np.ceil(max_time / controller.config.period - 1e-9))


def _plant_exit(segment: FlightSegment[Any], end_time: float, log: _FlightLog) -> ExitStatus | None:
    """PLANT_DIVERGED, with the plant's event, once a segment ends in anything but OK."""
    if segment.status is PlantStatus.OK:
        return None
    log.add(Event(end_time, EventKind.PLANT, segment.status.message))
    return ExitStatus.PLANT_DIVERGED


def _environment_exit(
    position: FloatArray, env: EnvironmentBox, margin: float
) -> ExitStatus | None:
    """LEFT_ENVIRONMENT once the vehicle is more than ``margin`` [m] outside the box."""
    outside = np.maximum(np.maximum(env.lower - position, position - env.upper), 0.0)
    return ExitStatus.LEFT_ENVIRONMENT if float(np.linalg.norm(outside)) > margin else None


@dataclass(slots=True)
class _SettleWatch:
    """COMPLETED once the mission is finished and the vehicle has stayed in the last
    waypoint's detection ball, slower than ``settle_speed``, for ``settle_time``."""

    waypoint: FloatArray
    radius: float
    config: SimulationConfig
    since: float | None = None

    def exit(self, end_time: float, finished: bool, state: VehicleState) -> ExitStatus | None:
        near, slow = self.near_and_slow(state.position, state.velocity)
        if not (finished and near and slow):
            self.since = None
            return None
        self.since = end_time if self.since is None else self.since
        if end_time - self.since >= self.config.settle_time - 1e-9:
            return ExitStatus.COMPLETED
        return None

    def near_and_slow(self, position: FloatArray, velocity: FloatArray) -> tuple[bool, bool]:
        """Within the last waypoint's detection ball; slower than ``settle_speed``."""
        near = np.linalg.norm(position - self.waypoint) <= self.radius
        slow = np.linalg.norm(velocity) <= self.config.settle_speed
        return bool(near), bool(slow)


@dataclass(slots=True)
class _OverspeedWatch:
    """One overspeed event per episode above ``bound`` [m/s], at the time it began, with
    the episode's peak speed; the event is logged when the episode ends."""

    bound: float
    episode: list[float] | None = None  # [start time, peak speed] of an ongoing episode

    def observe(self, t: float, start_speed: float, segment: FlightSegment[Any]) -> Event | None:
        return self.observe_path(t, start_speed, segment.times, segment.velocities)

    def observe_path(
        self, t: float, start_speed: float, times: FloatArray, velocities: FloatArray
    ) -> Event | None:
        """:meth:`observe` on a segment's ``times`` [s] (n,) and ``velocities`` (n, 3)."""
        speeds = np.linalg.norm(velocities, axis=1)
        fastest = max(start_speed, float(speeds.max()) if speeds.size else 0.0)
        if fastest > self.bound:
            if self.episode is None:
                above = speeds > self.bound
                first = 0.0 if start_speed > self.bound else float(times[above][0])
                self.episode = [round(t + first, 12), fastest]
            self.episode[1] = max(self.episode[1], fastest)
            return None
        return self.close()

    def close(self) -> Event | None:
        """The ongoing episode's event (the run ended during it), if there is one."""
        if self.episode is None:
            return None
        start, peak = self.episode
        self.episode = None
        return Event(
            start,
            EventKind.OVERSPEED,
            f"speed {peak:.3g} m/s above the bound {self.bound:.3g} m/s (1.5 v + 0.5 m/s)",
            peak,
        )


def _step_events(t: float, d: StepDiagnostics, passed: int) -> list[Event]:
    """A step's events at ``t`` [s]: waypoints reached since ``passed`` (the count passed
    before it), a softened step with each kind's slack, a braking fallback."""
    q = d.solution
    slacks = (q.slack_obstacles_m, q.slack_ground_m, q.slack_walls_m)
    softened = (q.max_slack, slacks) if d.softened else None
    return _events_of_step(t, passed, d.target + (1 if d.finished else 0), softened,
                           q.message if d.fallback else None)  # fmt: skip


def _events_of_step(
    t: float,
    passed: int,
    passed_now: int,
    softened: tuple[float, tuple[float, float, float]] | None,
    failure: str | None,
) -> list[Event]:
    """:func:`_step_events` from the waypoints passed before and after the step, a
    softened step's largest slack and each kind's (obstacles, ground, walls) [m], and a
    failed step's solver message."""
    events = [
        Event(t, EventKind.WAYPOINT_REACHED, f"waypoint {i + 1} reached", i)
        for i in range(passed, passed_now)
    ]
    if softened is not None:
        largest, (obstacles, ground, walls) = softened
        message = (
            f"position constraints softened, max slack {largest:.3g} m "
            f"(obstacles {obstacles:.3g} m, ground {ground:.3g} m, walls {walls:.3g} m)"
        )
        events.append(Event(t, EventKind.SOFTENED, message, largest))
    if failure is not None:
        message = f"QP failed ({failure}): braking fallback applied"
        events.append(Event(t, EventKind.FALLBACK, message))
    return events


def _frozen(a: ArrayLike, dtype: Any = float) -> Any:
    arr = np.array(a, dtype=dtype)
    arr.setflags(write=False)
    return arr


@dataclass(slots=True)
class _FlightLog:
    """What a run records as it flies: controller samples, the dense plant path, events."""

    times: list[float]
    positions: list[FloatArray]
    velocities: list[FloatArray]
    path_t: list[FloatArray]
    path_p: list[FloatArray]
    path_v: list[FloatArray]
    diagnostics: list[StepDiagnostics] = field(default_factory=list)
    accelerations: list[FloatArray] = field(default_factory=list)
    thrusts: list[FloatArray] = field(default_factory=list)
    tilts: list[float] = field(default_factory=list)
    channels: dict[str, list[FloatArray]] = field(default_factory=dict)
    events: list[Event] = field(default_factory=list)
    waypoint_times: dict[int, float] = field(default_factory=lambda: {0: 0.0})
    passed: int = 1
    """Waypoints passed so far (the first is the start)."""

    @classmethod
    def starting_at(cls, position: FloatArray, velocity: FloatArray) -> _FlightLog:
        return cls(
            times=[0.0],
            positions=[position.copy()],
            velocities=[velocity.copy()],
            path_t=[np.zeros(1)],
            path_p=[position[None, :].copy()],
            path_v=[velocity[None, :].copy()],
        )

    def add(self, event: Event | None) -> None:
        if event is not None:
            self.events.append(event)

    def record_step(self, t: float, out: ControlOutput) -> None:
        d = out.diagnostics
        for event in _step_events(t, d, self.passed):
            if event.kind is EventKind.WAYPOINT_REACHED:
                self.waypoint_times[int(event.value)] = t
            self.events.append(event)
        self.passed = d.target + (1 if d.finished else 0)
        self.diagnostics.append(d)
        self.accelerations.append(out.command.acceleration)
        self.thrusts.append(out.command.thrust_vector)
        self.tilts.append(out.command.tilt)

    def record_segment(self, t: float, period: float, segment: FlightSegment[Any]) -> None:
        self.path_t.append(t + segment.times)
        self.path_p.append(segment.positions)
        self.path_v.append(segment.velocities)
        for name, series in segment.channels.items():
            self.channels.setdefault(name, []).append(series)
        self.times.append(round(t + period, 12))
        self.positions.append(segment.state.position.copy())
        self.velocities.append(segment.state.velocity.copy())

    def result(self, plant: str, exit_status: ExitStatus, horizon: int) -> SimulationResult:
        self.events.sort(key=lambda e: e.time)  # stable: overspeed events come as they end
        ds = self.diagnostics
        K = len(ds)
        return SimulationResult(
            plant=plant,
            times=_frozen(self.times),
            positions=_frozen(self.positions),
            velocities=_frozen(self.velocities),
            accelerations=_frozen(self.accelerations).reshape(K, 3),
            thrust_vectors=_frozen(self.thrusts).reshape(K, 3),
            tilt_commands=_frozen(self.tilts),
            targets=_frozen([d.target for d in ds], np.int64),
            softened=_frozen([d.softened for d in ds], bool),
            max_slack=_frozen([d.solution.max_slack for d in ds]),
            fallback=_frozen([d.fallback for d in ds], bool),
            exitflags=_frozen([d.solution.exitflag for d in ds], np.int64),
            iterations=_frozen([d.solution.iterations for d in ds], np.int64),
            solve_times=_frozen([d.solution.solve_time_s for d in ds]),
            step_times=_frozen([d.step_time_s for d in ds]),
            n_perceived=_frozen([d.n_perceived for d in ds], np.int64),
            predictions=_frozen([d.predicted for d in ds]).reshape(K, horizon, 3),
            path_times=_frozen(np.concatenate(self.path_t)),
            path_positions=_frozen(np.concatenate(self.path_p)),
            path_velocities=_frozen(np.concatenate(self.path_v)),
            channels={
                name: _frozen(np.concatenate(parts)) for name, parts in self.channels.items()
            },
            events=tuple(self.events),
            exit_status=exit_status,
            waypoint_times=self.waypoint_times,
            slack_obstacles=_frozen([d.solution.slack_obstacles_m for d in ds]),
            slack_ground=_frozen([d.solution.slack_ground_m for d in ds]),
            slack_walls=_frozen([d.solution.slack_walls_m for d in ds]),
        )


# --- the plain configuration in the compiled closed loop (docs/method.md §10.8) -----------------
# simulate's result from what vehicles.quadrotor.closed_loop writes: the same arrays, events
# and exit as the general loop's, built from whole arrays after the flight.

_EXITS = {
    closed_loop.COMPLETED: ExitStatus.COMPLETED,
    closed_loop.TIME_LIMIT: ExitStatus.TIME_LIMIT,
    closed_loop.LEFT_ENVIRONMENT: ExitStatus.LEFT_ENVIRONMENT,
    closed_loop.PLANT_STOPPED: ExitStatus.PLANT_DIVERGED,
}


def exact_exit_checks(
    controller: GuidanceController, cfg: SimulationConfig
) -> closed_loop.ExitDecision:
    """:func:`simulate`'s own exit checks (left the environment; near the last waypoint;
    slow), for the compiled loop to take where its written-out norms lie within a hair of a
    threshold."""
    mission, env = controller.mission, controller.config.environment
    settle = _SettleWatch(mission.waypoints[mission.n_waypoints - 1], mission.detection_radius, cfg)

    def decide(position: FloatArray, velocity: FloatArray) -> tuple[bool, bool, bool]:
        left = _environment_exit(position, env, cfg.environment_margin) is not None
        return (left, *settle.near_and_slow(position, velocity))

    return decide


def _simulate_compiled(
    controller: GuidanceController,
    plant: Plant[Any],
    cfg: SimulationConfig,
    initial_position: ArrayLike | None,
    initial_velocity: ArrayLike | None,
) -> SimulationResult:
    """:func:`simulate` in the compiled closed loop (``plain_closed_loop`` holds)."""
    p0, v0, max_steps = _initial(controller, cfg, initial_position, initial_velocity)
    flight = closed_loop.fly_compiled(
        controller, plant, max_steps, cfg.environment_margin, cfg.settle_speed, cfg.settle_time,
        exact_exit_checks(controller, cfg), p0, v0,
    )  # fmt: skip
    return _compiled_result(flight, plant.name, controller)


def _compiled_result(
    flight: closed_loop.CompiledFlight, plant: str, controller: GuidanceController
) -> SimulationResult:
    """The :class:`SimulationResult` the general loop builds, from the flight's arrays."""
    cl = closed_loop
    ints, floats, path = flight.step_ints, flight.step_floats, flight.path
    period = controller.config.period
    starts = flight.step_starts
    status = ints[:, cl.I_STATUS]
    rows = ints[:, cl.I_ROWS]
    path_times = np.repeat(starts, rows) + path[:, LOG_TIME]
    events, waypoint_times = _compiled_events(flight, controller, np.cumsum(rows))
    failed = status == compiled_step.FAILED
    return SimulationResult(
        plant=plant,
        times=_frozen([0.0, *[round(t + period, 12) for t in starts.tolist()]]),
        positions=_frozen(flight.states[:, :3]),
        velocities=_frozen(flight.states[:, 3:]),
        accelerations=_frozen(floats[:, cl.F_ACCELERATION]),
        thrust_vectors=_frozen(floats[:, cl.F_THRUST_VECTOR]),
        tilt_commands=_frozen(floats[:, cl.F_TILT]),
        targets=_frozen(ints[:, cl.I_TARGET], np.int64),
        softened=_frozen(status == compiled_step.SOFTENED, bool),
        max_slack=_frozen(floats[:, cl.F_MAX_SLACK]),
        fallback=_frozen(failed, bool),
        exitflags=_frozen(np.where(failed, ints[:, cl.I_SOFT_FLAG], 1), np.int64),
        iterations=_frozen(ints[:, cl.I_ITERATIONS], np.int64),
        solve_times=_frozen(floats[:, cl.F_SOLVE_TIME]),
        step_times=_frozen(floats[:, cl.F_STEP_TIME]),
        n_perceived=_frozen(ints[:, cl.I_PERCEIVED], np.int64),
        predictions=_frozen(flight.predictions),
        path_times=_frozen(np.concatenate([np.zeros(1), path_times])),
        path_positions=_frozen(np.concatenate([flight.states[:1, :3], path[:, LOG_POSITION]])),
        path_velocities=_frozen(np.concatenate([flight.states[:1, 3:], path[:, LOG_VELOCITY]])),
        channels={
            name: _frozen(series)
            for name, series in (log_channels(path) if plant == "quadrotor" else {}).items()
        },
        events=events,
        exit_status=_EXITS[flight.exit],
        waypoint_times=waypoint_times,
        slack_obstacles=_frozen(floats[:, cl.F_SLACKS][:, 0]),
        slack_ground=_frozen(floats[:, cl.F_SLACKS][:, 1]),
        slack_walls=_frozen(floats[:, cl.F_SLACKS][:, 2]),
    )


def _compiled_events(
    flight: closed_loop.CompiledFlight, controller: GuidanceController, ends: NDArray[np.int64]
) -> tuple[tuple[Event, ...], dict[int, float]]:
    """The general loop's events and waypoint times, in its order, from the flight's
    arrays (``ends``: each segment's end row in ``flight.path``): the steps with a waypoint
    reached, a softened or failed solve, or a speed near the overspeed bound are walked
    through the general loop's own code; the others have none."""
    cl = closed_loop
    ints, floats = flight.step_ints, flight.step_floats
    path, starts = flight.path, flight.step_starts
    K = ints.shape[0]
    passed_now = ints[:, cl.I_TARGET] + ints[:, cl.I_FINISHED]
    passed = np.concatenate([[1], passed_now[:-1]])
    status = ints[:, cl.I_STATUS]
    eventful = (passed_now > passed) | (status != compiled_step.OPTIMAL)
    watch = _OverspeedWatch(speed_bound(controller.mission.speed))
    # Overspeed candidates: a segment's fastest (or its start) near or above the bound, and
    # the step after each (where an episode may end); their speeds are then taken exactly.
    speeds = np.linalg.norm(path[:, LOG_VELOCITY], axis=1)
    begins = np.concatenate([[0], ends[:-1]])
    fastest = np.maximum(
        np.maximum.reduceat(speeds, begins), np.linalg.norm(flight.states[:-1, 3:], axis=1)
    )
    fast = fastest > watch.bound * (1.0 - 1e-9)
    fast[1:] |= fast[:-1].copy()
    events: list[Event] = []
    waypoint_times: dict[int, float] = {0: 0.0}
    for k in np.flatnonzero(eventful | fast).tolist():
        t = float(starts[k])
        if eventful[k]:
            softened = None
            if status[k] == compiled_step.SOFTENED:
                slacks = floats[k, cl.F_SLACKS].tolist()
                softened = (float(floats[k, cl.F_MAX_SLACK]), (slacks[0], slacks[1], slacks[2]))
            failure = None
            if status[k] == compiled_step.FAILED:
                failure = failure_message(
                    int(ints[k, cl.I_HARD_FLAG]), int(ints[k, cl.I_SOFT_FLAG])
                )
            for event in _events_of_step(t, int(passed[k]), int(passed_now[k]), softened, failure):
                if event.kind is EventKind.WAYPOINT_REACHED:
                    waypoint_times[int(event.value)] = t
                events.append(event)
        if fast[k]:
            start_speed = float(np.linalg.norm(flight.states[k, 3:]))
            rows = slice(int(begins[k]), int(ends[k]))
            observed = watch.observe_path(
                t, start_speed, path[rows, LOG_TIME], path[rows, LOG_VELOCITY]
            )
            if observed is not None:
                events.append(observed)
    if flight.plant_status is not PlantStatus.OK:
        end = float(starts[K - 1]) + controller.config.period
        events.append(Event(end, EventKind.PLANT, flight.plant_status.message))
    closing = watch.close()
    if closing is not None:
        events.append(closing)
    events.sort(key=lambda e: e.time)  # stable, as the general loop's
    return tuple(events), waypoint_times


# --- sensors, estimator and latency (docs/method.md §13) ----------------------------------


class EstimatorKind(enum.Enum):
    """What the controller reads: the plant's exact state or the Kalman filter's estimate."""

    EXACT = "exact"
    KALMAN = "kalman"


class DisturbanceModel(enum.Enum):
    """Whether the MPC is handed an estimate of the disturbance acceleration (§13.4)."""

    NONE = "none"
    ESTIMATED = "estimated"


OBSERVER_SETTINGS = EstimatorSettings(
    unmodelled_acceleration_density=0.3,  # no IMU: the attitude loop's lag is unmodelled
    gnss_position_sigma_m=0.01,
    gnss_velocity_sigma_mps=0.01,
    initial_position_sigma_m=0.01,
    initial_velocity_sigma_mps=0.01,
)
"""The disturbance observer's filter with the exact state (``estimator: exact``,
``disturbance_model: estimated``): the state, measured each period, as a fix of 1 cm and
1 cm/s (nominal: a filter needs a noise), no IMU."""


@dataclass(frozen=True, slots=True)
class SensingConfig:
    """Sensors, estimator and disturbance model of a run.

    Attributes:
        sensors: the simulated GNSS and IMU; ``None``: ideal (no sensor is simulated).
        estimator: ``exact`` (the plant's state; sensors, if any, are only logged) or
            ``kalman`` (the filter of ``waypoint_mpc.estimation`` on the sensors).
        disturbance_model: ``estimated`` hands the MPC the filter's disturbance (with
            ``exact``, a disturbance observer's on the exact state).
        estimator_settings: the filter's noise model; ``None``: the sensors' own figures
            (``estimator_settings_for``).
    """

    sensors: SensorSuite | None = None
    estimator: EstimatorKind = EstimatorKind.EXACT
    disturbance_model: DisturbanceModel = DisturbanceModel.NONE
    estimator_settings: EstimatorSettings | None = None

    def __post_init__(self) -> None:
        object.__setattr__(self, "estimator", EstimatorKind(self.estimator))
        object.__setattr__(self, "disturbance_model", DisturbanceModel(self.disturbance_model))
        if self.estimator is EstimatorKind.KALMAN and self.sensors is None:
            raise ConfigError(
                "controller.estimator",
                self.estimator.value,
                "has no sensors to feed it: set sensors.preset: px4-defaults (or use "
                "estimator: exact with ideal sensors)",
            )

    def settings(self) -> EstimatorSettings:
        if self.estimator_settings is not None:
            return self.estimator_settings
        if self.estimator is EstimatorKind.EXACT or self.sensors is None:
            return OBSERVER_SETTINGS
        return estimator_settings_for(self.sensors)


def estimator_settings_for(sensors: SensorSuite) -> EstimatorSettings:
    """The filter told the sensors' white-noise figures (as EKF2 is told EKF2_GPS_P_NOISE
    and the others); a sensor without noise is given a nominal 1 cm, 1 cm/s, 0.01 m/s^2."""
    g, imu = sensors.gnss, sensors.imu
    return EstimatorSettings(
        gnss_position_sigma_m=max(g.position_noise_m, 0.01),
        gnss_velocity_sigma_mps=max(g.velocity_noise_mps, 0.01),
        accelerometer_sigma_mps2=max(imu.accelerometer_sigma_mps2, 0.01),
        initial_position_sigma_m=max(g.position_noise_m, 0.01),
        initial_velocity_sigma_mps=max(g.velocity_noise_mps, 0.01),
        horizon_s=max(1.0, 2.0 * g.delay_s + 1.0 / g.rate_hz),
    )


@dataclass(frozen=True, slots=True, eq=False)
class EstimationLog:
    """What a sensed run fed the controller, at the controller samples (K rows).

    Attributes:
        estimator, disturbance_model: the choices (``EstimatorKind``, ``DisturbanceModel``
            values).
        positions, velocities: the state the controller was given (K, 3) [m], [m/s].
        disturbances: the disturbance acceleration it was given (K, 3) [m/s^2]; NaN with
            ``disturbance_model: none``.
        gnss_positions, gnss_velocities: the latest GNSS fix delivered by each step (K, 3);
            NaN before the first (and without sensors).
        estimator_times: wall time of the estimator's work per period [s] (K,).
        nis: the normalised innovation squared of every fused fix (6 degrees of freedom).
        stale_fixes: fixes older than the filter's horizon when they arrived (dropped).
    """

    estimator: str
    disturbance_model: str
    positions: FloatArray
    velocities: FloatArray
    disturbances: FloatArray
    gnss_positions: FloatArray
    gnss_velocities: FloatArray
    estimator_times: FloatArray
    nis: FloatArray
    stale_fixes: int

    def columns(self) -> dict[str, Any]:
        """The ``timeseries.csv`` columns: estimated state and disturbance, measured fix."""
        cols: dict[str, Any] = {}
        for pattern, values in (
            ("{}_est_m", self.positions),
            ("v{}_est_mps", self.velocities),
            ("dist_{}_est_mps2", self.disturbances),
            ("{}_gnss_m", self.gnss_positions),
            ("v{}_gnss_mps", self.gnss_velocities),
        ):
            for i, axis in enumerate("xyz"):
                cols[pattern.format(axis)] = values[:, i]
        cols["estimator_us"] = self.estimator_times * 1e6
        return cols


class _Estimation:
    """The controller's view of the vehicle in a sensed run: the exact state, the Kalman
    filter on the simulated sensors, or the exact state with a disturbance observer.

    Per period it times only the estimator's own work (the filter's compiled call and
    handing its estimate over; docs/method.md §13.3): the sensors (the receiver's delay
    included) are the simulated vehicle's, and the log is written outside the timed
    part, into arrays allocated once."""

    def __init__(
        self,
        sensing: SensingConfig,
        p0: FloatArray,
        v0: FloatArray,
        gravity: float,
        max_steps: int,
    ) -> None:
        self.sensing = sensing
        self.sensors = SensorSimulator(sensing.sensors, gravity) if sensing.sensors else None
        wants_filter = (
            sensing.estimator is EstimatorKind.KALMAN
            or sensing.disturbance_model is DisturbanceModel.ESTIMATED
        )
        self.filter = KalmanEstimator(sensing.settings(), p0, v0) if wants_filter else None
        self.batch = FixBatch()
        self.reads_filter = sensing.estimator is EstimatorKind.KALMAN
        self.hands_disturbance = sensing.disturbance_model is DisturbanceModel.ESTIMATED
        # The filter's estimate at each step, [p, v, d] rows (step k + 1's comes from the
        # period after step k).
        self.estimates = np.zeros((max_steps + 1, 3, 3))
        self.estimates[0, :2] = p0, v0
        self.step = 0
        # The log, allocated once: the exact state given (estimator: exact), the latest
        # fix delivered by each step (as (step, fix row) at its arrival), the time spent.
        self.given = np.zeros((max_steps + 1, 2, 3))
        self.fixes_at: list[tuple[int, FloatArray]] = []
        self.times = np.zeros(max_steps + 1)
        self.spent = 0.0
        # The estimate the filter writes each period and the views of its rows that the
        # controller is handed (the disturbance ``None`` with ``disturbance_model: none``),
        # made once; each period's is copied into ``estimates`` after the timed part.
        self.current = self.estimates[0].copy()
        disturbance = self.current[2] if self.hands_disturbance else None
        self.handed = (self.current[0], self.current[1], disturbance)

    def estimate(self, state: VehicleState) -> tuple[FloatArray, FloatArray, FloatArray | None]:
        """Position, velocity and (``estimated``) disturbance for this step, logged."""
        k = self.step
        self.times[k] = self.spent
        self.spent = 0.0
        if self.reads_filter:
            return self.handed
        p, v = state.position, state.velocity
        self.given[k, 0], self.given[k, 1] = p, v
        return p, v, self.handed[2]

    def observe(
        self,
        start_time: float,
        start: VehicleState,
        segment: FlightSegment[Any],
        command: FloatArray,
        period: float,
    ) -> None:
        """Read the sensors over ``segment`` and advance the estimator to its end: one
        compiled call a period (``KalmanEstimator.period``)."""
        readings = None
        if self.sensors is not None and segment.status is PlantStatus.OK:
            readings = self.sensors.read(start_time, start.velocity, segment)
        f = self.filter
        k = self.step
        self.step = k + 1
        if readings is not None and len(readings.delivered_fixes):
            self.fixes_at.append((k + 1, readings.delivered_fixes[-1]))
        if f is None or segment.status is not PlantStatus.OK:
            self.estimates[k + 1] = self.estimates[k]
            return
        started = time.perf_counter()
        if self.reads_filter and readings is not None:
            forces, attitudes, fixes = (
                readings.specific_forces,
                readings.attitudes,
                readings.delivered_fixes,
            )
            f.period_of_arrays(forces, attitudes, readings.imu_period, command, fixes, self.current)
        else:  # the disturbance observer: the exact state as a fix each period
            batch = self.batch
            batch.clear()
            batch.add(start_time + period, segment.state.position, segment.state.velocity)
            f.period(None, None, period, command, batch, self.current)
        self.spent = time.perf_counter() - started
        self.estimates[k + 1] = self.current

    def log(self) -> EstimationLog:
        K = self.step  # estimate() and observe() run once a step each
        given = self.estimates[:K, :2] if self.reads_filter else self.given[:K]
        disturbances = self.estimates[:K, 2] if self.hands_disturbance else np.full((K, 3), np.nan)
        # The latest fix delivered by each step: each fix's row index forward-filled.
        delivered = np.full((len(self.fixes_at) + 1, 6), np.nan)
        latest = np.zeros(K, dtype=np.int64)
        for i, (k, row) in enumerate(self.fixes_at):
            delivered[i + 1] = row[1:]
            if k < K:
                latest[k] = i + 1
        fixes = delivered[np.maximum.accumulate(latest)] if K else np.zeros((0, 6))
        f = self.filter
        kalman = self.sensing.estimator is EstimatorKind.KALMAN
        return EstimationLog(
            estimator=self.sensing.estimator.value,
            disturbance_model=self.sensing.disturbance_model.value,
            positions=_frozen(given[:, 0]),
            velocities=_frozen(given[:, 1]),
            disturbances=_frozen(disturbances),
            gnss_positions=_frozen(fixes[:, :3]),
            gnss_velocities=_frozen(fixes[:, 3:]),
            estimator_times=_frozen(self.times[:K]),
            nis=_frozen(f.nis if f is not None and kalman else []),
            stale_fixes=f.stale_fixes if f is not None else 0,
        )

    def divergence(self, end_time: float, log: _FlightLog) -> ExitStatus | None:
        """ESTIMATOR_DIVERGED, with an event, once the filter counts as diverged."""
        f = self.filter
        if f is None or not f.diverged:
            return None
        last = f.nis[-1] if f.nis else math.nan
        log.add(
            Event(
                end_time,
                EventKind.ESTIMATOR,
                f"the estimator diverged (last NIS {last:.3g}, gate {NIS_GATE:g})",
                last,
            )
        )
        return ExitStatus.ESTIMATOR_DIVERGED


def command_delay_steps(delay: float, period: float) -> int:
    """``simulation.command_delay_s`` as whole controller periods, or ConfigError."""
    steps = delay / period
    k = round(steps)
    if abs(steps - k) > 1e-9 * max(1.0, steps):
        raise ConfigError(
            "simulation.command_delay_s",
            delay,
            f"must be a whole number of controller periods ({period:g} s): the command "
            "FIFO holds whole periods",
        )
    return int(k)


def _simulate_sensed(
    controller: GuidanceController,
    plant: Plant[Any],
    cfg: SimulationConfig,
    sensing: SensingConfig,
    initial_position: ArrayLike | None,
    initial_velocity: ArrayLike | None,
    moving: Sequence[MovingObstacle] = (),
    mapper: OnlineMapper | None = None,
) -> SimulationResult:
    """:func:`simulate` with sensors, an estimator, a disturbance model or a command delay:
    the same loop and exit checks, with the controller fed the estimate, the plant flying
    the command issued ``command_delay_s`` earlier, and the estimator's own exit."""
    mission = controller.mission
    config = controller.config
    period = config.period
    delay_steps = command_delay_steps(cfg.command_delay_s, period)
    if sensing.sensors is not None:
        sensing.sensors.check_rates(getattr(plant, "log_rate", 100.0), period)
    p0, v0, state, max_steps = _start(controller, plant, cfg, initial_position, initial_velocity)
    hover = command_from_acceleration(np.zeros(3), config.mass, config.heading, config.gravity)
    queue: deque[ThrustCommand] = deque([hover] * delay_steps)
    estimation = _Estimation(sensing, p0, v0, config.gravity, max_steps)
    log = _FlightLog.starting_at(state.position, state.velocity)
    overspeed = _OverspeedWatch(speed_bound(mission.speed))
    settle = _SettleWatch(mission.waypoints[mission.n_waypoints - 1], mission.detection_radius, cfg)
    shapes, horizon = tuple(o.shape for o in moving), controller.model.horizon
    stop: ExitStatus | None = None
    for k in range(max_steps):
        t = round(k * period, 12)
        p, v, d = estimation.estimate(state)
        if moving:  # their true current pose (no sensor noise on moving obstacles)
            stage = stage_obstacles_at(moving, shapes, t, period, horizon)
            out = controller.step(p, v, d, stage)
        else:
            out = controller.step(p, v, d)
        log.record_step(t, out)
        queue.append(out.command)
        flown = queue.popleft()
        start_speed = float(np.linalg.norm(state.velocity))
        segment = plant.fly(state, flown, t, period)
        estimation.observe(t, state, segment, flown.acceleration, period)
        state = segment.state
        if mapper is not None:
            mapper.observe(t + period, state.position, state.velocity, controller)
        log.record_segment(t, period, segment)
        log.add(overspeed.observe(t, start_speed, segment))
        stop = (
            _plant_exit(segment, t + period, log)
            or _environment_exit(state.position, config.environment, cfg.environment_margin)
            or estimation.divergence(t + period, log)
            or settle.exit(t + period, out.diagnostics.finished, state)
        )
        if stop is not None:
            break
    log.add(overspeed.close())
    result = log.result(plant.name, stop or ExitStatus.TIME_LIMIT, controller.model.horizon)
    return dataclasses.replace(result, estimation=estimation.log())


# --- the pieces a fleet reuses (waypoint_mpc.fleet; docs/fleet.md) ---------------------------
# The single-vehicle loop's own parts under public names, so that the fleet runner steps each
# vehicle exactly as :func:`simulate` does (the same log, exit checks and watches).

FlightLog = _FlightLog
"""What a run records as it flies (``starting_at``, ``record_step``, ``record_segment``,
``add``, ``result``)."""

SettleWatch = _SettleWatch
"""COMPLETED once the mission is finished and the vehicle has settled at the last waypoint."""

OverspeedWatch = _OverspeedWatch
"""One overspeed event per episode above the bound."""


def start_flight(
    controller: GuidanceController,
    plant: Plant[Any],
    config: SimulationConfig,
    initial_position: ArrayLike | None = None,
    initial_velocity: ArrayLike | None = None,
) -> tuple[Any, int]:
    """The controller reset to the initial state (the first waypoint at rest by default),
    the plant's initial state and the number of steps the time limit allows, as
    :func:`simulate` starts."""
    _, _, state, max_steps = _start(controller, plant, config, initial_position, initial_velocity)
    return state, max_steps


def flight_exit(
    segment: FlightSegment[Any],
    end_time: float,
    log: _FlightLog,
    env: EnvironmentBox,
    margin: float,
) -> ExitStatus | None:
    """:func:`simulate`'s exit checks before the settle check: the plant diverged (with its
    event in ``log``), then the vehicle beyond ``margin`` [m] outside ``env``."""
    return _plant_exit(segment, end_time, log) or _environment_exit(
        segment.state.position, env, margin
    )
