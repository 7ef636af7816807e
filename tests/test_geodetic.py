"""Geodetic <-> local ENU: checked against closed forms of the WGS-84 ellipsoid, not against
pymap3d itself, and round trips."""

from __future__ import annotations

import math

import numpy as np
import pytest

from waypoint_mpc.errors import ConfigError
from waypoint_mpc.missions.geodetic import (
    GeodeticOrigin,
    enu_to_geodetic,
    geodetic_to_enu,
    ground_to_enu,
    ground_to_geodetic,
    parse_origin,
)

A = 6378137.0  # WGS-84 semi-major axis [m]
F = 1.0 / 298.257223563
E2 = F * (2.0 - F)


def meridian_radius(lat_deg: float) -> float:
    """M = a (1 - e^2) / (1 - e^2 sin^2 phi)^(3/2): metres per radian of latitude."""
    s = math.sin(math.radians(lat_deg))
    return A * (1.0 - E2) / (1.0 - E2 * s * s) ** 1.5


def normal_radius(lat_deg: float) -> float:
    """N = a / sqrt(1 - e^2 sin^2 phi): a parallel's radius is N cos phi."""
    s = math.sin(math.radians(lat_deg))
    return A / math.sqrt(1.0 - E2 * s * s)


def test_a_thousandth_of_a_degree_north_at_the_equator_is_110_6_m_north() -> None:
    origin = GeodeticOrigin(0.0, 0.0, 0.0)
    east, north, up = geodetic_to_enu(origin, 0.001, 0.0, 0.0)[0]
    expected = meridian_radius(0.0) * math.radians(0.001)  # 110.574 m
    assert expected == pytest.approx(110.574, abs=1e-3)
    assert north == pytest.approx(expected, abs=1e-3)
    assert abs(east) < 1e-9
    # The ellipsoid falls away below the tangent plane: about d^2 / (2 R).
    assert up == pytest.approx(-(expected**2) / (2 * meridian_radius(0.0)), abs=1e-4)


def test_a_thousandth_of_a_degree_east_at_the_equator_is_111_3_m_east() -> None:
    origin = GeodeticOrigin(0.0, 30.0, 0.0)
    east, north, _ = geodetic_to_enu(origin, 0.0, 30.001, 0.0)[0]
    assert east == pytest.approx(A * math.radians(0.001), abs=1e-3)  # 111.319 m
    assert abs(north) < 1e-6


@pytest.mark.parametrize("lat", [-60.0, -12.5, 35.0, 47.3977419, 70.0])
def test_small_offsets_match_the_radii_of_curvature(lat: float) -> None:
    origin = GeodeticOrigin(lat, 8.5, 400.0)
    d = 2e-4  # deg: ~22 m, where the tangent plane and the ellipsoid differ by < 0.1 mm
    east, north, _ = geodetic_to_enu(origin, lat + d, 8.5 + d, 400.0)[0]
    assert north == pytest.approx(meridian_radius(lat) * math.radians(d), rel=2e-4)
    parallel = normal_radius(lat) * math.cos(math.radians(lat))
    assert east == pytest.approx(parallel * math.radians(d), rel=2e-4)


def test_altitude_is_up_at_the_origin() -> None:
    origin = GeodeticOrigin(47.3977419, 8.545594, 487.989)
    assert np.allclose(geodetic_to_enu(origin, 47.3977419, 8.545594, 587.989)[0], [0, 0, 100])


def test_enu_round_trips_to_a_nanometre_scale_over_kilometres() -> None:
    origin = GeodeticOrigin(-33.8688, 151.2093, 20.0)
    points = np.random.default_rng(7).uniform([-3000, -3000, -50], [3000, 3000, 500], (50, 3))
    geo = enu_to_geodetic(origin, points)
    back = geodetic_to_enu(origin, geo[:, 0], geo[:, 1], geo[:, 2])
    assert np.abs(back - points).max() < 1e-6


def test_ground_points_round_trip_on_the_tangent_plane() -> None:
    origin = GeodeticOrigin(47.3977419, 8.545594, 488.0)
    xy = np.array([[0.0, 0.0], [120.0, -40.0], [-900.0, 1500.0]])
    latlon = ground_to_geodetic(origin, xy)
    assert np.abs(ground_to_enu(origin, latlon[:, 0], latlon[:, 1]) - xy).max() < 1e-6


def test_parse_origin_reads_lat_lon_alt() -> None:
    assert parse_origin("47.5, 8.25, 410") == GeodeticOrigin(47.5, 8.25, 410.0)
    assert parse_origin("-1,2") == GeodeticOrigin(-1.0, 2.0, 0.0)


@pytest.mark.parametrize("text", ["47.5", "a,b,c", "91,0,0", "0,181,0", "1,2,3,4", "0,0,nan"])
def test_parse_origin_refuses_bad_text(text: str) -> None:
    with pytest.raises(ConfigError) as info:
        parse_origin(text)
    assert info.value.field == "--origin"
