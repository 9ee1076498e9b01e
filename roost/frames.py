"""Frames, in one place: mission frame ↔ NED ↔ WGS-84 geodetic (docs/problem.md, "Frames and models").

Mission frame: x north, y east, z up. NED: north, east, down. So x, y (and the heading ψ, from north
towards east) are the same in both; only z flips: z_NED = −z_mission.

Geodetic: the scenario's origin is the NED origin. Points are converted exactly through ECEF and the
local tangent plane at the origin (no flat-earth approximation), so a round trip loses well under a
millimetre within 10 km.

Every GPS fix and aircraft sample crosses the wire as geodetic integers, so the conversions are
scalar arithmetic (math, no numpy calls): a fix's round trip through the wire costs a few µs.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from functools import cached_property

import numpy as np

# WGS-84
_A = 6378137.0
_F = 1.0 / 298.257223563
_E2 = _F * (2.0 - _F)
_B = _A * (1.0 - _F)
_EP2 = (_A * _A - _B * _B) / (_B * _B)


def mission_to_ned(v) -> np.ndarray:
    """(x, y, z) mission → (n, e, d); works for positions, velocities and accelerations, any leading shape."""
    a = np.array(v, dtype=float)
    a[..., 2] = -a[..., 2]
    return a


ned_to_mission = mission_to_ned  # the flip is its own inverse


def _geodetic_to_ecef(lat, lon, alt):
    phi, lam = math.radians(lat), math.radians(lon)
    sp, cp = math.sin(phi), math.cos(phi)
    n = _A / math.sqrt(1.0 - _E2 * sp * sp)
    return (n + alt) * cp * math.cos(lam), (n + alt) * cp * math.sin(lam), (n * (1.0 - _E2) + alt) * sp


def _ecef_to_geodetic(x, y, z):
    # Bowring's initial value, then Newton-free fixed-point refinement: converges to < 1e-12 rad in 3 steps.
    lon = math.atan2(y, x)
    p = math.hypot(x, y)
    theta = math.atan2(z * _A, p * _B)
    lat = math.atan2(z + _EP2 * _B * math.sin(theta) ** 3, p - _E2 * _A * math.cos(theta) ** 3)
    for _ in range(3):
        n = _A / math.sqrt(1.0 - _E2 * math.sin(lat) ** 2)
        alt = p / math.cos(lat) - n if abs(lat) < math.radians(80) else z / math.sin(lat) - n * (1.0 - _E2)
        lat = math.atan2(z, p * (1.0 - _E2 * n / (n + alt)))
    n = _A / math.sqrt(1.0 - _E2 * math.sin(lat) ** 2)
    alt = p / math.cos(lat) - n if abs(lat) < math.radians(80) else z / math.sin(lat) - n * (1.0 - _E2)
    return math.degrees(lat), math.degrees(lon), alt


def _ned_to_ecef(origin, rot, n, e, d):
    """origin + rotᵀ (n, e, d): rot's rows are the NED axes in ECEF."""
    (r00, r01, r02), (r10, r11, r12), (r20, r21, r22) = rot
    return (origin[0] + ((r00 * n + r10 * e) + r20 * d), origin[1] + ((r01 * n + r11 * e) + r21 * d),
            origin[2] + ((r02 * n + r12 * e) + r22 * d))


def _ecef_to_ned(origin, rot, x, y, z):
    """rot (ecef − origin)."""
    (r00, r01, r02), (r10, r11, r12), (r20, r21, r22) = rot
    dx, dy, dz = x - origin[0], y - origin[1], z - origin[2]
    return (r00 * dx + r01 * dy) + r02 * dz, (r10 * dx + r11 * dy) + r12 * dz, (r20 * dx + r21 * dy) + r22 * dz


@dataclass(frozen=True)
class LocalFrame:
    """The tangent plane at a geodetic origin (degrees, degrees, metres above the ellipsoid)."""

    lat: float
    lon: float
    alt: float

    @cached_property
    def _origin_ecef(self) -> np.ndarray:
        return np.array(_geodetic_to_ecef(self.lat, self.lon, self.alt))

    @cached_property
    def _scalars(self) -> tuple:
        """The origin and the rotation as Python floats, for the scalar conversions."""
        return tuple(self._origin_ecef.tolist()), tuple(tuple(r) for r in self._rotation.tolist())

    @cached_property
    def _rotation(self) -> np.ndarray:
        # Rows: north, east, down unit vectors in ECEF.
        phi, lam = math.radians(self.lat), math.radians(self.lon)
        sp, cp, sl, cl = math.sin(phi), math.cos(phi), math.sin(lam), math.cos(lam)
        return np.array([[-sp * cl, -sp * sl, cp], [-sl, cl, 0.0], [-cp * cl, -cp * sl, -sp]])

    def ned_to_geodetic(self, ned) -> tuple[float, float, float]:
        n, e, d = (float(c) for c in ned)
        return _ecef_to_geodetic(*_ned_to_ecef(*self._scalars, n, e, d))

    def geodetic_to_ned(self, lat: float, lon: float, alt: float) -> np.ndarray:
        return np.array(_ecef_to_ned(*self._scalars, *_geodetic_to_ecef(lat, lon, alt)))

    def mission_to_geodetic(self, xyz) -> tuple[float, float, float]:
        # tolist: iterating an array makes a numpy scalar per element, at microseconds each
        x, y, z = xyz.tolist() if isinstance(xyz, np.ndarray) else (float(c) for c in xyz)
        return _ecef_to_geodetic(*_ned_to_ecef(*self._scalars, x, y, -z))

    def geodetic_to_mission(self, lat: float, lon: float, alt: float) -> np.ndarray:
        n, e, d = _ecef_to_ned(*self._scalars, *_geodetic_to_ecef(lat, lon, alt))
        return np.array([n, e, -d])


def local_frame(origin) -> LocalFrame:
    """The frame of a scenario's ``origin`` (anything with lat, lon, alt)."""
    return LocalFrame(float(origin.lat), float(origin.lon), float(origin.alt))
