"""The boundary conversions of the one world frame, each against an independent fact."""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from tugswarm.core.frames import (
    GeoOrigin,
    body_to_world,
    compass_to_yaw,
    enu_to_geodetic,
    enu_to_ned,
    geodetic_to_enu,
    ned_to_enu,
    world_to_body,
    wrap_pi,
    yaw_to_compass,
)

ORIGIN = GeoOrigin(38.9829, -76.4841, 0.0)  # Annapolis, the USNA basin


def test_a_point_north_of_the_origin_has_positive_y() -> None:
    # one arc-minute of latitude is one nautical mile (1852 m) to within ~0.5 % at this latitude
    x, y = geodetic_to_enu(ORIGIN.lat_deg + 1 / 60, ORIGIN.lon_deg, ORIGIN)
    assert abs(x) < 1e-6
    assert y == pytest.approx(1852.0, rel=6e-3)


def test_a_point_east_of_the_origin_has_positive_x() -> None:
    x, y = geodetic_to_enu(ORIGIN.lat_deg, ORIGIN.lon_deg + 0.001, ORIGIN)
    expected = math.radians(0.001) * 6378137.0 * math.cos(math.radians(ORIGIN.lat_deg))
    assert x == pytest.approx(expected, rel=5e-3)
    assert abs(y) < 0.01  # the tangent plane curves away by micrometres here


@settings(derandomize=True, max_examples=200)
@given(st.floats(-2000, 2000), st.floats(-2000, 2000))
def test_geodetic_round_trip_is_exact_to_a_millimetre(x: float, y: float) -> None:
    lat, lon = enu_to_geodetic(x, y, ORIGIN)
    x2, y2 = geodetic_to_enu(lat, lon, ORIGIN)
    assert x2 == pytest.approx(x, abs=1e-3)
    assert y2 == pytest.approx(y, abs=1e-3)


def test_ned_and_enu_swap_axes() -> None:
    assert ned_to_enu(3.0, 4.0) == (4.0, 3.0)
    assert enu_to_ned(4.0, 3.0) == (3.0, 4.0)


@pytest.mark.parametrize(
    ("heading_deg", "yaw_deg"),
    [(0, 90), (90, 0), (180, -90), (270, -180), (45, 45)],
)
def test_compass_heading_and_enu_yaw(heading_deg: float, yaw_deg: float) -> None:
    assert math.degrees(compass_to_yaw(math.radians(heading_deg))) == pytest.approx(yaw_deg)
    assert math.degrees(yaw_to_compass(math.radians(yaw_deg))) % 360 == pytest.approx(heading_deg % 360)


@settings(derandomize=True, max_examples=200)
@given(st.floats(-20, 20))
def test_compass_round_trip(angle: float) -> None:
    assert wrap_pi(compass_to_yaw(yaw_to_compass(angle)) - angle) == pytest.approx(0.0, abs=1e-12)


def test_body_frame_round_trip_and_orientation() -> None:
    barge = np.array([10.0, -5.0])
    yaw = math.pi / 2  # bow pointing north
    bow_world = body_to_world(np.array([1.0, 0.0]), barge, yaw)
    np.testing.assert_allclose(bow_world, [10.0, -4.0], atol=1e-12)
    np.testing.assert_allclose(world_to_body(bow_world, barge, yaw), [1.0, 0.0], atol=1e-12)


def test_origin_validation_names_the_field() -> None:
    with pytest.raises(ValueError, match="lat_deg"):
        GeoOrigin(91.0, 0.0)
    with pytest.raises(ValueError, match="lon_deg"):
        GeoOrigin(0.0, float("nan"))


@settings(max_examples=300, deadline=None, derandomize=True)
@given(
    st.floats(-89.0, 89.0), st.floats(-179.0, 179.0), st.floats(-100.0, 100.0),
    st.floats(-0.01, 0.01), st.floats(-0.01, 0.01), st.one_of(st.none(), st.floats(-50.0, 50.0)),
)
def test_geodetic_to_enu_gives_pymap3ds_floats_exactly(lat0: float, lon0: float, alt0: float, dlat: float,
                                                        dlon: float, alt: float | None) -> None:
    # The origin's ECEF is cached: the result must still be pymap3d.geodetic2enu's, bit for bit (replay).
    import pymap3d

    origin = GeoOrigin(lat0, lon0, alt0)
    lat, lon = lat0 + dlat, max(-180.0, min(180.0, lon0 + dlon))
    want = pymap3d.geodetic2enu(lat, lon, alt0 if alt is None else alt, lat0, lon0, alt0)
    for _ in range(2):  # the first call fills the cache, the second uses it
        assert geodetic_to_enu(lat, lon, origin, alt) == (float(want[0]), float(want[1]))
