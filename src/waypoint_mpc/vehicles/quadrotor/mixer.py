"""Control allocation: collective thrust and body torques to rotor speed commands.

The allocation matrix ``A`` (4, 4) maps rotor thrusts ``f_i = k_f w_i^2`` [N] to the wrench
``[T, tau_x, tau_y, tau_z]`` ([N], [N m], body axes) they produce (see ``dynamics.py``):

    T     = sum f_i
    tau_x = sum y_i f_i
    tau_y = -sum x_i f_i
    tau_z = -sum s_i (k_t / k_f) f_i

with ``(x_i, y_i)`` the rotor hub in body axes and ``s_i`` its spin (+1 counter-clockwise).

Saturation policy (each rotor thrust must lie in ``[0, f_max]``, ``f_max = k_f w_max^2``),
in order of priority:

1. the collective thrust ``T``, clipped to ``[0, 4 f_max]``, is always delivered exactly;
2. roll/pitch torques come next: when ``T`` plus the full roll/pitch torque fits, the yaw
   torque is scaled down by the largest factor in [0, 1] that fits (yaw is sacrificed first);
3. when even ``T`` plus roll/pitch does not fit, yaw is dropped entirely and the roll/pitch
   torque vector is scaled down (direction kept) by the largest factor that fits.

Every step is a scaling of a wrench component towards zero, so the realised wrench is
always feasible and, within its priority class, points the way the controller asked. A
final clip to ``[0, f_max]`` only removes rounding residue.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np
from numpy.typing import NDArray

from waypoint_mpc.compilation import compiled
from waypoint_mpc.vehicles.quadrotor.params import QuadrotorParams

FloatArray = NDArray[np.float64]

SATURATION_TOLERANCE = 1e-9
"""Relative margin (of f_max) within which a rotor thrust counts as at a bound."""


def allocation_matrix(params: QuadrotorParams) -> FloatArray:
    """``A`` (4, 4): rotor thrusts [N] to ``[T [N], tau_x, tau_y, tau_z [N m]]``, body axes."""
    pos = params.rotor_positions
    A = np.empty((4, 4))
    A[0] = 1.0
    A[1] = pos[:, 1]
    A[2] = -pos[:, 0]
    A[3] = -params.spin_directions * (params.k_t / params.k_f)
    return A


@compiled
def mix_into(
    thrust: float,
    torque: FloatArray,
    inverse: FloatArray,
    k_f: float,
    f_max: float,
    speeds: FloatArray,
) -> bool:
    """Allocation-free ``mix``: writes the speeds [rad/s] into ``speeds`` (4,), returns the flag."""
    T = min(max(thrust, 0.0), 4.0 * f_max)
    # Per rotor: thrust share, roll/pitch share and yaw share of A^-1 [T, tau].
    ft0 = inverse[0, 0] * T
    ft1 = inverse[1, 0] * T
    ft2 = inverse[2, 0] * T
    ft3 = inverse[3, 0] * T
    fr0 = inverse[0, 1] * torque[0] + inverse[0, 2] * torque[1]
    fr1 = inverse[1, 1] * torque[0] + inverse[1, 2] * torque[1]
    fr2 = inverse[2, 1] * torque[0] + inverse[2, 2] * torque[1]
    fr3 = inverse[3, 1] * torque[0] + inverse[3, 2] * torque[1]
    fy0 = inverse[0, 3] * torque[2]
    fy1 = inverse[1, 3] * torque[2]
    fy2 = inverse[2, 3] * torque[2]
    fy3 = inverse[3, 3] * torque[2]
    b0, b1, b2, b3 = ft0 + fr0, ft1 + fr1, ft2 + fr2, ft3 + fr3
    if 0.0 <= b0 <= f_max and 0.0 <= b1 <= f_max and 0.0 <= b2 <= f_max and 0.0 <= b3 <= f_max:
        # Priorities 1-2 met: scale yaw only (sacrificed first).
        s = _largest_scale(b0, fy0, f_max, 1.0)
        s = _largest_scale(b1, fy1, f_max, s)
        s = _largest_scale(b2, fy2, f_max, s)
        s = _largest_scale(b3, fy3, f_max, s)
        f0, f1, f2, f3 = b0 + s * fy0, b1 + s * fy1, b2 + s * fy2, b3 + s * fy3
    else:
        # Yaw dropped; scale the roll/pitch torque vector on top of the thrust.
        s = _largest_scale(ft0, fr0, f_max, 1.0)
        s = _largest_scale(ft1, fr1, f_max, s)
        s = _largest_scale(ft2, fr2, f_max, s)
        s = _largest_scale(ft3, fr3, f_max, s)
        f0, f1, f2, f3 = ft0 + s * fr0, ft1 + s * fr1, ft2 + s * fr2, ft3 + s * fr3
    tol = SATURATION_TOLERANCE * f_max
    saturated = False
    speeds[0] = _speed(f0, k_f, f_max)
    speeds[1] = _speed(f1, k_f, f_max)
    speeds[2] = _speed(f2, k_f, f_max)
    speeds[3] = _speed(f3, k_f, f_max)
    for f in (f0, f1, f2, f3):
        if f <= tol or f >= f_max - tol:
            saturated = True
    return saturated


@compiled
def _largest_scale(base: float, direction: float, f_max: float, s: float) -> float:
    """Lower ``s`` (>= 0) so that ``0 <= base + s direction <= f_max``, ``base`` feasible."""
    if direction > 0.0:
        s = min(s, (f_max - base) / direction)
    elif direction < 0.0:
        s = min(s, -base / direction)
    return max(s, 0.0)


@compiled
def _speed(f: float, k_f: float, f_max: float) -> float:
    """Rotor speed [rad/s] for thrust ``f`` [N], clipped to [0, f_max] (rounding residue)."""
    return math.sqrt(min(max(f, 0.0), f_max) / k_f)


@compiled
def mix(
    thrust: float, torque: FloatArray, inverse: FloatArray, k_f: float, f_max: float
) -> tuple[FloatArray, bool]:
    """Rotor speed commands [rad/s] (4,) and a saturation flag, by the module's policy.

    Args:
        thrust: requested collective thrust T [N].
        torque: requested body torques (3,) [N m].
        inverse: ``A^-1`` (4, 4), see ``allocation_matrix``.
        k_f: rotor force constant [N/(rad/s)^2].
        f_max: largest rotor thrust ``k_f w_max^2`` [N].

    Returns:
        ``(speeds, saturated)``: ``saturated`` is True when any rotor command sits at 0 or
        w_max (within ``SATURATION_TOLERANCE``), i.e. the rotors have no margin left there.
    """
    speeds = np.empty(4)
    saturated = mix_into(thrust, torque, inverse, k_f, f_max, speeds)
    return speeds, saturated


@dataclass(frozen=True, slots=True, eq=False)
class Mixer:
    """Allocation for one vehicle: the matrix, its inverse, and the saturating mix.

    Attributes:
        params: the vehicle.
        allocation: ``A`` (4, 4), rotor thrusts [N] to ``[T, tau_x, tau_y, tau_z]``.
        inverse: ``A^-1`` (4, 4).
    """

    params: QuadrotorParams
    allocation: FloatArray = field(init=False, repr=False)
    inverse: FloatArray = field(init=False, repr=False)

    def __post_init__(self) -> None:
        A = allocation_matrix(self.params)
        inv = np.linalg.inv(A)
        A.setflags(write=False)
        inv.setflags(write=False)
        object.__setattr__(self, "allocation", A)
        object.__setattr__(self, "inverse", inv)

    def rotor_speeds(self, thrust: float, torque: FloatArray) -> tuple[FloatArray, bool]:
        """Saturating allocation: ``(speeds [rad/s] (4,), saturated)`` (see the module policy)."""
        p = self.params
        return mix(
            float(thrust),
            np.array(torque, dtype=float),
            np.array(self.inverse),
            p.k_f,
            p.max_rotor_thrust,
        )

    def wrench(self, rotor_speeds: FloatArray) -> FloatArray:
        """``[T [N], tau_x, tau_y, tau_z [N m]]`` (4,) produced by rotor speeds [rad/s] (4,)."""
        w = np.asarray(rotor_speeds, dtype=float)
        return np.asarray(self.allocation @ (self.params.k_f * w * w), dtype=float)
