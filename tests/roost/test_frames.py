"""Mission frame ↔ NED ↔ geodetic: the round trip loses under 1 cm within 10 km (docs/problem.md)."""

import numpy as np

from roost import frames


def test_mission_ned_flip_is_z_only_and_an_involution():
    v = np.array([[1.0, 2.0, 3.0], [-4.0, 5.0, -6.0]])
    assert np.array_equal(frames.mission_to_ned(v), [[1, 2, -3], [-4, 5, 6]])
    assert np.array_equal(frames.ned_to_mission(frames.mission_to_ned(v)), v)


def test_geodetic_round_trip_within_10_km():
    f = frames.LocalFrame(42.2936, -83.7166, 250.0)
    rng = np.random.default_rng(0)
    pts = rng.uniform(-7071, 7071, size=(500, 3)) * [1, 1, 0.05]
    err = max(np.abs(f.geodetic_to_mission(*f.mission_to_geodetic(p)) - p).max() for p in pts)
    assert err < 1e-4  # 0.1 mm, far inside the 1 cm contract


def test_north_is_north_and_up_is_up():
    f = frames.LocalFrame(42.2936, -83.7166, 250.0)
    lat, lon, alt = f.mission_to_geodetic((1000.0, 0.0, 0.0))
    assert lat > f.lat and abs(lon - f.lon) < 1e-9
    lat, lon, alt = f.mission_to_geodetic((0.0, 1000.0, 0.0))
    assert lon > f.lon
    # 1000 m north is ~0.00899° of latitude at 42° N (meridian radius ≈ 6.364e6 m).
    assert abs(f.mission_to_geodetic((1000.0, 0.0, 0.0))[0] - f.lat - 0.008995) < 2e-5
    assert f.mission_to_geodetic((0.0, 0.0, 10.0))[2] - f.alt == np.float64(10.0) or \
        abs(f.mission_to_geodetic((0.0, 0.0, 10.0))[2] - f.alt - 10.0) < 1e-6


def test_the_scalar_tangent_plane_step_is_the_rotation_matrix_product_to_rounding():
    f = frames.LocalFrame(47.397742, 8.545594, 488.0)
    o, R = f._origin_ecef, f._rotation
    rng = np.random.default_rng(4)
    for ned in rng.normal(0, 3000, (300, 3)):
        geo = f.ned_to_geodetic(ned)
        np.testing.assert_allclose(geo, frames._ecef_to_geodetic(*(o + R.T @ ned)), rtol=0, atol=1e-9)
        np.testing.assert_allclose(f.geodetic_to_ned(*geo), R @ (np.array(frames._geodetic_to_ecef(*geo)) - o),
                                   rtol=0, atol=1e-8)
