"""Point-mass plant: the double integrator the MPC assumes, plus the disturbance it does not.

``m r'' = m g + F_c + F_d`` (docs/method.md §1, eq. 3.1) with the thrust ``F_c`` applied exactly as
commanded (assumption A2). With a constant disturbance the motion between controller
samples is a parabola, evaluated in closed form (no integration error). A time-varying
disturbance is held constant over each log interval (zero-order hold).

With wind or drag (docs/wind.md §5) the force depends on the velocity, so the motion is no
longer a parabola: classical RK4 at the log interval (10 ms by default; the slowest drag
time constant ``m / (k_r T)`` is about 2 s, so RK4's error is far below 1e-9 m per step),
the wind sampled once per interval and held over it.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numpy.typing import ArrayLike, NDArray

from waypoint_mpc.atmosphere.field import WindField
from waypoint_mpc.compilation import compiled
from waypoint_mpc.errors import ConfigError
from waypoint_mpc.guidance.commands import GRAVITY, ThrustCommand
from waypoint_mpc.vehicles.aerodynamics import AirSupply, DragCoefficients
from waypoint_mpc.vehicles.base import FlightSegment, PlantStatus
from waypoint_mpc.vehicles.disturbances import ConstantForce, Disturbance

FloatArray = NDArray[np.float64]


@dataclass(frozen=True, slots=True, eq=False)
class PointMassState:
    """Position [m] and velocity [m/s] in the ground frame, each (3,)."""

    position: FloatArray
    velocity: FloatArray


class PointMassPlant:
    """A point mass under thrust, gravity and a disturbance force.

    Args:
        mass: [kg] > 0.
        disturbance: disturbance force field (default: none).
        gravity: [m/s^2].
        log_rate: samples per second of the path returned by :meth:`fly` [Hz].
        speed_guard: speed [m/s] beyond which the run is stopped as diverged.
        wind: the air (docs/wind.md); with ``drag`` ``None`` too: still air, no drag (the
            closed form). Restarted by :meth:`initial_state`, advanced by each :meth:`fly`.
        drag: drag coefficients (``None``: the published defaults when ``wind`` is given).
    """

    name = "point-mass"

    def __init__(
        self,
        mass: float,
        disturbance: Disturbance | None = None,
        gravity: float = GRAVITY,
        log_rate: float = 100.0,
        speed_guard: float = 100.0,
        wind: WindField | None = None,
        drag: DragCoefficients | None = None,
    ) -> None:
        if not (np.isfinite(mass) and mass > 0.0):
            raise ConfigError("vehicle.mass", mass, "must be a finite number > 0 [kg]")
        if not (np.isfinite(log_rate) and log_rate > 0.0):
            raise ConfigError("simulation.log_rate", log_rate, "must be a finite number > 0 [Hz]")
        self._mass = float(mass)
        self.disturbance: Disturbance = disturbance if disturbance is not None else ConstantForce()
        self.gravity = float(gravity)
        self.log_rate = float(log_rate)
        self.speed_guard = float(speed_guard)
        self.wind = wind
        self._air = (
            AirSupply(wind, drag if drag is not None else DragCoefficients.published())
            if wind is not None or drag is not None
            else None
        )

    @property
    def mass(self) -> float:
        return self._mass

    def initial_state(self, position: ArrayLike, velocity: ArrayLike) -> PointMassState:
        if self._air is not None:
            self._air.restart()
        return PointMassState(np.array(position, dtype=float), np.array(velocity, dtype=float))

    def fly(
        self, state: PointMassState, command: ThrustCommand, time: float, duration: float
    ) -> FlightSegment[PointMassState]:
        n = max(1, int(np.ceil(duration * self.log_rate - 1e-9)))
        times = np.linspace(duration / n, duration, n)
        base = command.thrust_vector / self._mass + np.array([0.0, 0.0, -self.gravity])
        channels: dict[str, FloatArray] = {}
        if self._air is not None:
            positions, velocities, channels = self._fly_air(state, command, time, times, base)
        elif self.disturbance.is_constant:
            a = base + self.disturbance.force(time, state.position) / self._mass
            positions = (
                state.position + np.outer(times, state.velocity) + 0.5 * np.outer(times**2, a)
            )
            velocities = state.velocity + np.outer(times, a)
        else:
            positions = np.empty((n, 3))
            velocities = np.empty((n, 3))
            p, v, t_prev = state.position, state.velocity, 0.0
            for i, t in enumerate(times):
                h = t - t_prev
                a = base + self.disturbance.force(time + t_prev, p) / self._mass
                p = p + v * h + 0.5 * a * h * h
                v = v + a * h
                positions[i], velocities[i], t_prev = p, v, t
        final = PointMassState(positions[-1].copy(), velocities[-1].copy())
        status = PlantStatus.OK
        if not (np.all(np.isfinite(positions)) and np.all(np.isfinite(velocities))):
            status = PlantStatus.NON_FINITE
        elif float(np.max(np.linalg.norm(velocities, axis=1))) > self.speed_guard:
            status = PlantStatus.OVER_SPEED
        return FlightSegment(
            state=final,
            times=times,
            positions=positions,
            velocities=velocities,
            channels=channels,
            status=status,
        )

    def _fly_air(
        self,
        state: PointMassState,
        command: ThrustCommand,
        time: float,
        times: FloatArray,
        base: FloatArray,
    ) -> tuple[FloatArray, FloatArray, dict[str, FloatArray]]:
        """RK4 with drag in the wind, one step a log interval (module docstring): one
        compiled call for a constant disturbance, one a step otherwise."""
        assert self._air is not None
        n = len(times)
        h = float(times[0])
        wind = self._air.sample(time, h, n, state.position, state.velocity)
        drag = self._air.packed
        thrust = np.asarray(command.thrust_vector, dtype=float)
        positions = np.empty((n, 3))
        velocities = np.empty((n, 3))
        forces = np.empty((n, 3))
        p, v = state.position.copy(), state.velocity.copy()
        if self.disturbance.is_constant:
            acceleration = base + self.disturbance.force(time, p) / self._mass
            _fly_drag(
                p, v, acceleration, wind, drag, thrust, self._mass, h, positions, velocities, forces
            )
        else:
            for i in range(n):
                t0 = time + (float(times[i - 1]) if i else 0.0)
                acceleration = base + self.disturbance.force(t0, p) / self._mass
                k = slice(i, i + 1)
                _fly_drag(
                    p,
                    v,
                    acceleration,
                    wind[k],
                    drag,
                    thrust,
                    self._mass,
                    h,
                    positions[k],
                    velocities[k],
                    forces[k],
                )
        return positions, velocities, {"wind": wind, "aero_force": forces}


@compiled
def _fly_drag(
    p: FloatArray,
    v: FloatArray,
    acceleration: FloatArray,
    wind: FloatArray,
    drag: FloatArray,
    thrust: FloatArray,
    mass: float,
    h: float,
    positions: FloatArray,
    velocities: FloatArray,
    forces: FloatArray,
) -> None:
    """``n = len(wind)`` RK4 steps of ``h`` [s] from ``p``, ``v`` (updated in place) under
    ``acceleration`` [m/s^2] (thrust, gravity, disturbance) plus drag in ``wind[i]``;
    writes the states after each step and the drag [N] there. (Eleven arguments: the
    state, the step's inputs and the three outputs, all arrays the caller owns.)"""
    a = np.empty(3)
    work = np.empty((9, 3))  # the RK4 steps' scratch, allocated once for the segment
    for i in range(wind.shape[0]):
        _rk4_drag_step(p, v, acceleration, wind[i], drag, thrust, mass, h, work)
        _drag_acceleration(v, wind[i], drag, thrust, mass, a)
        for j in range(3):
            positions[i, j] = p[j]
            velocities[i, j] = v[j]
            forces[i, j] = mass * a[j]


@compiled
def _drag_acceleration(
    v: FloatArray,
    wind: FloatArray,
    drag: FloatArray,
    thrust: FloatArray,
    mass: float,
    out: FloatArray,
) -> None:
    """The point mass's drag (``aerodynamics.point_mass_drag``) over ``mass``, into ``out``."""
    a0 = v[0] - wind[0]
    a1 = v[1] - wind[1]
    a2 = v[2] - wind[2]
    speed = np.sqrt(a0 * a0 + a1 * a1 + a2 * a2)
    t = np.sqrt(thrust[0] ** 2 + thrust[1] ** 2 + thrust[2] ** 2)
    along = 0.0
    if t > 0.0:
        along = (a0 * thrust[0] + a1 * thrust[1] + a2 * thrust[2]) / t
    air = (a0, a1, a2)
    for i in range(3):
        axis = thrust[i] / t if t > 0.0 else 0.0
        out[i] = (-drag[i] * speed * air[i] - drag[3] * t * (air[i] - along * axis)) / mass


@compiled
def _rk4_drag_step(
    p: FloatArray,
    v: FloatArray,
    acceleration: FloatArray,
    wind: FloatArray,
    drag: FloatArray,
    thrust: FloatArray,
    mass: float,
    h: float,
    work: FloatArray,
) -> None:
    """One RK4 step of ``p' = v, v' = acceleration + drag(v) / m`` in place; ``work`` is
    scratch (9, 3) (the stages' accelerations, their velocities, the stage state)."""
    k = work[0:4]
    vs = work[4:8]
    tmp = work[8]
    for i in range(3):
        tmp[i] = v[i]
    for stage in range(4):
        _drag_acceleration(tmp, wind, drag, thrust, mass, k[stage])
        for i in range(3):
            k[stage, i] += acceleration[i]
            vs[stage, i] = tmp[i]
        if stage < 3:
            step = 0.5 * h if stage < 2 else h
            for i in range(3):
                tmp[i] = v[i] + step * k[stage, i]
    for i in range(3):
        p[i] += h / 6.0 * (vs[0, i] + 2.0 * vs[1, i] + 2.0 * vs[2, i] + vs[3, i])
        v[i] += h / 6.0 * (k[0, i] + 2.0 * k[1, i] + 2.0 * k[2, i] + k[3, i])
