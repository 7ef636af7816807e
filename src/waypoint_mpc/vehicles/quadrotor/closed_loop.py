"""The whole closed loop in one compiled loop: each control period the controller's
compiled step (``guidance.compiled_step.face_step``) and the flight of its command (the
quadrotor's ``flight_loop.fly_segment``: attitude loop, mixer, RK4; or the point mass's
closed form, :func:`_point_mass_segment`, ``PointMassPlant.fly``'s arithmetic in its
order), with no Python between periods (docs/method.md §10.8, "One compiled call per
step"; bench keys ``rtf_quadrotor`` and ``rtf_quadrotor_simulate``).

Scope: the plain configuration: the ``face`` mode with an untimed mission, the exact state
fed back (no sensors, estimator or command delay), no moving obstacles, no mapper, still
air with a constant (or no) disturbance force, on the quadrotor or the point mass (the
module lives beside the quadrotor's flight loop, its first plant). :func:`plain_closed_loop`
says whether a controller and plant are in it; ``simulation.simulate`` flies every such
run here (unless ``SimulationConfig.compiled_loop`` is off) and builds its
``SimulationResult`` from what this loop writes.

What the loop writes, per control step: the state at its end, the step's progress, faces
perceived, solve status, DAQP flags, iterations, command (acceleration, thrust vector,
tilt), largest slack, solve and step times, predicted positions; per segment the plant's
log rows (``flight_loop`` layout, the last one's time the exact period, as
``QuadrotorPlant.fly`` sets it; the point mass fills time, position and velocity). It hands
back to Python, and then resumes, only where Python must act: a new DAQP workspace (a
set-up, as the controller's step does), a softened step (the face mode's per-kind slacks
are the controller's numpy code), an exit check within a hair of its threshold (the
decision is taken by ``simulate``'s own numpy checks, so that the exits decide alike bit
for bit), a refused measured state (the controller's ConfigError) and a full buffer (every
:data:`CHUNK_STEPS` steps, which also lets a signal in). So the states, commands and logs
are ``simulate``'s general loop's bit for bit (``tests/test_closed_loop.py``); the solve
and step times are clock readings.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass
from typing import Any

import numpy as np
from numpy.typing import NDArray

from waypoint_mpc.compilation import compiled
from waypoint_mpc.guidance import compiled_step
from waypoint_mpc.guidance.controller import (
    MAX_MEASURED_POSITION_M,
    MAX_MEASURED_SPEED_MPS,
    _refuse_measured_state,
)
from waypoint_mpc.guidance.daqp_calls import monotonic_s
from waypoint_mpc.guidance.kernel_state import FINISHED, TARGET
from waypoint_mpc.vehicles.base import PlantStatus
from waypoint_mpc.vehicles.point_mass import PointMassPlant
from waypoint_mpc.vehicles.quadrotor.flight_loop import (
    LOG_TIME,
    LOG_WIDTH,
    STATUS_NON_FINITE,
    STATUS_OK,
    STATUS_OVER_SPEED,
    fly_segment,
)
from waypoint_mpc.vehicles.quadrotor.plant import PLANT_STATUSES, QuadrotorPlant

FloatArray = NDArray[np.float64]

RUNNING, PLANT_STOPPED, LEFT_ENVIRONMENT, COMPLETED, TIME_LIMIT = range(5)
"""How a compiled flight ended (``simulation.ExitStatus`` where it has one)."""

CHUNK_FULL, SOFTENED_STEP, CHECK_EXITS = range(10, 13)
"""What the loop hands back to Python besides ``compiled_step``'s codes (DONE, NEED_HARD,
NEED_SOFT, REFUSED): its buffers are full; a softened step wants its per-kind slacks; an
exit check lies within :data:`EXIT_BAND` of its threshold."""

STEP, RECORD, FLY, DECIDED = range(4)
"""Where a resumed period starts: the controller step; recording a step finished in Python
(after a set-up); flying a recorded step; the exit checks decided in Python."""

CHUNK_STEPS = 1024
"""Steps a buffer holds (about 35 ms of flight at full speed: a signal waits no longer)."""

EXIT_BAND = 1e-12
"""Relative band [-] around an exit threshold within which Python decides (numpy's norms
use BLAS; the loop's are written out: they may differ in the last bits); read at each
:func:`fly_compiled`."""

# Columns of a flight's step integers.
(I_TARGET, I_FINISHED, I_PERCEIVED, I_STATUS, I_HARD_FLAG, I_SOFT_FLAG, I_ITERATIONS,
 I_ROWS) = range(8)  # fmt: skip
N_INTS = 8
# Columns of a flight's step floats.
F_ACCELERATION, F_THRUST_VECTOR = slice(0, 3), slice(3, 6)
F_TILT, F_MAX_SLACK, F_SOLVE_TIME, F_STEP_TIME = range(6, 10)
F_SLACKS = slice(10, 13)  # obstacles, ground, walls (a softened step's; zeros otherwise)
N_FLOATS = 13
# Slots of the loop's scratch.
S_SINCE, S_STARTED, S_LEFT, S_NEAR, S_SLOW, S_PLANT = range(6)

QUADROTOR, POINT_MASS = range(2)
"""The plant a flight flies (``plant_sizes[3]``)."""

_STILL_AIR = np.zeros((0, 3))
_NO_DRAG = np.zeros(4)


@compiled
def _point_mass_segment(
    x0: np.ndarray,
    thrust_vector: np.ndarray,
    plant: tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray, np.ndarray],
) -> tuple[np.ndarray, np.ndarray, int]:
    """``PointMassPlant.fly``'s closed form under a constant force, operation for operation
    (so its numbers): ``plant`` = (force / mass (3,), the log times (n,) (``np.linspace``),
    unused (0, 0), [mass, gravity, speed guard], the times' squares (n,); typed as the
    quadrotor's, so one kernel flies both); returns (state (17,), log
    rows (n, LOG_WIDTH) with time, position, velocity, status)."""
    force_over_mass, times, constants, squares = plant[0], plant[1], plant[3], plant[4]
    mass, gravity, guard = constants[0], constants[1], constants[2]
    n = times.shape[0]
    log = np.zeros((n, LOG_WIDTH))
    a = np.empty(3)
    for j in range(3):
        down = -gravity if j == 2 else 0.0
        a[j] = (thrust_vector[j] / mass + down) + force_over_mass[j]
    finite, fastest = True, 0.0
    for i in range(n):
        log[i, LOG_TIME] = times[i]
        for j in range(3):
            p = (x0[j] + times[i] * x0[3 + j]) + 0.5 * (squares[i] * a[j])
            v = x0[3 + j] + times[i] * a[j]
            log[i, 1 + j], log[i, 4 + j] = p, v
            finite = finite and math.isfinite(p) and math.isfinite(v)
        # numpy's norm along rows: sqrt((x^2 + y^2) + z^2)
        speed = math.sqrt((log[i, 4] * log[i, 4] + log[i, 5] * log[i, 5]) + log[i, 6] * log[i, 6])
        fastest = max(fastest, speed)
    x = x0.copy()
    for j in range(6):
        x[j] = log[n - 1, 1 + j]
    if not finite:
        return x, log, STATUS_NON_FINITE
    return x, log, STATUS_OVER_SPEED if fastest > guard else STATUS_OK


@compiled
def _record_step(
    j: int,
    state: Any,
    solve: Any,
    outputs: tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray, np.ndarray],
    chunk: tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray, np.ndarray, np.ndarray, Any],
    step_time: float,
) -> int:
    """Row ``j`` of the step arrays from the finished step; returns its solve status."""
    ints, floats, predictions = chunk[1], chunk[2], chunk[3]
    out = solve.outputs
    ints[j, I_TARGET] = state.progress[TARGET]
    ints[j, I_FINISHED] = state.progress[FINISHED]
    ints[j, I_PERCEIVED] = solve.counts[compiled_step.N_PERCEIVED]
    status = int(out[compiled_step.STATUS])
    ints[j, I_STATUS] = status
    ints[j, I_HARD_FLAG] = int(out[compiled_step.HARD_FLAG])
    ints[j, I_SOFT_FLAG] = int(out[compiled_step.SOFT_FLAG])
    ints[j, I_ITERATIONS] = int(out[compiled_step.ITERATIONS])
    largest = 0.0
    for t in range(solve.slack.shape[0]):
        largest = max(largest, solve.slack[t])
    for i in range(3):
        floats[j, i] = outputs[1][i]
        floats[j, 3 + i] = outputs[2][i]
        floats[j, 10 + i] = 0.0
    floats[j, F_TILT] = out[compiled_step.TILT]
    floats[j, F_MAX_SLACK] = largest
    floats[j, F_SOLVE_TIME] = out[compiled_step.SOLVE_TIME]
    floats[j, F_STEP_TIME] = step_time
    predictions[j] = outputs[0]
    return status


@compiled
def _near(value: float, threshold: float, band: float) -> bool:
    return abs(value - threshold) <= band * max(1.0, abs(threshold))


# 14 positional parameters: the flight's state, the controller's records, the plant, the
# limits and the buffers; one compiled call for many periods is the point.
@compiled
def _fly(
    start: int,
    phase: int,
    chunk_start: int,
    x: np.ndarray,
    waypoints: np.ndarray,
    state: Any,
    solve: Any,
    command: Any,
    plant: tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray, np.ndarray],
    plant_sizes: np.ndarray,
    exits: np.ndarray,
    chunk: tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray, np.ndarray, np.ndarray, Any],
    scratch: np.ndarray,
    outputs: tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray, np.ndarray],
) -> tuple[int, int, int]:
    """Periods ``start..`` of a flight from state ``x`` (17,) (updated), the first entered
    at ``phase``.

    ``plant``: the quadrotor's (force (3,), packed model, mixer inverse, attitude gains,
    [step, speed guard, rate guard]) or the point mass's (``_point_mass_segment``);
    ``plant_sizes``: [inner periods a control period, RK4 substeps, log stride, the plant
    (:data:`QUADROTOR`, :data:`POINT_MASS`)]; ``exits``: [max steps, period, environment
    lower (3), upper (3), margin, last waypoint (3), detection radius, settle speed, settle
    time, exit band]; ``chunk``: the buffers of
    steps ``chunk_start..`` (states at each step's end (C, 6), step integers (C, N_INTS),
    step floats (C, N_FLOATS), predictions (C, N, 3), plant log rows (C R, LOG_WIDTH), each
    step's start time [s] (C,) (``round(k T, 12)``, Python's), [rows written]);
    ``scratch``: the ``S_*`` slots; ``outputs``: the step's command outputs (as
    ``face_step``'s). Returns (the period to resume at or the step count, a code, exit).
    """
    force, model, inverse, gains, floats = plant
    states, ints, path, step_starts, cursor = chunk[0], chunk[1], chunk[4], chunk[5], chunk[6]
    n_inner, substeps, log_every = plant_sizes[0], plant_sizes[1], plant_sizes[2]
    max_steps, period = int(exits[0]), exits[1]
    functions, timespec = solve.hard.functions, solve.hard.timespec
    reference = np.empty_like(outputs[0])
    lp, lv = MAX_MEASURED_POSITION_M, MAX_MEASURED_SPEED_MPS
    for k in range(start, max_steps):
        j = k - chunk_start
        if j >= states.shape[0]:
            return k, CHUNK_FULL, RUNNING
        entry = phase if k == start else STEP
        if entry == STEP:
            for i in range(3):  # the controller's measured-state check (NaN refused too)
                if not (abs(x[i]) <= lp and abs(x[3 + i]) <= lv):
                    return k, compiled_step.REFUSED, RUNNING
            scratch[S_STARTED] = monotonic_s(functions, timespec)
            p, v = x[:3].copy(), x[3:6].copy()
            code = compiled_step.face_step(
                p, v, waypoints, reference, state, solve, command, outputs
            )
            if code != compiled_step.DONE:
                return k, code, RUNNING
        if entry <= RECORD:  # STEP or RECORD
            elapsed = monotonic_s(functions, timespec) - scratch[S_STARTED]
            status = _record_step(j, state, solve, outputs, chunk, elapsed)
            if status == compiled_step.SOFTENED:
                return k, SOFTENED_STEP, RUNNING
        if entry != DECIDED:
            if plant_sizes[3] == POINT_MASS:
                flown, log, status = _point_mass_segment(x, outputs[2], plant)
            else:
                flown, log, status = fly_segment(
                    x, solve.outputs[compiled_step.THRUST], outputs[4], force, model, inverse,
                    gains, n_inner, substeps, floats[0], log_every, floats[1], floats[2],
                    _STILL_AIR, _NO_DRAG,
                )  # fmt: skip
            x[:] = flown
            rows = log.shape[0]
            if status == STATUS_OK and plant_sizes[3] == QUADROTOR:
                log[rows - 1, LOG_TIME] = period  # exact, as QuadrotorPlant.fly sets it
            path[cursor[0] : cursor[0] + rows] = log
            cursor[0] += rows
            ints[j, I_ROWS] = rows
            for i in range(6):
                states[j, i] = x[i]
            if status != STATUS_OK:
                scratch[S_PLANT] = status
                return k + 1, compiled_step.DONE, PLANT_STOPPED
            outside = 0.0
            for a in range(3):
                d = max(max(exits[2 + a] - x[a], x[a] - exits[5 + a]), 0.0)
                outside += d * d
            outside = math.sqrt(outside)
            near = 0.0
            for a in range(3):
                d = x[a] - exits[9 + a]
                near += d * d
            near = math.sqrt(near)
            speed = math.sqrt(x[3] * x[3] + x[4] * x[4] + x[5] * x[5])
            finished = state.progress[FINISHED] != 0
            band = exits[15]
            if _near(outside, exits[8], band) or (
                finished and (_near(near, exits[12], band) or _near(speed, exits[13], band))
            ):
                return k, CHECK_EXITS, RUNNING
            left = outside > exits[8]
            settling = finished and near <= exits[12] and speed <= exits[13]
        else:
            left = scratch[S_LEFT] != 0.0
            settling = state.progress[FINISHED] != 0 and scratch[S_NEAR] != 0.0
            settling = settling and scratch[S_SLOW] != 0.0
        if left:
            return k + 1, compiled_step.DONE, LEFT_ENVIRONMENT
        end_time = step_starts[j] + period
        if settling:
            if scratch[S_SINCE] != scratch[S_SINCE]:  # NaN: not settling yet
                scratch[S_SINCE] = end_time
            if end_time - scratch[S_SINCE] >= exits[14] - 1e-9:
                return k + 1, compiled_step.DONE, COMPLETED
        else:
            scratch[S_SINCE] = np.nan
    return max_steps, compiled_step.DONE, TIME_LIMIT


@dataclass(frozen=True, slots=True, eq=False)
class CompiledFlight:
    """A compiled closed-loop flight of K control steps.

    Attributes:
        states: ``[position; velocity]`` at each control step and at the end (K+1, 6).
        targets: the target waypoint of each step (K,).
        exit: :data:`COMPLETED`, :data:`LEFT_ENVIRONMENT`, :data:`PLANT_STOPPED` or
            :data:`TIME_LIMIT`.
        duration: simulated time [s].
        step_ints: per step (K, N_INTS), columns ``I_*`` (target, finished, faces
            perceived, solve status, hard and softened DAQP flags, iterations, log rows).
        step_floats: per step (K, N_FLOATS), columns ``F_*`` (acceleration [m/s^2], thrust
            vector [N], tilt [rad], largest slack [m], solve and step time [s], a softened
            step's slack of each kind [m]).
        predictions: predicted positions of each step (K, N, 3) [m].
        path: the plant's log rows of every segment in order (L, LOG_WIDTH), times from
            each segment's start [s].
        step_starts: each step's start time ``round(k T, 12)`` [s] (K,).
        plant_status: the plant's health at the end (not OK: :data:`PLANT_STOPPED`).
    """

    states: FloatArray
    targets: NDArray[np.int64]
    exit: int
    duration: float
    step_ints: NDArray[np.int64]
    step_floats: FloatArray
    predictions: FloatArray
    path: FloatArray
    step_starts: FloatArray
    plant_status: PlantStatus


def plain_closed_loop(controller: Any, plant: Any) -> bool:
    """Whether this controller and plant fly in the compiled loop (module docstring: the
    plain configuration; a period that is not a whole number of inner periods is left to
    ``QuadrotorPlant.fly``'s ConfigError)."""
    from waypoint_mpc.guidance.avoidance import AvoidanceMode

    if not (
        controller._compiled is not None
        and controller.mode is AvoidanceMode.FACE
        and not controller._timed
    ):
        return False
    # The exact types: a subclass may fly otherwise.
    if type(plant) is PointMassPlant:
        return plant._air is None and plant.disturbance.is_constant
    if type(plant) is not QuadrotorPlant:
        return False
    inner = controller.config.period * plant.inner_rate
    return (
        plant._air is None
        and plant._force is not None
        and round(inner) >= 1
        and abs(inner - round(inner)) <= 1e-6
    )


ExitDecision = Callable[[FloatArray, FloatArray], tuple[bool, bool, bool]]
"""``(position, velocity) -> (left the environment, near the last waypoint, slow)``: the
exact exit checks, for a state within :data:`EXIT_BAND` of a threshold."""


def _chunk(size: int, rows: int, horizon: int, first: int, period: float) -> tuple[Any, ...]:
    """Buffers for steps ``first..first + size`` (``_fly``'s ``chunk``)."""
    starts = np.array([round(k * period, 12) for k in range(first, first + size)])
    return (
        np.zeros((size, 6)),
        np.zeros((size, N_INTS), dtype=np.int64),
        np.zeros((size, N_FLOATS)),
        np.zeros((size, horizon, 3)),
        np.empty((size * rows, LOG_WIDTH)),
        starts,
        np.zeros(1, dtype=np.int64),
    )


# 10 parameters: the simulation's limits, passed as simulate takes them, and the start.
def fly_compiled(
    controller: Any,
    plant: Any,
    max_steps: int,
    environment_margin: float,
    settle_speed: float,
    settle_time: float,
    decide: ExitDecision,
    initial_position: FloatArray | None = None,
    initial_velocity: FloatArray | None = None,
    chunk_steps: int | None = None,
) -> CompiledFlight:
    """Fly ``controller.mission`` on ``plant`` (quadrotor or point mass) in the compiled loop
    (``plain_closed_loop`` must hold) from ``initial_position`` [m] and
    ``initial_velocity`` [m/s] (the first waypoint at rest by default), for at most
    ``max_steps``; ``decide`` takes the exit checks near their thresholds; ``chunk_steps``:
    the steps a buffer holds (:data:`CHUNK_STEPS` by default)."""
    if not plain_closed_loop(controller, plant):
        raise ValueError("fly_compiled takes the plain configuration (plain_closed_loop)")
    mission, period = controller.mission, controller.config.period
    p0 = np.array(mission.waypoints[0] if initial_position is None else initial_position, float)
    v0 = np.zeros(3) if initial_velocity is None else np.array(initial_velocity, float)
    controller.reset(p0, v0)
    controller._use_disturbance(p0, v0, None)  # as a first plain step does
    start = plant.initial_state(p0, v0)
    x = np.zeros(17)
    x[:3], x[3:6] = start.position, start.velocity
    if isinstance(plant, QuadrotorPlant):
        x = np.array(start.vector)
    x0 = x[:6].copy()
    env = controller.config.environment
    last = mission.waypoints[mission.n_waypoints - 1]
    exits = np.array(
        [max_steps, period, *env.lower, *env.upper, environment_margin, *last,
         mission.detection_radius, settle_speed, settle_time, EXIT_BAND],
        dtype=float,
    )  # fmt: skip
    sizes, plant_arrays, rows = _plant_inputs(plant, period, p0)
    compiled = controller._compiled
    N = controller._N
    outputs = (np.empty((N, 3)), np.empty(3), np.empty(3), np.empty(3), np.empty((3, 3)))
    scratch = np.zeros(6)
    scratch[S_SINCE] = np.nan
    chunk_steps = CHUNK_STEPS if chunk_steps is None else chunk_steps
    size = max(1, min(chunk_steps, max_steps))
    chunk, first, done = _chunk(size, rows, N, 0, period), 0, []
    k, phase = 0, STEP
    while True:
        k, code, exit_code = _fly(
            k, phase, first, x, controller._waypoints, controller._face_step, compiled.arrays,
            controller._command_arrays, plant_arrays, sizes, exits, chunk, scratch, outputs,
        )  # fmt: skip
        if exit_code != RUNNING:
            break
        j = k - first
        if code == CHUNK_FULL:
            done.append(chunk)
            size = max(1, min(chunk_steps, max_steps - k))
            chunk, first, phase = _chunk(size, rows, N, k, period), k, STEP
        elif code == compiled_step.REFUSED:
            _refuse_measured_state(x[:3].copy(), x[3:6].copy())
        elif code == SOFTENED_STEP:
            chunk[2][j, F_SLACKS] = _face_slacks(controller, chunk[3][j].copy())
            phase = FLY
        elif code == CHECK_EXITS:
            scratch[S_LEFT : S_SLOW + 1] = decide(chunk[0][j, :3].copy(), chunk[0][j, 3:].copy())
            phase = DECIDED
        else:  # a new workspace: set it up, finish this period's step, record it
            while code != compiled_step.DONE:
                controller._set_up_compiled(code)
                code = compiled_step.face_resume(
                    code, x[:3].copy(), x[3:6].copy(), controller._face_step, compiled.arrays,
                    controller._command_arrays, outputs,
                )  # fmt: skip
            phase = RECORD
    done.append(chunk)
    return _flight(controller, done, k, x0, exit_code, PLANT_STATUSES[int(scratch[S_PLANT])])


PlantArrays = tuple[FloatArray, FloatArray, FloatArray, FloatArray, FloatArray]
"""``_fly``'s ``plant``: five arrays typed alike for both plants (one kernel flies both)."""


def _plant_inputs(
    plant: Any, period: float, p0: FloatArray
) -> tuple[NDArray[np.int64], PlantArrays, int]:
    """``_fly``'s ``plant_sizes`` and ``plant`` for this plant, and its log rows a period."""
    if isinstance(plant, PointMassPlant):
        # PointMassPlant.fly's own log instants and force, computed as it computes them.
        n = max(1, int(np.ceil(period * plant.log_rate - 1e-9)))
        times = np.linspace(period / n, period, n)
        force = np.array(plant.disturbance.force(0.0, p0), dtype=float) / plant.mass
        constants = np.array([plant.mass, plant.gravity, plant.speed_guard])
        sizes = np.array([n, 1, 1, POINT_MASS], dtype=np.int64)
        return sizes, (force, times, np.zeros((0, 0)), constants, times**2), n
    n_inner = round(period * plant.inner_rate)
    sizes = np.array([n_inner, plant._substeps, plant._log_every, QUADROTOR], dtype=np.int64)
    floats = np.array([plant.integration_step, plant.speed_guard, plant.body_rate_guard])
    rows = n_inner // plant._log_every + (1 if n_inner % plant._log_every else 0)
    return sizes, (plant._force, plant._model, plant._inverse, plant._gains, floats), rows


def _face_slacks(controller: Any, predicted: FloatArray) -> tuple[float, float, float]:
    """A softened step's slack of each kind [m], as the controller's step gives them."""
    compiled = controller._compiled
    n_perceived = int(compiled.counts[compiled_step.N_PERCEIVED])
    faces = controller._choices(n_perceived) if n_perceived else ()
    solution = controller._face_slacks(compiled.solution(), predicted, faces)
    return solution.slack_obstacles_m, solution.slack_ground_m, solution.slack_walls_m


def _flight(
    controller: Any,
    chunks: list[tuple[Any, ...]],
    steps: int,
    x0: FloatArray,
    exit_code: int,
    plant_status: PlantStatus,
) -> CompiledFlight:
    """The chunks' first ``steps`` steps as one flight, and the controller left as after
    its last step (progress, step count, faces)."""
    parts: list[list[Any]] = [[] for _ in range(6)]
    left = steps
    for chunk in chunks:
        n = min(left, chunk[0].shape[0])
        left -= n
        for i in range(4):
            parts[i].append(chunk[i][:n])
        parts[4].append(chunk[4][: int(chunk[6][0])])
        parts[5].append(chunk[5][:n])
    states = np.concatenate([x0[None], *parts[0]])
    ints = np.concatenate(parts[1])
    period = controller.config.period
    controller._progress_after_kernel(None)
    controller._steps += steps
    n_last = int(ints[-1, I_PERCEIVED]) if steps else 0
    controller._faces = controller._choices(n_last) if n_last else ()
    controller._pending_faces = -1
    return CompiledFlight(
        states=states,
        targets=ints[:, I_TARGET].copy(),
        exit=exit_code,
        duration=steps * period,
        step_ints=ints,
        step_floats=np.concatenate(parts[2]),
        predictions=np.concatenate(parts[3]),
        path=np.concatenate(parts[4]),
        step_starts=np.concatenate(parts[5]),
        plant_status=plant_status,
    )
