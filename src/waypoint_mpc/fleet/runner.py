"""Flying a fleet: every vehicle's controller and plant on one clock (docs/fleet.md §1).

Each controller period ``T``, for every vehicle in turn: the others' newest received plans
(``exchange``) become translated cubes (``split``), the controller steps with them as its
stage obstacles, and the plant flies the command for one period; then every vehicle's plan
is broadcast. The single-vehicle simulation's pieces do the rest, per vehicle: its log, its
overspeed watch, its exit checks and its settle watch (``simulation``).

A vehicle that has completed its mission (settled at its last waypoint) goes on hovering
there under control, seen by the others; the fleet stops once every vehicle has completed,
at the time limit (the longest of the vehicles' own), or as soon as one vehicle's plant
diverges or leaves the environment (that vehicle's exit status says which; the others keep
theirs: completed, or the time limit).

A vehicle's *step time* here is its whole work of one period: building its stage obstacles
from the received plans and the controller step (``FleetResult.agent_step_times``, wall
time; ``agent_step_cpu_times`` the thread's CPU time).
"""

from __future__ import annotations

import dataclasses
import math
import time
from collections.abc import Sequence
from dataclasses import dataclass, field
from typing import Any

import numpy as np
from numpy.typing import NDArray

from waypoint_mpc.errors import ConfigError
from waypoint_mpc.fleet.exchange import CommunicationSettings, PlanExchange
from waypoint_mpc.fleet.separation import SeparationReport, pairwise_separation
from waypoint_mpc.fleet.split import FairSplit
from waypoint_mpc.fleet.stall import StallRule, detour_mission, original_target
from waypoint_mpc.guidance.controller import ControlOutput, GuidanceController
from waypoint_mpc.guidance.moving import StageObstacles
from waypoint_mpc.simulation import (
    ExitStatus,
    FlightLog,
    OverspeedWatch,
    SettleWatch,
    SimulationConfig,
    SimulationResult,
    flight_exit,
    speed_bound,
    stage_obstacles_at,
    start_flight,
)
from waypoint_mpc.vehicles.base import Plant
from waypoint_mpc.world.motion import MovingObstacle

FloatArray = NDArray[np.float64]


@dataclass(frozen=True, slots=True, eq=False)
class FleetVehicle:
    """One vehicle of a fleet: its name, controller (with its mission), plant and limits
    (``SimulationConfig``: settle time and speed, environment margin; ``max_time`` its
    own time limit)."""

    name: str
    controller: GuidanceController
    plant: Plant[Any]
    config: SimulationConfig = field(default_factory=SimulationConfig)


@dataclass(frozen=True, slots=True, eq=False)
class FleetResult:
    """A fleet's flight.

    Attributes:
        names: the vehicles' names.
        results: each vehicle's flight, as a single run's (the whole fleet's duration).
        completion_times: when each vehicle completed [s] (settled at its last waypoint),
            ``None`` if it did not.
        agent_step_times: ``(K, n)`` [s]: each vehicle's work per period (module docstring).
        separation: the closest approaches on the dense paths (``separation``).
        separation_m: the separation ``s`` [m] the fleet flew with.
        stop_reason: why the fleet stopped, in words.
        detours: each stall rule's detour taken: (vehicle index, time [s], point (3,) [m]).
        agent_step_cpu_times: ``(K, n)`` [s]: the same work in the thread's CPU time, which
            a shared machine's scheduler does not lengthen (its wall time does: a step
            preempted waits out another process's time slice, a few milliseconds).
    """

    names: tuple[str, ...]
    results: tuple[SimulationResult, ...]
    completion_times: tuple[float | None, ...]
    agent_step_times: FloatArray
    separation: SeparationReport
    separation_m: float
    stop_reason: str
    detours: tuple[tuple[int, float, FloatArray], ...] = ()
    agent_step_cpu_times: FloatArray = field(default_factory=lambda: np.zeros((0, 0)))

    @property
    def completed(self) -> bool:
        """Every vehicle completed its mission."""
        return all(t is not None for t in self.completion_times)

    @property
    def mission_time_s(self) -> float | None:
        """When the last vehicle completed [s]; ``None`` unless all did."""
        return max(t for t in self.completion_times if t is not None) if self.completed else None

    @property
    def collision_free(self) -> bool:
        return not self.separation.collisions

    @property
    def agent_step_median_s(self) -> float:
        """The median per-agent step time [s] over every vehicle and period."""
        return float(np.median(self.agent_step_times)) if self.agent_step_times.size else 0.0


def _check_clock(vehicles: Sequence[FleetVehicle]) -> float:
    if not vehicles:
        raise ConfigError("vehicles", 0, "a fleet needs at least one vehicle")
    periods = {v.controller.config.period for v in vehicles}
    horizons = {v.controller.model.horizon for v in vehicles}
    if len(periods) > 1:
        raise ConfigError(
            "vehicles.controller.period",
            sorted(periods),
            "every vehicle of a fleet steps on one clock: give them one controller period",
        )
    if len(horizons) > 1:
        raise ConfigError(
            "vehicles.controller.horizon",
            sorted(horizons),
            "the vehicles exchange plans stage by stage: give them one prediction horizon",
        )
    return periods.pop()


@dataclass(slots=True)
class _Flying:
    """One vehicle's state during the flight."""

    vehicle: FleetVehicle
    state: Any
    log: FlightLog
    overspeed: OverspeedWatch
    settle: SettleWatch
    own: FloatArray  # (N + 1, 3): the position, then the shifted previous plan
    others: NDArray[np.int64]
    status: ExitStatus | None = None
    completed_at: float | None = None
    controller: GuidanceController | None = None
    """The controller flying now: the vehicle's own, or one along a stall detour."""
    detour_base: int = -1
    """With a detour: the vehicle's own waypoint the detour mission flies to (``stall``)."""
    detours: int = 0
    still_since: float | None = None


def _start(vehicle: FleetVehicle, index: int, n: int, horizon: int) -> tuple[_Flying, int]:
    controller = vehicle.controller
    state, max_steps = start_flight(controller, vehicle.plant, vehicle.config)
    mission = controller.mission
    own = np.repeat(state.position[None, :], horizon + 1, axis=0)
    flying = _Flying(
        vehicle=vehicle,
        state=state,
        log=FlightLog.starting_at(state.position, state.velocity),
        overspeed=OverspeedWatch(speed_bound(mission.speed)),
        settle=SettleWatch(
            mission.waypoints[mission.n_waypoints - 1], mission.detection_radius, vehicle.config
        ),
        own=own,
        others=np.array([j for j in range(n) if j != index], dtype=np.int64),
        controller=controller,
    )
    return flying, max_steps


def _stage_obstacles(
    f: _Flying,
    split: FairSplit,
    received: FloatArray,
    moving: StageObstacles | None,
    reach: float,
) -> StageObstacles:
    """A vehicle's stage obstacles: the moving obstacles' (all of them, first), then the
    other vehicles' cubes it can perceive (``split``)."""
    if moving is None:
        return split.stage_obstacles(f.own, received, f.others, reach)[0]
    poses, kept = split.neighbour_poses(f.own, received, f.others, reach)
    assert moving.current is not None
    return StageObstacles.unchecked(
        split.shapes_after(moving.shapes, len(kept)),
        np.concatenate([moving.offsets, poses[:, 1:]]),
        np.concatenate([moving.current, poses[:, 0]]),
    )


def simulate_fleet(
    vehicles: Sequence[FleetVehicle],
    split: FairSplit,
    communication: CommunicationSettings | None = None,
    max_time: float | None = None,
    moving: Sequence[MovingObstacle] = (),
    stall: StallRule | None = None,
) -> FleetResult:
    """Fly ``vehicles`` together (module docstring) until all complete, one fails, or the
    time limit: ``max_time`` [s], by default the longest of the vehicles' own limits.
    ``communication``: every controller period without delay by default. ``moving``: the
    world's moving obstacles (docs/moving.md), told to every controller each step as
    ``simulate`` tells them (their true pose and velocity, extrapolated at constant
    velocity), before the other vehicles' cubes. ``stall``: the stall rule (``fleet.stall``),
    none by default.

    With one vehicle nothing is exchanged: it flies exactly as :func:`simulate` flies it.
    """
    period = _check_clock(vehicles)
    communication = communication or CommunicationSettings()
    n = len(vehicles)
    horizon = vehicles[0].controller.model.horizon
    fleet: list[_Flying] = []
    most = 0
    for i, vehicle in enumerate(vehicles):
        flying, steps = _start(vehicle, i, n, horizon)
        fleet.append(flying)
        most = max(most, steps)
    if max_time is not None:
        most = int(np.ceil(max_time / period - 1e-9))
    exchange = PlanExchange(communication, [f.state.position for f in fleet], horizon)
    plans = np.zeros((n, horizon, 3))
    step_times = np.zeros((most, n))
    cpu_times = np.zeros((most, n))
    stop_reason = "time limit reached before every vehicle completed"
    steps_flown = 0
    shapes = tuple(o.shape for o in moving)  # one tuple for the flight (the record stays)
    detours: list[tuple[int, float, FloatArray]] = []
    for k in range(most):
        t = round(k * period, 12)
        received = exchange.received(k)
        now = stage_obstacles_at(moving, shapes, t, period, horizon) if moving else None
        for i, f in enumerate(fleet):
            started, started_cpu = time.perf_counter(), time.thread_time()
            controller = f.controller or f.vehicle.controller
            position, velocity = f.state.position, f.state.velocity
            if n > 1:
                f.own[0] = position
                reach = controller.config.perception_radius
                obstacles = _stage_obstacles(f, split, received, now, reach)
                out = controller.step(position, velocity, stage_obstacles=obstacles)
            elif now is not None:  # one vehicle: exactly as simulate(moving=...) steps it
                out = controller.step(position, velocity, stage_obstacles=now)
            else:
                out = controller.step(position, velocity)
            step_times[k, i] = time.perf_counter() - started
            cpu_times[k, i] = time.thread_time() - started_cpu
            predicted = out.diagnostics.predicted
            plans[i] = predicted
            f.own[1:-1] = predicted[1:]
            f.own[-1] = predicted[-1]
            f.log.record_step(t, out if f.detour_base < 0 else _as_planned(out, f.detour_base))
            start_speed = float(np.linalg.norm(f.state.velocity))
            segment = f.vehicle.plant.fly(f.state, out.command, t, period)
            f.state = segment.state
            f.log.record_segment(t, period, segment)
            f.log.add(f.overspeed.observe(t, start_speed, segment))
            env = controller.config.environment
            f.status = flight_exit(
                segment, t + period, f.log, env, f.vehicle.config.environment_margin
            )
            settled = f.settle.exit(t + period, out.diagnostics.finished, f.state)
            if settled is ExitStatus.COMPLETED and f.completed_at is None:
                f.completed_at = round(t + period, 12)
        exchange.broadcast(k, plans)
        if stall is not None and n > 1:
            detours.extend(_stall_detours(stall, fleet, round(t + period, 12)))
        steps_flown = k + 1
        failed = [f for f in fleet if f.status is not None]
        if failed:
            names = ", ".join(f"{f.vehicle.name}: {f.status.message}" for f in failed if f.status)
            stop_reason = f"stopped: {names}"
            break
        if all(f.completed_at is not None for f in fleet):
            stop_reason = "every vehicle completed its mission"
            break
    results = []
    for f in fleet:
        f.log.add(f.overspeed.close())
        status = f.status or (
            ExitStatus.COMPLETED if f.completed_at is not None else ExitStatus.TIME_LIMIT
        )
        results.append(f.log.result(f.vehicle.plant.name, status, horizon))
    report = pairwise_separation(
        [r.path_times for r in results], [r.path_positions for r in results], split.separation_m
    )
    return FleetResult(
        names=tuple(f.vehicle.name for f in fleet),
        results=tuple(results),
        completion_times=tuple(f.completed_at for f in fleet),
        agent_step_times=step_times[:steps_flown],
        agent_step_cpu_times=cpu_times[:steps_flown],
        separation=report,
        separation_m=split.separation_m,
        stop_reason=stop_reason,
        detours=tuple(detours),
    )


def _as_planned(out: ControlOutput, base: int) -> ControlOutput:
    """A detour mission's step seen in the vehicle's own mission's indices (the log counts
    its own waypoints; ``stall.original_target``)."""
    d = out.diagnostics
    target = original_target(base, d.target)
    return dataclasses.replace(out, diagnostics=dataclasses.replace(d, target=target))


def _stall_detours(
    rule: StallRule, fleet: list[_Flying], t: float
) -> list[tuple[int, float, FloatArray]]:
    """The stall rule at time ``t`` (``fleet.stall``): every vehicle stalled now takes its
    detour, a new controller along the detour mission reset to the vehicle's state and last
    input (its first step plans afresh, as a flight's first step does); the detours taken.
    A stalled vehicle whose detour is refused tries again after another ``after_s``."""
    positions: FloatArray | None = None
    taken = []
    for i, f in enumerate(fleet):
        own = f.vehicle.controller
        if f.completed_at is not None or f.detours >= rule.max_detours or own.mission.timed:
            f.still_since = None
            continue
        if math.hypot(*f.state.velocity) >= rule.speed_mps:
            f.still_since = None
            continue
        if f.still_since is None:
            f.still_since = t
        if t - f.still_since < rule.after_s - 1e-9:
            continue
        current = f.controller or own
        progress = current.progress
        if progress.finished:
            continue
        target = (
            progress.target
            if f.detour_base < 0
            else original_target(f.detour_base, progress.target)
        )
        goal = own.mission.waypoints[target]
        if positions is None:  # only once someone has stood long enough
            positions = np.array([g.state.position for g in fleet])
        via = rule.detour(positions[i], goal, np.delete(positions, i, axis=0))
        if via is None:
            f.still_since = t
            continue
        mission = detour_mission(own.mission, target, positions[i], via)
        flying = GuidanceController(own.config, mission, own.obstacles.obstacles)
        flying.reset(f.state.position, f.state.velocity, current.previous_input)
        f.controller, f.detour_base = flying, target
        f.detours += 1
        f.still_since = None
        taken.append((i, t, via))
    return taken
