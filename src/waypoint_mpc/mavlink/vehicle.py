"""``waypoint-mpc serve``: a scenario's world and vehicle as a MAVLink autopilot.

:class:`VehicleServer` owns the link (:mod:`.endpoint`), the mission protocol
(:mod:`.mission_transfer`), the commands and the telemetry, all in one thread; the
flights run in the :class:`~.flight.FlightEngine`'s thread. What it speaks is listed in
docs/mavlink.md. Every flight (a mission, a take-off, a return, a landing, a hold's
braking) is a scenario of its own: the served scenario with that flight's waypoints,
planned through the scenario's obstacles and flown by its controller and plant.
"""

from __future__ import annotations

import math
import queue
import threading
import time
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import NDArray

from waypoint_mpc.errors import ConfigError
from waypoint_mpc.mavlink.codec import FlightMode, dialect
from waypoint_mpc.mavlink.endpoint import Endpoint, EndpointAddress, Peer
from waypoint_mpc.mavlink.flight import Flight, FlightEngine, SimClock, Snapshot
from waypoint_mpc.mavlink.mission_transfer import (
    ITEM_TIMEOUT_S,
    MissionProtocol,
    RawItem,
    refusal_of,
)
from waypoint_mpc.mavlink.served_flights import FlightBuilder, PreparedFlight
from waypoint_mpc.mavlink.telemetry import home_message, ned_to_enu, position_messages
from waypoint_mpc.missions.geodetic import GeodeticOrigin
from waypoint_mpc.missions.interchange_limits import MAX_SPEED_MPS
from waypoint_mpc.scenarios.schema import Scenario

FloatArray = NDArray[np.float64]

DEFAULT_ORIGIN = GeodeticOrigin(47.397742, 8.545594, 488.0)
"""The origin of a scenario without ``geodetic_origin``: PX4 SITL's default home."""
TELEMETRY_HZ = 10.0
"""Positions and attitude at least this often [Hz] of wall time (and after every
controller period while flying)."""
STATUS_HZ = 1.0
"""HEARTBEAT, SYS_STATUS, EXTENDED_SYS_STATE, HOME_POSITION, MISSION_CURRENT [Hz]."""
TAKEOFF_ALTITUDE_M = 2.5
"""A take-off without an altitude climbs this high over the ground (PX4 MIS_TAKEOFF_ALT)."""
LOG_KEPT = 100
"""The server keeps this many of its latest log lines (``status.log``, ``missions.log``)."""
FORCE_DISARM_MAGIC = 21196.0
"""``param2`` of a disarm that is obeyed in the air (MAVLink's force value)."""
OFFBOARD_LOSS_S = 1.0
"""Offboard mode falls back to hold when no setpoint arrived for this long [s] of the
vehicle's time (PX4's ``COM_OF_LOSS_T`` default), and never sooner than
:data:`OFFBOARD_LOSS_WALL_S` of wall time (a sped-up vehicle must not punish a client for
its scheduler's hiccups)."""
OFFBOARD_LOSS_WALL_S = 0.5
ACCELERATION_ONLY_MASK = 0b0000_1100_0011_1111
"""SET_POSITION_TARGET_LOCAL_NED type mask: position, velocity, yaw and yaw rate ignored."""

PX4_VERSION = (1 << 24) | (15 << 16) | (0 << 8) | 255
"""``flight_sw_version`` of AUTOPILOT_VERSION: PX4 1.15.0, a release (type 255), the
conventions followed here (ground stations check the PX4 version they talk to)."""
SYSTEM_ID = 1
"""The vehicle's MAVLink system id (component 1, the autopilot)."""
LANDED_ON_GROUND = 1
LANDED_IN_AIR = 2
MAV_TYPE_QUADROTOR = 2
MAV_AUTOPILOT_PX4 = 12
MAV_STATE_STANDBY = 3
MAV_STATE_ACTIVE = 4
MODE_FLAG_CUSTOM = 1
MODE_FLAG_AUTO = 4
MODE_FLAG_GUIDED = 8
MODE_FLAG_STABILIZE = 16
MODE_FLAG_ARMED = 128


@dataclass(slots=True)
class ServerSettings:
    """How to serve: the link, the speed-up, the origin, where to write results."""

    address: EndpointAddress
    speed_up: float = 1.0
    origin: GeodeticOrigin | None = None
    results: Path | None = None
    item_timeout_s: float = ITEM_TIMEOUT_S
    telemetry_hz: float = TELEMETRY_HZ
    report: Callable[[str], None] | None = None
    """Called (in the server's thread) with each line worth telling the user: a refused
    upload or flight, a timed-out transfer, a lost offboard stream."""


@dataclass(slots=True)
class _Setpoint:
    acceleration_enu: FloatArray
    wall: float


@dataclass(slots=True)
class _VehicleStatus:
    armed: bool = False
    in_air: bool = False
    mode: FlightMode = FlightMode.HOLD
    current_seq: int = 0
    speed: float | None = None
    setpoint: _Setpoint | None = None
    log: list[str] = field(default_factory=list)


class VehicleServer:
    """The served vehicle (module docstring). ``serve_forever(stop)`` runs until ``stop``
    is set; ``start``/``close`` run it in a thread (tests)."""

    def __init__(self, scenario: Scenario, settings: ServerSettings):
        self.scenario = scenario
        self.settings = settings
        spec = scenario.geodetic_origin
        self.origin = settings.origin or (
            GeodeticOrigin(spec.lat, spec.lon, spec.alt) if spec is not None else DEFAULT_ORIGIN
        )
        self.start = np.array(scenario.mission.waypoints[0], dtype=float)
        self.home = np.array([self.start[0], self.start[1], 0.0])
        self.builder = FlightBuilder(scenario, self.origin, self.start, settings.results)
        self.clock = SimClock(settings.speed_up)
        self._fresh = threading.Event()
        self.engine = FlightEngine(scenario.build_plant(), self.start, self.clock, self._on_state)
        self.endpoint = Endpoint(settings.address)
        self.status = _VehicleStatus()
        self.events: queue.Queue[tuple[str, Any]] = queue.Queue()
        self.missions = MissionProtocol(
            send=self._send,
            accept=self._accept_mission,
            fence=self.builder.fence_items(),
            item_timeout_s=settings.item_timeout_s,
        )
        self._stop = threading.Event()
        self._thread: threading.Thread | None = None
        self._reported: dict[int, int] = {}
        self._next_status = 0.0
        self._next_position = 0.0
        self.messages_handled = 0

    # --- running ---------------------------------------------------------------------------

    def warm_up(self) -> None:
        """Load (or, on first use, compile) the controller's and the plant's kernels before
        anything is paced: one controller step and one plant period, thrown away."""
        from waypoint_mpc.guidance.commands import command_from_acceleration

        scenario = self.scenario
        plant = scenario.build_plant()
        period = scenario.controller.period
        hover = command_from_acceleration(np.zeros(3), plant.mass)
        plant.fly(plant.initial_state(self.start, np.zeros(3)), hover, 0.0, period)
        try:
            controller = scenario.build_controller()
        except ConfigError:  # corridor mode: its controller needs a planned route
            return
        controller.reset(self.start, np.zeros(3))
        controller.step(self.start, np.zeros(3))

    def serve_forever(self, stop: threading.Event | None = None) -> None:
        stop = stop or self._stop
        self.engine.start()
        try:
            while not stop.is_set():
                self.step()
        finally:
            self.engine.stop()
            self.endpoint.close()

    def start_thread(self) -> VehicleServer:
        self.warm_up()
        self._thread = threading.Thread(
            target=self.serve_forever, name="mavlink-serve", daemon=True
        )
        self._thread.start()
        return self

    def close(self, timeout: float = 5.0) -> None:
        self._stop.set()
        if self._thread is not None:
            self._thread.join(timeout)

    def step(self) -> None:
        """One turn: read what arrived, answer it, send the telemetry that is due."""
        wait = 0.002 if self.engine.flying else 0.01
        for peer, message in self.endpoint.poll(wait):
            self.messages_handled += 1
            try:
                self._handle(peer, message)
            except Exception as exc:  # one message never stops the vehicle: logged, dropped
                self.status.log.append(f"{message.get_type()} ignored: {exc!r}")
        self.missions.tick()
        self._drain_events()
        self._offboard_watch()
        self._report()
        now = time.monotonic()
        if self._fresh.is_set() or now >= self._next_position:
            self._fresh.clear()
            self._next_position = now + 1.0 / self.settings.telemetry_hz
            for message in position_messages(
                self.engine.snapshot, self.origin, self.scenario.mission.heading_deg
            ):
                self._send(message)
        if now >= self._next_status:
            self._next_status = now + 1.0 / STATUS_HZ
            self._send_status()

    def _report(self) -> None:
        """Hand the new log lines to ``settings.report``; keep the last ``LOG_KEPT``."""
        for log in (self.missions.log, self.status.log):
            report = self.settings.report
            if report is not None:
                for line in log[self._reported.get(id(log), 0) :]:
                    report(line)
            del log[: max(len(log) - LOG_KEPT, 0)]
            self._reported[id(log)] = len(log)

    def _send(self, message: Any, peer: Peer | None = None) -> None:
        self.endpoint.send(message, peer)

    def _on_state(self, snapshot: Snapshot) -> None:  # the flight thread
        self._fresh.set()

    # --- status ----------------------------------------------------------------------------

    def heartbeat(self) -> Any:
        m = dialect()
        s = self.status
        base = MODE_FLAG_CUSTOM | MODE_FLAG_STABILIZE | MODE_FLAG_GUIDED
        if s.mode is not FlightMode.POSITION:
            base |= MODE_FLAG_AUTO
        if s.armed:
            base |= MODE_FLAG_ARMED
        state = MAV_STATE_ACTIVE if s.armed else MAV_STATE_STANDBY
        return m.MAVLink_heartbeat_message(
            MAV_TYPE_QUADROTOR, MAV_AUTOPILOT_PX4, base, s.mode.custom_mode, state, 3
        )

    def _send_status(self) -> None:
        m = dialect()
        sensors = 0b1111_1111  # gyro, accel, mag, pressures, GPS, optical flow, vision
        self._send(self.heartbeat())
        self._send(
            m.MAVLink_sys_status_message(
                sensors, sensors, sensors, 100, 16000, -1, 100, 0, 0, 0, 0, 0, 0
            )
        )
        landed = LANDED_IN_AIR if self.status.in_air else LANDED_ON_GROUND
        self._send(m.MAVLink_extended_sys_state_message(0, landed))
        self._send(home_message(self.origin, self.home))
        self._send_mission_current()

    def _send_mission_current(self) -> None:
        m = dialect()
        total = len(self.missions.items)
        self._send(m.MAVLink_mission_current_message(self.status.current_seq, total))

    # --- messages --------------------------------------------------------------------------

    def _handle(self, peer: Peer, message: Any) -> None:
        if getattr(message, "target_system", 0) not in (0, SYSTEM_ID):
            return  # addressed to another vehicle on the same link
        if self.missions.handle(peer, message):
            return
        kind = message.get_type()
        if kind in ("COMMAND_LONG", "COMMAND_INT"):
            self._command(peer, message)
        elif kind == "MISSION_SET_CURRENT":
            self._set_current(int(message.seq))
        elif kind == "SET_POSITION_TARGET_LOCAL_NED":
            self._setpoint(message)

    def _command(self, peer: Peer, message: Any) -> None:
        m = dialect()
        command = int(message.command)
        params = [float(getattr(message, f"param{i}")) for i in range(1, 5)]
        if message.get_type() == "COMMAND_INT":
            params += [float(message.x), float(message.y), float(message.z)]
        else:
            params += [float(message.param5), float(message.param6), float(message.param7)]
        handler: Callable[[list[float]], int] | None = {
            400: self._arm,
            22: self._takeoff,
            300: self._mission_start,
            176: self._set_mode,
            20: lambda p: self._enter(FlightMode.RETURN),
            21: lambda p: self._enter(FlightMode.LAND),
            17: lambda p: self._enter(FlightMode.HOLD),
            193: self._pause_continue,
            178: self._change_speed,
            224: lambda p: self._set_current(int(p[0])) if math.isfinite(p[0]) else 2,
            511: lambda p: int(m.MAV_RESULT_ACCEPTED),  # intervals: we stream at our rates
            512: lambda p: self._request_message(peer, p),
            520: lambda p: self._request_message(peer, [148.0]),
        }.get(command)
        result = int(m.MAV_RESULT_UNSUPPORTED) if handler is None else handler(params)
        self._send(
            m.MAVLink_command_ack_message(
                command, result, 0, 0, peer.system_id, int(message.get_srcComponent())
            ),
            peer,
        )
        if command == 512 or command == 520:
            self._answer_request(peer, params if command == 512 else [148.0])

    # --- commands: each returns a MAV_RESULT -------------------------------------------------

    def _arm(self, p: list[float]) -> int:
        s = self.status
        if p[0] == 1.0:
            s.armed = True
            return 0
        if p[0] != 0.0:
            return 2  # DENIED: param1 is 0 or 1
        if s.in_air and p[1] != FORCE_DISARM_MAGIC:
            return 1  # TEMPORARILY_REJECTED: land first (or force)
        s.armed = False
        self.engine.fly(None)
        return 0

    def _takeoff(self, p: list[float]) -> int:
        if not self.status.armed:
            return 1
        altitude = p[6]
        here = self.engine.snapshot.position
        height = (
            here[2] + TAKEOFF_ALTITUDE_M
            if not math.isfinite(altitude)
            else altitude - self.origin.alt
        )
        return self._fly_flight(
            FlightMode.TAKEOFF,
            lambda pos: self.builder.goto(pos, [np.array([pos[0], pos[1], height])]),
        )

    def _mission_start(self, p: list[float]) -> int:
        first = int(p[0]) if math.isfinite(p[0]) and p[0] > 0 else self.status.current_seq
        if first >= len(self.missions.items):
            return 2
        self.status.current_seq = first
        return self._enter(FlightMode.MISSION)

    def _set_mode(self, p: list[float]) -> int:
        if not all(math.isfinite(v) for v in p[:3]) or not int(p[0]) & MODE_FLAG_CUSTOM:
            return 2
        mode = FlightMode.from_px4(int(p[1]), int(p[2]))
        if mode is None:
            return 3  # UNSUPPORTED
        if mode is FlightMode.TAKEOFF:
            return self._takeoff([math.nan] * 7)
        return self._enter(mode)

    def _pause_continue(self, p: list[float]) -> int:
        return self._enter(FlightMode.MISSION if p[0] == 1.0 else FlightMode.HOLD)

    def _change_speed(self, p: list[float]) -> int:
        speed = p[1]
        if not (math.isfinite(speed) and 0.0 < speed <= MAX_SPEED_MPS):
            return 2
        self.status.speed = speed
        if self.status.mode is FlightMode.MISSION and self.engine.flying:
            return self._enter(FlightMode.MISSION)  # goes on from the current item
        return 0

    def _set_current(self, seq: int) -> int:
        if not 0 <= seq < max(len(self.missions.items), 1):
            return 2
        self.status.current_seq = seq
        self._send_mission_current()
        if self.status.mode is FlightMode.MISSION and self.engine.flying:
            return self._enter(FlightMode.MISSION)
        return 0

    def _request_message(self, peer: Peer, p: list[float]) -> int:
        return 0 if int(p[0]) in (148, 242) else 3

    def _answer_request(self, peer: Peer, p: list[float]) -> None:
        m = dialect()
        if int(p[0]) == 148:
            capabilities = (
                m.MAV_PROTOCOL_CAPABILITY_MISSION_INT
                | m.MAV_PROTOCOL_CAPABILITY_COMMAND_INT
                | m.MAV_PROTOCOL_CAPABILITY_MISSION_FENCE
                | m.MAV_PROTOCOL_CAPABILITY_SET_POSITION_TARGET_LOCAL_NED
                | m.MAV_PROTOCOL_CAPABILITY_MAVLINK2
            )
            self._send(
                m.MAVLink_autopilot_version_message(
                    capabilities, PX4_VERSION, 0, 0, 0, [0] * 8, [0] * 8, [0] * 8, 0, 0, 1
                ),
                peer,
            )
        elif int(p[0]) == 242:
            self._send(home_message(self.origin, self.home), peer)

    # --- modes -------------------------------------------------------------------------------

    def _enter(self, mode: FlightMode) -> int:
        """Switch to ``mode``, starting its flight; a MAV_RESULT."""
        s = self.status
        if mode is FlightMode.MISSION:
            if not s.armed or not self.missions.items:
                return 1
            items, first, speed = self.missions.items, s.current_seq, s.speed
            return self._fly_flight(
                mode, lambda pos: self.builder.mission(items, first, speed, pos)
            )
        if mode is FlightMode.OFFBOARD:
            if not s.armed or not self._setpoint_fresh():
                return 1  # PX4's rule: stream setpoints before switching
            s.mode, s.in_air = mode, True
            source = self._latest_setpoint
            self.engine.fly(
                Flight(
                    lambda pos: self.builder.setpoints(source), self._on_step, self._flight_ended
                )
            )
            return 0
        if mode is FlightMode.RETURN:
            if not s.in_air:
                return 1
            return self._fly_flight(mode, self._return_flight)
        if mode is FlightMode.LAND:
            if not s.in_air:
                return 1
            start_z = float(self.start[2])
            return self._fly_flight(
                mode,
                lambda pos: self.builder.goto(
                    pos, [np.array([pos[0], pos[1], start_z])], landing=True
                ),
            )
        # HOLD and POSITION: brake and hover
        s.mode = mode
        if self.engine.flying:
            engine = self.engine
            self.engine.fly(
                Flight(
                    lambda pos: self.builder.brake(pos, engine.state.velocity.copy()),
                    self._on_step,
                    self._flight_ended,
                )
            )
        return 0

    def _return_flight(self, pos: FloatArray) -> PreparedFlight:
        """Up to the start's height if below it, over the start, down to it (landed)."""
        home = self.start
        z = max(float(pos[2]), float(home[2]))
        over_home = np.array([home[0], home[1], z])
        return self.builder.goto(
            pos, [np.array([pos[0], pos[1], z]), over_home, home], landing=True
        )

    def _fly_flight(self, mode: FlightMode, build: Callable[[FloatArray], PreparedFlight]) -> int:
        s = self.status
        if not s.armed:
            return 1
        s.mode, s.in_air = mode, True
        self.engine.fly(Flight(build=build, on_step=self._on_step, on_end=self._flight_ended))
        return 0

    # --- from the flight thread --------------------------------------------------------------

    def _on_step(self, reached: list[int], current: int | None) -> None:
        self.events.put(("step", (reached, current)))

    def _flight_ended(self, outcome: str, detail: str) -> None:
        self.events.put(("end", (outcome, detail)))

    def _drain_events(self) -> None:
        m = dialect()
        while True:
            try:
                kind, payload = self.events.get_nowait()
            except queue.Empty:
                return
            if kind == "step":
                reached, current = payload
                for seq in reached:
                    self._send(m.MAVLink_mission_item_reached_message(seq))
                if current is not None and current != self.status.current_seq:
                    self.status.current_seq = current
                    self._send_mission_current()
            else:
                self._ended(*payload)

    def _ended(self, outcome: str, detail: str) -> None:
        """A flight ended: ``completed`` (its last waypoint settled), ``landed`` (the same,
        on the ground), ``interrupted`` (another follows) or ``refused`` (``detail``)."""
        s = self.status
        m = dialect()
        if outcome == "interrupted":
            return
        if outcome in ("refused", "failed"):
            # MAV_SEVERITY_ERROR; STATUSTEXT holds 50 characters (the log keeps it whole)
            self._send(m.MAVLink_statustext_message(3, f"flight {outcome}: {detail}"[:50].encode()))
            s.log.append(f"flight {outcome}: {detail}")
        if outcome == "landed":
            s.in_air = False
            s.armed = False  # PX4 disarms after landing
        if s.mode is FlightMode.MISSION and outcome in ("completed", "landed"):
            s.current_seq = max(len(self.missions.items) - 1, 0)
            self._send_mission_current()
        s.mode = FlightMode.HOLD

    # --- offboard ----------------------------------------------------------------------------

    def _setpoint(self, message: Any) -> None:
        if int(message.coordinate_frame) != 1 or int(message.type_mask) & 0b11_1100_0000:
            return  # only LOCAL_NED acceleration setpoints (not forces) are flown
        a = np.array([message.afx, message.afy, message.afz], dtype=float)
        if np.all(np.isfinite(a)):
            self.status.setpoint = _Setpoint(ned_to_enu(a), time.monotonic())

    def _loss_timeout_wall(self) -> float:
        return max(OFFBOARD_LOSS_S / self.settings.speed_up, OFFBOARD_LOSS_WALL_S)

    def _setpoint_fresh(self) -> bool:
        sp = self.status.setpoint
        return sp is not None and time.monotonic() - sp.wall <= self._loss_timeout_wall()

    def _latest_setpoint(self) -> FloatArray | None:
        sp = self.status.setpoint
        return sp.acceleration_enu if sp is not None else None

    def _offboard_watch(self) -> None:
        if self.status.mode is FlightMode.OFFBOARD and not self._setpoint_fresh():
            self.status.log.append("offboard setpoints lost: hold")
            self._enter(FlightMode.HOLD)

    # --- uploads -----------------------------------------------------------------------------

    def _accept_mission(self, items: tuple[RawItem, ...]) -> tuple[int, str] | None:
        if not items:
            self.status.current_seq = 0
            if self.status.mode is FlightMode.MISSION:
                self._enter(FlightMode.HOLD)
            return None
        try:
            self.builder.check_mission(items)
        except ConfigError as exc:
            return refusal_of(exc)
        self.status.current_seq = 0
        if self.status.mode is FlightMode.MISSION and self.engine.flying:
            self.missions.items = items
            self._enter(FlightMode.MISSION)  # a new mission mid-flight: fly it from its start
        return None
