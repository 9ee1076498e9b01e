"""The wire contract (SPEC §4): MAVLink ids, type masks, endpoints, and the field encodings.

The encodings here are the single definition of what a value becomes on the wire (lat/lon in 1e-7°,
altitude in mm, heading in centidegrees, time in ms, accelerations as float32). The SITL processes
encode and decode through them, and the in-process closed loop passes its values through the same
round trip, so both see bit-identical inputs for the same seed.
"""

from __future__ import annotations

import math

import numpy as np

from roost.frames import LocalFrame, ned_to_seed, seed_to_ned

# --- identities -------------------------------------------------------------------------------------
DRONE_SYSID, DRONE_COMPID = 1, 1
GUIDANCE_SYSID, GUIDANCE_COMPID = 1, 191       # MAV_COMP_ID_ONBOARD_COMPUTER
AIRCRAFT_SYSID, AIRCRAFT_COMPID = 2, 1

# SET_POSITION_TARGET_LOCAL_NED: ignore position (1|2|4), velocity (8|16|32), yaw (1024), yaw rate (2048):
# acceleration only.
TYPE_MASK_ACCEL_ONLY = 0b1100_0011_1111  # 3135

# --- default endpoints ------------------------------------------------------------------------------
AIRCRAFT_TO_GUIDANCE = ("127.0.0.1", 14560)
GUIDANCE_TO_DRONE = ("127.0.0.1", 14540)
GROUND_STATION = ("127.0.0.1", 14550)
ZENOH_ROUTER = "tcp/127.0.0.1:7447"

_INT32 = 2 ** 31 - 1


# --- field encodings ----------------------------------------------------------------------------------


def time_ms(t: float) -> int:
    """Sim seconds → time_boot_ms (uint32)."""
    return int(round(t * 1000.0)) & 0xFFFFFFFF


def position_fields(frame: LocalFrame, xyz_seed) -> tuple[int, int, int]:
    """Seed-frame position → (lat 1e-7°, lon 1e-7°, alt mm)."""
    lat, lon, alt = frame.seed_to_geodetic(xyz_seed)
    return int(round(lat * 1e7)), int(round(lon * 1e7)), int(round(alt * 1000.0))


def position_from_fields(frame: LocalFrame, lat_e7: int, lon_e7: int, alt_mm: int) -> np.ndarray:
    return frame.geodetic_to_seed(lat_e7 * 1e-7, lon_e7 * 1e-7, alt_mm * 1e-3)


def heading_cdeg(psi: float) -> int:
    """Heading (rad, any wrap) → centidegrees in [0, 35999] (GLOBAL_POSITION_INT.hdg)."""
    return int(round(math.degrees(psi) * 100.0)) % 36000


def heading_from_cdeg(cdeg: int) -> float:
    """Centidegrees → heading wrapped to (−π, π]."""
    a = math.radians(cdeg / 100.0)
    return a - 2 * math.pi if a > math.pi else a


def accel_ned_float32(u_seed) -> np.ndarray:
    """The seed-frame command as the three float32 NED fields afx, afy, afz (afz = −u_z)."""
    return seed_to_ned(np.asarray(u_seed, float)).astype(np.float32)


def accel_from_ned(afx: float, afy: float, afz: float) -> np.ndarray:
    return ned_to_seed(np.array([afx, afy, afz], dtype=float))


# --- the round trips the in-process closed loop applies ------------------------------------------------


def quantize_position(frame: LocalFrame, xyz_seed) -> np.ndarray:
    return position_from_fields(frame, *position_fields(frame, xyz_seed))


def quantize_aircraft_sample(frame: LocalFrame, t: float, y) -> tuple[float, np.ndarray]:
    """What the guidance service decodes from one GLOBAL_POSITION_INT of the aircraft."""
    pos = quantize_position(frame, y[:3])
    return time_ms(t) / 1000.0, np.array([pos[0], pos[1], pos[2], heading_from_cdeg(heading_cdeg(y[3]))])


def quantize_accel(u_seed) -> np.ndarray:
    return accel_from_ned(*accel_ned_float32(u_seed))


def finite(*values: float) -> bool:
    return all(math.isfinite(v) for v in values)
