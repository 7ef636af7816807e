"""The whole controller step in one compiled call: the step kernel's preparation, the two
DAQP stages (hard, then softened when the hard QP is infeasible or fails) in C through
``daqp_calls``, and the command (docs/method.md §10.8, "One compiled call per step").

This is the readable solvers' logic (``solver.SoftenedQPSolver.solve_rows`` for the
``face`` mode, ``solver.PrioritySoftenedSolver.solve_rows`` for ``separating`` and
``corridor``) written for numba: the same rows, keys, warm-started workspaces and softened
bounds, so the same answers bit for bit (``tests/test_compiled_step.py``). The one case it
hands back to Python is a key with no workspace yet (a new set of general faces or row
count: a set-up, about ten solves' worth, which the readable path also pays): the step
returns :data:`NEED_HARD` or :data:`NEED_SOFT`, the controller sets one up
(``daqp_calls.DaqpStage.set_up``) and :func:`face_resume` / :func:`avoiding_resume`
continue where the step stopped.

Outputs go to the record's arrays (:class:`SolveArrays`): ``dU``, ``slack`` and the
scalars in ``outputs`` (slots below); a step creates no Python object.
"""

from __future__ import annotations

from typing import Any

import numba.core.types
import numba.experimental.structref
import numpy as np

from waypoint_mpc.compilation import compiled, inlined
from waypoint_mpc.guidance.daqp_calls import (
    NO_ROWS_ID,
    STAGE_ARRAYS,
    find_workspace,
    monotonic_s,
    solve_in,
)
from waypoint_mpc.guidance.kernel_state import (
    COMMAND_ARRAYS,
    FACE_STEP_ARRAYS,
    HAS_PLAN,
    LEG,
)
from waypoint_mpc.guidance.step_kernel import (
    all_finite,
    finish_step,
    prepare_avoiding_step,
    prepare_step,
)

types: Any = numba.core.types
structref: Any = numba.experimental.structref

DONE, NEED_HARD, NEED_SOFT, REFUSED = range(4)
"""What a compiled step returns: finished, or a workspace of that stage must be set up;
:func:`face_call` also: the measured state was refused (nothing changed)."""

OPTIMAL, SOFTENED, FAILED = range(3)
"""``outputs[STATUS]`` (``solver.SolveStatus`` in order)."""

# Slots of ``outputs``.
(
    STATUS,
    HARD_FLAG,
    SOFT_FLAG,
    ITERATIONS,
    SOLVE_TIME,
    SLACK_OBSTACLES,
    SLACK_GROUND,
    SLACK_WALLS,
    THRUST,
    TILT,
    STARTED,
) = range(11)
N_OUTPUTS = 11

# Slots of ``counts`` (integers of the step, kept for a resume).
(
    N_PERCEIVED,
    N_GENERAL,
    CROSSING,
    N_SELECTED,
    N_ROWS,
    CHANGED,
    N_MOVING,
    N_MOVING_PERCEIVED,
    ROWS_ID,
    KEY_LENGTH,
    FALLBACK,
) = range(11)
N_COUNTS = 11

# Slots of ``constants``.
HORIZON, INPUTS, FIXED_ROWS, CORRIDOR_MODE, ROWS_COUNTER = range(5)

SLACK_TOLERANCE = 1e-6
"""[m] (``solver.SLACK_TOLERANCE``)."""

_F1, _F2 = types.float64[::1], types.float64[:, ::1]
_I1 = types.int64[::1]


@structref.register
class _SolveArraysType(types.StructRef):  # type: ignore[misc]
    pass


class SolveArrays(structref.StructRefProxy):  # type: ignore[misc]
    """The compiled solve's workspaces and buffers: ``hard`` and ``soft`` stages
    (``daqp_calls.StageArrays``); ``soft_linear`` the softened stage's linear term (its
    penalties, then the hard one's); ``soft_upper``, ``soft_lower`` its bounds (written);
    ``key`` this step's workspace key; ``dU`` (3M,), ``slack`` (N,) and ``outputs`` the
    answer; ``counts`` the step's integers; ``constants`` ``[N, M, fixed rows, corridor,
    rows id counter]``;
    ``scales`` ``[slack scale 1 / sqrt(w)]``; ``LinvT`` ``L^-T`` (the separating modes' ``dU
    = L^-T w``; empty in the face mode); ``corridor_rows`` every leg's rows in ``w``
    stacked, leg ``j`` owning ``corridor_starts[j]:corridor_starts[j + 1]``."""

    __slots__ = ()


SOLVE_ARRAYS = _SolveArraysType(
    [
        ("hard", STAGE_ARRAYS),
        ("soft", STAGE_ARRAYS),
        ("soft_linear", _F1),
        ("soft_upper", _F1),
        ("soft_lower", _F1),
        ("key", _I1),
        ("dU", _F1),
        ("slack", _F1),
        ("outputs", _F1),
        ("counts", _I1),
        ("constants", _I1),
        ("scales", _F1),
        ("LinvT", _F2),
        ("corridor_rows", _F2),
        ("corridor_starts", _I1),
    ],
)
structref.define_boxing(_SolveArraysType, SolveArrays)


# 15 positional parameters: a record's constructor takes each of its fields once, in order.
@compiled
def make_solve_arrays(
    hard: Any,
    soft: Any,
    soft_linear: Any,
    soft_upper: Any,
    soft_lower: Any,
    key: Any,
    dU: Any,
    slack: Any,
    outputs: Any,
    counts: Any,
    constants: Any,
    scales: Any,
    LinvT: Any,
    corridor_rows: Any,
    corridor_starts: Any,
) -> SolveArrays:
    record = structref.new(SOLVE_ARRAYS)
    record.hard = hard
    record.soft = soft
    record.soft_linear = soft_linear
    record.soft_upper = soft_upper
    record.soft_lower = soft_lower
    record.key = key
    record.dU = dU
    record.slack = slack
    record.outputs = outputs
    record.counts = counts
    record.constants = constants
    record.scales = scales
    record.LinvT = LinvT
    record.corridor_rows = corridor_rows
    record.corridor_starts = corridor_starts
    return record


@inlined
def _failed(solve: Any, soft_flag: int, iterations: int) -> None:
    """Both stages failed: zero increments (the controller's braking fallback follows)."""
    out = solve.outputs
    out[STATUS] = FAILED
    out[SOFT_FLAG] = soft_flag
    out[ITERATIONS] = iterations
    solve.dU[:] = 0.0
    solve.slack[:] = 0.0


@inlined
def _begin(solve: Any, phase: int) -> None:
    out = solve.outputs
    if phase == NEED_HARD:
        for slot in range(N_OUTPUTS):
            out[slot] = 0.0
        out[HARD_FLAG] = 1
        out[STARTED] = monotonic_s(solve.hard.functions, solve.hard.timespec)


@inlined
def _end(solve: Any, status: int) -> int:
    out = solve.outputs
    out[SOLVE_TIME] = monotonic_s(solve.hard.functions, solve.hard.timespec) - out[STARTED]
    solve.counts[FALLBACK] = 1 if status == FAILED else 0
    return DONE


@inlined
def _face_key(state: Any, solve: Any, n_perceived: int) -> int:
    """The general faces' ``(obstacle, face)`` pairs in perceived order (``_general_faces``)."""
    perceived, key = state.perceived, solve.key
    length = 0
    for i in range(n_perceived):
        if perceived[i, 3] == 1:
            key[length] = perceived[i, 0]
            key[length + 1] = perceived[i, 1]
            length += 2
    return length


@inlined
def _face_solve(phase: int, state: Any, solve: Any) -> int:
    """``SoftenedQPSolver.solve_rows`` from ``phase`` (NEED_HARD: the start)."""
    counts, out, constants = solve.counts, solve.outputs, solve.constants
    N, M, fixed = constants[HORIZON], constants[INPUTS], constants[FIXED_ROWS]
    n_general = counts[N_GENERAL]
    m = fixed + N * n_general
    key_length = counts[KEY_LENGTH]
    upper, lower, linear = state.upper, state.lower, state.linear
    no_rows = np.zeros((0, 0))
    _begin(solve, phase)
    if phase == NEED_HARD:
        if counts[CROSSING]:
            out[HARD_FLAG] = -1
        else:
            slot = find_workspace(solve.hard, solve.key, key_length)
            if slot < 0:
                return NEED_HARD
            flag, iterations = solve_in(
                solve.hard, slot, linear, upper[:m], lower[:m], no_rows, 0, NO_ROWS_ID
            )
            out[HARD_FLAG] = flag
            out[ITERATIONS] = iterations
            x = solve.hard.x[slot]
            if flag == 1 and all_finite(x):
                solve.dU[:] = x
                solve.slack[:] = 0.0
                out[STATUS] = OPTIMAL
                return _end(solve, OPTIMAL)
        # The softened stage's vectors (SoftenedQPSolver._soft_bounds).
        soft_linear, su, sl = solve.soft_linear, solve.soft_upper, solve.soft_lower
        soft_linear[N:] = linear
        env = 3 * N
        thrust = fixed - env
        obstacle = m - fixed
        su[:N] = np.inf
        sl[:N] = 0.0
        for i in range(env):
            su[N + i] = upper[i]
            su[N + env + i] = -lower[i]
            sl[N + i] = -np.inf
            sl[N + env + i] = -np.inf
        base = N + 2 * env
        for i in range(thrust):
            su[base + i] = upper[env + i]
            sl[base + i] = lower[env + i]
        for i in range(obstacle):
            su[base + thrust + i] = upper[fixed + i]
            sl[base + thrust + i] = -np.inf
    n_soft = N + 6 * N + (fixed - 3 * N) + (m - fixed)
    slot = find_workspace(solve.soft, solve.key, key_length)
    if slot < 0:
        return NEED_SOFT
    flag, iterations = solve_in(
        solve.soft,
        slot,
        solve.soft_linear,
        solve.soft_upper[:n_soft],
        solve.soft_lower[:n_soft],
        no_rows,
        0,
        NO_ROWS_ID,
    )
    iterations += int(out[ITERATIONS])
    xs = solve.soft.x[slot]
    if flag != 1 or not all_finite(xs):
        _failed(solve, flag, iterations)
        return _end(solve, FAILED)
    out[SOFT_FLAG] = flag
    out[ITERATIONS] = iterations
    largest = 0.0
    for t in range(N):
        s = max(xs[t], 0.0)
        solve.slack[t] = s
        largest = max(largest, s)
    solve.dU[:] = xs[N : N + 3 * M]
    status = SOFTENED if largest > SLACK_TOLERANCE else OPTIMAL
    out[STATUS] = status
    return _end(solve, status)


@inlined
def _finish(
    position: np.ndarray,
    velocity: np.ndarray,
    solve: Any,
    command: Any,
    outputs: tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray, np.ndarray],
) -> None:
    predicted, acceleration, thrust_vector, tilt_axis, attitude = outputs
    thrust, tilt = finish_step(
        position,
        velocity,
        solve.dU,
        solve.counts[FALLBACK] != 0,
        command,
        predicted,
        acceleration,
        thrust_vector,
        tilt_axis,
        attitude,
    )
    solve.outputs[THRUST] = thrust
    solve.outputs[TILT] = tilt


@compiled
def face_step(
    position: np.ndarray,
    velocity: np.ndarray,
    waypoints: np.ndarray,
    reference: np.ndarray,
    state: Any,
    solve: Any,
    command: Any,
    outputs: tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray, np.ndarray],
) -> int:
    """One ``face``-mode step: ``step_kernel.prepare_step``, the solve, ``finish_step``.

    ``state``: the ``FaceStepArrays``; ``solve``: :class:`SolveArrays`; ``command``: the
    ``CommandArrays``; ``outputs``: (predicted (N, 3), acceleration, thrust vector, tilt
    axis (3,), attitude (3, 3)), written. Returns :data:`DONE` or the stage to set up.
    """
    n_perceived, n_general, crossing = prepare_step(position, velocity, waypoints, reference, state)
    counts = solve.counts
    counts[N_PERCEIVED] = n_perceived
    counts[N_GENERAL] = n_general
    counts[CROSSING] = 1 if crossing else 0
    counts[KEY_LENGTH] = _face_key(state, solve, n_perceived) if n_general else 0
    code = _face_solve(NEED_HARD, state, solve)
    if code == DONE:
        _finish(position, velocity, solve, command, outputs)
    return code


@compiled
def face_resume(
    phase: int,
    position: np.ndarray,
    velocity: np.ndarray,
    state: Any,
    solve: Any,
    command: Any,
    outputs: tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray, np.ndarray],
) -> int:
    """Continue a :func:`face_step` that returned ``phase`` (its workspace now set up)."""
    code = _face_solve(phase, state, solve)
    if code == DONE:
        _finish(position, velocity, solve, command, outputs)
    return code


@inlined
def _avoiding_rows(state: Any, solve: Any) -> np.ndarray:
    """This step's avoidance rows in ``w`` (separating: the step's; corridor: its leg's)."""
    n_rows = solve.counts[N_ROWS]
    if solve.constants[CORRIDOR_MODE] and n_rows:
        leg = state.progress[LEG]
        return solve.corridor_rows[solve.corridor_starts[leg] : solve.corridor_starts[leg + 1]]
    return state.rows[:n_rows]


@inlined
def _avoiding_solve(phase: int, state: Any, solve: Any) -> int:
    """``PrioritySoftenedSolver.solve_rows`` from ``phase`` (NEED_HARD: the start)."""
    counts, out, constants = solve.counts, solve.outputs, solve.constants
    N, M, fixed = constants[HORIZON], constants[INPUTS], constants[FIXED_ROWS]
    n_rows, rows_id, key_length = counts[N_ROWS], counts[ROWS_ID], counts[KEY_LENGTH]
    m = fixed + n_rows
    upper, lower, linear = state.upper, state.lower, state.linear
    rows = _avoiding_rows(state, solve)
    _begin(solve, phase)
    if phase == NEED_HARD:
        slot = find_workspace(solve.hard, solve.key, key_length)
        if slot < 0:
            return NEED_HARD
        flag, iterations = solve_in(
            solve.hard, slot, linear, upper[:m], lower[:m], rows, rows.shape[0], rows_id
        )
        out[HARD_FLAG] = flag
        out[ITERATIONS] = iterations
        x = solve.hard.x[slot]
        if flag == 1 and all_finite(x):
            solve.dU[:] = np.dot(solve.LinvT, x.copy())
            solve.slack[:] = 0.0
            out[STATUS] = OPTIMAL
            return _end(solve, OPTIMAL)
        # The softened stage's vectors (PrioritySoftenedSolver._soft_bounds).
        soft_linear, su, sl = solve.soft_linear, solve.soft_upper, solve.soft_lower
        ns = 3 * N
        soft_linear[ns:] = linear
        su[:ns] = np.inf
        sl[:ns] = 0.0
        for i in range(ns):
            su[ns + i] = upper[i]
            sl[ns + i] = -np.inf
        j = 2 * ns
        for i in range(ns):  # the xy walls' lower rows, then the ground's
            if i % 3 != 2:
                su[j] = -lower[i]
                sl[j] = -np.inf
                j += 1
        for t in range(N):
            su[j] = -lower[3 * t + 2]
            sl[j] = -np.inf
            j += 1
        for i in range(ns, fixed):
            su[j] = upper[i]
            sl[j] = lower[i]
            j += 1
        for i in range(fixed, m):
            su[j] = upper[i]
            sl[j] = -np.inf
            j += 1
    n_soft = 3 * N + 6 * N + (fixed - 3 * N) + n_rows
    slot = find_workspace(solve.soft, solve.key, key_length)
    if slot < 0:
        return NEED_SOFT
    flag, iterations = solve_in(
        solve.soft,
        slot,
        solve.soft_linear,
        solve.soft_upper[:n_soft],
        solve.soft_lower[:n_soft],
        rows,
        rows.shape[0],
        rows_id,
    )
    iterations += int(out[ITERATIONS])
    xs = solve.soft.x[slot]
    if flag != 1 or not all_finite(xs):
        _failed(solve, flag, iterations)
        return _end(solve, FAILED)
    out[SOFT_FLAG] = flag
    out[ITERATIONS] = iterations
    scale = solve.scales[0]
    largest = 0.0
    kinds = np.zeros(3)  # ground, obstacles, walls (the slack blocks' order)
    for t in range(N):
        s = 0.0
        for kind in range(3):
            value = max(xs[kind * N + t] * scale, 0.0)
            kinds[kind] = max(kinds[kind], value)
            s = max(s, value)
        solve.slack[t] = s
        largest = max(largest, s)
    out[SLACK_GROUND], out[SLACK_OBSTACLES], out[SLACK_WALLS] = kinds[0], kinds[1], kinds[2]
    solve.dU[:] = np.dot(solve.LinvT, xs[3 * N : 3 * N + 3 * M].copy())
    status = SOFTENED if largest > SLACK_TOLERANCE else OPTIMAL
    out[STATUS] = status
    return _end(solve, status)


@inlined
def _avoiding_finish(
    position: np.ndarray,
    velocity: np.ndarray,
    state: Any,
    solve: Any,
    command: Any,
    outputs: tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray, np.ndarray],
) -> None:
    _finish(position, velocity, solve, command, outputs)
    state.plan[:] = outputs[0]
    state.progress[HAS_PLAN] = 1


# 9 parameters: the face step's, and the stage obstacles' record.
@compiled
def avoiding_step(
    position: np.ndarray,
    velocity: np.ndarray,
    waypoints: np.ndarray,
    reference: np.ndarray,
    state: Any,
    moving: Any,
    solve: Any,
    command: Any,
    outputs: tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray, np.ndarray],
) -> int:
    """One ``separating`` or ``corridor`` step: ``step_kernel.prepare_avoiding_step``, the
    solve, ``finish_step`` (and the plan kept for the next step); as :func:`face_step`,
    with ``state`` the ``AvoidingStepArrays`` and ``moving`` the ``MovingArrays``."""
    n_selected, n_rows, changed, n_perceived, n_moving, n_moving_perceived = prepare_avoiding_step(
        position, velocity, waypoints, reference, state, moving
    )
    counts, key = solve.counts, solve.key
    counts[N_SELECTED] = n_selected
    counts[N_ROWS] = n_rows
    counts[CHANGED] = 1 if changed else 0
    counts[N_PERCEIVED] = n_perceived
    counts[N_MOVING] = n_moving
    counts[N_MOVING_PERCEIVED] = n_moving_perceived
    counts[KEY_LENGTH] = 1
    if not solve.constants[CORRIDOR_MODE]:  # the controller's _step_avoiding
        if changed:
            solve.constants[ROWS_COUNTER] += 1
        key[0] = n_rows
        counts[ROWS_ID] = solve.constants[ROWS_COUNTER]
    elif n_rows:
        key[0] = -1 - state.progress[LEG]
        counts[ROWS_ID] = state.progress[LEG]
    else:
        key[0] = 0
        counts[ROWS_ID] = NO_ROWS_ID
    code = _avoiding_solve(NEED_HARD, state, solve)
    if code == DONE:
        _avoiding_finish(position, velocity, state, solve, command, outputs)
    return code


@compiled
def solve_slot(
    stage: Any,
    slot: int,
    linear: np.ndarray,
    upper: np.ndarray,
    lower: np.ndarray,
    rows: np.ndarray,
    rows_id: int,
) -> tuple[int, int]:
    """One solve in workspace ``slot`` (the controller's first solves of the template)."""
    return solve_in(stage, slot, linear, upper, lower, rows, rows.shape[0], rows_id)


@compiled
def avoiding_resume(
    phase: int,
    position: np.ndarray,
    velocity: np.ndarray,
    state: Any,
    solve: Any,
    command: Any,
    outputs: tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray, np.ndarray],
) -> int:
    """Continue an :func:`avoiding_step` that returned ``phase``."""
    code = _avoiding_solve(phase, state, solve)
    if code == DONE:
        _avoiding_finish(position, velocity, state, solve, command, outputs)
    return code


@structref.register
class _FaceCallType(types.StructRef):  # type: ignore[misc]
    pass


class FaceCall(structref.StructRefProxy):  # type: ignore[misc]
    """Everything one :func:`face_step` takes, in one record, so that a call from Python
    unboxes one object instead of three records, a tuple and four arrays (~4 us a step):
    ``state``, ``solve``, ``command`` the step's records; ``position``, ``velocity`` (3,)
    the measured state (written by the caller); ``waypoints`` the mission's; ``reference``,
    ``predicted`` (N, 3), ``acceleration``, ``thrust_vector``, ``tilt_axis`` (3,),
    ``attitude`` (3, 3) the step's outputs (overwritten each step); ``bounds`` ``[largest
    |position| m, largest |velocity| m/s]`` on any axis."""

    __slots__ = ()


FACE_CALL = _FaceCallType(
    [
        ("state", FACE_STEP_ARRAYS),
        ("solve", SOLVE_ARRAYS),
        ("command", COMMAND_ARRAYS),
        ("position", _F1),
        ("velocity", _F1),
        ("waypoints", _F2),
        ("reference", _F2),
        ("predicted", _F2),
        ("acceleration", _F1),
        ("thrust_vector", _F1),
        ("tilt_axis", _F1),
        ("attitude", _F2),
        ("bounds", _F1),
    ],
)
structref.define_boxing(_FaceCallType, FaceCall)


# 13 positional parameters: a record's constructor takes each of its fields once, in order.
@compiled
def make_face_call(
    state: Any,
    solve: Any,
    command: Any,
    position: Any,
    velocity: Any,
    waypoints: Any,
    reference: Any,
    predicted: Any,
    acceleration: Any,
    thrust_vector: Any,
    tilt_axis: Any,
    attitude: Any,
    bounds: Any,
) -> FaceCall:
    record = structref.new(FACE_CALL)
    record.state = state
    record.solve = solve
    record.command = command
    record.position = position
    record.velocity = velocity
    record.waypoints = waypoints
    record.reference = reference
    record.predicted = predicted
    record.acceleration = acceleration
    record.thrust_vector = thrust_vector
    record.tilt_axis = tilt_axis
    record.attitude = attitude
    record.bounds = bounds
    return record


@compiled
def face_call(call: Any) -> int:
    """:func:`face_step` on the record's measured state, after checking it: a component
    beyond ``bounds`` (or NaN) returns :data:`REFUSED` before anything changes."""
    p, v, bounds = call.position, call.velocity, call.bounds
    for i in range(3):
        # `not (... <= ...)` is also true for NaN, unlike `... > ...`.
        if not (abs(p[i]) <= bounds[0] and abs(v[i]) <= bounds[1]):
            return REFUSED
    outputs = (call.predicted, call.acceleration, call.thrust_vector, call.tilt_axis, call.attitude)
    return face_step(
        p, v, call.waypoints, call.reference, call.state, call.solve, call.command, outputs
    )


# Slots of a lean step's command (``GuidanceController.step_into``): ThrustCommand's fields
# in order, the attitude row by row.
ACCELERATION, THRUST_VECTOR, COMMAND_THRUST, COMMAND_TILT, TILT_AXIS, HEADING, ATTITUDE = (
    0,
    3,
    6,
    7,
    8,
    11,
    12,
)
COMMAND_SIZE = 21


@compiled
def pack_command(call: Any, heading: float, command: np.ndarray) -> None:
    """The step's command into ``command`` (:data:`COMMAND_SIZE`,)."""
    out = call.solve.outputs
    for i in range(3):
        command[ACCELERATION + i] = call.acceleration[i]
        command[THRUST_VECTOR + i] = call.thrust_vector[i]
        command[TILT_AXIS + i] = call.tilt_axis[i]
        for j in range(3):
            command[ATTITUDE + 3 * i + j] = call.attitude[i, j]
    command[COMMAND_THRUST] = out[THRUST]
    command[COMMAND_TILT] = out[TILT]
    command[HEADING] = heading


@compiled
def face_call_into(call: Any, heading: float, command: np.ndarray) -> int:
    """:func:`face_call`, and its command packed into ``command`` when it is done."""
    code = face_call(call)
    if code == DONE:
        pack_command(call, heading, command)
    return code
