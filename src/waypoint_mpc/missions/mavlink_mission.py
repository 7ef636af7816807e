"""MAVLink mission items (what QGroundControl's ``.plan`` and ``QGC WPL 110`` files hold) to
the scenario's mission, and back.

**Frames** (``MAV_FRAME``): 0 ``GLOBAL`` (altitude AMSL), 3 ``GLOBAL_RELATIVE_ALT``
(altitude above the home position), and their deprecated ``_INT`` twins 5 and 6. The
terrain frames 10 and 11 (altitude above the terrain below the item) are read only with a
terrain model: ``terrain="flat"`` (``import --terrain flat``) puts the ground everywhere at
the home position's altitude, so ``h = alt_home + alt`` as in frame 3; without one they are
refused, naming the option. Any other frame for an item with a position is refused. Items without a
position (a speed change) may carry any frame (QGroundControl writes 2, ``MISSION``).

**Positions**: ``(lat, lon, alt)`` becomes a local ENU point about the home position
(:mod:`waypoint_mpc.missions.geodetic`): ``h = alt`` (frame 0) or ``h = alt_home + alt``
(frame 3). The home is the ground: ``z = 0``. A null (NaN) altitude is refused; a null or
0/0 latitude and longitude, for take-off, landing and loiter, is the current position
(MAVLink's convention). The mission starts at rest ``START_HEIGHT_M`` (1 m) over the home
position (the route planner needs waypoints strictly above the ground); a landing ends the
same height over the landing spot. An item at the same place as the previous waypoint (within
``MERGE_DISTANCE_M``) adds no waypoint; its hold time adds to that waypoint's.

**Commands** (``MAV_CMD``):

==== ====================== ===========================================================
16   ``NAV_WAYPOINT``       a waypoint; ``param1`` (hold time [s]) becomes its hold
22   ``NAV_TAKEOFF``        a waypoint at the take-off altitude (climb from the start)
21   ``NAV_LAND``           a waypoint ``START_HEIGHT_M`` over the landing spot
20   ``NAV_RETURN_TO_LAUNCH`` back over home at the current altitude, then down to
                            ``START_HEIGHT_M``; later items are never flown (skipped,
                            with a warning)
19   ``NAV_LOITER_TIME``    a waypoint with a hold of ``param1`` seconds
93   ``NAV_DELAY``          a hold of ``param1`` seconds at the current waypoint
178  ``DO_CHANGE_SPEED``    ``param2`` [m/s] is the speed of the following legs (-1: no
                            change, -2: back to the mission speed; climb and descent
                            speeds, ``param1`` 2 or 3, are ignored with a warning)
195  ``DO_SET_ROI_LOCATION`` the heading that faces the location from the waypoint
201  ``DO_SET_ROI``         the same, for ``param1`` 3 (a location); other modes warn
==== ====================== ===========================================================

The mission flies one heading (``mission.heading_deg``, ENU: counter-clockwise from east):
the first region of interest, or the first yaw (``param4`` of 16, 21 and 22, compass
degrees clockwise from north: ``heading = 90 - yaw``), sets it; a later different one is
ignored with a warning. Any other navigation command (``NAV_*``, 16-99: loiter unlimited
or turns, spline waypoints, VTOL take-off and landing, ...) and ``DO_JUMP`` (177),
``DO_SET_HOME`` (179), ``DO_VTOL_TRANSITION`` (3000) change the path and are refused;
an unknown command that carries a position (a user waypoint, 31000-31009, or any
command not known to be position-free, in a global frame, with a latitude and longitude)
is refused too: the vehicle would fly to it. Every other command (camera, gimbal, servo,
conditions) is skipped with a warning.
``autoContinue: false`` warns (the vehicle would wait there for the pilot; the simulation
goes on).
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass, field

import numpy as np
from numpy.typing import NDArray

from waypoint_mpc.errors import ConfigError
from waypoint_mpc.missions.geodetic import (
    GeodeticOrigin,
    enu_to_geodetic,
    geodetic_to_enu,
    ground_to_enu,
    ground_to_geodetic,
)
from waypoint_mpc.missions.interchange_limits import MAX_MISSION_ITEMS

FloatArray = NDArray[np.float64]

START_HEIGHT_M = 1.0
"""The mission starts (and a landing ends) this high [m] over the ground."""
MERGE_DISTANCE_M = 1e-3
"""An item this close [m] to the previous waypoint adds no waypoint of its own."""
DEFAULT_SPEED = 5.0
"""Mission speed [m/s] when the file gives none (QGroundControl's default hover speed)."""

NAV_WAYPOINT = 16
NAV_LOITER_TIME = 19
NAV_RETURN_TO_LAUNCH = 20
NAV_LAND = 21
NAV_TAKEOFF = 22
NAV_DELAY = 93
DO_JUMP = 177
DO_CHANGE_SPEED = 178
DO_SET_HOME = 179
DO_SET_ROI_LOCATION = 195
DO_SET_ROI_NONE = 197
DO_SET_ROI = 201
DO_VTOL_TRANSITION = 3000

FRAME_GLOBAL = 0
FRAME_MISSION = 2
FRAME_GLOBAL_RELATIVE_ALT = 3
FRAME_GLOBAL_INT = 5
FRAME_GLOBAL_RELATIVE_ALT_INT = 6
FRAME_GLOBAL_TERRAIN_ALT = 10
FRAME_GLOBAL_TERRAIN_ALT_INT = 11

COMMAND_NAMES = {
    16: "NAV_WAYPOINT",
    17: "NAV_LOITER_UNLIM",
    18: "NAV_LOITER_TURNS",
    19: "NAV_LOITER_TIME",
    20: "NAV_RETURN_TO_LAUNCH",
    21: "NAV_LAND",
    22: "NAV_TAKEOFF",
    31: "NAV_LOITER_TO_ALT",
    82: "NAV_SPLINE_WAYPOINT",
    84: "NAV_VTOL_TAKEOFF",
    85: "NAV_VTOL_LAND",
    93: "NAV_DELAY",
    112: "CONDITION_DELAY",
    115: "CONDITION_YAW",
    177: "DO_JUMP",
    178: "DO_CHANGE_SPEED",
    179: "DO_SET_HOME",
    183: "DO_SET_SERVO",
    189: "DO_LAND_START",
    195: "DO_SET_ROI_LOCATION",
    197: "DO_SET_ROI_NONE",
    201: "DO_SET_ROI",
    203: "DO_DIGICAM_CONTROL",
    205: "DO_MOUNT_CONTROL",
    206: "DO_SET_CAM_TRIGG_DIST",
    530: "SET_CAMERA_MODE",
    2000: "IMAGE_START_CAPTURE",
    2001: "IMAGE_STOP_CAPTURE",
    2500: "VIDEO_START_CAPTURE",
    2501: "VIDEO_STOP_CAPTURE",
    3000: "DO_VTOL_TRANSITION",
}
_POSITIONAL = {NAV_WAYPOINT, NAV_TAKEOFF, NAV_LAND, NAV_LOITER_TIME}
_USER_POSITION_COMMANDS = range(31000, 31010)
"""``MAV_CMD_WAYPOINT_USER_1..5`` and ``MAV_CMD_SPATIAL_USER_1..5``: user-defined items
whose params 5-7 are a position (MAVLink's common.xml)."""
_NO_POSITION_COMMANDS = frozenset(
    {112, 113, 114, 115, 176, 180, 181, 182, 183, 184, 194, 197, 200, 202, 203, 204, 205, 206}
    | {214, 220, 221, 222, 530, 531, 2000, 2001, 2003, 2004, 2500, 2501, 2502, 2503, 2504}
    | {189}  # DO_LAND_START: a marker; the vehicle does not fly to its position
    | set(range(31010, 31015))  # MAV_CMD_USER_1..5: user commands without a position
)
"""Commands known to carry no position in params 5-7 (conditions, camera, gimbal, servo,
relay, ...): skipped with a warning whatever those params hold."""
_POSITION_FRAMES = {0, 3, 5, 6, 10, 11}
"""Global frames: an item in one, with a latitude and longitude, is at a place."""
_PATH_CHANGING = {DO_JUMP, DO_SET_HOME, DO_VTOL_TRANSITION}
_FRAMES_AMSL = {FRAME_GLOBAL, FRAME_GLOBAL_INT}
_FRAMES_RELATIVE = {FRAME_GLOBAL_RELATIVE_ALT, FRAME_GLOBAL_RELATIVE_ALT_INT}
_FRAMES_TERRAIN = {FRAME_GLOBAL_TERRAIN_ALT, FRAME_GLOBAL_TERRAIN_ALT_INT}


def command_name(command: int) -> str:
    return f"{command} ({COMMAND_NAMES[command]})" if command in COMMAND_NAMES else str(command)


@dataclass(frozen=True, slots=True)
class MissionItem:
    """One MAVLink mission item.

    Attributes:
        label: where it is in its file, for messages (``mission.items.3``, ``line 5``).
        command: ``MAV_CMD``.
        frame: ``MAV_FRAME``.
        params: ``param1..param4, x (lat), y (lon), z (alt)``; None for null / NaN.
        autocontinue: go on to the next item by itself.
        altitude_mode: see below.
    """

    label: str
    command: int
    frame: int
    params: tuple[float | None, ...]
    autocontinue: bool = True
    altitude_mode: int | None = None
    """QGroundControl's ``AltitudeMode`` when it set the frame (3: "calculated above
    terrain", read as frame 10 with the item's ``Altitude``), for messages."""


@dataclass(slots=True)
class ImportedMission:
    """A mission read from mission items, in the local ENU frame about ``origin``.

    Attributes:
        origin: the home position (the ENU origin; the ground is z = 0).
        waypoints: the waypoints [m], the start first.
        sources: the item each waypoint came from (``home`` for the start).
        leg_speeds: per leg, the speed [m/s] or None (the mission speed).
        holds_s: per waypoint, the hold time [s].
        speed: the mission speed [m/s].
        heading_deg: the heading [deg], ENU (counter-clockwise from east).
        warnings: what was skipped or ignored, each naming its item.
        items: how many items were read.
    """

    origin: GeodeticOrigin
    waypoints: list[tuple[float, float, float]]
    sources: list[str]
    leg_speeds: list[float | None]
    holds_s: list[float]
    speed: float
    heading_deg: float = 0.0
    warnings: list[str] = field(default_factory=list)
    items: int = 0

    def mission_dict(self) -> dict[str, object]:
        """The scenario's ``mission`` section."""
        speeds = [None if s is None or s == self.speed else float(s) for s in self.leg_speeds]
        return {
            "waypoints": [[float(c) for c in w] for w in self.waypoints],
            "speed": float(self.speed),
            "heading_deg": float(self.heading_deg),
            "leg_speeds": speeds if any(s is not None for s in speeds) else None,
            "holds_s": [float(h) for h in self.holds_s] if any(self.holds_s) else None,
        }


TERRAIN_MODELS = ("flat",)
"""The terrain models items above terrain can be read with (``import --terrain``)."""


def interpret_items(
    items: Sequence[MissionItem],
    origin: GeodeticOrigin,
    speed: float,
    terrain: str | None = None,
    start: Sequence[float] | None = None,
) -> ImportedMission:
    """The mission of ``items`` flown from ``origin`` at ``speed`` (module docstring);
    ``terrain`` (None or ``"flat"``) reads the items given above terrain; ``start`` [m]
    (ENU) is where the vehicle starts (default ``START_HEIGHT_M`` over the origin; a
    served vehicle starts a mission where it is).

    Raises:
        ConfigError: an item that cannot be flown faithfully, naming it (``field``).
    """
    if len(items) > MAX_MISSION_ITEMS:
        raise ConfigError(
            "mission.items",
            f"{len(items)} items",
            f"a mission may hold at most {MAX_MISSION_ITEMS} items; split it",
        )
    mission = ImportedMission(
        origin=origin,
        waypoints=[
            (0.0, 0.0, START_HEIGHT_M)
            if start is None
            else (float(start[0]), float(start[1]), float(start[2]))
        ],
        sources=["home"],
        leg_speeds=[],
        holds_s=[0.0],
        speed=speed,
        items=len(items),
    )
    state = _State(mission, terrain=terrain)
    for item in items:
        if state.ended_by is not None:
            mission.warnings.append(
                f"{item.label}: {command_name(item.command)} after the return to launch at "
                f"{state.ended_by}: never flown; skipped"
            )
            continue
        state.apply(item)
        if not item.autocontinue:
            mission.warnings.append(
                f"{item.label}: autoContinue is false (the vehicle would wait for the pilot "
                "there); the simulated mission goes on"
            )
    if len(mission.waypoints) < 2:
        raise ConfigError(
            "mission.items", len(items), "no item moves the vehicle: a mission needs a waypoint"
        )
    return mission


@dataclass(slots=True)
class _State:
    mission: ImportedMission
    speed: float | None = None
    heading_from: str | None = None
    ended_by: str | None = None
    terrain: str | None = None

    def add(self, point: FloatArray, source: str, hold: float = 0.0) -> None:
        m = self.mission
        if math.dist(m.waypoints[-1], point) <= MERGE_DISTANCE_M:
            m.holds_s[-1] += hold
            return
        m.waypoints.append((float(point[0]), float(point[1]), float(point[2])))
        m.sources.append(source)
        m.holds_s.append(hold)
        m.leg_speeds.append(self.speed)

    def apply(self, item: MissionItem) -> None:
        command = item.command
        if command in _POSITIONAL:
            self._positional(item)
        elif command == NAV_RETURN_TO_LAUNCH:
            last = self.mission.waypoints[-1]
            self.add(np.array([0.0, 0.0, last[2]]), item.label)
            self.add(np.array([0.0, 0.0, START_HEIGHT_M]), item.label)
            self.ended_by = item.label
        elif command == NAV_DELAY:
            delay = item.params[0]
            if delay is None or not delay >= 0.0:
                raise ConfigError(
                    item.label,
                    delay,
                    f"{command_name(command)}: only a delay in seconds (param1 >= 0) is "
                    "supported, not a time of day",
                )
            self.mission.holds_s[-1] += float(delay)
        elif command == DO_CHANGE_SPEED:
            self._speed(item)
        elif command in (DO_SET_ROI_LOCATION, DO_SET_ROI):
            self._roi(item)
        elif 16 <= command < 100 or command in _PATH_CHANGING:
            raise ConfigError(
                item.label,
                command_name(command),
                "this command changes the path in a way the mission model cannot fly "
                "(supported: 16, 19, 20, 21, 22, 93, 178, 195, 201); replace it with "
                "waypoints in the ground station",
            )
        elif _carries_position(item):
            lat, lon, alt = item.params[4:7]
            raise ConfigError(
                item.label,
                f"{command_name(command)} at lat, lon, alt = {[lat, lon, alt]} (frame "
                f"{item.frame})",
                "an unknown command that carries a position (params 5-7 in a global frame, "
                "or a user waypoint 31000-31009): the vehicle would fly to it, and skipping it "
                "would lose that place; replace it with a waypoint (16) in the ground station",
            )
        else:
            self.mission.warnings.append(
                f"{item.label}: command {command_name(command)} does not change the path; ignored"
            )

    def _positional(self, item: MissionItem) -> None:
        command, p = item.command, item.params
        point = self._position(item)
        hold = 0.0
        if command in (NAV_WAYPOINT, NAV_LOITER_TIME):
            hold = 0.0 if p[0] is None else float(p[0])
            if not hold >= 0.0:
                raise ConfigError(item.label, hold, "the hold time (param1) must be >= 0 [s]")
        if command in (NAV_WAYPOINT, NAV_TAKEOFF, NAV_LAND) and p[3] is not None:
            self._heading(90.0 - float(p[3]), item.label, "yaw (param4)")
        self.add(point, item.label, hold)

    def _position(self, item: MissionItem) -> FloatArray:
        """The ENU point of an item's ``(lat, lon, alt)`` (module docstring). A landing is
        ``START_HEIGHT_M`` over the ground point below its latitude and longitude; the
        current position (take-off, landing, loiter without one) is straight above or
        below the previous waypoint."""
        frame, (lat, lon, alt) = item.frame, item.params[4:7]
        origin = self.mission.origin
        if frame in _FRAMES_TERRAIN and self.terrain is None:
            given = (
                f"QGroundControl AltitudeMode {item.altitude_mode} (calculated above terrain, "
                f"{alt:g} m) with no AMSL altitude"
                if item.altitude_mode is not None
                else f"frame {frame}"
            )
            raise ConfigError(
                item.label,
                given,
                f"{command_name(item.command)}: the altitude is above terrain and no terrain "
                "model is loaded; pass --terrain flat to read it above a flat ground at the "
                "home position's altitude, or give altitudes relative to home (frame 3) or "
                "AMSL (frame 0)",
            )
        if (
            frame not in _FRAMES_AMSL
            and frame not in _FRAMES_RELATIVE
            and frame not in _FRAMES_TERRAIN
        ):
            raise ConfigError(
                item.label,
                f"frame {frame}",
                f"{command_name(item.command)}: unsupported frame; only 0 (AMSL) and 3 "
                "(relative to home) are read",
            )
        land = item.command == NAV_LAND
        if alt is None and not land:
            raise ConfigError(
                item.label, None, f"{command_name(item.command)}: the altitude is null"
            )
        current = (lat is None or lon is None or (lat == 0.0 and lon == 0.0)) and item.command in (
            NAV_TAKEOFF,
            NAV_LAND,
            NAV_LOITER_TIME,
        )
        previous = np.array(self.mission.waypoints[-1])
        if current:
            if land:
                return np.array([previous[0], previous[1], START_HEIGHT_M])
            assert alt is not None
            here = enu_to_geodetic(origin, [previous])[0]
            h = alt if frame in _FRAMES_AMSL else origin.alt + alt
            z = geodetic_to_enu(origin, here[0], here[1], h)[0, 2]
            return np.array([previous[0], previous[1], z])
        if lat is None or lon is None:
            raise ConfigError(item.label, [lat, lon], "the latitude or longitude is null")
        if not (-90.0 <= lat <= 90.0 and -180.0 <= lon <= 180.0):
            raise ConfigError(item.label, [lat, lon], "latitude or longitude out of range [deg]")
        if land:
            x, y = ground_to_enu(origin, [lat], [lon])[0]
            return np.array([x, y, START_HEIGHT_M])
        assert alt is not None
        h = alt if frame in _FRAMES_AMSL else origin.alt + alt
        return geodetic_to_enu(origin, lat, lon, h)[0]

    def _speed(self, item: MissionItem) -> None:
        kind, value = item.params[0], item.params[1]
        if kind in (2.0, 3.0):
            self.mission.warnings.append(
                f"{item.label}: {command_name(item.command)} sets a climb or descent speed; ignored"
            )
            return
        if value is None or value == -1.0:
            return
        if value == -2.0:
            self.speed = None
            return
        if not value > 0.0:
            raise ConfigError(item.label, value, "a speed (param2) must be > 0 [m/s]")
        self.speed = float(value)

    def _roi(self, item: MissionItem) -> None:
        if item.command == DO_SET_ROI and item.params[0] != 3.0:
            mode = item.params[0]
            self.mission.warnings.append(
                f"{item.label}: {command_name(item.command)} mode {mode} is not a location "
                "(only mode 3 is read); ignored"
            )
            return
        lat, lon = item.params[4:6]
        if lat is None or lon is None:
            raise ConfigError(item.label, [lat, lon], "the region of interest has no position")
        here = self.mission.waypoints[-1]
        target = geodetic_to_enu(self.mission.origin, lat, lon, self.mission.origin.alt)[0]
        dx, dy = float(target[0] - here[0]), float(target[1] - here[1])
        if math.hypot(dx, dy) < 1e-6:
            self.mission.warnings.append(
                f"{item.label}: the region of interest is right above or below the "
                "vehicle; no heading; ignored"
            )
            return
        self._heading(math.degrees(math.atan2(dy, dx)), item.label, "region of interest")

    def _heading(self, heading: float, label: str, what: str) -> None:
        heading = _wrap(heading)
        m = self.mission
        if self.heading_from is None:
            m.heading_deg = heading
            self.heading_from = label
        elif abs(_wrap(heading - m.heading_deg)) > 1e-9:
            m.warnings.append(
                f"{label}: {what} asks for heading {heading:.1f} deg, but the mission flies "
                f"one heading, {m.heading_deg:.1f} deg (from {self.heading_from}); ignored"
            )


def _carries_position(item: MissionItem) -> bool:
    """Whether a command this module does not read holds a position: a user waypoint
    (31000-31009), or any command not known to be position-free whose frame is global and
    whose latitude and longitude are given (not null, not both 0: MAVLink's "unset")."""
    if item.command in _USER_POSITION_COMMANDS:
        return True
    if item.command in _NO_POSITION_COMMANDS or item.frame not in _POSITION_FRAMES:
        return False
    lat, lon = item.params[4], item.params[5]
    return lat is not None and lon is not None and not (lat == 0.0 and lon == 0.0)


def _wrap(angle_deg: float) -> float:
    """``angle`` in (-180, 180] [deg]."""
    wrapped = math.fmod(angle_deg, 360.0)
    if wrapped > 180.0:
        wrapped -= 360.0
    elif wrapped <= -180.0:
        wrapped += 360.0
    return wrapped + 0.0


# --- writing ---------------------------------------------------------------------------------


@dataclass(frozen=True, slots=True)
class RouteToWrite:
    """A route to write as mission items, in the local ENU frame about ``origin``.

    Attributes:
        waypoints: (K, 3) [m]; row 0 is the start.
        leg_speeds: K - 1 speeds [m/s] (the effective speed of each leg).
        holds_s: K hold times [s].
        speed: the mission speed [m/s].
        heading_deg: the mission heading [deg], ENU.
    """

    origin: GeodeticOrigin
    waypoints: FloatArray
    leg_speeds: tuple[float, ...]
    holds_s: tuple[float, ...]
    speed: float
    heading_deg: float


def route_items(route: RouteToWrite, leading_speed: bool) -> tuple[list[MissionItem], list[str]]:
    """Mission items that fly ``route`` from the home position (its origin), and warnings.

    The start (row 0) is the home position when it is ``START_HEIGHT_M`` over the origin;
    otherwise it is written as the first waypoint (with a warning: a vehicle starts where it
    is, at home). The first row after it becomes a take-off (22) when it is straight above
    the start, the last a landing (21) when it is ``START_HEIGHT_M`` over the ground; every
    other row a waypoint (16) with its hold in ``param1``. A speed change (178) precedes each
    leg whose speed differs from the one before (``leading_speed``: also the first leg's,
    for formats that carry no mission speed). Every position item gets the mission heading
    as its yaw (``param4``, compass degrees). Altitudes are relative to home (frame 3).
    """
    w = np.asarray(route.waypoints, dtype=float)
    geo = enu_to_geodetic(route.origin, w)
    yaw = (90.0 - route.heading_deg) % 360.0
    items: list[MissionItem] = []
    warnings: list[str] = []
    home = np.array([0.0, 0.0, START_HEIGHT_M])
    start_is_home = bool(np.linalg.norm(w[0] - home) <= 1e-6)
    current = route.speed
    if leading_speed:
        items.append(_speed_item(route.speed))

    def position(command: int, row: int, hold: float = 0.0) -> None:
        lat, lon, h = geo[row]
        z = h - route.origin.alt
        if command == NAV_LAND:  # over the ground point below (see _State._position)
            (lat, lon), z = ground_to_geodetic(route.origin, w[row, :2])[0], 0.0
        p4 = None if command == NAV_LOITER_TIME else yaw
        items.append(
            MissionItem(
                f"row {row}",
                command,
                FRAME_GLOBAL_RELATIVE_ALT,
                (hold, 0.0, 0.0, p4, float(lat), float(lon), float(z)),
            )
        )

    if not start_is_home:
        warnings.append(
            f"the start {w[0].round(3).tolist()} m is not {START_HEIGHT_M:g} m over the "
            "origin: written as the first waypoint (a vehicle starts where it stands)"
        )
        position(NAV_WAYPOINT, 0, route.holds_s[0])
    elif route.holds_s[0] > 0.0:
        position(NAV_LOITER_TIME, 0, route.holds_s[0])  # merges into the start on reading
    last = w.shape[0] - 1
    for row in range(1, w.shape[0]):
        leg_speed = route.leg_speeds[row - 1]
        if leg_speed != current:
            items.append(_speed_item(leg_speed))
            current = leg_speed
        hold = route.holds_s[row]
        if hold > 0.0:
            position(NAV_WAYPOINT, row, hold)
        elif row == 1 and start_is_home and float(np.hypot(*(w[1, :2] - w[0, :2]))) <= 1e-6:
            position(NAV_TAKEOFF, row)
        elif row == last and abs(w[row, 2] - START_HEIGHT_M) <= 1e-9:
            position(NAV_LAND, row)
        else:
            position(NAV_WAYPOINT, row)
    return items, warnings


def _speed_item(speed: float) -> MissionItem:
    # QGroundControl's speed section: ground speed (1) for multirotors, no throttle change.
    return MissionItem(
        "speed", DO_CHANGE_SPEED, FRAME_MISSION, (1.0, speed, -1.0, 0.0, 0.0, 0.0, 0.0)
    )
