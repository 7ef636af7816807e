"""Inner attitude loop: geometric SO(3) controller (Lee, Leok & McClamroch, CDC 2010).

From a :class:`~waypoint_mpc.guidance.commands.ThrustCommand` (thrust magnitude, attitude matrix
``D`` including the heading, docs/method.md §7) to body torques [N m]. With ``R`` the body-to-ground
rotation of the vehicle and ``R_d = D^T`` the desired one (``dynamics.py`` conventions):

    e_R   = vee(R_d^T R - R^T R_d) / 2          attitude error, body axes
    e_w   = omega                               rate error (the held command has omega_d = 0)
    tau   = J (-k_R e_R - k_w e_w) + omega x J omega

The gains act on angular acceleration ([1/s^2], [1/s]), so one design serves all three
axes. Linearised about hover, each axis is ``theta'' = tau/J`` behind the motor lag (the
rotor thrusts follow their commands with the first-order lag ``tau_m``), giving the
closed loop

    theta / theta_d = k_R / (tau_m s^3 + s^2 + k_w s + k_R).

:meth:`AttitudeGains.from_response` places its poles at ``s = -p`` and
``s^2 + 2 zeta w_n s + w_n^2`` (``p = 1/tau_m - 2 zeta w_n``, fixed by the motor lag):
``k_w = tau_m (2 zeta w_n p + w_n^2)``, ``k_R = tau_m p w_n^2``. The default
``w_n = 25 rad/s``, ``zeta = 0.8`` on Table V (``tau_m = 0.01 s``) gives ``p = 60 rad/s``,
``k_R = 375 1/s^2``, ``k_w = 30.25 1/s`` (torque gains ``J k_R = 7.5 / 7.5 / 11.25 N m/rad``);
the linear step response overshoots 1.3 % and settles to 2 % in 0.17 s (under two MPC
periods of 0.1 s), while a 10 deg tilt error asks for 1.3 N m, just inside the 1.39 N m
roll torque the rotors have at hover thrust. The nonlinear plant matches this closely
(tests/test_quadrotor_attitude_control.py: 10 deg step, 1.2 % and 0.170 s).

Thrust: the commanded magnitude is applied as is, not projected on the current body z
axis, so that the vehicle delivers what the MPC assumes it does (docs/method.md §2, A2); the
attitude loop is fast enough that ``cos`` of the tilt error stays near 1.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np
from numpy.typing import NDArray

from waypoint_mpc.compilation import compiled, inlined
from waypoint_mpc.errors import ConfigError
from waypoint_mpc.guidance.commands import ThrustCommand
from waypoint_mpc.vehicles.quadrotor.dynamics import pack_model
from waypoint_mpc.vehicles.quadrotor.params import QuadrotorParams

FloatArray = NDArray[np.float64]

DEFAULT_NATURAL_FREQUENCY = 25.0
"""Natural frequency w_n of the dominant attitude poles [rad/s]."""
DEFAULT_DAMPING = 0.8
"""Damping ratio zeta of the dominant attitude poles."""


def _gain_vector(name: str, value: object) -> FloatArray:
    try:
        g = np.array(value, dtype=float)
    except (TypeError, ValueError):
        raise ConfigError(name, value, "must be a number or 3 numbers > 0") from None
    if g.ndim == 0:
        g = np.full(3, float(g))
    if g.shape != (3,) or not np.all(np.isfinite(g)) or np.any(g <= 0.0):
        raise ConfigError(name, value, "must be a number or 3 finite numbers > 0 (x, y, z)")
    g.setflags(write=False)
    return g


@dataclass(frozen=True, slots=True, eq=False)
class AttitudeGains:
    """Gains of the geometric attitude law, per body axis, as angular accelerations.

    Attributes:
        attitude: ``k_R`` [1/s^2], (3,) (a scalar is broadcast).
        rate: ``k_w`` [1/s], (3,) (a scalar is broadcast).
    """

    attitude: FloatArray
    rate: FloatArray

    def __post_init__(self) -> None:
        object.__setattr__(self, "attitude", _gain_vector("attitude_gains.attitude", self.attitude))
        object.__setattr__(self, "rate", _gain_vector("attitude_gains.rate", self.rate))

    def __eq__(self, other: object) -> bool:
        """Value equality (the generated one would compare arrays element-wise)."""
        if not isinstance(other, AttitudeGains):
            return NotImplemented
        return bool(
            np.array_equal(self.attitude, other.attitude) and np.array_equal(self.rate, other.rate)
        )

    def __hash__(self) -> int:
        return hash((self.attitude.tobytes(), self.rate.tobytes()))

    @classmethod
    def from_response(
        cls,
        motor_time_constant: float,
        natural_frequency: float = DEFAULT_NATURAL_FREQUENCY,
        damping: float = DEFAULT_DAMPING,
    ) -> AttitudeGains:
        """Gains that place the linearised poles (module docstring) for a given motor lag [s].

        Raises:
            ConfigError: when ``2 zeta w_n >= 1/tau_m``: the motor lag leaves no room for
                the requested poles.
        """
        tau = float(motor_time_constant)
        wn = float(natural_frequency)
        zeta = float(damping)
        if not (math.isfinite(wn) and wn > 0.0):
            raise ConfigError(
                "attitude.natural_frequency", natural_frequency, "must be > 0 [rad/s]"
            )
        if not (math.isfinite(zeta) and zeta > 0.0):
            raise ConfigError("attitude.damping", damping, "must be > 0")
        p = 1.0 / tau - 2.0 * zeta * wn
        if p <= 0.0:
            raise ConfigError(
                "attitude.natural_frequency",
                natural_frequency,
                f"2 zeta w_n = {2 * zeta * wn:.4g} rad/s must stay below 1/tau_m = "
                f"{1 / tau:.4g} rad/s (the motor pole); lower w_n or zeta",
            )
        return cls(
            attitude=np.full(3, tau * p * wn**2),
            rate=np.full(3, tau * (2.0 * zeta * wn * p + wn**2)),
        )

    @property
    def packed(self) -> FloatArray:
        """``[k_R (3), k_w (3)]`` (6,), the layout the compiled law reads."""
        return np.concatenate([self.attitude, self.rate])


# Inlined into the flight loops (every inner period), as dynamics.state_derivative_into.
@inlined
def attitude_torque_into(
    x: FloatArray,
    attitude_command: FloatArray,
    gains: FloatArray,
    model: FloatArray,
    torque: FloatArray,
) -> None:
    """Allocation-free ``attitude_torque``: writes the torques [N m] into ``torque`` (3,)."""
    qx, qy, qz, qw = x[6], x[7], x[8], x[9]
    # R(q), body to ground (dynamics.rotation_matrix), as scalars.
    R00 = 1.0 - 2.0 * (qy * qy + qz * qz)
    R01 = 2.0 * (qx * qy - qz * qw)
    R02 = 2.0 * (qx * qz + qy * qw)
    R10 = 2.0 * (qx * qy + qz * qw)
    R11 = 1.0 - 2.0 * (qx * qx + qz * qz)
    R12 = 2.0 * (qy * qz - qx * qw)
    R20 = 2.0 * (qx * qz - qy * qw)
    R21 = 2.0 * (qy * qz + qx * qw)
    R22 = 1.0 - 2.0 * (qx * qx + qy * qy)
    D = attitude_command
    # R_d^T R - R^T R_d = M - M^T with M = D R; only M's off-diagonal entries are needed.
    M01 = D[0, 0] * R01 + D[0, 1] * R11 + D[0, 2] * R21
    M02 = D[0, 0] * R02 + D[0, 1] * R12 + D[0, 2] * R22
    M10 = D[1, 0] * R00 + D[1, 1] * R10 + D[1, 2] * R20
    M12 = D[1, 0] * R02 + D[1, 1] * R12 + D[1, 2] * R22
    M20 = D[2, 0] * R00 + D[2, 1] * R10 + D[2, 2] * R20
    M21 = D[2, 0] * R01 + D[2, 1] * R11 + D[2, 2] * R21
    e0 = 0.5 * (M21 - M12)
    e1 = 0.5 * (M02 - M20)
    e2 = 0.5 * (M10 - M01)
    p, q, r = x[10], x[11], x[12]
    a0 = -gains[0] * e0 - gains[3] * p
    a1 = -gains[1] * e1 - gains[4] * q
    a2 = -gains[2] * e2 - gains[5] * r
    J = model[6:15]  # J, row-major (dynamics.pack_model)
    hx = J[0] * p + J[1] * q + J[2] * r
    hy = J[3] * p + J[4] * q + J[5] * r
    hz = J[6] * p + J[7] * q + J[8] * r
    # J a + omega x (J omega)
    torque[0] = J[0] * a0 + J[1] * a1 + J[2] * a2 + (q * hz - r * hy)
    torque[1] = J[3] * a0 + J[4] * a1 + J[5] * a2 + (r * hx - p * hz)
    torque[2] = J[6] * a0 + J[7] * a1 + J[8] * a2 + (p * hy - q * hx)


@compiled
def attitude_torque(
    x: FloatArray, attitude_command: FloatArray, gains: FloatArray, model: FloatArray
) -> FloatArray:
    """Body torques [N m] (3,) of the geometric law at state ``x`` (17,).

    Args:
        x: quadrotor state vector (``dynamics.py`` layout).
        attitude_command: desired ``D`` (3, 3), ground-to-body (``R_d = D^T``).
        gains: ``[k_R (3), k_w (3)]``.
        model: packed model vector (``dynamics.pack_model``), for the inertia.
    """
    torque = np.empty(3)
    attitude_torque_into(x, attitude_command, gains, model, torque)
    return torque


@dataclass(frozen=True, slots=True, eq=False)
class AttitudeController:
    """The geometric attitude law for one vehicle (Python entry point; the plant inlines it).

    Attributes:
        params: the vehicle (its inertia scales the gains).
        gains: defaults to ``AttitudeGains.from_response(params.motor_time_constant)``.
    """

    params: QuadrotorParams
    gains: AttitudeGains | None = None
    _model: FloatArray = field(init=False, repr=False, compare=False)

    def __post_init__(self) -> None:
        if self.gains is None:
            object.__setattr__(
                self, "gains", AttitudeGains.from_response(self.params.motor_time_constant)
            )
        object.__setattr__(self, "_model", pack_model(self.params))

    @property
    def resolved_gains(self) -> AttitudeGains:
        """The gains in use (the default design when none were given)."""
        assert self.gains is not None  # set in __post_init__
        return self.gains

    def torque(self, state_vector: FloatArray, command: ThrustCommand) -> FloatArray:
        """Body torques [N m] (3,) for ``state_vector`` (17,) and the command's attitude ``D``."""
        return np.asarray(
            attitude_torque(
                np.array(state_vector, dtype=float),
                np.array(command.attitude, dtype=float),
                self.resolved_gains.packed,
                self._model,
            ),
            dtype=float,
        )
