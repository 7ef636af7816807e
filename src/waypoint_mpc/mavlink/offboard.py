"""The controller as an offboard client: our MPC drives any MAVLink vehicle (PX4
conventions) with acceleration setpoints, reading its telemetry as the measured state.

The recipe (PX4's offboard rules, docs/mavlink.md "Offboard"):

1. wait for the autopilot's HEARTBEAT and its first ``LOCAL_POSITION_NED``;
2. plan the scenario's route (from the vehicle's position) and build its controller;
3. stream setpoints (a hover: zero acceleration) for :data:`STREAM_BEFORE_S` before
   asking for anything (PX4 refuses offboard mode without a stream), then arm and switch
   to offboard (``DO_SET_MODE``, PX4 main mode 6);
4. each time a new state arrives (``LOCAL_POSITION_NED``, NED, converted to ENU here), step
   the controller and send its acceleration as ``SET_POSITION_TARGET_LOCAL_NED`` (ENU to
   NED here; position, velocity and yaw ignored by the type mask); when no new state comes,
   repeat the last setpoint at least every controller period, so the stream never falls
   below PX4's 2 Hz;
5. once the mission is complete (last waypoint reached, settled as ``simulate`` settles),
   switch to hold (AUTO.LOITER) and stop streaming.

Times are the vehicle's (``time_boot_ms``): against a vehicle served ``speed_up`` times
faster than real time, pass the same ``speed_up`` so the keep-alive follows its clock.
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from waypoint_mpc.errors import ConfigError
from waypoint_mpc.guidance.controller import GuidanceController
from waypoint_mpc.mavlink.codec import PX4_MAIN_AUTO, PX4_MAIN_OFFBOARD, dialect
from waypoint_mpc.mavlink.endpoint import Endpoint, EndpointAddress, Peer
from waypoint_mpc.mavlink.telemetry import enu_to_ned, ned_to_enu
from waypoint_mpc.scenarios.schema import Scenario
from waypoint_mpc.simulation import SimulationConfig, default_time_limit

FloatArray = NDArray[np.float64]

STREAM_BEFORE_S = 1.0
"""Setpoints stream this long [s] (the vehicle's time) before offboard mode is asked for."""
CONNECT_TIMEOUT_S = 10.0
"""[s] of wall time to hear the vehicle's heartbeat and position, and each command's ack."""
ACCELERATION_ONLY = 0b0000_1100_0011_1111
"""SET_POSITION_TARGET_LOCAL_NED type mask: ignore position, velocity, yaw, yaw rate."""
MAV_FRAME_LOCAL_NED = 1
MODE_FLAG_CUSTOM = 1
AUTO_LOITER = 3


@dataclass(frozen=True, slots=True)
class OffboardResult:
    """How an offboard flight went: ``completed`` (the mission's last waypoint reached and
    settled), the waypoints reached of the total, the vehicle's time flown [s], and every
    measured position [m] (ENU, (n, 3))."""

    completed: bool
    waypoints_reached: int
    waypoints_total: int
    duration_s: float
    positions: FloatArray
    message: str


class OffboardClient:
    """Flies ``scenario``'s mission on the vehicle at ``address`` (module docstring)."""

    def __init__(self, scenario: Scenario, address: EndpointAddress, speed_up: float = 1.0):
        self.scenario = scenario
        self.speed_up = speed_up
        self.endpoint = Endpoint(address, system_id=245, component_id=191)
        self.vehicle: Peer | None = None
        self.target = (1, 1)
        self.position = np.zeros(3)
        self.velocity = np.zeros(3)
        self.vehicle_time = -1.0
        self._new_state = False
        self._acks: dict[int, int] = {}
        self.vehicle_mode: int | None = None
        """The vehicle's PX4 main mode, from its heartbeats."""
        self._last_heartbeat = 0.0

    def close(self) -> None:
        self.endpoint.close()

    # --- the link ----------------------------------------------------------------------------

    def _pump(self, wait: float) -> None:
        m = dialect()
        now = time.monotonic()
        if now - self._last_heartbeat >= 1.0:
            self._last_heartbeat = now
            self.endpoint.send(m.MAVLink_heartbeat_message(18, 8, 0, 0, 4, 3))  # onboard
        for peer, message in self.endpoint.poll(wait):
            kind = message.get_type()
            if kind == "HEARTBEAT" and message.autopilot != 8:
                if self.vehicle is None:
                    self.vehicle = peer
                    self.target = (message.get_srcSystem(), message.get_srcComponent())
                if peer is self.vehicle:
                    self.vehicle_mode = (int(message.custom_mode) >> 16) & 0xFF
            elif kind == "LOCAL_POSITION_NED":
                t = message.time_boot_ms / 1000.0
                if t > self.vehicle_time:
                    self.vehicle_time = t
                    self.position = ned_to_enu(np.array([message.x, message.y, message.z]))
                    self.velocity = ned_to_enu(np.array([message.vx, message.vy, message.vz]))
                    self._new_state = True
            elif kind == "COMMAND_ACK":
                self._acks[int(message.command)] = int(message.result)

    def _wait_for(self, what: str, ready: object) -> None:
        deadline = time.monotonic() + CONNECT_TIMEOUT_S
        while not ready():  # type: ignore[operator]
            if time.monotonic() > deadline:
                raise ConfigError("--mavlink", str(self.endpoint.address), f"no {what}")
            self._pump(0.01)

    def _send_setpoint(self, acceleration_enu: FloatArray) -> None:
        m = dialect()
        a = enu_to_ned(acceleration_enu)
        self.endpoint.send(
            m.MAVLink_set_position_target_local_ned_message(
                int(max(self.vehicle_time, 0.0) * 1000) & 0xFFFFFFFF,
                *self.target,
                MAV_FRAME_LOCAL_NED,
                ACCELERATION_ONLY,
                0.0,
                0.0,
                0.0,
                0.0,
                0.0,
                0.0,
                float(a[0]),
                float(a[1]),
                float(a[2]),
                0.0,
                0.0,
            )
        )

    def _command(self, command: int, *params: float) -> int:
        """Send COMMAND_LONG and wait for its ack (hover setpoints streaming meanwhile)."""
        m = dialect()
        self._acks.pop(command, None)
        p = [*params, *([0.0] * (7 - len(params)))]
        self.endpoint.send(m.MAVLink_command_long_message(*self.target, command, 0, *p))
        deadline = time.monotonic() + CONNECT_TIMEOUT_S
        while command not in self._acks:
            if time.monotonic() > deadline:
                raise ConfigError("--mavlink", str(self.endpoint.address), f"no ack to {command}")
            self._send_setpoint(np.zeros(3))
            self._pump(self._keepalive_s())
        return self._acks[command]

    def _keepalive_s(self) -> float:
        """Wall seconds between setpoints when no state arrives: one controller period of
        the vehicle's time (well above PX4's 2 Hz)."""
        return self.scenario.controller.period / self.speed_up

    # --- the flight --------------------------------------------------------------------------

    def fly(self) -> OffboardResult:
        from waypoint_mpc.scenarios.routes import flight_plan

        self._wait_for("heartbeat from an autopilot", lambda: self.vehicle is not None)
        self._wait_for("LOCAL_POSITION_NED", lambda: self.vehicle_time >= 0.0)
        controller = flight_plan(self.scenario).build_controller(self.scenario)
        controller.reset(self.position.copy(), self.velocity.copy())
        streamed_from = self.vehicle_time
        while self.vehicle_time - streamed_from < STREAM_BEFORE_S:
            self._send_setpoint(np.zeros(3))
            self._pump(self._keepalive_s())
        for command, params in (
            (400, (1.0,)),
            (176, (float(MODE_FLAG_CUSTOM), float(PX4_MAIN_OFFBOARD), 0.0)),
        ):
            result = self._command(command, *params)
            if result != 0:
                raise ConfigError(
                    "offboard", command, f"the vehicle refused it (MAV_RESULT {result})"
                )
        try:
            return self._follow(controller)
        finally:
            self._command(176, float(MODE_FLAG_CUSTOM), float(PX4_MAIN_AUTO), float(AUTO_LOITER))

    def _follow(self, controller: GuidanceController) -> OffboardResult:
        config = self.scenario.build_simulation_config()
        limit = config.max_time or default_time_limit(controller)
        mission = controller.mission
        last = mission.waypoints[mission.n_waypoints - 1]
        start = self.vehicle_time
        positions: list[FloatArray] = [self.position.copy()]
        settled_since: float | None = None
        command = np.zeros(3)
        finished = False
        passed = 1
        last_sent = time.monotonic()
        self.vehicle_mode = PX4_MAIN_OFFBOARD  # acknowledged; its heartbeats say so next
        while self.vehicle_time - start < limit:
            if self.vehicle_mode != PX4_MAIN_OFFBOARD:  # its failsafe, or a pilot's switch
                total = mission.n_waypoints
                return self._result(False, passed, total, start, positions, "left offboard")
            if self._new_state:
                self._new_state = False
                out = controller.step(self.position.copy(), self.velocity.copy())
                command = out.command.acceleration
                finished = out.diagnostics.finished
                passed = out.diagnostics.target + (1 if finished else 0)
                positions.append(self.position.copy())
                self._send_setpoint(command)
                last_sent = time.monotonic()
                settled_since = _settle(
                    self, config, last, mission.detection_radius, finished, settled_since
                )
                if (
                    settled_since is not None
                    and self.vehicle_time - settled_since >= config.settle_time - 1e-9
                ):
                    return self._result(
                        True, passed, mission.n_waypoints, start, positions, "completed"
                    )
            elif time.monotonic() - last_sent >= self._keepalive_s():
                self._send_setpoint(command)
                last_sent = time.monotonic()
            self._pump(self._keepalive_s() / 4.0)
        return self._result(False, passed, mission.n_waypoints, start, positions, "time limit")

    def _result(
        self,
        completed: bool,
        passed: int,
        total: int,
        start: float,
        positions: list[FloatArray],
        message: str,
    ) -> OffboardResult:
        return OffboardResult(
            completed,
            min(passed, total),
            total,
            self.vehicle_time - start,
            np.array(positions),
            message,
        )


def _settle(
    client: OffboardClient,
    config: SimulationConfig,
    last: FloatArray,
    radius: float,
    finished: bool,
    since: float | None,
) -> float | None:
    """When the vehicle began to stay settled at the last waypoint (as ``simulate``'s
    settle watch), or None while it is not."""
    near = float(np.linalg.norm(client.position - last)) <= radius
    slow = float(np.linalg.norm(client.velocity)) <= config.settle_speed
    if not (finished and near and slow):
        return None
    return client.vehicle_time if since is None else since


def fly_offboard(
    scenario: Scenario, address: EndpointAddress, speed_up: float = 1.0
) -> OffboardResult:
    """Fly ``scenario``'s mission on the vehicle at ``address`` (module docstring)."""
    if not (math.isfinite(speed_up) and speed_up > 0.0):
        raise ConfigError("--speed-up", speed_up, "must be a number > 0")
    client = OffboardClient(scenario, address, speed_up)
    try:
        return client.fly()
    finally:
        client.close()
