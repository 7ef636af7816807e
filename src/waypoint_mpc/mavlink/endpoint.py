"""The link: a UDP or TCP endpoint written as pymavlink writes it, with one peer per ground
station or script.

``udpout:HOST:PORT`` sends to a ground station listening there (QGroundControl and MAVSDK
listen on 14550 by default) and answers whoever replies; ``udpin:HOST:PORT`` listens and
answers every sender; ``tcpin:HOST:PORT`` accepts TCP connections; ``tcp:HOST:PORT``
connects to one (the offboard client to a TCP vehicle). Each UDP datagram is parsed on its
own (MAVLink sends whole frames per datagram), so garbage in one never eats the next; a
TCP stream resynchronises after a bad frame by MAVLink's own checksum. Port 0 binds a free port
(:attr:`Endpoint.local_address` says which). Every peer has its own parser, so two clients
at once, or garbage from one, never corrupt another's frames; a UDP peer silent for
:data:`PEER_TIMEOUT_S` is forgotten (the ``udpout`` target never is).
"""

from __future__ import annotations

import select
import socket
import time
from dataclasses import dataclass, field
from typing import Any

from waypoint_mpc.errors import ConfigError
from waypoint_mpc.mavlink.codec import new_parser

SCHEMES = ("udpout", "udpin", "tcpin", "tcp")
PEER_TIMEOUT_S = 5.0
"""A UDP peer that sent nothing for this long [s] gets no more telemetry."""
READ_SIZE = 65536


@dataclass(frozen=True, slots=True)
class EndpointAddress:
    """``scheme:host:port`` (see the module docstring)."""

    scheme: str
    host: str
    port: int

    @classmethod
    def parse(cls, text: str, field_name: str = "--mavlink") -> EndpointAddress:
        parts = text.split(":")
        if len(parts) != 3 or parts[0] not in SCHEMES:
            raise ConfigError(
                field_name,
                text,
                "expected SCHEME:HOST:PORT with SCHEME one of "
                f"{', '.join(SCHEMES)} (e.g. udpout:127.0.0.1:14550)",
            )
        scheme, host, port_text = parts
        try:
            port = int(port_text)
        except ValueError:
            raise ConfigError(field_name, text, "the port must be a whole number") from None
        if not 0 <= port <= 65535 or (port == 0 and scheme in ("udpout", "tcp")):
            raise ConfigError(
                field_name, text, "the port must be in [1, 65535] (0: any free port, to listen)"
            )
        if not host:
            raise ConfigError(field_name, text, "the host is empty")
        return cls(scheme, host, port)

    def __str__(self) -> str:
        return f"{self.scheme}:{self.host}:{self.port}"


@dataclass(slots=True)
class Peer:
    """One ground station or script: where it is, its parser, when it was last heard."""

    key: tuple[Any, ...]
    parser: Any
    udp_address: tuple[str, int] | None = None
    tcp_socket: socket.socket | None = None
    last_heard: float = field(default_factory=time.monotonic)
    permanent: bool = False
    bad_frames: int = 0
    system_id: int = 255
    """The MAVLink system id it last sent from (255, a ground station's, until then)."""


class Endpoint:
    """A MAVLink link with any number of peers (not thread-safe: one thread uses it)."""

    def __init__(self, address: EndpointAddress, system_id: int = 1, component_id: int = 1):
        self.address = address
        self._encoder = new_parser(system_id, component_id)
        self._peers: dict[tuple[Any, ...], Peer] = {}
        self._listener: socket.socket | None = None
        self._udp: socket.socket | None = None
        try:
            self._open(address)
        except OSError as exc:
            self.close()
            raise ConfigError("--mavlink", str(address), f"cannot open: {exc.strerror}") from None

    def _open(self, a: EndpointAddress) -> None:
        if a.scheme in ("udpout", "udpin"):
            udp = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
            self._udp = udp
            udp.setblocking(False)
            if a.scheme == "udpin":
                udp.setsockopt(socket.SOL_SOCKET, socket.SO_REUSEADDR, 1)
                udp.bind((a.host, a.port))
            else:
                udp.bind(("0.0.0.0", 0))
                target = (socket.gethostbyname(a.host), a.port)
                self._peer_udp(target).permanent = True
        elif a.scheme == "tcpin":
            listener = socket.socket(socket.AF_INET, socket.SOCK_STREAM)
            self._listener = listener
            listener.setsockopt(socket.SOL_SOCKET, socket.SO_REUSEADDR, 1)
            listener.bind((a.host, a.port))
            listener.listen(8)
            listener.setblocking(False)
        else:  # tcp: connect to a vehicle
            conn = socket.create_connection((a.host, a.port), timeout=5.0)
            conn.setblocking(False)
            conn.setsockopt(socket.IPPROTO_TCP, socket.TCP_NODELAY, 1)
            self._peers[("tcp", conn.fileno())] = Peer(
                ("tcp", conn.fileno()), new_parser(), tcp_socket=conn, permanent=True
            )

    @property
    def local_address(self) -> tuple[str, int]:
        """The bound (host, port): the port a ``...:0`` endpoint was given."""
        sock = self._udp or self._listener
        if sock is None:
            raise ConfigError("--mavlink", str(self.address), "a TCP client has no local port")
        host, port = sock.getsockname()[:2]
        return str(host), int(port)

    @property
    def peers(self) -> list[Peer]:
        return list(self._peers.values())

    def _peer_udp(self, address: tuple[str, int]) -> Peer:
        key = ("udp", address)
        peer = self._peers.get(key)
        if peer is None:
            peer = self._peers[key] = Peer(key, new_parser(), udp_address=address)
        return peer

    def encode(self, message: Any) -> bytes:
        """``message`` packed as one MAVLink 2 frame, with this link's next sequence number."""
        data: bytes = message.pack(self._encoder)
        self._encoder.seq = (self._encoder.seq + 1) % 256
        return data

    def send(self, message: Any, peer: Peer | None = None) -> None:
        """Send ``message`` to ``peer``, or to every peer; a peer whose socket fails is
        dropped (a vanished TCP client), never the endpoint."""
        data = self.encode(message)
        for target in [peer] if peer is not None else list(self._peers.values()):
            try:
                if target.tcp_socket is not None:
                    target.tcp_socket.sendall(data)
                elif self._udp is not None and target.udp_address is not None:
                    self._udp.sendto(data, target.udp_address)
            except (BlockingIOError, InterruptedError):
                continue  # a full buffer drops this frame (as a radio link would)
            except OSError:
                self._drop(target)

    def poll(self, timeout: float) -> list[tuple[Peer, Any]]:
        """The messages that arrive within ``timeout`` [s] (at most one wait), with their
        peers; corrupt frames are counted on their peer and left out."""
        sockets: list[socket.socket] = [s for s in (self._udp, self._listener) if s is not None] + [
            p.tcp_socket for p in self._peers.values() if p.tcp_socket is not None
        ]
        readable, _, _ = select.select(sockets, [], [], max(timeout, 0.0))
        received: list[tuple[Peer, Any]] = []
        for sock in readable:
            if sock is self._listener:
                self._accept()
            elif sock is self._udp:
                self._read_udp(received)
            else:
                self._read_tcp(sock, received)
        self._forget_silent()
        return received

    def _accept(self) -> None:
        assert self._listener is not None
        try:
            conn, _ = self._listener.accept()
        except OSError:
            return
        conn.setblocking(False)
        conn.setsockopt(socket.IPPROTO_TCP, socket.TCP_NODELAY, 1)
        key = ("tcp", conn.fileno())
        self._peers[key] = Peer(key, new_parser(), tcp_socket=conn)

    def _read_udp(self, received: list[tuple[Peer, Any]]) -> None:
        assert self._udp is not None
        while True:
            try:
                data, address = self._udp.recvfrom(READ_SIZE)
            except (BlockingIOError, InterruptedError):
                return
            except OSError:  # ICMP port unreachable from a vanished peer, and the like
                return
            peer = self._peer_udp((str(address[0]), int(address[1])))
            # A datagram holds whole frames: what a garbled one leaves unfinished must not
            # swallow the next datagram's frames, so each datagram starts a fresh parse.
            peer.parser = new_parser()
            self._parse(peer, data, received)

    def _read_tcp(self, sock: socket.socket, received: list[tuple[Peer, Any]]) -> None:
        peer = next((p for p in self._peers.values() if p.tcp_socket is sock), None)
        if peer is None:  # dropped earlier in this poll
            return
        try:
            data = sock.recv(READ_SIZE)
        except (BlockingIOError, InterruptedError):
            return
        except OSError:
            data = b""
        if not data:
            self._drop(peer)
            return
        self._parse(peer, data, received)

    @staticmethod
    def _parse(peer: Peer, data: bytes, received: list[tuple[Peer, Any]]) -> None:
        peer.last_heard = time.monotonic()
        for message in peer.parser.parse_buffer(data) or []:
            if message.get_type() == "BAD_DATA":
                peer.bad_frames += 1
            else:
                peer.system_id = int(message.get_srcSystem())
                received.append((peer, message))

    def _forget_silent(self) -> None:
        now = time.monotonic()
        for peer in list(self._peers.values()):
            if (
                not peer.permanent
                and peer.tcp_socket is None
                and now - peer.last_heard > PEER_TIMEOUT_S
            ):
                self._peers.pop(peer.key, None)

    def _drop(self, peer: Peer) -> None:
        self._peers.pop(peer.key, None)
        if peer.tcp_socket is not None:
            peer.tcp_socket.close()

    def close(self) -> None:
        for peer in list(self._peers.values()):
            if peer.tcp_socket is not None:
                peer.tcp_socket.close()
        self._peers.clear()
        for sock in (self._udp, self._listener):
            if sock is not None:
                sock.close()
        self._udp = self._listener = None
