"""The interface between guidance and vehicle: what the position controller commands.

This module is the only thing the controller and the plants share, so that the prediction
model (what the MPC believes) and the plants (what the simulator flies) never import each
other. Ground frame throughout: x, y horizontal, z up; SI units.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

FloatArray = NDArray[np.float64]


@dataclass(frozen=True, slots=True)
class ThrustCommand:
    """Thrust and attitude command of docs/method.md §7, as sent to a vehicle.

    Attributes:
        acceleration: commanded acceleration ``u_k = F/m + g`` [m/s^2], shape (3,), ground
            frame, gravity included (so hover is ``[0, 0, 0]``).
        thrust_vector: resultant rotor thrust ``F_k = m u_k - m g`` [N], shape (3,), ground frame.
        thrust: its magnitude ``||F_k||`` [N].
        tilt: angle between the body z axis and the vertical, ``arccos(n_k . e3)`` [rad].
        tilt_axis: unit Euler axis ``e3 x n_k`` (normalised) of the tilt, shape (3,).
        heading: heading command ``psi`` [rad], rotation about the vertical.
        attitude: attitude matrix ``D = D3(psi) D_a(phi)`` (3, 3), ground-to-body components
            (``v_B = D v_G``, Shuster's passive convention); its third row ``D' e3`` equals
            the thrust direction ``n_k``.
    """

    acceleration: FloatArray
    thrust_vector: FloatArray
    thrust: float
    tilt: float
    tilt_axis: FloatArray
    heading: float
    attitude: FloatArray

    @property
    def thrust_direction(self) -> FloatArray:
        """Unit thrust direction ``n_k`` (body z axis in ground components), shape (3,)."""
        return self.attitude[2]


GRAVITY = 9.81
"""Standard gravity used by the study [m/s^2] (SCENARIOS.md Table V)."""


def heading_rotation(heading: float) -> FloatArray:
    """``D3(psi)``: passive rotation by ``heading`` [rad] about the third axis, (3, 3)."""
    c, s = math.cos(heading), math.sin(heading)
    return np.array([[c, s, 0.0], [-s, c, 0.0], [0.0, 0.0, 1.0]])


def axis_angle_attitude(axis: FloatArray, angle: float) -> FloatArray:
    """Euler axis/angle attitude matrix ``D_a(phi)`` (passive), (3, 3).

    ``D = cos(phi) I + (1 - cos(phi)) a a' - sin(phi) [a x]`` for a unit axis ``a``.
    """
    x, y, z = (float(v) for v in axis)
    c, s = math.cos(angle), math.sin(angle)
    k = 1.0 - c
    return np.array(
        [
            [c + k * x * x, k * x * y + s * z, k * x * z - s * y],
            [k * y * x - s * z, c + k * y * y, k * y * z + s * x],
            [k * z * x + s * y, k * z * y - s * x, c + k * z * z],
        ]
    )


def command_from_acceleration(
    acceleration: FloatArray, mass: float, heading: float = 0.0, gravity: float = GRAVITY
) -> ThrustCommand:
    """Turn a commanded acceleration into thrust and attitude commands (docs/method.md §7).

    Args:
        acceleration: ``u_k`` [m/s^2], shape (3,), gravity included (hover is zero).
        mass: vehicle mass [kg].
        heading: heading command ``psi`` [rad].
        gravity: magnitude of gravity [m/s^2].

    A zero thrust vector has no direction; the command then keeps the body z axis vertical
    (the thrust bounds of the controller keep F_z >= F_min_z > 0, so this only happens
    for hand-made inputs). Scalar arithmetic on purpose: this runs every controller step.
    """
    u = np.array(acceleration, dtype=float)
    fx, fy, fz = mass * float(u[0]), mass * float(u[1]), mass * (float(u[2]) + gravity)
    thrust = math.sqrt(fx * fx + fy * fy + fz * fz)
    if thrust > 0.0:
        nx, ny, nz = fx / thrust, fy / thrust, fz / thrust
    else:
        nx, ny, nz = 0.0, 0.0, 1.0
    tilt = math.acos(min(1.0, max(-1.0, nz)))
    horizontal = math.hypot(nx, ny)  # |e3 x n| = sin(tilt)
    # Any horizontal axis serves when the thrust is vertical (docs/method.md §7); x by convention.
    ax, ay = (-ny / horizontal, nx / horizontal) if horizontal > 1e-12 else (1.0, 0.0)
    # D_a(phi) of axis_angle_attitude with a = [ax, ay, 0], cos(phi) = nz, sin(phi) = horizontal,
    # then D = D3(psi) D_a: written out because this runs every controller step.
    c, s, k = nz, horizontal, 1.0 - nz
    r0 = (c + k * ax * ax, k * ax * ay, -s * ay)
    r1 = (k * ax * ay, c + k * ay * ay, s * ax)
    cp, sp = math.cos(heading), math.sin(heading)
    attitude = np.array(
        [
            [cp * r0[0] + sp * r1[0], cp * r0[1] + sp * r1[1], cp * r0[2] + sp * r1[2]],
            [cp * r1[0] - sp * r0[0], cp * r1[1] - sp * r0[1], cp * r1[2] - sp * r0[2]],
            [s * ay, -s * ax, c],
        ]
    )
    axis = np.array([ax, ay, 0.0])
    return ThrustCommand(
        acceleration=u,
        thrust_vector=np.array([fx, fy, fz]),
        thrust=thrust,
        tilt=tilt,
        tilt_axis=axis,
        heading=float(heading),
        attitude=attitude,
    )
