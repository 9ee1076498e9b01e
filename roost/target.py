"""The relative measurement of the pad, as the guidance receives it, and its frames (docs/protocol.md).

A relative sensor on the drone (sitl.target_sensor) measures the pad's centre minus the drone. On the
wire it is a LANDING_TARGET in one of two frames:

* MAV_FRAME_BODY_FRD: the drone's body frame at the measurement time (forward, right, down), with
  ``q`` the body attitude used, the Hamilton unit quaternion (w, x, y, z) that rotates body vectors
  into NED: r_NED = R(q) r_FRD.
* MAV_FRAME_LOCAL_NED: the relative position already in north, east, down.

Both become :class:`RelativeFix` in the mission frame (x north, y east, z up): r = flip_z(R(q) r_FRD)
or flip_z(r_NED). Covariances rotate the same way, P = M P_src Mᵀ.

The declared noise models live here too, because both the sensor (which draws from them) and the
guidance (which must know its own sensor's spec sheet, never the truth) read them:

* camera, per axis: σ = noise_scale · (z (0.01 + 0.01 |ω|) + 0.02) m, with z the height of the drone
  above the pad (m) and |ω| the body rate (rad/s): ArduPilot SITL's precision-landing sensor model;
* beacon: range σ_ρ and bearing σ_β (azimuth and elevation each), mapped to Cartesian by the
  Jacobian of the spherical → Cartesian map, P = J diag(σ_ρ², σ_β², σ_β²) Jᵀ.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

CAMERA, BEACON = "camera", "beacon"
KINDS = (CAMERA, BEACON)


@dataclass(frozen=True)
class RelativeFix:
    """One relative measurement of the pad.

    t: measurement time, sim s (the LANDING_TARGET's time_usec), not the arrival time.
    r: (3,) pad centre minus drone, mission frame (x north, y east, z up), m.
    cov: (3, 3) m², the sensor's declared noise at that geometry (what a filter uses as R).
    kind: "camera" | "beacon".
    """

    t: float
    r: np.ndarray
    cov: np.ndarray
    kind: str


# --- rotations -----------------------------------------------------------------------------------------


def quat_to_rot(q) -> np.ndarray:
    """R(q) for the unit quaternion q = (w, x, y, z): body → NED. ``q`` is normalised first (the wire
    carries float32)."""
    w, x, y, z = np.asarray(q, float) / np.linalg.norm(q)
    return np.array([
        [1 - 2 * (y * y + z * z), 2 * (x * y - w * z), 2 * (x * z + w * y)],
        [2 * (x * y + w * z), 1 - 2 * (x * x + z * z), 2 * (y * z - w * x)],
        [2 * (x * z - w * y), 2 * (y * z + w * x), 1 - 2 * (x * x + y * y)],
    ])


def quat_from_euler(roll: float, pitch: float, yaw: float) -> np.ndarray:
    """(w, x, y, z) of the aerospace 3-2-1 sequence (yaw ψ, then pitch θ, then roll φ), body → NED."""
    cr, sr = math.cos(roll / 2), math.sin(roll / 2)
    cp, sp = math.cos(pitch / 2), math.sin(pitch / 2)
    cy, sy = math.cos(yaw / 2), math.sin(yaw / 2)
    return np.array([cr * cp * cy + sr * sp * sy, sr * cp * cy - cr * sp * sy,
                     cr * sp * cy + sr * cp * sy, cr * cp * sy - sr * sp * cy])


_FLIP = np.diag([1.0, 1.0, -1.0])   # NED ↔ mission frame (its own inverse)


def body_frd_to_mission(r_frd, q) -> np.ndarray:
    """A BODY_FRD vector at attitude q → mission frame."""
    return _FLIP @ (quat_to_rot(q) @ np.asarray(r_frd, float))


def mission_to_body_frd(r, q) -> np.ndarray:
    """A mission-frame vector → BODY_FRD at attitude q (the inverse of :func:`body_frd_to_mission`)."""
    return quat_to_rot(q).T @ (_FLIP @ np.asarray(r, float))


def local_ned_to_mission(r_ned) -> np.ndarray:
    """A LOCAL_NED relative position → mission frame (only z flips)."""
    return _FLIP @ np.asarray(r_ned, float)


def body_frd_cov_to_mission(cov_frd, q) -> np.ndarray:
    """A covariance in BODY_FRD at attitude q → mission frame."""
    m = _FLIP @ quat_to_rot(q)
    return m @ np.asarray(cov_frd, float) @ m.T


# --- the declared noise models ----------------------------------------------------------------------


def camera_sigma(height: float, omega: float, noise_scale: float) -> float:
    """σ per axis (m) of the camera's relative position at ``height`` m above the pad and body rate
    |ω| = ``omega`` rad/s: noise_scale · (z (0.01 + 0.01 |ω|) + 0.02)."""
    return noise_scale * (abs(height) * (0.01 + 0.01 * abs(omega)) + 0.02)


def camera_cov(height: float, omega: float, noise_scale: float) -> np.ndarray:
    """The camera's covariance (isotropic, so the same in every frame), m²."""
    return camera_sigma(height, omega, noise_scale) ** 2 * np.eye(3)


def spherical(r) -> tuple[float, float, float]:
    """(range, azimuth, elevation) of a NED vector: azimuth from north towards east, elevation
    positive below the horizon (towards +down), rad."""
    n, e, d = (float(v) for v in r)
    return math.sqrt(n * n + e * e + d * d), math.atan2(e, n), math.atan2(d, math.hypot(n, e))


def from_spherical(rng: float, az: float, el: float) -> np.ndarray:
    """The NED vector of (range, azimuth, elevation) (the inverse of :func:`spherical`)."""
    return rng * np.array([math.cos(el) * math.cos(az), math.cos(el) * math.sin(az), math.sin(el)])


def beacon_cov_ned(r_ned, range_std: float, bearing_std: float) -> np.ndarray:
    """The beacon's covariance in NED at the relative position ``r_ned``: J diag(σ_ρ², σ_β², σ_β²) Jᵀ,
    J the Jacobian of :func:`from_spherical` (first order, the filter's usual linearisation)."""
    rng, az, el = spherical(r_ned)
    ca, sa, ce, se = math.cos(az), math.sin(az), math.cos(el), math.sin(el)
    j = np.array([[ce * ca, -rng * ce * sa, -rng * se * ca],
                  [ce * sa, rng * ce * ca, -rng * se * sa],
                  [se, 0.0, rng * ce]])
    return j @ np.diag([range_std ** 2, bearing_std ** 2, bearing_std ** 2]) @ j.T


def beacon_cov(r, range_std: float, bearing_std: float) -> np.ndarray:
    """The beacon's covariance in the mission frame at the mission-frame relative position ``r``."""
    return _FLIP @ beacon_cov_ned(_FLIP @ np.asarray(r, float), range_std, bearing_std) @ _FLIP
