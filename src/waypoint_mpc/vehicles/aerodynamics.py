"""Aerodynamic drag on the relative air velocity (docs/wind.md §5), the readable twin of
the quadrotor's compiled form (``quadrotor/dynamics.py``) and the point mass's model.

With ``v_a = v - w`` the air velocity relative to the vehicle's motion (ground frame) and
``v_b = R^T v_a`` in body axes (``R`` body to ground)::

    F_body  = -R diag(c) (|v_b| v_b)                     (parasitic drag, per body axis)
    F_rotor = -k_r T R [v_b,x, v_b,y, 0]                 (rotor drag: thrust x in-plane airspeed)

``c`` [N/(m/s)^2] per body axis, ``k_r`` [s/m] the rotor-drag force per newton of thrust
per m/s of in-plane airspeed (Faessler et al. 2018's linear rotor drag, written per unit
thrust as RotorPy's per-rotor ``k_d w_i`` sums at hover). On the point mass the body axes
are the ground axes (``R = I``) and the rotor plane is the one normal to the thrust vector.

Defaults (:meth:`DragCoefficients.published`): RotorPy's AscTec Hummingbird, ``c = (0.005,
0.005, 0.01)`` N/(m/s)^2, and ``k_r = 4 k_d w_hover / (m g) = 0.045 s/m`` from its
``k_d = 1.19e-4`` kg/rad at its hover speed (469 rad/s, 0.5 kg).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np
from numpy.typing import NDArray

from waypoint_mpc.atmosphere.field import (
    AIR_CONSTANTS_SIZE,
    AIR_STATE_SIZE,
    NO_GUSTS,
    NO_NORMALS,
    WindField,
    WindStream,
)
from waypoint_mpc.errors import ConfigError

FloatArray = NDArray[np.float64]

PUBLISHED_BODY_DRAG = (0.005, 0.005, 0.01)
"""[N/(m/s)^2] RotorPy's Hummingbird ``c_Dx, c_Dy, c_Dz``."""
PUBLISHED_ROTOR_DRAG = 0.045
"""[s/m] RotorPy's Hummingbird ``4 k_d w_hover / (m g)``, 4 x 1.19e-4 x 469 / 4.905."""


@dataclass(frozen=True, slots=True, eq=False)
class DragCoefficients:
    """Body drag ``body`` [N/(m/s)^2] (3,) per body axis and rotor drag ``rotor`` [s/m]."""

    body: FloatArray = field(default_factory=lambda: np.zeros(3))
    rotor: float = 0.0

    def __post_init__(self) -> None:
        b = np.array(self.body, dtype=float)
        if b.shape != (3,) or not np.all(np.isfinite(b)) or np.any(b < 0.0):
            raise ConfigError(
                "vehicle.body_drag", self.body, "must be 3 finite numbers >= 0 [N/(m/s)^2]"
            )
        if not (math.isfinite(self.rotor) and self.rotor >= 0.0):
            raise ConfigError(
                "vehicle.rotor_drag", self.rotor, "must be a finite number >= 0 [s/m]"
            )
        b.setflags(write=False)
        object.__setattr__(self, "body", b)

    @classmethod
    def published(cls) -> DragCoefficients:
        """The documented defaults (module docstring)."""
        return cls(np.array(PUBLISHED_BODY_DRAG), PUBLISHED_ROTOR_DRAG)

    @property
    def packed(self) -> FloatArray:
        """``[c_x, c_y, c_z, k_r]`` (4,), the compiled loop's form."""
        return np.array([*self.body, self.rotor])


def aerodynamic_force(
    air_velocity: FloatArray, rotation: FloatArray, thrust: float, drag: DragCoefficients
) -> FloatArray:
    """``F_body + F_rotor`` [N] (3,), ground frame, for the relative air velocity
    ``air_velocity = v - w`` [m/s] (3,), body-to-ground ``rotation`` (3, 3) and collective
    ``thrust`` [N] along body z (module docstring)."""
    vb = rotation.T @ np.asarray(air_velocity, dtype=float)
    fb = -drag.body * np.linalg.norm(vb) * vb
    fb[:2] -= drag.rotor * thrust * vb[:2]
    return np.asarray(rotation @ fb)


def rotations(quaternions: FloatArray) -> FloatArray:
    """Body-to-ground matrices (n, 3, 3) of unit quaternions ``[x, y, z, w]`` (n, 4)."""
    x, y, z, w = (quaternions[:, i] for i in range(4))
    return np.stack(
        [
            np.stack([1 - 2 * (y * y + z * z), 2 * (x * y - z * w), 2 * (x * z + y * w)], -1),
            np.stack([2 * (x * y + z * w), 1 - 2 * (x * x + z * z), 2 * (y * z - x * w)], -1),
            np.stack([2 * (x * z - y * w), 2 * (y * z + x * w), 1 - 2 * (x * x + y * y)], -1),
        ],
        -2,
    )


def aerodynamic_forces(
    air_velocities: FloatArray, quaternions: FloatArray, thrusts: FloatArray, drag: DragCoefficients
) -> FloatArray:
    """:func:`aerodynamic_force` of many states at once: (n, 3) air velocities [m/s],
    (n, 4) attitudes ``[x, y, z, w]``, (n,) thrusts [N]; returns (n, 3) [N]."""
    R = rotations(np.asarray(quaternions, dtype=float))
    vb = np.einsum("nji,nj->ni", R, air_velocities)
    fb = -drag.body[None, :] * np.linalg.norm(vb, axis=1)[:, None] * vb
    fb[:, :2] -= drag.rotor * np.asarray(thrusts)[:, None] * vb[:, :2]
    return np.asarray(np.einsum("nij,nj->ni", R, fb))


def point_mass_drag(
    air_velocity: FloatArray, thrust_vector: FloatArray, drag: DragCoefficients
) -> FloatArray:
    """The point mass's drag [N] (3,): body drag in ground axes, rotor drag in the plane
    normal to ``thrust_vector`` [N] (3,)."""
    va = np.asarray(air_velocity, dtype=float)
    force = -drag.body * np.linalg.norm(va) * va
    thrust = float(np.linalg.norm(thrust_vector))
    if thrust > 0.0 and drag.rotor > 0.0:
        axis = thrust_vector / thrust
        force -= drag.rotor * thrust * (va - float(va @ axis) * axis)
    return np.asarray(force)


class AirSupply:
    """The air a plant flies through in one run: a wind field's realisation, restarted
    when the plant makes its initial state, advanced by each ``fly`` in time order.

    Without a wind field the air is still (zero wind) and only the drag acts."""

    __slots__ = ("_still", "_stream", "drag", "packed", "wind")

    def __init__(self, wind: WindField | None, drag: DragCoefficients) -> None:
        self.wind = wind
        self.drag = drag
        self.packed = drag.packed
        self._stream: WindStream | None = None
        # Still air's inputs for the compiled flight call: no turbulence, no gusts, zero mean.
        self._still = (
            np.zeros(AIR_STATE_SIZE),
            np.zeros(AIR_CONSTANTS_SIZE),
            np.zeros(3),
            NO_NORMALS,
            NO_GUSTS,
        )
        self.restart()

    def restart(self) -> None:
        """Start the realisation again from time 0 (same seed: the same wind)."""
        self._stream = None if self.wind is None else self.wind.stream()

    def sample(
        self, time: float, period: float, n: int, position: FloatArray, velocity: FloatArray
    ) -> FloatArray:
        """The wind [m/s] (n, 3) for the next ``n`` periods (``WindStream.sample``)."""
        if self._stream is None:
            return np.zeros((n, 3))
        return self._stream.sample(time, period, n, position, velocity)

    def inputs(
        self, time: float, period: float, n: int, height: float
    ) -> tuple[FloatArray, FloatArray, FloatArray, FloatArray, FloatArray]:
        """``(state, constants, mean, normals, gusts)`` for ``atmosphere.field.wind_into``
        over the next ``n`` periods from ``time`` [s] at ``height`` [m], for a compiled
        flight call that realises the wind itself (``WindStream.inputs``); ``state`` is
        advanced in place by that call."""
        stream = self._stream
        if stream is None:
            return self._still
        mean, normals, gusts = stream.inputs(time, period, n, height)
        return stream.state, stream.constants, mean, normals, gusts
