"""The quadrotor's whole closed loop in one compiled loop: each control period the
controller's compiled step (``guidance.compiled_step.face_step``) and the flight of its
command (``flight_loop.fly_segment``: attitude loop, mixer, RK4), with no Python between
periods (docs/method.md §3, "One compiled call per step"; bench key ``rtf_quadrotor``).

Scope: the plain configuration, which is what ``simulation.simulate`` flies when none of
its hooks is in use: the ``face`` mode with an untimed mission, the exact state fed back (no
sensors, estimator or command delay), no moving obstacles, no mapper, still air with a
constant (or no) disturbance force. :func:`plain_closed_loop` says whether a controller and
plant are in it; ``simulate`` stays the general loop (and its log, events and channels are
not written here: the loop keeps the control steps' states and targets). The states are
``simulate``'s, bit for bit, where the exits (the environment margin, the settle rule; the
norms here are written out, numpy's use BLAS) decide alike (``tests/test_compiled_step.py``
compares a whole flight).
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any

import numpy as np
from numpy.typing import NDArray

from waypoint_mpc.compilation import compiled
from waypoint_mpc.guidance import compiled_step
from waypoint_mpc.guidance.kernel_state import FINISHED, TARGET
from waypoint_mpc.vehicles.quadrotor.flight_loop import STATUS_OK, fly_segment

FloatArray = NDArray[np.float64]

RUNNING, PLANT_STOPPED, LEFT_ENVIRONMENT, COMPLETED, TIME_LIMIT = range(5)
"""How a compiled flight ended (``simulation.ExitStatus`` where it has one)."""

_STILL_AIR = np.zeros((0, 3))
_NO_DRAG = np.zeros(4)


@compiled
def _fly(
    start: int,
    resumed: bool,
    x: np.ndarray,
    waypoints: np.ndarray,
    state: Any,
    solve: Any,
    command: Any,
    plant: tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray, np.ndarray],
    plant_sizes: np.ndarray,
    exits: np.ndarray,
    log: tuple[np.ndarray, np.ndarray, np.ndarray],
    outputs: tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray, np.ndarray],
) -> tuple[int, int, int]:
    """Periods ``start..`` of a flight from state ``x`` (17,) (updated).

    ``plant``: (force (3,), packed model, mixer inverse, attitude gains, [step, speed guard,
    rate guard]); ``plant_sizes``: [inner periods a control period, RK4 substeps, log
    stride]; ``exits``: [max steps, period, environment lower (3), upper (3), margin, last
    waypoint (3), detection radius, settle speed, settle time]; ``log``: (states (K+1, 6),
    targets (K,), settle clock [since]) written. ``resumed``: period ``start``'s step was
    already taken (after a set-up); ``outputs``: the step's command outputs (as
    ``face_step``'s). Returns (next period, compiled step code, exit).
    """
    force, model, inverse, gains, floats = plant
    states, targets, since = log
    n_inner, substeps, log_every = plant_sizes[0], plant_sizes[1], plant_sizes[2]
    max_steps, period = int(exits[0]), exits[1]
    reference = np.empty_like(outputs[0])
    for k in range(start, max_steps):
        if not (resumed and k == start):
            p, v = x[:3].copy(), x[3:6].copy()
            code = compiled_step.face_step(
                p, v, waypoints, reference, state, solve, command, outputs
            )
            if code != compiled_step.DONE:
                return k, code, RUNNING
        targets[k] = state.progress[TARGET]
        flown, _, status = fly_segment(
            x, solve.outputs[compiled_step.THRUST], outputs[4], force, model, inverse, gains,
            n_inner, substeps, floats[0], log_every, floats[1], floats[2], _STILL_AIR, _NO_DRAG,
        )  # fmt: skip
        x[:] = flown
        for i in range(6):
            states[k + 1, i] = x[i]
        if status != STATUS_OK:
            return k + 1, compiled_step.DONE, PLANT_STOPPED
        outside = 0.0
        for a in range(3):
            d = max(max(exits[2 + a] - x[a], x[a] - exits[5 + a]), 0.0)
            outside += d * d
        if math.sqrt(outside) > exits[8]:
            return k + 1, compiled_step.DONE, LEFT_ENVIRONMENT
        end_time = round(k * period, 12) + period
        near = 0.0
        for a in range(3):
            d = x[a] - exits[9 + a]
            near += d * d
        speed = math.sqrt(x[3] * x[3] + x[4] * x[4] + x[5] * x[5])
        if state.progress[FINISHED] and math.sqrt(near) <= exits[12] and speed <= exits[13]:
            if since[0] != since[0]:  # NaN: not settling yet
                since[0] = end_time
            if end_time - since[0] >= exits[14] - 1e-9:
                return k + 1, compiled_step.DONE, COMPLETED
        else:
            since[0] = np.nan
    return max_steps, compiled_step.DONE, TIME_LIMIT


@dataclass(frozen=True, slots=True, eq=False)
class CompiledFlight:
    """A compiled closed-loop flight.

    Attributes:
        states: ``[position; velocity]`` at each control step and at the end (K+1, 6).
        targets: the target waypoint of each step (K,).
        exit: :data:`COMPLETED`, :data:`LEFT_ENVIRONMENT`, :data:`PLANT_STOPPED` or
            :data:`TIME_LIMIT`.
        duration: simulated time [s].
    """

    states: FloatArray
    targets: NDArray[np.int64]
    exit: int
    duration: float


def plain_closed_loop(controller: Any, plant: Any) -> bool:
    """Whether this controller and quadrotor plant fly in the compiled loop (module
    docstring: the plain configuration)."""
    from waypoint_mpc.guidance.avoidance import AvoidanceMode

    return (
        controller._compiled is not None
        and controller.mode is AvoidanceMode.FACE
        and not controller._timed
        and getattr(plant, "_air", None) is None
        and getattr(plant, "_force", None) is not None
    )


# 16 positional parameters: the simulation's limits, passed as simulate takes them.
def fly_compiled(
    controller: Any,
    plant: Any,
    max_steps: int,
    environment_margin: float,
    settle_speed: float,
    settle_time: float,
) -> CompiledFlight:
    """Fly ``controller.mission`` on the quadrotor ``plant`` from the first waypoint at rest
    in the compiled loop (``plain_closed_loop`` must hold), for at most ``max_steps``."""
    if not plain_closed_loop(controller, plant):
        raise ValueError("fly_compiled takes the plain configuration (plain_closed_loop)")
    mission, period = controller.mission, controller.config.period
    p0 = np.array(mission.waypoints[0], dtype=float)
    controller.reset(p0, np.zeros(3))
    x = np.array(plant.initial_state(p0, np.zeros(3)).vector)
    env = controller.config.environment
    last = mission.waypoints[mission.n_waypoints - 1]
    exits = np.array(
        [max_steps, period, *env.lower, *env.upper, environment_margin, *last,
         mission.detection_radius, settle_speed, settle_time],
        dtype=float,
    )  # fmt: skip
    n_inner = round(period * plant.inner_rate)
    sizes = np.array([n_inner, plant._substeps, plant._log_every], dtype=np.int64)
    floats = np.array([plant.integration_step, plant.speed_guard, plant.body_rate_guard])
    plant_arrays = (plant._force, plant._model, plant._inverse, plant._gains, floats)
    states = np.zeros((max_steps + 1, 6))
    states[0] = x[:6]
    targets = np.zeros(max_steps, dtype=np.int64)
    log = (states, targets, np.full(1, np.nan))
    compiled = controller._compiled
    outputs = (np.empty((controller._N, 3)), np.empty(3), np.empty(3), np.empty(3))
    step_outputs = (*outputs, np.empty((3, 3)))
    k, resumed = 0, False
    while True:
        k, code, exit_code = _fly(
            k, resumed, x, controller._waypoints, controller._face_step, compiled.arrays,
            controller._command_arrays, plant_arrays, sizes, exits, log, step_outputs,
        )  # fmt: skip
        if code == compiled_step.DONE:
            break
        # A new workspace: set it up, finish this period's step, fly on from it.
        while code != compiled_step.DONE:
            controller._set_up_compiled(code)
            code = compiled_step.face_resume(
                code, x[:3].copy(), x[3:6].copy(), controller._face_step, compiled.arrays,
                controller._command_arrays, step_outputs,
            )  # fmt: skip
        resumed = True
    return CompiledFlight(states[: k + 1], targets[:k], exit_code, k * period)
