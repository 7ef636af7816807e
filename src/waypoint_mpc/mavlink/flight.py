"""The paced closed loop: :func:`waypoint_mpc.simulation.simulate` itself, against the
wall clock.

A served flight is ``simulate`` of the flight's scenario, with two thin wrappers: the
plant's ``fly`` publishes each period's end state and then waits until the wall clock
reaches that instant (simulated time / speed-up), and the controller's ``step`` reports
each step's diagnostics (the waypoints reached). The arithmetic is ``simulate``'s, so a
served mission flies exactly as ``waypoint-mpc run`` flies the same mission (docs/mavlink.md,
"Pacing"). A flight is interrupted between two periods (a new mission, hold, return);
the next one starts from the plant's state as it was, attitude and rotor speeds
included. Between flights the vehicle hovers at rest where it is (the clock runs on).
"""

from __future__ import annotations

import threading
import time
from collections.abc import Callable
from dataclasses import dataclass, field
from typing import Any, cast

import numpy as np
from numpy.typing import NDArray
from scipy.spatial.transform import Rotation

from waypoint_mpc.errors import WaypointMPCError
from waypoint_mpc.guidance.commands import command_from_acceleration
from waypoint_mpc.guidance.controller import ControlOutput, GuidanceController
from waypoint_mpc.mavlink.served_flights import PreparedFlight
from waypoint_mpc.simulation import SimulationResult, simulate
from waypoint_mpc.vehicles.base import FlightSegment, Plant, PlantStatus

FloatArray = NDArray[np.float64]


class FlightInterrupted(Exception):  # noqa: N818 (a signal, not an error)
    """Raised inside a paced flight to end it between two periods."""


@dataclass(slots=True)
class SimClock:
    """Simulated time [s] = wall time since start x ``speed_up``."""

    speed_up: float
    wall0: float = field(default_factory=time.monotonic)

    def now(self) -> float:
        return (time.monotonic() - self.wall0) * self.speed_up

    def wall_at(self, sim_time: float) -> float:
        return self.wall0 + sim_time / self.speed_up


@dataclass(frozen=True, slots=True)
class Snapshot:
    """The vehicle at ``time`` [s] (simulated): ENU position [m], velocity [m/s],
    attitude (3, 3) body-to-ground (None for the point mass: level)."""

    time: float
    position: FloatArray
    velocity: FloatArray
    attitude: FloatArray | None


@dataclass(slots=True)
class PacingStats:
    """How well a flight kept to the clock: ``periods`` paced, the worst lag [s] of a
    period's end behind its wall-clock instant, and the simulated over the wall time
    elapsed x speed-up, minus 1 (the rate error)."""

    periods: int = 0
    max_lag_s: float = 0.0
    rate_error: float = 0.0
    origin: tuple[float, float] | None = None
    """(wall [s], simulated time [s]) where the current flight's pacing began."""


@dataclass(slots=True)
class Flight:
    """One flight to fly: ``build`` makes it from the vehicle's position (in the flight
    thread: planning takes a while); ``on_step`` gets each step's (items reached, current
    item), ``on_end`` the outcome (``completed``, ``landed``, ``failed``, ``refused``,
    ``interrupted``) and a detail."""

    build: Callable[[FloatArray], PreparedFlight]
    on_step: Callable[[list[int], int | None], None]
    on_end: Callable[[str, str], None]


def attitude_of(state: Any) -> FloatArray | None:
    """The body-to-ground rotation matrix (3, 3) of a plant state that has an attitude
    (the quadrotor's unit quaternion ``[x, y, z, w]``), else None (the point mass)."""
    quaternion = getattr(state, "attitude", None)
    if quaternion is None:
        return None
    matrix: FloatArray = Rotation.from_quat(np.asarray(quaternion, dtype=float)).as_matrix()
    return matrix


class _PacedPlant:
    """``plant`` whose ``fly`` publishes the period's end state and waits for its instant."""

    def __init__(self, engine: FlightEngine, start_time: float):
        self.engine = engine
        self.inner = engine.plant
        self.start_time = start_time

    @property
    def name(self) -> str:
        return self.inner.name

    @property
    def mass(self) -> float:
        return self.inner.mass

    def initial_state(self, position: FloatArray, velocity: FloatArray) -> Any:
        return self.engine.state  # the flight goes on from the state as it was

    def fly(self, state: Any, command: Any, t: float, period: float) -> FlightSegment[Any]:
        engine = self.engine
        if engine.interrupt.is_set():
            raise FlightInterrupted
        segment = self.inner.fly(state, command, t, period)
        end = self.start_time + t + period
        engine.publish(segment.state, end)
        engine.wait_until(end)
        return segment


class _ObservedController:
    """``controller`` whose ``step`` output also goes to ``on_step``."""

    def __init__(self, inner: GuidanceController, on_step: Callable[[ControlOutput], None]):
        self._inner = inner
        self._on_step = on_step

    def __getattr__(self, name: str) -> Any:
        return getattr(self._inner, name)

    def step(self, position: FloatArray, velocity: FloatArray) -> ControlOutput:
        out = self._inner.step(position, velocity)
        self._on_step(out)
        return out


class FlightEngine:
    """Flies one :class:`Flight` at a time in its own thread, paced by ``clock``; the
    latest state goes to ``on_state`` (from that thread) after every period."""

    def __init__(
        self,
        plant: Plant[Any],
        start: FloatArray,
        clock: SimClock,
        on_state: Callable[[Snapshot], None],
    ):
        self.plant = plant
        self.clock = clock
        self.on_state = on_state
        self.state: Any = plant.initial_state(np.asarray(start, float), np.zeros(3))
        self.interrupt = threading.Event()
        self.stats = PacingStats()
        self._pending: Flight | None = None
        self._flying = False
        self._wake = threading.Condition()
        self._stop = False
        self._thread = threading.Thread(target=self._run, name="waypoint-mpc-flight", daemon=True)
        self._last = Snapshot(0.0, self.state.position.copy(), np.zeros(3), attitude_of(self.state))

    @property
    def snapshot(self) -> Snapshot:
        """The latest state; between flights the hover at rest, at the clock's time."""
        last = self._last
        if self._flying:
            return last
        return Snapshot(max(self.clock.now(), last.time), last.position, np.zeros(3), last.attitude)

    @property
    def flying(self) -> bool:
        return self._flying or self._pending is not None

    def start(self) -> None:
        self._thread.start()

    def fly(self, flight: Flight | None) -> None:
        """Interrupt the current flight (if any) and fly ``flight`` next (None: hover)."""
        with self._wake:
            self._pending = flight
            self.interrupt.set()
            self._wake.notify()

    def stop(self, timeout: float = 5.0) -> None:
        with self._wake:
            self._stop = True
            self.interrupt.set()
            self._wake.notify()
        if self._thread.is_alive():
            self._thread.join(timeout)

    def publish(self, state: Any, time_s: float) -> None:
        self.state = state
        self._last = Snapshot(
            time_s, state.position.copy(), state.velocity.copy(), attitude_of(state)
        )
        self.on_state(self._last)

    def wait_until(self, sim_time: float) -> None:
        deadline = self.clock.wall_at(sim_time)
        now = time.monotonic()
        stats = self.stats
        stats.periods += 1
        stats.max_lag_s = max(stats.max_lag_s, now - deadline)
        if deadline > now:
            self.interrupt.wait(deadline - now)
        if stats.origin is not None:
            wall0, sim0 = stats.origin
            elapsed = time.monotonic() - wall0
            if elapsed > 0.0:
                stats.rate_error = (sim_time - sim0) / (elapsed * self.clock.speed_up) - 1.0

    def _run(self) -> None:
        while True:
            with self._wake:
                while self._pending is None and not self._stop:
                    self._wake.wait()
                if self._stop:
                    return
                flight, self._pending = self._pending, None
                self.interrupt.clear()
                self._flying = True
            assert flight is not None
            self._fly(flight)

    def _fly(self, flight: Flight) -> None:
        outcome, detail = "interrupted", ""
        try:
            prepared = flight.build(self.state.position.copy())
            # the flight's clock starts once it is planned (the vehicle hovered meanwhile)
            start_time = max(self.clock.now(), self._last.time)
            self.stats.origin = (self.clock.wall_at(start_time), start_time)
            if prepared.setpoints is not None:
                outcome, detail = self._fly_setpoints(prepared, start_time)
            elif prepared.controller is None:
                outcome, detail = prepared.finish(None)
            else:
                outcome, detail = prepared.finish(self._simulate(prepared, flight, start_time))
        except FlightInterrupted:
            outcome = "interrupted"
        except WaypointMPCError as exc:  # refused by the check, or no route
            outcome, detail = "refused", str(exc)
        except Exception as exc:  # a flight that breaks ends; the vehicle hovers on
            outcome, detail = "failed", repr(exc)
        finally:
            with self._wake:
                if self._pending is None:  # nothing follows: hover at rest where it is
                    self.state = self.plant.initial_state(self.state.position.copy(), np.zeros(3))
                    self._last = Snapshot(
                        self._last.time, self.state.position.copy(), np.zeros(3), None
                    )
                self._flying = False
        flight.on_end(outcome, detail)

    def _simulate(
        self, prepared: PreparedFlight, flight: Flight, start_time: float
    ) -> SimulationResult | None:
        assert prepared.controller is not None

        def on_step(out: ControlOutput) -> None:
            flight.on_step(*prepared.observe(out))

        plant = _PacedPlant(self, start_time)
        controller = cast(GuidanceController, _ObservedController(prepared.controller, on_step))
        return simulate(
            controller,
            cast(Plant[Any], plant),
            prepared.config,
            initial_position=self.state.position.copy(),
            initial_velocity=self.state.velocity.copy(),
        )

    def _fly_setpoints(self, prepared: PreparedFlight, start_time: float) -> tuple[str, str]:
        """Offboard: each period, the latest acceleration setpoint held on the plant (zero,
        a hover, until one arrives), until interrupted."""
        assert prepared.setpoints is not None
        period, heading = prepared.period, prepared.heading
        t = 0.0
        while not self.interrupt.is_set():
            a = prepared.setpoints()
            command = command_from_acceleration(
                np.zeros(3) if a is None else a, self.plant.mass, heading
            )
            segment = self.plant.fly(self.state, command, t, period)
            if segment.status is not PlantStatus.OK:
                return "failed", segment.status.message
            t = round(t + period, 12)
            self.publish(segment.state, start_time + t)
            self.wait_until(start_time + t)
        raise FlightInterrupted
