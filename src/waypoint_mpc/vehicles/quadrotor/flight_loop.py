"""One compiled call per controller period: attitude loop + mixer + RK4, with logging.

``fly_segment`` holds one thrust/attitude command for ``n_inner`` inner-loop periods. At
the start of each period it evaluates the attitude law and the mixer (zero-order hold of
the rotor speed commands over the period), then takes ``substeps`` RK4 steps of ``step``
seconds. After every RK4 step it checks the divergence guards; it logs one row every
``log_every`` inner periods and always at the end.

Log row layout (``LOG_WIDTH`` = 20 float64): time after the segment start [s], position
(3) [m], velocity (3) [m/s], quaternion (4) ``[x, y, z, w]``, body rates (3) [rad/s], rotor
speeds (4) [rad/s], rotor-saturated flag (0/1) of the command in force, tilt [rad].
"""

from __future__ import annotations

import math

import numpy as np
from numpy.typing import NDArray

from waypoint_mpc.atmosphere.field import wind_into
from waypoint_mpc.compilation import compiled, inlined
from waypoint_mpc.vehicles.quadrotor.attitude_control import attitude_torque_into
from waypoint_mpc.vehicles.quadrotor.dynamics import air_log, held_force_into, rk4_step_into
from waypoint_mpc.vehicles.quadrotor.mixer import mix_into

FloatArray = NDArray[np.float64]

LOG_WIDTH = 20
LOG_TIME = 0
LOG_POSITION = slice(1, 4)
LOG_VELOCITY = slice(4, 7)
LOG_QUATERNION = slice(7, 11)
LOG_BODY_RATES = slice(11, 14)
LOG_ROTOR_SPEEDS = slice(14, 18)
LOG_SATURATED = 18
LOG_TILT = 19

STATUS_OK = 0
STATUS_NON_FINITE = 1
STATUS_OVER_SPEED = 2
STATUS_OVER_SPIN = 3


# Inlined into the flight loops (after every RK4 step), as dynamics.state_derivative_into.
@inlined
def check_guards(x: FloatArray, speed_guard: float, rate_guard: float) -> int:
    """Status code of state ``x`` (17,): non-finite first, then speed [m/s], then body rate."""
    for i in range(17):
        if not math.isfinite(x[i]):
            return STATUS_NON_FINITE
    if x[3] * x[3] + x[4] * x[4] + x[5] * x[5] > speed_guard * speed_guard:
        return STATUS_OVER_SPEED
    if x[10] * x[10] + x[11] * x[11] + x[12] * x[12] > rate_guard * rate_guard:
        return STATUS_OVER_SPIN
    return STATUS_OK


@compiled
def _write_row(log: FloatArray, row: int, t: float, x: FloatArray, saturated: bool) -> None:
    log[row, 0] = t
    for i in range(17):
        log[row, 1 + i] = x[i]
    log[row, LOG_SATURATED] = 1.0 if saturated else 0.0
    # tilt = arccos(R[2, 2]) = arccos(1 - 2 (qx^2 + qy^2)), in a form exact near zero.
    log[row, LOG_TILT] = 2.0 * math.atan2(
        math.sqrt(x[6] * x[6] + x[7] * x[7]), math.sqrt(x[8] * x[8] + x[9] * x[9])
    )


@compiled
def fly_segment(
    x0: FloatArray,
    thrust: float,
    attitude_command: FloatArray,
    force: FloatArray,
    model: FloatArray,
    allocation_inverse: FloatArray,
    gains: FloatArray,
    n_inner: int,
    substeps: int,
    step: float,
    log_every: int,
    speed_guard: float,
    rate_guard: float,
    wind: FloatArray,
    drag: FloatArray,
) -> tuple[FloatArray, FloatArray, int]:
    """Fly one held command; returns ``(final state (17,), log (n, LOG_WIDTH), status)``.

    Args:
        x0: initial state (17,) (``dynamics.py`` layout); not modified.
        thrust: commanded collective thrust [N].
        attitude_command: desired attitude matrix ``D`` (3, 3), ground-to-body.
        force: disturbance force [N] (3,), ground frame, held over the call.
        model: packed model (``dynamics.pack_model``).
        allocation_inverse: ``A^-1`` (4, 4) of the mixer.
        gains: ``[k_R (3), k_w (3)]`` of the attitude law.
        n_inner: number of inner-loop periods to fly.
        substeps: RK4 steps per inner period.
        step: RK4 step [s].
        log_every: inner periods between log rows.
        speed_guard: largest admissible speed [m/s].
        rate_guard: largest admissible body-rate magnitude [rad/s].
        wind: the wind [m/s] of each inner period (n_inner, 3), held over it, or (0, 3):
            still air without drag, today's arithmetic exactly (docs/wind.md §5).
        drag: ``[c_x, c_y, c_z, k_r]`` (4,) of ``vehicles.aerodynamics`` (used with wind).

    A state that already violates a guard is logged once at time 0 and returned with its
    status; otherwise integration stops after the first RK4 step that violates one, and
    that state is the last row and the returned state.
    """
    n_rows = n_inner // log_every + (1 if n_inner % log_every else 0)
    log = np.empty((max(n_rows, 1), LOG_WIDTH))
    x = x0.copy()
    status = check_guards(x, speed_guard, rate_guard)
    if status != STATUS_OK:
        _write_row(log, 0, 0.0, x, False)
        return x, log[:1], status
    k_f = model[2]
    f_max = k_f * model[5] * model[5]  # k_f w_max^2 (dynamics.pack_model layout)
    torque = np.empty(3)
    rotor_command = np.empty(4)
    work = np.empty((5, 17))
    held = np.empty(3)
    air = wind.shape[0] > 0
    row = 0
    for k in range(n_inner):
        attitude_torque_into(x, attitude_command, gains, model, torque)
        # mix_into's speeds already lie in [0, w_max]: no further clip needed.
        saturated = mix_into(thrust, torque, allocation_inverse, k_f, f_max, rotor_command)
        for j in range(substeps):
            if air:
                # Drag held over the step from its start (docs/wind.md §5).
                held_force_into(x, wind[k], drag, model, force, held)
                rk4_step_into(x, rotor_command, model, held, step, x, work)
            else:
                rk4_step_into(x, rotor_command, model, force, step, x, work)
            status = check_guards(x, speed_guard, rate_guard)
            if status != STATUS_OK:
                _write_row(log, row, (k * substeps + j + 1) * step, x, saturated)
                return x, log[: row + 1], status
        if (k + 1) % log_every == 0 or k == n_inner - 1:
            _write_row(log, row, (k + 1) * substeps * step, x, saturated)
            row += 1
    return x, log[:row], status


# 21 parameters: fly_segment's 15 and the air's; one compiled call a controller period is
# the point (docs/wind.md §9), and packing them into arrays would cost a copy a call.
@compiled
def fly_air_segment(
    x0: FloatArray,
    thrust: float,
    attitude_command: FloatArray,
    force: FloatArray,
    model: FloatArray,
    allocation_inverse: FloatArray,
    gains: FloatArray,
    n_inner: int,
    substeps: int,
    step: float,
    log_every: int,
    speed_guard: float,
    rate_guard: float,
    drag: FloatArray,
    inner_rate: float,
    air_state: FloatArray,
    air_constants: FloatArray,
    mean: FloatArray,
    normals: FloatArray,
    gusts: FloatArray,
    period: float,
) -> tuple[FloatArray, FloatArray, int, FloatArray, FloatArray, FloatArray]:
    """:func:`fly_segment` in moving air, realising the wind itself: the wind of each inner
    period (``atmosphere.field.wind_into`` from ``air_state``, ``air_constants``, ``mean``,
    ``normals`` and ``gusts``, advected at the velocity of ``x0``), the flight with drag
    ``drag`` (4,), and the log's ``wind`` and ``aero_force`` channels (``dynamics.air_log``
    at ``inner_rate`` [Hz]); returns ``(state, log, status, wind (n_inner, 3), log winds,
    log forces)``. The same arithmetic as the three calls, so the same numbers."""
    wind = np.empty((n_inner, 3))
    wind_into(air_state, air_constants, period, normals, gusts, mean, x0[3:6], wind)
    x, log, status = fly_segment(
        x0,
        thrust,
        attitude_command,
        force,
        model,
        allocation_inverse,
        gains,
        n_inner,
        substeps,
        step,
        log_every,
        speed_guard,
        rate_guard,
        wind,
        drag,
    )
    winds, forces = air_log(log, wind, drag, model, inner_rate)
    return x, log, status, wind, winds, forces
