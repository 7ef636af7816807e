"""The vehicle's state as MAVLink telemetry: ENU/FLU inside, NED/FRD on the wire.

The local frame's origin is the scenario's geodetic origin (``LOCAL_POSITION_NED`` x north
= ENU y, y east = ENU x, z down = -ENU z); attitudes are the body FRD axes in NED (the body
FLU axes of the plants, y and z flipped). Times are the vehicle's clock: simulated time
since the server started [ms].
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np
from numpy.typing import NDArray

from waypoint_mpc.mavlink.codec import dialect
from waypoint_mpc.mavlink.flight import Snapshot
from waypoint_mpc.missions.geodetic import GeodeticOrigin, enu_to_geodetic

FloatArray = NDArray[np.float64]

ENU_TO_NED = np.array([[0.0, 1.0, 0.0], [1.0, 0.0, 0.0], [0.0, 0.0, -1.0]])
"""``v_NED = ENU_TO_NED v_ENU`` (its own inverse)."""
FLU_TO_FRD = np.diag([1.0, -1.0, -1.0])


def enu_to_ned(v: FloatArray) -> FloatArray:
    out: FloatArray = ENU_TO_NED @ np.asarray(v, dtype=float)
    return out


ned_to_enu = enu_to_ned  # the swap and the sign flip are their own inverses


def euler_ned(body_to_enu: FloatArray | None, heading_deg: float) -> tuple[float, float, float]:
    """(roll, pitch, yaw) [rad], ZYX, of the FRD body in NED; a level body facing
    ``heading_deg`` (ENU, counter-clockwise from east) when there is no attitude."""
    if body_to_enu is None:
        return 0.0, 0.0, _wrap_pi(math.radians(90.0 - heading_deg))
    r = ENU_TO_NED @ body_to_enu @ FLU_TO_FRD
    roll = math.atan2(r[2, 1], r[2, 2])
    pitch = -math.asin(max(-1.0, min(1.0, float(r[2, 0]))))
    yaw = math.atan2(r[1, 0], r[0, 0])
    return roll, pitch, yaw


def _wrap_pi(angle: float) -> float:
    return math.atan2(math.sin(angle), math.cos(angle))


def position_messages(snapshot: Snapshot, origin: GeodeticOrigin, heading_deg: float) -> list[Any]:
    """GLOBAL_POSITION_INT, LOCAL_POSITION_NED and ATTITUDE of ``snapshot``."""
    m = dialect()
    t_ms = int(snapshot.time * 1000.0) & 0xFFFFFFFF
    p_ned = enu_to_ned(snapshot.position)
    v_ned = enu_to_ned(snapshot.velocity)
    lat, lon, alt = enu_to_geodetic(origin, snapshot.position)[0]
    roll, pitch, yaw = euler_ned(snapshot.attitude, heading_deg)
    hdg = round(math.degrees(yaw) * 100.0) % 36000
    cms = [int(max(-32768, min(32767, round(c * 100.0)))) for c in v_ned]
    return [
        m.MAVLink_global_position_int_message(
            t_ms,
            round(lat * 1e7),
            round(lon * 1e7),
            round(alt * 1000.0),
            round(float(snapshot.position[2]) * 1000.0),
            *cms,
            hdg,
        ),
        m.MAVLink_local_position_ned_message(
            t_ms, *(float(c) for c in p_ned), *(float(c) for c in v_ned)
        ),
        m.MAVLink_attitude_message(t_ms, roll, pitch, yaw, 0.0, 0.0, 0.0),
    ]


def home_message(origin: GeodeticOrigin, home: FloatArray) -> Any:
    """HOME_POSITION: the ground point ``home`` (ENU) [m]."""
    m = dialect()
    lat, lon, alt = enu_to_geodetic(origin, home)[0]
    x, y, z = enu_to_ned(home)
    return m.MAVLink_home_position_message(
        round(lat * 1e7),
        round(lon * 1e7),
        round(alt * 1000.0),
        float(x),
        float(y),
        float(z),
        [1.0, 0.0, 0.0, 0.0],
        0.0,
        0.0,
        0.0,
    )
