"""Point-mass plant: the double integrator the MPC assumes, plus the disturbance it does not.

``m r'' = m g + F_c + F_d`` (docs/method.md §1, eq. 3.1) with the thrust ``F_c`` applied exactly as
commanded (assumption A2). With a constant disturbance the motion between controller
samples is a parabola, evaluated in closed form (no integration error). A time-varying
disturbance is held constant over each log interval (zero-order hold).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numpy.typing import ArrayLike, NDArray

from waypoint_mpc.errors import ConfigError
from waypoint_mpc.guidance.commands import GRAVITY, ThrustCommand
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
    """

    name = "point-mass"

    def __init__(
        self,
        mass: float,
        disturbance: Disturbance | None = None,
        gravity: float = GRAVITY,
        log_rate: float = 100.0,
        speed_guard: float = 100.0,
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

    @property
    def mass(self) -> float:
        return self._mass

    def initial_state(self, position: ArrayLike, velocity: ArrayLike) -> PointMassState:
        return PointMassState(np.array(position, dtype=float), np.array(velocity, dtype=float))

    def fly(
        self, state: PointMassState, command: ThrustCommand, time: float, duration: float
    ) -> FlightSegment[PointMassState]:
        n = max(1, int(np.ceil(duration * self.log_rate - 1e-9)))
        times = np.linspace(duration / n, duration, n)
        base = command.thrust_vector / self._mass + np.array([0.0, 0.0, -self.gravity])
        if self.disturbance.is_constant:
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
            state=final, times=times, positions=positions, velocities=velocities, status=status
        )
