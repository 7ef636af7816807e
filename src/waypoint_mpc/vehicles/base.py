"""What every plant offers the simulator.

A plant advances its own state under a held :class:`~waypoint_mpc.guidance.commands.ThrustCommand`
for one controller period and returns a :class:`FlightSegment`: the final state and the
path flown in between, densely enough for collision checks along the path.
"""

from __future__ import annotations

import enum
from dataclasses import dataclass, field
from typing import Generic, Protocol, TypeVar

import numpy as np
from numpy.typing import NDArray

from waypoint_mpc.guidance.commands import ThrustCommand

FloatArray = NDArray[np.float64]


class PlantStatus(enum.Enum):
    """Health of a plant after a segment; anything but OK stops the simulation."""

    OK = "ok"
    NON_FINITE = "non-finite state"
    OVER_SPEED = "speed beyond the plant's guard"
    OVER_SPIN = "body rate beyond the plant's guard"

    @property
    def message(self) -> str:
        return {
            PlantStatus.OK: "plant healthy",
            PlantStatus.NON_FINITE: "the plant state became NaN or infinite",
            PlantStatus.OVER_SPEED: "the vehicle exceeded the plant's speed guard",
            PlantStatus.OVER_SPIN: "the vehicle exceeded the plant's body-rate guard",
        }[self]


class VehicleState(Protocol):
    """Every plant state exposes ground-frame position [m] and velocity [m/s], shape (3,)."""

    @property
    def position(self) -> FloatArray: ...

    @property
    def velocity(self) -> FloatArray: ...


StateT = TypeVar("StateT", bound=VehicleState)


@dataclass(frozen=True, slots=True)
class FlightSegment(Generic[StateT]):
    """The plant's flight over one held command.

    Attributes:
        state: state at the end of the segment.
        times: instants after the segment start [s], shape (n,), increasing, last = duration.
        positions: positions at those instants [m], shape (n, 3).
        velocities: velocities at those instants [m/s], shape (n, 3).
        channels: plant-specific extra series, each shape (n,) or (n, k), e.g. ``tilt``
            [rad] or ``rotor_speeds`` [rad/s] for a quadrotor.
        status: plant health at the end of the segment.
    """

    state: StateT
    times: FloatArray
    positions: FloatArray
    velocities: FloatArray
    channels: dict[str, FloatArray] = field(default_factory=dict)
    status: PlantStatus = PlantStatus.OK


class Plant(Protocol[StateT]):
    """A simulated vehicle. Pure: ``fly`` never mutates ``state``."""

    @property
    def name(self) -> str:
        """Short label of the plant kind (``point-mass``, ``quadrotor``)."""
        ...

    @property
    def mass(self) -> float:
        """Vehicle mass [kg]."""
        ...

    def initial_state(self, position: FloatArray, velocity: FloatArray) -> StateT:
        """State at rest-like initial conditions: given position [m] and velocity [m/s]."""
        ...

    def fly(
        self, state: StateT, command: ThrustCommand, time: float, duration: float
    ) -> FlightSegment[StateT]:
        """Fly from ``state`` at absolute ``time`` [s] for ``duration`` [s] holding ``command``."""
        ...
