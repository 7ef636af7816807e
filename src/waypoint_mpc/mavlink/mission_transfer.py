"""The MAVLink mission protocol, vehicle side: upload, download, clear (docs/mavlink.md).

**Upload** (``MISSION_COUNT``, then the vehicle asks for each item with
``MISSION_REQUEST_INT`` and the client answers ``MISSION_ITEM_INT``; ``MISSION_ITEM`` is
read too): one upload at a time (another client's ``MISSION_COUNT`` meanwhile is answered
``MAV_MISSION_DENIED``). An item is checked as it arrives: a latitude outside [-90, 90]
is ``MAV_MISSION_INVALID_PARAM5_X``, a longitude outside [-180, 180]
``MAV_MISSION_INVALID_PARAM6_Y``, a command the mission model refuses (a path-changing
one, :mod:`waypoint_mpc.missions.mavlink_mission`) ``MAV_MISSION_UNSUPPORTED``, a
position in a frame it does not read ``MAV_MISSION_UNSUPPORTED_FRAME``; the whole list is
then read as ``import`` reads a file (any refusal left is ``MAV_MISSION_INVALID``). An item
not answered within the item timeout is asked for again, up to :data:`ITEM_RETRIES`
times; then the transfer is cancelled (``MAV_MISSION_OPERATION_CANCELLED``). Only a
complete, accepted list replaces the mission: a half-uploaded one is never flown.

**Download** (``MISSION_REQUEST_LIST``, ``MISSION_COUNT``, ``MISSION_REQUEST_INT`` /
``MISSION_REQUEST`` per item): the stored items exactly as uploaded (type 0), the
obstacles' footprints as exclusion polygons (type 1, the geofence, so the ground station
draws them), no rally points (type 2). Each client downloads from its own snapshot.
"""

from __future__ import annotations

import math
import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from typing import Any

from waypoint_mpc.errors import ConfigError
from waypoint_mpc.mavlink.codec import dialect
from waypoint_mpc.mavlink.endpoint import Peer
from waypoint_mpc.missions.geodetic import GeodeticOrigin
from waypoint_mpc.missions.interchange_limits import MAX_MISSION_ITEMS
from waypoint_mpc.missions.mavlink_mission import (
    COMMAND_NAMES,
    DO_JUMP,
    DO_SET_HOME,
    DO_VTOL_TRANSITION,
    NAV_DELAY,
    NAV_LAND,
    NAV_LOITER_TIME,
    NAV_RETURN_TO_LAUNCH,
    NAV_TAKEOFF,
    NAV_WAYPOINT,
    ImportedMission,
    MissionItem,
    interpret_items,
)

ITEM_TIMEOUT_S = 0.5
"""An item not received this long [s] after it was asked for is asked for again."""
ITEM_RETRIES = 5
"""After this many unanswered requests in a row, the upload is cancelled."""
MISSION_TYPE_MISSION = 0
MISSION_TYPE_FENCE = 1
MISSION_TYPE_RALLY = 2
FENCE_VERTEX_EXCLUSION = 5002
"""``MAV_CMD_NAV_FENCE_POLYGON_VERTEX_EXCLUSION``: param1 is the polygon's vertex count."""

_NAV_READ = {NAV_WAYPOINT, NAV_LOITER_TIME, NAV_RETURN_TO_LAUNCH, NAV_LAND, NAV_TAKEOFF, NAV_DELAY}
_POSITION_FRAMES = {0, 3, 5, 6, 10, 11}


@dataclass(frozen=True, slots=True)
class RawItem:
    """One mission item as it travelled (``MISSION_ITEM_INT`` fields): downloads return it
    unchanged. ``x``, ``y``: latitude and longitude [deg * 1e7] in a global frame."""

    seq: int
    frame: int
    command: int
    current: int
    autocontinue: int
    params: tuple[float, float, float, float]
    x: int
    y: int
    z: float

    def mission_item(self) -> MissionItem:
        """The item as the mission model reads it (``item SEQ`` in its messages)."""

        def value(v: float) -> float | None:
            return None if math.isnan(v) else float(v)

        global_frame = self.frame in _POSITION_FRAMES
        lat = self.x * 1e-7 if global_frame else float(self.x)
        lon = self.y * 1e-7 if global_frame else float(self.y)
        return MissionItem(
            f"item {self.seq}",
            self.command,
            self.frame,
            (*(value(p) for p in self.params), lat, lon, value(self.z)),
            bool(self.autocontinue),
        )


def read_items(
    items: Sequence[RawItem],
    origin: GeodeticOrigin,
    speed: float,
    first: int = 0,
    start: Sequence[float] | None = None,
) -> ImportedMission:
    """The mission flown from item ``first`` on, from ``start`` [m] (ENU), as ``import``
    reads a file."""
    return interpret_items([i.mission_item() for i in items[first:]], origin, speed, start=start)


def item_error(item: RawItem) -> int | None:
    """The ``MAV_MISSION_RESULT`` refusing ``item`` as it arrives, or None (module docs)."""
    m = dialect()
    global_frame = item.frame in _POSITION_FRAMES
    positional = item.command in _NAV_READ and item.command not in (NAV_DELAY,)
    if 16 <= item.command < 100 and item.command not in _NAV_READ:
        return int(m.MAV_MISSION_UNSUPPORTED)
    if item.command in (DO_JUMP, DO_SET_HOME, DO_VTOL_TRANSITION):
        return int(m.MAV_MISSION_UNSUPPORTED)
    if positional and item.command != NAV_RETURN_TO_LAUNCH and not global_frame:
        return int(m.MAV_MISSION_UNSUPPORTED_FRAME)
    if global_frame and not -90.0 <= item.x * 1e-7 <= 90.0:
        return int(m.MAV_MISSION_INVALID_PARAM5_X)
    if global_frame and not -180.0 <= item.y * 1e-7 <= 180.0:
        return int(m.MAV_MISSION_INVALID_PARAM6_Y)
    if positional and item.command != NAV_LAND and math.isnan(item.z):
        return int(m.MAV_MISSION_INVALID_PARAM7)
    return None


def raw_item(message: Any) -> RawItem:
    """A ``MISSION_ITEM_INT`` or (float) ``MISSION_ITEM`` message as a :class:`RawItem`."""
    x, y = message.x, message.y
    if message.get_type() == "MISSION_ITEM":
        global_frame = message.frame in _POSITION_FRAMES
        scale = 1e7 if global_frame else 1.0
        x = _clamped_int(x * scale) if math.isfinite(x) else 0
        y = _clamped_int(y * scale) if math.isfinite(y) else 0
    return RawItem(
        int(message.seq),
        int(message.frame),
        int(message.command),
        int(message.current),
        int(message.autocontinue),
        (
            float(message.param1),
            float(message.param2),
            float(message.param3),
            float(message.param4),
        ),
        int(x),
        int(y),
        float(message.z),
    )


def _clamped_int(value: float) -> int:
    return int(max(-(2**31), min(2**31 - 1, round(value))))


@dataclass(slots=True)
class _Upload:
    peer: Peer
    count: int
    items: list[RawItem] = field(default_factory=list)
    asked_at: float = 0.0
    retries: int = 0


@dataclass(slots=True)
class MissionProtocol:
    """The vehicle's side of the mission protocol.

    Args:
        send: sends a message to a peer.
        accept: called with a complete upload; returns None to accept it, or a
            ``(MAV_MISSION_RESULT, reason)`` to refuse it (the mission is then unchanged).
        fence: the geofence items (type 1) the vehicle offers for download.
        item_timeout_s: see :data:`ITEM_TIMEOUT_S`.
    """

    send: Callable[[Any, Peer], None]
    accept: Callable[[tuple[RawItem, ...]], tuple[int, str] | None]
    fence: tuple[RawItem, ...] = ()
    item_timeout_s: float = ITEM_TIMEOUT_S
    items: tuple[RawItem, ...] = ()
    upload: _Upload | None = None
    downloads: dict[tuple[Any, ...], tuple[RawItem, ...]] = field(default_factory=dict)
    log: list[str] = field(default_factory=list)
    """What was refused or timed out, one line each (the server prints them)."""

    def handle(self, peer: Peer, message: Any) -> bool:
        """Answer ``message`` if it belongs to the mission protocol (True if it did)."""
        kind = message.get_type()
        handler = {
            "MISSION_COUNT": self._count,
            "MISSION_ITEM_INT": self._item,
            "MISSION_ITEM": self._item,
            "MISSION_REQUEST_LIST": self._request_list,
            "MISSION_REQUEST_INT": self._request,
            "MISSION_REQUEST": self._request,
            "MISSION_CLEAR_ALL": self._clear,
        }.get(kind)
        if handler is None:
            return False
        handler(peer, message)
        return True

    def _ack(self, peer: Peer, result: int, mission_type: int = MISSION_TYPE_MISSION) -> None:
        m = dialect()
        self.send(m.MAVLink_mission_ack_message(peer_system(peer), 0, result, mission_type), peer)

    def _count(self, peer: Peer, message: Any) -> None:
        m = dialect()
        mission_type = int(getattr(message, "mission_type", 0))
        if self.upload is not None and self.upload.peer.key != peer.key:
            self._ack(peer, m.MAV_MISSION_DENIED, mission_type)
            self.log.append("a second client's upload refused: another upload is in progress")
            return
        if mission_type != MISSION_TYPE_MISSION:
            self._ack(peer, m.MAV_MISSION_UNSUPPORTED, mission_type)
            return
        if message.count > MAX_MISSION_ITEMS:
            self._ack(peer, m.MAV_MISSION_NO_SPACE)
            return
        if message.count == 0:
            self.upload = None
            self._install(peer, ())
            return
        self.upload = _Upload(peer, int(message.count))
        self._ask(self.upload)

    def _ask(self, upload: _Upload) -> None:
        m = dialect()
        seq = len(upload.items)
        upload.asked_at = time.monotonic()
        self.send(
            m.MAVLink_mission_request_int_message(
                peer_system(upload.peer), 0, seq, MISSION_TYPE_MISSION
            ),
            upload.peer,
        )

    def _item(self, peer: Peer, message: Any) -> None:
        upload = self.upload
        if upload is None or upload.peer.key != peer.key:
            return  # nothing asked for it: ignored (the protocol's rule)
        expected = len(upload.items)
        if int(message.seq) != expected:
            if int(message.seq) != expected - 1:  # a duplicate of the last one is ignored
                self._ask(upload)
            return
        item = raw_item(message)
        error = item_error(item)
        if error is not None:
            self.upload = None
            self._ack(peer, error)
            name = COMMAND_NAMES.get(item.command, str(item.command))
            self.log.append(f"upload refused at item {item.seq} ({name}): MAV_MISSION {error}")
            return
        upload.items.append(item)
        upload.retries = 0
        if len(upload.items) < upload.count:
            self._ask(upload)
            return
        self.upload = None
        self._install(peer, tuple(upload.items))

    def _install(self, peer: Peer, items: tuple[RawItem, ...]) -> None:
        refused = self.accept(items)
        if refused is not None:
            result, reason = refused
            self._ack(peer, result)
            self.log.append(f"upload refused: {reason}")
            # the ack has no room for why: a ground station shows this text beside it
            notice = f"mission refused: {reason}"[:50]
            self.send(dialect().MAVLink_statustext_message(4, notice.encode()), peer)
            return
        self.items = items
        self._ack(peer, dialect().MAV_MISSION_ACCEPTED)

    def tick(self) -> None:
        """Ask again for an unanswered item, or cancel the upload after the retries."""
        upload = self.upload
        if upload is None or time.monotonic() - upload.asked_at < self.item_timeout_s:
            return
        upload.retries += 1
        if upload.retries > ITEM_RETRIES:
            self.upload = None
            self._ack(upload.peer, dialect().MAV_MISSION_OPERATION_CANCELLED)
            self.log.append(
                f"upload timed out after item {len(upload.items)} of {upload.count}: "
                "cancelled, the mission is unchanged"
            )
            return
        self._ask(upload)

    def _request_list(self, peer: Peer, message: Any) -> None:
        m = dialect()
        mission_type = int(getattr(message, "mission_type", 0))
        snapshot = {MISSION_TYPE_MISSION: self.items, MISSION_TYPE_FENCE: self.fence}.get(
            mission_type, ()
        )
        self.downloads[(peer.key, mission_type)] = snapshot
        self.send(
            m.MAVLink_mission_count_message(peer_system(peer), 0, len(snapshot), mission_type),
            peer,
        )

    def _request(self, peer: Peer, message: Any) -> None:
        m = dialect()
        mission_type = int(getattr(message, "mission_type", 0))
        snapshot = self.downloads.get((peer.key, mission_type))
        seq = int(message.seq)
        if snapshot is None or not 0 <= seq < len(snapshot):
            self._ack(peer, m.MAV_MISSION_INVALID_SEQUENCE, mission_type)
            return
        i = snapshot[seq]
        self.send(
            m.MAVLink_mission_item_int_message(
                peer_system(peer),
                0,
                i.seq,
                i.frame,
                i.command,
                i.current,
                i.autocontinue,
                *i.params,
                i.x,
                i.y,
                i.z,
                mission_type,
            ),
            peer,
        )

    def _clear(self, peer: Peer, message: Any) -> None:
        mission_type = int(getattr(message, "mission_type", 0))
        if mission_type not in (MISSION_TYPE_MISSION, 255):  # 255: MAV_MISSION_TYPE_ALL
            self._ack(peer, dialect().MAV_MISSION_UNSUPPORTED, mission_type)
            return
        self._install(peer, ())


def peer_system(peer: Peer) -> int:
    """The system id a peer last sent from (255, a ground station's, before it sent)."""
    return peer.system_id


def refusal_of(exc: ConfigError) -> tuple[int, str]:
    """A mission the model refuses, as ``(MAV_MISSION_INVALID, the reason)``."""
    return int(dialect().MAV_MISSION_INVALID), str(exc)
