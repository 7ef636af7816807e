"""A small pymavlink ground-station client for the serve tests: pymavlink's own MAVLink 2
codec over a UDP socket, every wait bounded."""

from __future__ import annotations

import socket
import time
from collections.abc import Callable
from typing import Any

from pymavlink.dialects.v20 import common as mavlink

WAIT_S = 5.0
"""Every wait for a message gives up (and fails the test) after this long [s]."""


class GroundStation:
    """A client sending to a vehicle at 127.0.0.1:``port`` (its ``udpin``)."""

    def __init__(self, port: int, system_id: int = 255):
        self.address = ("127.0.0.1", port)
        self.sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        self.sock.bind(("127.0.0.1", 0))
        self.sock.settimeout(0.05)
        self.mav = mavlink.MAVLink(None, srcSystem=system_id, srcComponent=190)
        self.mav.robust_parsing = True
        self.backlog: list[Any] = []

    def send(self, message: Any) -> None:
        self.raw(message.pack(self.mav))
        self.mav.seq = (self.mav.seq + 1) % 256

    def raw(self, data: bytes) -> None:
        self.sock.sendto(data, self.address)

    def heartbeat(self) -> None:
        self.send(mavlink.MAVLink_heartbeat_message(6, 8, 0, 0, 0, 3))

    def receive(
        self, kind: str, where: Callable[[Any], bool] = lambda m: True, wait: float = WAIT_S
    ) -> Any:
        """The first ``kind`` message (satisfying ``where``) to arrive within ``wait`` [s]."""
        deadline = time.monotonic() + wait
        while time.monotonic() < deadline:
            for i, message in enumerate(self.backlog):
                if message.get_type() == kind and where(message):
                    return self.backlog.pop(i)
            self.backlog.clear()  # only what arrives from now on is looked at again
            try:
                data = self.sock.recv(65536)
            except TimeoutError:
                continue
            self.backlog = [
                m for m in self.mav.parse_buffer(data) or [] if m.get_type() != "BAD_DATA"
            ]
        raise AssertionError(f"no {kind} within {wait} s")

    def command(self, command: int, *params: float) -> int:
        """Send COMMAND_LONG ``command`` and return its COMMAND_ACK's result."""
        p = [*params, *([0.0] * (7 - len(params)))]
        self.send(mavlink.MAVLink_command_long_message(1, 1, command, 0, *p))
        ack = self.receive("COMMAND_ACK", lambda m: m.command == command)
        return int(ack.result)

    def upload(self, items: list[Any], mission_type: int = 0) -> int:
        """Upload ``items`` (MISSION_ITEM_INT messages) and return the MISSION_ACK's type."""
        self.send(mavlink.MAVLink_mission_count_message(1, 1, len(items), mission_type))
        while True:
            message = self.receive_any(("MISSION_REQUEST_INT", "MISSION_ACK"))
            if message.get_type() == "MISSION_ACK":
                return int(message.type)
            self.send(items[message.seq])

    def receive_any(self, kinds: tuple[str, ...], wait: float = WAIT_S) -> Any:
        return self.receive(kinds[0], wait=wait) if len(kinds) == 1 else self._either(kinds, wait)

    def _either(self, kinds: tuple[str, ...], wait: float) -> Any:
        deadline = time.monotonic() + wait
        while time.monotonic() < deadline:
            try:
                data = self.sock.recv(65536)
            except TimeoutError:
                continue
            for m in self.mav.parse_buffer(data) or []:
                if m.get_type() in kinds:
                    return m
        raise AssertionError(f"none of {kinds} within {wait} s")

    def download(self, mission_type: int = 0) -> list[Any]:
        self.send(mavlink.MAVLink_mission_request_list_message(1, 1, mission_type))
        count = self.receive("MISSION_COUNT").count
        items = []
        for seq in range(count):
            self.send(mavlink.MAVLink_mission_request_int_message(1, 1, seq, mission_type))
            items.append(self.receive("MISSION_ITEM_INT", lambda m, s=seq: m.seq == s))
        self.send(mavlink.MAVLink_mission_ack_message(1, 1, 0, mission_type))
        return items

    def close(self) -> None:
        self.sock.close()


def waypoint(
    seq: int, lat: float, lon: float, alt: float, command: int = 16, frame: int = 6
) -> Any:
    return mavlink.MAVLink_mission_item_int_message(
        1, 1, seq, frame, command, 0, 1, 0.0, 0.0, 0.0, float("nan"),
        round(lat * 1e7), round(lon * 1e7), alt, 0,
    )  # fmt: skip
