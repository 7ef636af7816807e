"""``waypoint-mpc serve``: real clients (pymavlink's codec, MAVSDK) against the served
vehicle over loopback. Every wait is bounded; every server is closed."""

from __future__ import annotations

import math
import os
import time
from collections.abc import Iterator

import numpy as np
import pymap3d
import pytest

from mavlink_client import GroundStation, mavlink, waypoint
from waypoint_mpc.mavlink.endpoint import EndpointAddress
from waypoint_mpc.mavlink.vehicle import DEFAULT_ORIGIN, ServerSettings, VehicleServer
from waypoint_mpc.scenarios.loading import load_scenario

CITY = ("city-inspection", ["plant=point-mass"])
ORIGIN = DEFAULT_ORIGIN  # city-inspection has no geodetic_origin


def _geo(e: float, n: float) -> tuple[float, float]:
    lat, lon, _ = pymap3d.enu2geodetic(e, n, ORIGIN.alt, ORIGIN.lat, ORIGIN.lon, ORIGIN.alt)
    return float(lat), float(lon)


def _items(points: list[tuple[float, float, float]]) -> list[object]:
    return [waypoint(k, *_geo(e, n), u) for k, (e, n, u) in enumerate(points)]


STREETS = [(4, 4, 10), (26, 26, 10), (26, 48, 10), (48, 48, 25), (37, 59, 35)]
"""Five waypoints through the city: up, along two streets, over the block-12 tower."""


@pytest.fixture
def vehicle() -> Iterator[VehicleServer]:
    scenario = load_scenario(CITY[0], CITY[1])
    settings = ServerSettings(
        EndpointAddress.parse("udpin:127.0.0.1:0"), speed_up=20.0, item_timeout_s=0.05
    )
    server = VehicleServer(scenario, settings).start_thread()
    try:
        yield server
    finally:
        server.close()


@pytest.fixture
def gcs(vehicle: VehicleServer) -> Iterator[GroundStation]:
    client = GroundStation(vehicle.endpoint.local_address[1])
    client.heartbeat()
    try:
        yield client
    finally:
        client.close()


def test_heartbeat_is_a_px4_multirotor(gcs: GroundStation) -> None:
    hb = gcs.receive("HEARTBEAT")
    assert (hb.type, hb.autopilot) == (mavlink.MAV_TYPE_QUADROTOR, mavlink.MAV_AUTOPILOT_PX4)
    # AUTO.LOITER (PX4 main mode 4, sub mode 3) on the ground, disarmed
    assert hb.custom_mode == (4 << 16) | (3 << 24)
    assert not hb.base_mode & mavlink.MAV_MODE_FLAG_SAFETY_ARMED


def test_local_position_is_the_start_in_ned(gcs: GroundStation) -> None:
    p = gcs.receive("LOCAL_POSITION_NED")
    # city-inspection starts at ENU (4, 4, 1): north 4, east 4, down -1
    assert (p.x, p.y, p.z) == (4.0, 4.0, -1.0)
    g = gcs.receive("GLOBAL_POSITION_INT")
    lat, lon = _geo(4.0, 4.0)
    assert abs(g.lat - lat * 1e7) <= 1 and abs(g.lon - lon * 1e7) <= 1
    assert g.relative_alt == 1000


def test_download_returns_what_was_uploaded(gcs: GroundStation) -> None:
    items = _items(STREETS)
    speed = mavlink.MAVLink_mission_item_int_message(
        1, 1, 2, 2, 178, 0, 1, 1.0, 2.5, -1.0, 0.0, 0, 0, 0.0, 0
    )
    items = [*items[:2], speed, *items[2:]]
    for seq, item in enumerate(items):
        item.seq = seq
    assert gcs.upload(items) == mavlink.MAV_MISSION_ACCEPTED
    got = gcs.download()
    fields = ("seq", "frame", "command", "param1", "param2", "param3", "x", "y", "z")
    assert [[getattr(m, f) for f in fields] for m in got] == [
        [getattr(m, f) for f in fields] for m in items
    ]
    assert all(math.isnan(m.param4) for m in got if m.command == 16)


@pytest.mark.parametrize(
    ("bad", "result"),
    [
        pytest.param(
            waypoint(1, 0.0, 0.0, 10.0, command=177, frame=2),
            mavlink.MAV_MISSION_UNSUPPORTED,
            id="DO_JUMP",
        ),
        pytest.param(
            waypoint(1, 91.0, ORIGIN.lon, 10.0), mavlink.MAV_MISSION_INVALID_PARAM5_X, id="lat-91"
        ),
        pytest.param(
            waypoint(1, ORIGIN.lat, 181.0, 10.0), mavlink.MAV_MISSION_INVALID_PARAM6_Y, id="lon-181"
        ),
        pytest.param(
            waypoint(1, ORIGIN.lat, ORIGIN.lon, 10.0, frame=1),
            mavlink.MAV_MISSION_UNSUPPORTED_FRAME,
            id="local-frame",
        ),
        pytest.param(
            waypoint(1, *_geo(500.0, 500.0), 10.0),
            mavlink.MAV_MISSION_INVALID,
            id="outside-the-environment",
        ),
    ],
)
def test_a_bad_item_is_refused_and_the_mission_kept(
    gcs: GroundStation, vehicle: VehicleServer, bad: object, result: int
) -> None:
    good = _items(STREETS[:2])
    assert gcs.upload(good) == mavlink.MAV_MISSION_ACCEPTED
    assert gcs.upload([good[0], bad]) == result
    assert [m.x for m in gcs.download()] == [m.x for m in good]  # the mission is unchanged
    assert gcs.receive("LOCAL_POSITION_NED") is not None  # and the server keeps serving


def test_malformed_frames_and_garbage_are_dropped_and_the_server_keeps_serving(
    gcs: GroundStation, vehicle: VehicleServer
) -> None:
    frame = bytearray(mavlink.MAVLink_mission_count_message(1, 1, 3, 0).pack(gcs.mav))
    frame[-1] ^= 0xFF  # a broken checksum: no MISSION_REQUEST may follow
    gcs.raw(bytes(frame))
    rng = np.random.default_rng(7)
    for _ in range(20):
        gcs.raw(rng.integers(0, 256, 1000, dtype=np.uint8).tobytes())
    gcs.raw(b"\xfd" * 300)  # many frame starts, none whole
    assert vehicle.missions.upload is None
    assert gcs.upload(_items(STREETS[:2])) == mavlink.MAV_MISSION_ACCEPTED
    assert gcs.receive("LOCAL_POSITION_NED") is not None


def test_commands_with_bad_fields_are_denied_and_unknown_ones_unsupported(
    gcs: GroundStation,
) -> None:
    nan = float("nan")
    assert gcs.command(176, nan, nan, nan) == mavlink.MAV_RESULT_DENIED  # DO_SET_MODE
    assert gcs.command(400, 7.0) == mavlink.MAV_RESULT_DENIED  # arm with param1 neither 0 nor 1
    assert gcs.command(178, 1.0, -3.0) == mavlink.MAV_RESULT_DENIED  # a negative speed
    assert gcs.command(31337) == mavlink.MAV_RESULT_UNSUPPORTED
    # a command for another vehicle on the link is not this one's to answer
    gcs.send(mavlink.MAVLink_command_long_message(7, 1, 400, 0, 1, 0, 0, 0, 0, 0, 0))
    with pytest.raises(AssertionError, match="no COMMAND_ACK"):
        gcs.receive("COMMAND_ACK", wait=0.5)
    # mission start with no mission: rejected, nothing flies
    assert gcs.command(400, 1.0) == mavlink.MAV_RESULT_ACCEPTED
    assert gcs.command(300) != mavlink.MAV_RESULT_ACCEPTED


def test_a_client_that_vanishes_mid_upload_times_out_and_nothing_flies(
    vehicle: VehicleServer,
) -> None:
    station = GroundStation(vehicle.endpoint.local_address[1])
    try:
        items = _items(STREETS)
        station.send(mavlink.MAVLink_mission_count_message(1, 1, len(items), 0))
        asked = station.receive("MISSION_REQUEST_INT")
        station.send(items[asked.seq])
        station.receive("MISSION_REQUEST_INT", lambda m: m.seq == 1)
        # ... and it sends nothing more: the vehicle asks again, then cancels
        ack = station.receive("MISSION_ACK")
        assert ack.type == mavlink.MAV_MISSION_OPERATION_CANCELLED
        assert vehicle.missions.items == ()
        assert station.command(400, 1.0) == mavlink.MAV_RESULT_ACCEPTED
        assert station.command(300) != mavlink.MAV_RESULT_ACCEPTED  # no mission to fly
        assert not vehicle.engine.flying
    finally:
        station.close()


def test_two_clients_at_once_each_served_one_upload_at_a_time(vehicle: VehicleServer) -> None:
    port = vehicle.endpoint.local_address[1]
    a, b = GroundStation(port, 250), GroundStation(port, 251)
    try:
        a.heartbeat()
        b.heartbeat()
        assert a.receive("HEARTBEAT") and b.receive("HEARTBEAT")
        items = _items(STREETS[:3])
        a.send(mavlink.MAVLink_mission_count_message(1, 1, 3, 0))
        a.receive("MISSION_REQUEST_INT", lambda m: m.seq == 0)
        b.send(mavlink.MAVLink_mission_count_message(1, 1, 2, 0))
        assert b.receive("MISSION_ACK").type == mavlink.MAV_MISSION_DENIED
        for item in items:
            a.send(item)
            if item is not items[-1]:
                a.receive("MISSION_REQUEST_INT", lambda m, s=item.seq + 1: m.seq == s)
        assert a.receive("MISSION_ACK").type == mavlink.MAV_MISSION_ACCEPTED
        assert [m.x for m in b.download()] == [m.x for m in items]
    finally:
        a.close()
        b.close()


def test_the_geofence_is_every_obstacle_footprint(
    gcs: GroundStation, vehicle: VehicleServer
) -> None:
    fence = gcs.download(mission_type=1)
    assert {m.command for m in fence} == {mavlink.MAV_CMD_NAV_FENCE_POLYGON_VERTEX_EXCLUSION}
    # polygons: runs of param1 vertices each; one per obstacle
    polygons, seq = 0, 0
    while seq < len(fence):
        seq += int(fence[seq].param1)
        polygons += 1
    assert seq == len(fence)
    assert polygons == vehicle.scenario.n_obstacles
    # block-00 is the box [8, 22] x [8, 22]: its corners, at ground level
    lat, lon = _geo(8.0, 8.0)
    assert any(abs(m.x - lat * 1e7) <= 1 and abs(m.y - lon * 1e7) <= 1 for m in fence[:4])


os.environ.setdefault("MAVSDK_QUIET", "1")


def _landed_state(gcs: GroundStation) -> int:
    return int(gcs.receive("EXTENDED_SYS_STATE").landed_state)


@pytest.mark.slow
def test_takeoff_then_return_lands_disarmed_and_each_flight_is_a_results_folder(
    tmp_path: object,
) -> None:
    from pathlib import Path

    folder = Path(str(tmp_path)) / "flights"
    scenario = load_scenario(CITY[0], CITY[1])
    settings = ServerSettings(
        EndpointAddress.parse("udpin:127.0.0.1:0"), speed_up=20.0, results=folder
    )
    server = VehicleServer(scenario, settings).start_thread()
    gcs = GroundStation(server.endpoint.local_address[1])
    try:
        gcs.heartbeat()
        nan = float("nan")
        assert gcs.command(22, nan, nan, nan, nan, nan, nan, nan) == 1  # not armed yet
        assert gcs.command(400, 1.0) == mavlink.MAV_RESULT_ACCEPTED
        assert gcs.command(22, nan, nan, nan, nan, nan, nan, nan) == 0
        # up 2.5 m from the start 1 m over the pad (PX4's default take-off height)
        top = gcs.receive("LOCAL_POSITION_NED", lambda m: abs(m.z + 3.5) < 0.05, wait=10.0)
        assert (abs(top.x - 4.0), abs(top.y - 4.0)) < (0.05, 0.05)
        assert _landed_state(gcs) == mavlink.MAV_LANDED_STATE_IN_AIR
        assert gcs.command(400, 0.0) == 1  # no disarming in the air ...
        gcs.receive("HEARTBEAT", lambda m: m.custom_mode == (4 << 16) | (3 << 24), wait=10.0)
        assert gcs.command(20) == 0  # ... but a return lands and disarms
        gcs.receive(
            "HEARTBEAT",
            lambda m: not m.base_mode & mavlink.MAV_MODE_FLAG_SAFETY_ARMED,
            wait=10.0,
        )
        assert _landed_state(gcs) == mavlink.MAV_LANDED_STATE_ON_GROUND
    finally:
        gcs.close()
        server.close()
    written = sorted(p.name for p in folder.iterdir())
    assert written == ["flight-001", "flight-002"]  # the take-off and the return
    assert (folder / "flight-002" / "summary.json").is_file()


@pytest.mark.slow
def test_a_mission_uploaded_in_flight_replaces_the_one_flown(
    gcs: GroundStation, vehicle: VehicleServer
) -> None:
    first = _items([(4, 4, 10), (26, 26, 10), (26, 100, 10)])  # up, then a long street north
    assert gcs.upload(first) == mavlink.MAV_MISSION_ACCEPTED
    assert gcs.command(400, 1.0) == 0 and gcs.command(300) == 0
    gcs.receive("MISSION_ITEM_REACHED", lambda m: m.seq == 1, wait=15.0)
    second = _items([(48, 26, 10), (48, 4, 10)])  # east along the street, then south
    assert gcs.upload(second) == mavlink.MAV_MISSION_ACCEPTED
    gcs.receive("MISSION_ITEM_REACHED", lambda m: m.seq == 1, wait=15.0)
    # it ends over the second mission's last waypoint
    end = gcs.receive("LOCAL_POSITION_NED", lambda m: m.vx**2 + m.vy**2 < 0.01, wait=10.0)
    assert math.hypot(end.x - 4.0, end.y - 48.0) < 1.0  # NED: north 4, east 48
    assert [m.x for m in gcs.download()] == [m.x for m in second]


def test_a_flight_the_preflight_check_refuses_is_reported_and_the_vehicle_holds(
    gcs: GroundStation,
) -> None:
    inside = _items([(4, 4, 10), (15, 15, 5)])  # (15, 15, 5) is inside block-00 (18 m tall)
    assert gcs.upload(inside) == mavlink.MAV_MISSION_ACCEPTED  # a place in the box: read
    assert gcs.command(400, 1.0) == 0 and gcs.command(300) == 0
    text = gcs.receive("STATUSTEXT", wait=10.0)
    assert text.severity == mavlink.MAV_SEVERITY_ERROR and "flight refused" in text.text
    hover = gcs.receive("LOCAL_POSITION_NED")
    assert (hover.x, hover.y, hover.z) == (4.0, 4.0, -1.0)  # nothing flew


def test_a_flood_of_requests_is_answered_and_the_server_keeps_serving(
    gcs: GroundStation,
) -> None:
    for _ in range(500):
        gcs.send(mavlink.MAVLink_mission_request_list_message(1, 1, 0))
        gcs.send(mavlink.MAVLink_command_long_message(1, 1, 31337, 0, 0, 0, 0, 0, 0, 0, 0))
    answers = 0
    deadline = time.monotonic() + 3.0
    while time.monotonic() < deadline:  # the answers, until they stop coming
        try:
            data = gcs.sock.recv(65536)
        except TimeoutError:
            break
        kinds = [m.get_type() for m in gcs.mav.parse_buffer(data) or []]
        answers += kinds.count("MISSION_COUNT") + kinds.count("COMMAND_ACK")
    # every one the kernel's buffers kept was answered (UDP may drop some of a flood)
    assert answers > 100
    assert gcs.upload(_items(STREETS[:2])) == mavlink.MAV_MISSION_ACCEPTED
    assert gcs.receive("LOCAL_POSITION_NED") is not None


def test_tcp_clients_and_the_scenario_s_geodetic_origin() -> None:
    import socket as sockets

    origin = {"lat": -33.8568, "lon": 151.2153, "alt": 20.0}
    scenario = load_scenario(CITY[0], [*CITY[1], f"geodetic_origin={origin}"])
    server = VehicleServer(
        scenario, ServerSettings(EndpointAddress.parse("tcpin:127.0.0.1:0"))
    ).start_thread()
    conn = sockets.create_connection(server.endpoint.local_address, timeout=5.0)
    try:
        parser = mavlink.MAVLink(None, srcSystem=255, srcComponent=190)
        conn.sendall(mavlink.MAVLink_heartbeat_message(6, 8, 0, 0, 0, 3).pack(parser))
        found = None
        deadline = time.monotonic() + 5.0
        while found is None and time.monotonic() < deadline:
            for m in parser.parse_buffer(conn.recv(4096)) or []:
                if m.get_type() == "GLOBAL_POSITION_INT":
                    found = m
        assert found is not None, "no GLOBAL_POSITION_INT over TCP"
        lat, lon, _ = pymap3d.enu2geodetic(4.0, 4.0, 1.0, origin["lat"], origin["lon"], 20.0)
        assert abs(found.lat - lat * 1e7) <= 1 and abs(found.lon - lon * 1e7) <= 1
        assert found.alt == 21000  # 1 m over the origin's 20 m AMSL [mm]
    finally:
        conn.close()
        server.close()


@pytest.mark.slow
def test_hold_brakes_and_hovers_and_continue_finishes_the_mission(gcs: GroundStation) -> None:
    assert gcs.upload(_items(STREETS[:3])) == mavlink.MAV_MISSION_ACCEPTED
    assert gcs.command(400, 1.0) == 0 and gcs.command(300) == 0
    gcs.receive("MISSION_ITEM_REACHED", lambda m: m.seq == 1, wait=15.0)
    custom, px4_loiter = float(mavlink.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED), (4.0, 3.0)
    assert gcs.command(176, custom, *px4_loiter) == 0  # hold, mid-leg
    stopped = gcs.receive("LOCAL_POSITION_NED", lambda m: m.vx**2 + m.vy**2 < 1e-6, wait=10.0)
    time.sleep(0.5)  # 10 s of the vehicle's time at 20x: it stays
    later = gcs.receive("LOCAL_POSITION_NED")
    assert (later.x, later.y, later.z) == (stopped.x, stopped.y, stopped.z)
    assert 26.0 < stopped.x < 48.0  # between items 1 and 2 (north 26 .. 48), short of 2
    assert gcs.command(193, 1.0) == 0  # continue: on to item 2 and the mission's end
    gcs.receive("MISSION_ITEM_REACHED", lambda m: m.seq == 2, wait=15.0)


def test_a_refused_mission_says_why_in_statustext(gcs: GroundStation) -> None:
    outside = _items([(4, 4, 10), (500, 500, 10)])
    assert gcs.upload(outside) == mavlink.MAV_MISSION_INVALID
    text = gcs.receive("STATUSTEXT")
    assert text.text.startswith("mission refused: item 1")  # the item, then the reason
