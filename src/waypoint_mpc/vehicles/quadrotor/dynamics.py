"""Rigid-body and motor dynamics of the quadrotor, compiled, with its RK4 step.

State vector ``x`` (17,), all SI, in this order:

====== =========================================================================
0:3    position r of the centre of mass [m], ground frame (x, y horizontal, z up)
3:6    velocity r' [m/s], ground frame
6:10   attitude quaternion q, scalar last ``[x, y, z, w]`` (RotorPy/scipy order), unit
10:13  body rates omega [rad/s], body axes
13:17  rotor speeds w_1..w_4 [rad/s], >= 0
====== =========================================================================

Attitude convention, stated once: ``q`` rotates body to ground, ``v_G = R(q) v_B``
(Hamilton product, active rotation). The attitude matrix of ``commands.py`` (Shuster's
passive ``v_B = D v_G``, docs/method.md §1) is therefore ``D = R(q)^T``; the third row of ``D``
(third column of ``R``) is the body z axis in ground components.

Equations (docs/method.md §1 and §9; no ground contact; in still air no aerodynamic drag, so the
model can be cross-checked against RotorPy with ``aero=False``; with wind or drag set,
:func:`held_force_into` adds the drag of docs/wind.md §5 to ``F_d``, held over each RK4
step from its start):

- ``r' = v``;  ``m v' = R [0, 0, sum k_f w_i^2] - m g e3 + F_d``  (F_d: disturbance, ground);
- ``q' = q (x) [omega, 0] / 2``  (quaternion kinematics, body rates);
- ``J omega' = tau - omega x J omega``  with ``tau = sum p_i x [0, 0, k_f w_i^2]
  - sum s_i k_t w_i^2 e3``  (p_i rotor hub, s_i spin: +1 counter-clockwise, whose drag
  torque on the airframe is clockwise);
- ``w_i' = (sat(w_cmd,i) - w_i) / tau_m``  with ``sat`` clipping to [0, w_max].

The quaternion is renormalised after every RK4 step.
"""

from __future__ import annotations

import math

import numpy as np
from numpy.typing import NDArray

from waypoint_mpc.compilation import compiled, inlined
from waypoint_mpc.vehicles.quadrotor.params import QuadrotorParams

FloatArray = NDArray[np.float64]

STATE_SIZE = 17
POSITION = slice(0, 3)
VELOCITY = slice(3, 6)
QUATERNION = slice(6, 10)
BODY_RATES = slice(10, 13)
ROTOR_SPEEDS = slice(13, 17)

# Packed model vector (see pack_model): scalars first, then the arrays, flattened.
_MASS, _GRAVITY, _KF, _KT, _TAU, _WMAX = 0, 1, 2, 3, 4, 5
_J, _JINV, _RX, _RY, _SPIN = 6, 15, 24, 28, 32
MODEL_SIZE = 36


def pack_model(params: QuadrotorParams) -> FloatArray:
    """Flatten ``params`` into the (36,) float vector the compiled functions read."""
    model = np.empty(MODEL_SIZE)
    model[_MASS] = params.mass
    model[_GRAVITY] = params.gravity
    model[_KF] = params.k_f
    model[_KT] = params.k_t
    model[_TAU] = params.motor_time_constant
    model[_WMAX] = params.max_rotor_speed
    model[_J : _J + 9] = params.inertia.ravel()
    model[_JINV : _JINV + 9] = np.linalg.inv(params.inertia).ravel()
    model[_RX : _RX + 4] = params.rotor_positions[:, 0]
    model[_RY : _RY + 4] = params.rotor_positions[:, 1]
    model[_SPIN : _SPIN + 4] = params.spin_directions
    return model


def hover_state_vector(
    params: QuadrotorParams, position: FloatArray, velocity: FloatArray, heading: float = 0.0
) -> FloatArray:
    """State (17,) with level attitude at ``heading`` [rad], zero rates, hover rotor speeds."""
    x = np.zeros(STATE_SIZE)
    x[POSITION] = position
    x[VELOCITY] = velocity
    x[QUATERNION] = [0.0, 0.0, math.sin(0.5 * heading), math.cos(0.5 * heading)]
    x[ROTOR_SPEEDS] = params.hover_rotor_speed
    return x


@compiled
def rotation_matrix(q: FloatArray) -> FloatArray:
    """Body-to-ground rotation ``R(q)`` (3, 3) of a unit quaternion ``[x, y, z, w]``."""
    x, y, z, w = q[0], q[1], q[2], q[3]
    R = np.empty((3, 3))
    R[0, 0] = 1.0 - 2.0 * (y * y + z * z)
    R[0, 1] = 2.0 * (x * y - z * w)
    R[0, 2] = 2.0 * (x * z + y * w)
    R[1, 0] = 2.0 * (x * y + z * w)
    R[1, 1] = 1.0 - 2.0 * (x * x + z * z)
    R[1, 2] = 2.0 * (y * z - x * w)
    R[2, 0] = 2.0 * (x * z - y * w)
    R[2, 1] = 2.0 * (y * z + x * w)
    R[2, 2] = 1.0 - 2.0 * (x * x + y * y)
    return R


# Inlined into its callers (the RK4 step, the flight loops): a call a derivative, 400 a
# control period, cost ~a quarter of the period; the arithmetic is the same, bit for bit.
@inlined
def state_derivative_into(
    x: FloatArray, rotor_command: FloatArray, model: FloatArray, force: FloatArray, dx: FloatArray
) -> None:
    """Write ``x'`` (17,) into ``dx`` (allocation-free form of ``state_derivative``)."""
    m = model[_MASS]
    kf = model[_KF]
    kt = model[_KT]
    inv_tau = 1.0 / model[_TAU]
    qx, qy, qz, qw = x[6], x[7], x[8], x[9]
    p, r_, s = x[10], x[11], x[12]

    thrust = 0.0
    tau_x = 0.0
    tau_y = 0.0
    tau_z = 0.0
    for i in range(4):
        wi = x[13 + i]
        fi = kf * wi * wi
        thrust += fi
        # p_i x [0, 0, f_i] = [y_i f_i, -x_i f_i, 0]
        tau_x += model[_RY + i] * fi
        tau_y -= model[_RX + i] * fi
        tau_z -= model[_SPIN + i] * kt * wi * wi
        dx[13 + i] = (rotor_command[i] - wi) * inv_tau

    dx[0] = x[3]
    dx[1] = x[4]
    dx[2] = x[5]
    # Third column of R(q) times the collective thrust.
    dx[3] = (2.0 * (qx * qz + qy * qw) * thrust + force[0]) / m
    dx[4] = (2.0 * (qy * qz - qx * qw) * thrust + force[1]) / m
    dx[5] = ((1.0 - 2.0 * (qx * qx + qy * qy)) * thrust + force[2]) / m - model[_GRAVITY]

    # q' = q (x) [omega, 0] / 2  (scalar last)
    dx[6] = 0.5 * (qw * p + qy * s - qz * r_)
    dx[7] = 0.5 * (qw * r_ + qz * p - qx * s)
    dx[8] = 0.5 * (qw * s + qx * r_ - qy * p)
    dx[9] = -0.5 * (qx * p + qy * r_ + qz * s)

    # J omega' = tau - omega x (J omega)
    J = model[_J : _J + 9]
    hx = J[0] * p + J[1] * r_ + J[2] * s
    hy = J[3] * p + J[4] * r_ + J[5] * s
    hz = J[6] * p + J[7] * r_ + J[8] * s
    mx = tau_x - (r_ * hz - s * hy)
    my = tau_y - (s * hx - p * hz)
    mz = tau_z - (p * hy - r_ * hx)
    Ji = model[_JINV : _JINV + 9]
    dx[10] = Ji[0] * mx + Ji[1] * my + Ji[2] * mz
    dx[11] = Ji[3] * mx + Ji[4] * my + Ji[5] * mz
    dx[12] = Ji[6] * mx + Ji[7] * my + Ji[8] * mz


@inlined
def aerodynamic_force_into(
    x: FloatArray, wind: FloatArray, drag: FloatArray, model: FloatArray, out: FloatArray
) -> None:
    """Drag [N] (3,), ground frame, at state ``x`` in ``wind`` [m/s] (3,), into ``out``:
    body drag ``-R diag(c) |v_b| v_b`` and rotor drag ``-k_r T R [v_b,x, v_b,y, 0]`` on the
    body-axis air velocity ``v_b = R^T (v - wind)`` (docs/wind.md §5; the readable twin is
    ``vehicles.aerodynamics.aerodynamic_force``). ``drag`` = ``[c_x, c_y, c_z, k_r]``.
    Allocation-free: ``R`` (``rotation_matrix``) is written out entry by entry."""
    qx, qy, qz, qw = x[6], x[7], x[8], x[9]
    r00 = 1.0 - 2.0 * (qy * qy + qz * qz)
    r01 = 2.0 * (qx * qy - qz * qw)
    r02 = 2.0 * (qx * qz + qy * qw)
    r10 = 2.0 * (qx * qy + qz * qw)
    r11 = 1.0 - 2.0 * (qx * qx + qz * qz)
    r12 = 2.0 * (qy * qz - qx * qw)
    r20 = 2.0 * (qx * qz - qy * qw)
    r21 = 2.0 * (qy * qz + qx * qw)
    r22 = 1.0 - 2.0 * (qx * qx + qy * qy)
    ax = x[3] - wind[0]
    ay = x[4] - wind[1]
    az = x[5] - wind[2]
    bx = r00 * ax + r10 * ay + r20 * az
    by = r01 * ax + r11 * ay + r21 * az
    bz = r02 * ax + r12 * ay + r22 * az
    speed = math.sqrt(bx * bx + by * by + bz * bz)
    thrust = 0.0
    for i in range(4):
        thrust += model[_KF] * x[13 + i] * x[13 + i]
    fx = -drag[0] * speed * bx - drag[3] * thrust * bx
    fy = -drag[1] * speed * by - drag[3] * thrust * by
    fz = -drag[2] * speed * bz
    out[0] = r00 * fx + r01 * fy + r02 * fz
    out[1] = r10 * fx + r11 * fy + r12 * fz
    out[2] = r20 * fx + r21 * fy + r22 * fz


@compiled
def air_log(
    log: FloatArray, wind: FloatArray, drag: FloatArray, model: FloatArray, inner_rate: float
) -> tuple[FloatArray, FloatArray]:
    """The plant's ``wind`` and ``aero_force`` channels (n, 3) of a segment's log rows
    (``flight_loop`` layout: time, then the state): the wind of the inner period each row
    ends [m/s] and the drag at the row's state in it [N]."""
    n = log.shape[0]
    winds = np.empty((n, 3))
    forces = np.empty((n, 3))
    x = np.empty(17)
    last = wind.shape[0] - 1
    for r in range(n):
        k = min(max(math.ceil(log[r, 0] * inner_rate - 1e-6) - 1, 0), last)
        for i in range(3):
            winds[r, i] = wind[k, i]
        for i in range(17):
            x[i] = log[r, 1 + i]
        aerodynamic_force_into(x, winds[r], drag, model, forces[r])
    return winds, forces


@inlined
def held_force_into(
    x: FloatArray,
    wind: FloatArray,
    drag: FloatArray,
    model: FloatArray,
    force: FloatArray,
    out: FloatArray,
) -> None:
    """``force`` [N] (3,) plus the drag at ``x`` in ``wind`` [m/s] (3,)
    (:func:`aerodynamic_force_into`) into ``out`` (3,): the force an RK4 step holds from its
    start (docs/wind.md §5: drag's time constant is seconds, the step a millisecond)."""
    aerodynamic_force_into(x, wind, drag, model, out)
    for i in range(3):
        out[i] += force[i]


@compiled
def state_derivative(
    x: FloatArray, rotor_command: FloatArray, model: FloatArray, force: FloatArray
) -> FloatArray:
    """``x'`` (17,) at state ``x`` under rotor speed commands [rad/s] (4,) and force F_d [N] (3,).

    ``rotor_command`` must already lie in [0, w_max] (``rk4_step`` clips it).
    """
    dx = np.empty(17)
    state_derivative_into(x, rotor_command, model, force, dx)
    return dx


@compiled
def clip_rotor_command(rotor_command: FloatArray, model: FloatArray, out: FloatArray) -> None:
    """Write the rotor speed command [rad/s] (4,) clipped to [0, w_max] into ``out``."""
    w_max = model[_WMAX]
    for i in range(4):
        out[i] = min(max(rotor_command[i], 0.0), w_max)


# Inlined, as state_derivative_into.
@inlined
def rk4_step_into(
    x: FloatArray,
    command: FloatArray,
    model: FloatArray,
    force: FloatArray,
    step: float,
    out: FloatArray,
    work: FloatArray,
) -> None:
    """Allocation-free RK4 step: ``out`` (17,) may be ``x``; ``work`` is scratch (5, 17).

    ``command`` [rad/s] (4,) must already be clipped (``clip_rotor_command``).
    """
    k1 = work[0]
    k2 = work[1]
    k3 = work[2]
    k4 = work[3]
    tmp = work[4]
    half = 0.5 * step
    state_derivative_into(x, command, model, force, k1)
    for i in range(17):
        tmp[i] = x[i] + half * k1[i]
    state_derivative_into(tmp, command, model, force, k2)
    for i in range(17):
        tmp[i] = x[i] + half * k2[i]
    state_derivative_into(tmp, command, model, force, k3)
    for i in range(17):
        tmp[i] = x[i] + step * k3[i]
    state_derivative_into(tmp, command, model, force, k4)
    sixth = step / 6.0
    for i in range(17):
        out[i] = x[i] + sixth * (k1[i] + 2.0 * k2[i] + 2.0 * k3[i] + k4[i])
    norm = math.sqrt(out[6] ** 2 + out[7] ** 2 + out[8] ** 2 + out[9] ** 2)
    for i in range(6, 10):
        out[i] /= norm


@compiled
def rk4_step(
    x: FloatArray, rotor_command: FloatArray, model: FloatArray, force: FloatArray, step: float
) -> FloatArray:
    """One classical RK4 step of ``step`` [s] holding the rotor command; returns the new ``x``.

    The command [rad/s] (4,) is clipped to [0, w_max] first; the quaternion is renormalised.
    """
    cmd = np.empty(4)
    clip_rotor_command(rotor_command, model, cmd)
    out = np.empty(17)
    rk4_step_into(x, cmd, model, force, step, out, np.empty((5, 17)))
    return out


@compiled
def integrate(
    x: FloatArray,
    rotor_commands: FloatArray,
    model: FloatArray,
    force: FloatArray,
    step: float,
    steps_per_command: int,
) -> FloatArray:
    """Fly a sequence of rotor commands open loop (no attitude controller, no mixer).

    Args:
        x: initial state (17,).
        rotor_commands: (n, 4) rotor speed commands [rad/s], each held for
            ``steps_per_command`` RK4 steps of ``step`` [s].
        model: packed model vector (``pack_model``).
        force: constant disturbance force [N], ground frame (3,).

    Returns:
        States (n + 1, 17): the initial one, then one after each command.
    """
    n = rotor_commands.shape[0]
    out = np.empty((n + 1, 17))
    out[0] = x
    cur = x.copy()
    cmd = np.empty(4)
    work = np.empty((5, 17))
    for k in range(n):
        clip_rotor_command(rotor_commands[k], model, cmd)
        for _ in range(steps_per_command):
            rk4_step_into(cur, cmd, model, force, step, cur, work)
        out[k + 1] = cur
    return out
