"""The controller step called from a compiled loop, as a vehicle's own stack would call it
(bench key ``step_us_compiled_loop``), and the quadrotor's closed loop with the step inside
the compiled flight loop (``rtf_quadrotor``): no Python between steps.

A flight's measured states (point mass, roof-inspection, face mode) are replayed through a
fresh controller's compiled step (``guidance.compiled_step.face_step``) in a numba loop
that times each call with the monotonic clock; started from the same reset, the replay
makes the flight's own calls, so its steps are the flight's steps. A step that needs a new
workspace returns to Python for the set-up (``daqp_calls``) and is left out of the timing.
"""

from __future__ import annotations

from typing import Any

import numpy as np

from waypoint_mpc.compilation import compiled
from waypoint_mpc.guidance import compiled_step
from waypoint_mpc.guidance.daqp_calls import FUNCTIONS, monotonic_s


@compiled
def _replay_face(
    start: int,
    positions: np.ndarray,
    velocities: np.ndarray,
    waypoints: np.ndarray,
    state: Any,
    solve: Any,
    command: Any,
    times: np.ndarray,
    functions: np.ndarray,
) -> tuple[int, int]:
    """Steps ``start..`` of the replay, each timed into ``times`` [s]; returns (the step that
    stopped, its code) or (the count, DONE)."""
    N = state.free_response.shape[0] // 3
    reference = np.empty((N, 3))
    outputs = (np.empty((N, 3)), np.empty(3), np.empty(3), np.empty(3), np.empty((3, 3)))
    timespec = np.zeros(2, dtype=np.int64)
    for k in range(start, positions.shape[0]):
        p = positions[k].copy()
        v = velocities[k].copy()
        t0 = monotonic_s(functions, timespec)
        code = compiled_step.face_step(p, v, waypoints, reference, state, solve, command, outputs)
        if code != compiled_step.DONE:
            return k, code
        times[k] = monotonic_s(functions, timespec) - t0
    return positions.shape[0], compiled_step.DONE


def compiled_loop_step_us(scenario: Any, positions: np.ndarray, velocities: np.ndarray) -> float:
    """Median step [us] of ``scenario``'s controller replaying these measured states (the
    first replay compiles and is discarded)."""
    median = float("nan")
    for _ in range(2):
        controller = scenario.build_controller()
        if controller._compiled is None or controller._timed:
            return median
        times = np.full(positions.shape[0], np.nan)
        k = 0
        while k < positions.shape[0]:
            k, code = _replay_face(
                k,
                positions,
                velocities,
                controller._waypoints,
                controller._face_step,
                controller._compiled.arrays,
                controller._command_arrays,
                times,
                FUNCTIONS,
            )
            if code != compiled_step.DONE:
                controller._set_up_compiled(code)
                p, v = positions[k].copy(), velocities[k].copy()
                record = controller._face_step
                N = controller._N
                outputs = (np.empty((N, 3)), np.empty(3), np.empty(3), np.empty(3), np.eye(3))
                while code != compiled_step.DONE:
                    code = compiled_step.face_resume(
                        code, p, v, record, controller._compiled.arrays,
                        controller._command_arrays, outputs,
                    )  # fmt: skip
                    if code != compiled_step.DONE:
                        controller._set_up_compiled(code)
                k += 1
        median = float(np.nanmedian(times) * 1e6)
    return median


def lean_step_us(
    scenario: Any, positions: np.ndarray, velocities: np.ndarray
) -> tuple[float, float, float]:
    """Median and 99th percentile [us] of ``GuidanceController.step_into`` (the command
    into an array, no diagnostics built; bench keys ``lean_step_us_median`` and
    ``lean_step_us_p99``) and the median of ``step`` (with its diagnostics;
    ``step_us_replayed``), each call timed from Python, replaying these
    measured states on a fresh controller each, one replay after the other (the first
    round loads their code and is discarded). Both replay hot, one step after another;
    ``simulate``'s own step times (``step_us_median``) carry its plant and log between
    steps."""
    import time

    command = np.zeros(compiled_step.COMMAND_SIZE)

    def replay(lean: bool) -> tuple[float, float]:
        controller = scenario.build_controller()
        step_into, step = controller.step_into, controller.step
        times = np.empty(positions.shape[0])
        for k in range(positions.shape[0]):
            p, v = positions[k], velocities[k]
            t0 = time.perf_counter()
            if lean:
                step_into(p, v, command)
            else:
                step(p, v)
            times[k] = time.perf_counter() - t0
        return float(np.median(times) * 1e6), float(np.percentile(times, 99) * 1e6)

    lean = rich = (float("nan"), float("nan"))
    for _ in range(2):
        lean, rich = replay(True), replay(False)
    return lean[0], lean[1], rich[0]


def compiled_closed_loop_rtf(scenario: Any, plant: Any, repeats: int) -> float | None:
    """The best real-time factor of ``repeats`` compiled closed-loop flights of ``scenario``
    on ``plant`` (``vehicles.quadrotor.closed_loop``) after one warm-up flight, or ``None``
    where the scenario is not in the compiled loop's plain configuration."""
    import time

    from waypoint_mpc.simulation import default_time_limit, exact_exit_checks
    from waypoint_mpc.vehicles.quadrotor.closed_loop import fly_compiled, plain_closed_loop

    config = scenario.build_simulation_config()
    if not plain_closed_loop(scenario.build_controller(), plant):
        return None
    best = 0.0
    for i in range(repeats + 1):
        controller = scenario.build_controller()
        limit = config.max_time if config.max_time is not None else default_time_limit(controller)
        max_steps = int(np.ceil(limit / controller.config.period - 1e-9))
        t0 = time.perf_counter()
        flight = fly_compiled(
            controller, plant, max_steps, config.environment_margin, config.settle_speed,
            config.settle_time, exact_exit_checks(controller, config),
        )  # fmt: skip
        wall = time.perf_counter() - t0
        if i:  # the first flight loads (or compiles) the loop
            best = max(best, flight.duration / wall)
    return best
