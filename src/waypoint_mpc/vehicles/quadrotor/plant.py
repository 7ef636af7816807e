"""The full-dynamics quadrotor plant: rigid body, motors, mixer and attitude loop.

:class:`QuadrotorPlant` implements :class:`~waypoint_mpc.vehicles.base.Plant`. Each
``fly`` holds the position controller's :class:`~waypoint_mpc.guidance.commands.ThrustCommand` for
one controller period and runs, in one compiled call (``flight_loop.fly_segment``), the
geometric attitude loop at ``inner_rate`` (default 500 Hz, zero-order hold in between),
the saturating mixer, and RK4 on the dynamics of ``dynamics.py``.

Integration step: RK4 at 1 ms by default, two steps per inner period. The stiffest mode
is the motor lag (``1/tau_m = 100 1/s`` on Table V); the closed attitude loop's fastest
pole sits at 60 rad/s. ``|lambda h| <= 0.1`` keeps RK4's per-step relative error near
``(lambda h)^5 / 120 ~ 1e-7``, far below anything the position loop can see, and the
rotation per step stays below 0.05 rad up to the 50 rad/s spin guard. Halving the step
changes a 2 s, 2 m manoeuvre by < 4e-7 m, and the error falls 16-fold per halving
(fourth order, tests/test_quadrotor_plant.py).

Log: one sample per ``1/log_rate`` (default 100 Hz) plus the final instant, 20 float64 per
sample in one buffer that every array of the segment views (no copies): 160 bytes per
sample, **16 kB per simulated second** at 100 Hz (plus ~1 kB of array headers per segment).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import ClassVar

import numpy as np
from numpy.typing import NDArray

from waypoint_mpc.atmosphere.field import WindField
from waypoint_mpc.errors import ConfigError
from waypoint_mpc.guidance.commands import ThrustCommand
from waypoint_mpc.vehicles.aerodynamics import AirSupply, DragCoefficients
from waypoint_mpc.vehicles.base import FlightSegment, PlantStatus
from waypoint_mpc.vehicles.disturbances import ConstantForce, Disturbance
from waypoint_mpc.vehicles.quadrotor.attitude_control import AttitudeGains
from waypoint_mpc.vehicles.quadrotor.dynamics import (
    BODY_RATES,
    POSITION,
    QUATERNION,
    ROTOR_SPEEDS,
    STATE_SIZE,
    VELOCITY,
    air_log,
    hover_state_vector,
    pack_model,
)
from waypoint_mpc.vehicles.quadrotor.flight_loop import (
    LOG_BODY_RATES,
    LOG_POSITION,
    LOG_QUATERNION,
    LOG_ROTOR_SPEEDS,
    LOG_SATURATED,
    LOG_TILT,
    LOG_TIME,
    LOG_VELOCITY,
    LOG_WIDTH,
    fly_air_segment,
    fly_segment,
)
from waypoint_mpc.vehicles.quadrotor.mixer import Mixer
from waypoint_mpc.vehicles.quadrotor.params import QuadrotorParams

FloatArray = NDArray[np.float64]

PLANT_STATUSES = (
    PlantStatus.OK,
    PlantStatus.NON_FINITE,
    PlantStatus.OVER_SPEED,
    PlantStatus.OVER_SPIN,
)
"""The plant's health for each of ``flight_loop``'s status codes."""
_QUATERNION_TOLERANCE = 1e-6
_STILL_AIR = np.zeros((0, 3))
_NO_DRAG = np.zeros(4)


def log_channels(log: FloatArray) -> dict[str, FloatArray]:
    """The plant's channels (views) of log rows (n, ``LOG_WIDTH``): ``tilt`` (n,) [rad],
    ``rotor_speeds`` (n, 4) [rad/s], ``rotor_saturated`` (n,), ``body_rates`` (n, 3)
    [rad/s], ``attitude`` (n, 4) ``[x, y, z, w]``, in this order."""
    return {
        "tilt": log[:, LOG_TILT],
        "rotor_speeds": log[:, LOG_ROTOR_SPEEDS],
        "rotor_saturated": log[:, LOG_SATURATED],
        "body_rates": log[:, LOG_BODY_RATES],
        "attitude": log[:, LOG_QUATERNION],
    }


@dataclass(frozen=True, slots=True, eq=False)
class QuadrotorState:
    """Quadrotor state, one read-only vector (17,) in the ``dynamics.py`` layout.

    Position [m] and velocity [m/s] are ground-frame; ``attitude`` is the unit quaternion
    ``[x, y, z, w]`` rotating body to ground; body rates [rad/s] are body axes; rotor
    speeds [rad/s]. A state may hold NaN or inf: that is how a diverged flight is reported
    (``PlantStatus.NON_FINITE``); a finite one must carry a unit quaternion.
    """

    vector: FloatArray

    def __post_init__(self) -> None:
        v = np.array(self.vector, dtype=float)
        if v.shape != (STATE_SIZE,):
            raise ConfigError(
                "quadrotor_state.vector", self.vector, f"must have shape ({STATE_SIZE},)"
            )
        norm = float(np.linalg.norm(v[QUATERNION]))
        if np.all(np.isfinite(v)) and abs(norm - 1.0) > _QUATERNION_TOLERANCE:
            raise ConfigError(
                "quadrotor_state.attitude", v[QUATERNION], "must be a unit quaternion [x, y, z, w]"
            )
        v.setflags(write=False)
        object.__setattr__(self, "vector", v)

    def __eq__(self, other: object) -> bool:
        """Value equality of the vectors, NaN equal to NaN."""
        if not isinstance(other, QuadrotorState):
            return NotImplemented
        return bool(np.array_equal(self.vector, other.vector, equal_nan=True))

    def __hash__(self) -> int:
        return hash(self.vector.tobytes())

    @classmethod
    def from_parts(
        cls,
        position: FloatArray,
        velocity: FloatArray,
        attitude: FloatArray,
        body_rates: FloatArray,
        rotor_speeds: FloatArray,
    ) -> QuadrotorState:
        """Assemble a state; shapes (3,), (3,), (4,) ``[x, y, z, w]``, (3,), (4,)."""
        parts = {
            "position": (position, 3),
            "velocity": (velocity, 3),
            "attitude": (attitude, 4),
            "body_rates": (body_rates, 3),
            "rotor_speeds": (rotor_speeds, 4),
        }
        arrays = []
        for name, (value, size) in parts.items():
            a = np.asarray(value, dtype=float)
            if a.shape != (size,):
                raise ConfigError(f"quadrotor_state.{name}", value, f"must have shape ({size},)")
            arrays.append(a)
        return cls(np.concatenate(arrays))

    @classmethod
    def _trusted(cls, vector: FloatArray) -> QuadrotorState:
        """Wrap a vector the compiled loop produced (skips the checks; freezes it)."""
        state = object.__new__(cls)
        vector.setflags(write=False)
        object.__setattr__(state, "vector", vector)
        return state

    @property
    def position(self) -> FloatArray:
        """Position of the centre of mass [m], ground frame, (3,)."""
        return self.vector[POSITION]

    @property
    def velocity(self) -> FloatArray:
        """Velocity [m/s], ground frame, (3,)."""
        return self.vector[VELOCITY]

    @property
    def attitude(self) -> FloatArray:
        """Unit quaternion ``[x, y, z, w]``, body to ground, (4,)."""
        return self.vector[QUATERNION]

    @property
    def body_rates(self) -> FloatArray:
        """Body angular velocity [rad/s], body axes, (3,)."""
        return self.vector[BODY_RATES]

    @property
    def rotor_speeds(self) -> FloatArray:
        """Rotor speeds [rad/s], (4,), rotor numbering of ``params.py``."""
        return self.vector[ROTOR_SPEEDS]

    def rotation_matrix(self) -> FloatArray:
        """``R`` (3, 3), body to ground: ``v_G = R v_B``."""
        x, y, z, w = (float(c) for c in self.attitude)
        return np.array(
            [
                [1 - 2 * (y * y + z * z), 2 * (x * y - z * w), 2 * (x * z + y * w)],
                [2 * (x * y + z * w), 1 - 2 * (x * x + z * z), 2 * (y * z - x * w)],
                [2 * (x * z - y * w), 2 * (y * z + x * w), 1 - 2 * (x * x + y * y)],
            ]
        )

    def attitude_matrix(self) -> FloatArray:
        """``D = R^T`` (3, 3), ground to body (``v_B = D v_G``), as in ``commands.py``."""
        return self.rotation_matrix().T

    @property
    def tilt(self) -> float:
        """Angle between body z and ground z [rad]."""
        x, y, z, w = (float(c) for c in self.attitude)
        return 2.0 * math.atan2(math.hypot(x, y), math.hypot(z, w))


def _positive(name: str, value: float, unit: str) -> float:
    v = float(value)
    if not (math.isfinite(v) and v > 0.0):
        raise ConfigError(name, value, f"must be a finite number > 0 [{unit}]")
    return v


def _ratio(name: str, value: float, numerator: float, denominator: float, what: str) -> int:
    n = numerator / denominator
    k = round(n)
    if k < 1 or abs(n - k) > 1e-9 * max(1.0, n):
        raise ConfigError(name, value, f"{what} (got a ratio of {n:.9g})")
    return int(k)


@dataclass(frozen=True, slots=True, eq=False)
class QuadrotorPlant:
    """Full-dynamics quadrotor behind a geometric attitude loop (docs/method.md §9).

    Compared by identity (a plant is a simulator object, not a value).

    Attributes:
        params: the vehicle (default Table V).
        gains: attitude gains (default ``AttitudeGains.from_response`` of the motor lag).
        disturbance: force acting on the vehicle [N], ground frame (default none). A
            constant one (``is_constant``) is evaluated once; any other is sampled at the
            start of each inner period and held (slower: one compiled call per period).
        inner_rate: attitude loop rate [Hz].
        integration_step: RK4 step [s]; must divide the inner period and be at most half
            the motor time constant.
        log_rate: log sample rate [Hz]; must divide the inner rate.
        speed_guard: speed [m/s] beyond which the flight stops with ``OVER_SPEED``.
        body_rate_guard: body-rate magnitude [rad/s] beyond which it stops with
            ``OVER_SPIN`` (50 rad/s: beyond a 2000 deg/s gyro, far beyond any sane flight).
        wind: the air (docs/wind.md); ``None`` with ``drag`` ``None``: still air, no drag,
            exactly the plant without this feature. Its realisation restarts at
            :meth:`initial_state` and advances with each :meth:`fly`, so segments must
            be flown in order (as the simulator does).
        drag: drag coefficients (``None``: the published defaults when ``wind`` is given,
            none otherwise).
    """

    name: ClassVar[str] = "quadrotor"

    params: QuadrotorParams = field(default_factory=QuadrotorParams.table_v)
    gains: AttitudeGains | None = None
    disturbance: Disturbance = field(default_factory=ConstantForce)
    inner_rate: float = 500.0
    integration_step: float = 1e-3
    log_rate: float = 100.0
    speed_guard: float = 50.0
    body_rate_guard: float = 50.0
    wind: WindField | None = None
    drag: DragCoefficients | None = None

    _model: FloatArray = field(init=False, repr=False, compare=False)
    _inverse: FloatArray = field(init=False, repr=False, compare=False)
    _gains: FloatArray = field(init=False, repr=False, compare=False)
    _force: FloatArray | None = field(init=False, repr=False, compare=False)
    _substeps: int = field(init=False, repr=False, compare=False)
    _log_every: int = field(init=False, repr=False, compare=False)
    _air: AirSupply | None = field(init=False, repr=False, compare=False)

    def __post_init__(self) -> None:
        set_ = object.__setattr__
        if not isinstance(self.params, QuadrotorParams):
            raise ConfigError("quadrotor.params", self.params, "must be a QuadrotorParams")
        gains = self.gains
        if gains is None:
            gains = AttitudeGains.from_response(self.params.motor_time_constant)
            set_(self, "gains", gains)
        inner = _positive("quadrotor.inner_rate", self.inner_rate, "Hz")
        step = _positive("quadrotor.integration_step", self.integration_step, "s")
        log_rate = _positive("quadrotor.log_rate", self.log_rate, "Hz")
        half_tau = 0.5 * self.params.motor_time_constant
        if step > half_tau:
            raise ConfigError(
                "quadrotor.integration_step",
                self.integration_step,
                f"must be <= half the motor time constant ({half_tau:g} s) for RK4 to resolve "
                "the motor lag",
            )
        set_(
            self,
            "_substeps",
            _ratio(
                "quadrotor.integration_step",
                step,
                1.0 / inner,
                step,
                "the inner period 1/inner_rate must be a whole number of RK4 steps",
            ),
        )
        set_(
            self,
            "_log_every",
            _ratio(
                "quadrotor.log_rate",
                log_rate,
                inner,
                log_rate,
                "the inner rate must be a whole multiple of the log rate",
            ),
        )
        _positive("quadrotor.speed_guard", self.speed_guard, "m/s")
        _positive("quadrotor.body_rate_guard", self.body_rate_guard, "rad/s")
        set_(self, "_model", pack_model(self.params))
        set_(self, "_inverse", np.array(Mixer(self.params).inverse))
        set_(self, "_gains", gains.packed)
        air = self.wind is not None or self.drag is not None
        drag = self.drag if self.drag is not None else DragCoefficients.published()
        set_(self, "_air", AirSupply(self.wind, drag) if air else None)
        if self.disturbance.is_constant:
            f = np.array(self.disturbance.force(0.0, np.zeros(3)), dtype=float)
            if f.shape != (3,) or not np.all(np.isfinite(f)):
                raise ConfigError(
                    "quadrotor.disturbance", self.disturbance, "force must be 3 finite numbers [N]"
                )
            set_(self, "_force", f)
        else:
            set_(self, "_force", None)

    @property
    def mass(self) -> float:
        """Vehicle mass [kg]."""
        return self.params.mass

    @property
    def resolved_gains(self) -> AttitudeGains:
        """The attitude gains in use (the default design when none were given)."""
        return AttitudeGains(attitude=self._gains[:3], rate=self._gains[3:])

    @property
    def inner_period(self) -> float:
        """Attitude loop period [s]."""
        return 1.0 / self.inner_rate

    def initial_state(
        self, position: FloatArray, velocity: FloatArray, heading: float = 0.0
    ) -> QuadrotorState:
        """Hover trim at ``position`` [m] moving at ``velocity`` [m/s]: level at ``heading``
        [rad], zero body rates, every rotor at the hover speed ``sqrt(m g / (4 k_f))``."""
        p = np.asarray(position, dtype=float)
        v = np.asarray(velocity, dtype=float)
        if p.shape != (3,):
            raise ConfigError("initial_state.position", position, "must have shape (3,) [m]")
        if v.shape != (3,):
            raise ConfigError("initial_state.velocity", velocity, "must have shape (3,) [m/s]")
        if self._air is not None:
            self._air.restart()
        return QuadrotorState(hover_state_vector(self.params, p, v, heading))

    def fly(
        self, state: QuadrotorState, command: ThrustCommand, time: float, duration: float
    ) -> FlightSegment[QuadrotorState]:
        """Hold ``command`` for ``duration`` [s] from ``state`` at absolute ``time`` [s].

        ``duration`` must be a whole number of inner periods (0.1 s = 50 at 500 Hz).
        Stops early, with the matching ``PlantStatus``, at the first state that is
        non-finite or beyond the speed or body-rate guard; the segment then ends there.

        Channels: ``tilt`` (n,) [rad], ``rotor_speeds`` (n, 4) [rad/s], ``rotor_saturated``
        (n,) 1.0/0.0 (a rotor command of the inner period at 0 or w_max), ``body_rates`` (n, 3)
        [rad/s], ``attitude`` (n, 4) quaternion ``[x, y, z, w]``.
        """
        n_inner = round(duration * self.inner_rate)
        if n_inner < 1 or abs(duration * self.inner_rate - n_inner) > 1e-6:
            raise ConfigError(
                "fly.duration",
                duration,
                f"must be a positive whole number of inner periods of {self.inner_period:g} s",
            )
        x0 = np.array(state.vector)
        D = np.array(command.attitude, dtype=float, order="C")  # any layout: one compiled loop
        thrust = float(command.thrust)
        step = self.integration_step
        air = self._air
        air_channels: dict[str, FloatArray] = {}
        if self._force is not None:
            loop = (
                x0,
                thrust,
                D,
                self._force,
                self._model,
                self._inverse,
                self._gains,
                n_inner,
                self._substeps,
                step,
                self._log_every,
                self.speed_guard,
                self.body_rate_guard,
            )
        if air is not None and self._force is not None:
            # The wind realised inside the flight call: one compiled call a period (§9).
            air_state, constants, mean, normals, gusts = air.inputs(
                time, self.inner_period, n_inner, float(state.vector[2])
            )
            x, log, code, _, winds, forces = fly_air_segment(
                *loop,
                air.packed,
                self.inner_rate,
                air_state,
                constants,
                mean,
                normals,
                gusts,
                self.inner_period,
            )
            air_channels = {"wind": winds, "aero_force": forces}
        elif self._force is not None:
            x, log, code = fly_segment(*loop, _STILL_AIR, _NO_DRAG)
        else:
            wind = (
                _STILL_AIR
                if air is None
                else air.sample(time, self.inner_period, n_inner, state.position, state.velocity)
            )
            drag = _NO_DRAG if air is None else air.packed
            x, log, code = self._fly_varying(x0, thrust, D, time, n_inner, wind, drag)
            if air is not None:
                air_channels = self._air_channels(log, wind, drag)
        if code == 0:
            log[-1, LOG_TIME] = duration  # exact, not a sum of steps
        log.setflags(write=False)
        channels = log_channels(log)
        channels.update(air_channels)  # after the others: the log's column order
        return FlightSegment(
            state=QuadrotorState._trusted(x),
            times=log[:, LOG_TIME],
            positions=log[:, LOG_POSITION],
            velocities=log[:, LOG_VELOCITY],
            channels=channels,
            status=PLANT_STATUSES[code],
        )

    def _air_channels(
        self, log: FloatArray, wind: FloatArray, drag: FloatArray
    ) -> dict[str, FloatArray]:
        """``wind`` [m/s] (n, 3): the wind of the inner period each row ends; ``aero_force``
        [N] (n, 3): the drag at the row's state in that wind, both ground frame."""
        winds, forces = air_log(log, wind, drag, self._model, self.inner_rate)
        return {"wind": winds, "aero_force": forces}

    def _fly_varying(
        self,
        x0: FloatArray,
        thrust: float,
        D: FloatArray,
        time: float,
        n_inner: int,
        wind: FloatArray,
        drag: FloatArray,
    ) -> tuple[FloatArray, FloatArray, int]:
        """Slow path for a time/position-dependent disturbance: one call per inner period."""
        period = self.inner_period
        rows: list[FloatArray] = []
        x = x0
        code = 0
        for k in range(n_inner):
            t0 = time + k * period
            f = np.array(self.disturbance.force(t0, x[POSITION]), dtype=float)
            x, piece, code = fly_segment(
                x,
                thrust,
                D,
                f,
                self._model,
                self._inverse,
                self._gains,
                1,
                self._substeps,
                self.integration_step,
                1,
                self.speed_guard,
                self.body_rate_guard,
                wind[k : k + 1] if len(wind) else wind,
                drag,
            )
            piece = piece.copy()
            piece[:, LOG_TIME] += k * period
            if code != 0:
                rows.append(piece)
                break
            if (k + 1) % self._log_every == 0 or k == n_inner - 1:
                rows.append(piece)
        log = np.concatenate(rows) if rows else np.empty((0, LOG_WIDTH))
        return x, log, code
