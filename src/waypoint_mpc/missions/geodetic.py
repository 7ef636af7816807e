"""Geodetic coordinates (latitude, longitude, altitude) to the local ENU frame and back.

The scenario frame is local east-north-up (x east, y north, z up, metres) about a
*geodetic origin* ``(lat0, lon0, alt0)``: the tangent plane of the WGS-84 ellipsoid at the
origin, z along the ellipsoid normal there. The conversion is pymap3d's
``geodetic2enu``/``enu2geodetic`` (exact, WGS-84; round trips agree to about 1e-9 m over
a few kilometres).

Altitudes: the files this package reads give altitudes above mean sea level (AMSL) or
relative to the home position. Both are used as heights above the ellipsoid *relative to
the origin's*: ``h = alt0 + (alt_amsl - alt0)``. The geoid-ellipsoid separation (tens of
metres) is nearly constant over a mission's few kilometres, so only altitude *differences*
matter and they are kept. A point at the origin's altitude ``d`` metres away lies
``d^2 / (2 R)`` below the tangent plane (8 cm at 1 km): pymap3d's z includes that drop.
Building footprints and the ground, by contrast, are projected onto the tangent plane
(``z = 0`` is the ground everywhere; see :mod:`waypoint_mpc.missions.geojson_buildings`).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
import pymap3d
from numpy.typing import ArrayLike, NDArray

from waypoint_mpc.errors import ConfigError
from waypoint_mpc.missions.interchange_limits import MAX_ALTITUDE_M, MIN_ALTITUDE_M

FloatArray = NDArray[np.float64]


@dataclass(frozen=True, slots=True)
class GeodeticOrigin:
    """The geodetic point at the local ENU origin.

    Attributes:
        lat: latitude [deg], WGS-84, in [-90, 90].
        lon: longitude [deg], in [-180, 180].
        alt: altitude [m] (AMSL, used as the ellipsoidal height; see the module docstring).
    """

    lat: float
    lon: float
    alt: float

    def __post_init__(self) -> None:
        for name, value, bound in (("lat", self.lat, 90.0), ("lon", self.lon, 180.0)):
            if not (math.isfinite(value) and -bound <= value <= bound):
                raise ConfigError(
                    f"origin.{name}",
                    value,
                    f"must be a finite angle in [-{bound:g}, {bound:g}] deg",
                )
        if not (math.isfinite(self.alt) and MIN_ALTITUDE_M <= self.alt <= MAX_ALTITUDE_M):
            raise ConfigError(
                "origin.alt",
                self.alt,
                f"must be a finite altitude in [{MIN_ALTITUDE_M:g}, {MAX_ALTITUDE_M:g}] m",
            )

    def as_dict(self) -> dict[str, float]:
        return {"lat": float(self.lat), "lon": float(self.lon), "alt": float(self.alt)}


def parse_origin(text: str, field: str = "--origin") -> GeodeticOrigin:
    """``"lat,lon,alt"`` (degrees, degrees, metres; the altitude may be left out: 0)."""
    parts = [p.strip() for p in text.split(",")]
    if len(parts) not in (2, 3):
        raise ConfigError(field, text, "expected lat,lon,alt (degrees, degrees, metres AMSL)")
    try:
        values = [float(p) for p in parts]
    except ValueError:
        raise ConfigError(field, text, "expected numbers: lat,lon,alt") from None
    try:
        return GeodeticOrigin(values[0], values[1], values[2] if len(values) == 3 else 0.0)
    except ConfigError as exc:
        raise ConfigError(field, text, exc.reason) from None


def geodetic_to_enu(
    origin: GeodeticOrigin, lat: ArrayLike, lon: ArrayLike, alt: ArrayLike
) -> FloatArray:
    """ENU positions [m], shape (n, 3), of points at ``lat``, ``lon`` [deg] and altitude
    ``alt`` [m] (same datum as ``origin.alt``)."""
    e, n, u = pymap3d.geodetic2enu(
        np.asarray(lat, dtype=float),
        np.asarray(lon, dtype=float),
        np.asarray(alt, dtype=float),
        origin.lat,
        origin.lon,
        origin.alt,
    )
    return np.column_stack([np.ravel(e), np.ravel(n), np.ravel(u)]).astype(float)


def enu_to_geodetic(origin: GeodeticOrigin, points: ArrayLike) -> FloatArray:
    """``(lat [deg], lon [deg], alt [m])`` rows, shape (n, 3), of ENU points (n, 3) [m]."""
    p = np.asarray(points, dtype=float).reshape(-1, 3)
    lat, lon, alt = pymap3d.enu2geodetic(
        p[:, 0], p[:, 1], p[:, 2], origin.lat, origin.lon, origin.alt
    )
    return np.column_stack([np.ravel(lat), np.ravel(lon), np.ravel(alt)]).astype(float)


def ground_to_enu(origin: GeodeticOrigin, lat: ArrayLike, lon: ArrayLike) -> FloatArray:
    """East and north [m], shape (n, 2), of ground points (footprints): the points at the
    origin's altitude, projected onto the tangent plane (their small z is dropped)."""
    lat_a = np.asarray(lat, dtype=float)
    enu = geodetic_to_enu(origin, lat_a, lon, np.full(lat_a.shape, origin.alt))
    return enu[:, :2]


def ground_to_geodetic(origin: GeodeticOrigin, east_north: ArrayLike) -> FloatArray:
    """``(lat, lon)`` [deg] rows of tangent-plane points ``(x, y)`` [m] on the ground: the
    inverse of :func:`ground_to_enu` (the point of the ellipsoid surface at the origin's
    altitude below or above ``(x, y)``)."""
    xy = np.asarray(east_north, dtype=float).reshape(-1, 2)
    out = np.empty((xy.shape[0], 2))
    for i, (x, y) in enumerate(xy):
        # The ground point (x, y, z) with h = alt0: z is the curvature drop, found by a few
        # fixed-point steps (it changes lat/lon by far less than 1e-9 deg).
        z = 0.0
        for _ in range(3):
            lat, lon, h = pymap3d.enu2geodetic(x, y, z, origin.lat, origin.lon, origin.alt)
            z -= float(h) - origin.alt
        out[i] = (float(lat), float(lon))
    return out
