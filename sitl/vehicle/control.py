"""Offboard setpoints as PX4 reads them, and the vehicle's own position/velocity controller.

A SET_POSITION_TARGET_LOCAL_NED or _GLOBAL_INT becomes a Setpoint: per NED axis a position, a
velocity and an acceleration, each None where the type_mask ignores it (PX4 turns ignored fields into
NaN the same way). Like PX4: a setpoint with none of position, velocity, acceleration, or with
FORCE_SET and an acceleration, is refused; so is one that leaves an axis with nothing to fly (PX4's
position controller would reject that input). Yaw and yaw rate are read and ignored: the point mass
has no heading.

The controller is a cascade like PX4's multicopter position control: position error → velocity
setpoint (P, clamped to the velocity limits), plus the velocity feed-forward; velocity error →
acceleration (P), plus the acceleration feed-forward and the drag the model feels; the result is
limited to the acceleration limit by the world.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from pymavlink.dialects.v20 import common as mavlink

IGNORE_POS, IGNORE_VEL, IGNORE_ACC = (0b111, 0b111_000, 0b111_000_000)
FORCE_SET = mavlink.POSITION_TARGET_TYPEMASK_FORCE_SET
LOCAL_FRAMES = (mavlink.MAV_FRAME_LOCAL_NED,)
GLOBAL_FRAMES = (mavlink.MAV_FRAME_GLOBAL_INT, mavlink.MAV_FRAME_GLOBAL_RELATIVE_ALT_INT)
ABSURD = 100_000.0   # m, m/s, m/s²: beyond it a field is not a setpoint of this vehicle


class SetpointError(Exception):
    """A setpoint that must not fly; ``kind`` is the counter it goes to."""

    def __init__(self, kind: str):
        super().__init__(kind)
        self.kind = kind


@dataclass(frozen=True)
class Setpoint:
    """NED components; an ignored component is NaN."""
    position: np.ndarray
    velocity: np.ndarray
    acceleration: np.ndarray

    @property
    def accel_only(self) -> bool:
        return bool(np.all(np.isnan(self.position)) and np.all(np.isnan(self.velocity)))


def _axes(mask: int, first_bit: int, values) -> np.ndarray:
    out = np.array(values, dtype=float)
    for axis in range(3):
        if mask & (1 << (first_bit + axis)):
            out[axis] = math.nan
    return out


def from_fields(type_mask: int, position, velocity, acceleration) -> Setpoint:
    """PX4's reading of a type_mask over NED position, velocity and acceleration fields."""
    mask = int(type_mask)
    pos, vel, acc = _axes(mask, 0, position), _axes(mask, 3, velocity), _axes(mask, 6, acceleration)
    given = [not np.all(np.isnan(a)) for a in (pos, vel, acc)]
    if not any(given):
        raise SetpointError("wrong_type_mask")
    if given[2] and mask & FORCE_SET:
        raise SetpointError("wrong_type_mask")   # PX4: "force not supported"
    for a in (pos, vel, acc):
        used = a[~np.isnan(a)]
        if np.any(np.isinf(used)):
            raise SetpointError("non_finite")
        if np.any(np.abs(used) > ABSURD):
            raise SetpointError("out_of_range")
    if np.any(np.isnan(pos) & np.isnan(vel) & np.isnan(acc)):
        raise SetpointError("wrong_type_mask")   # an axis with nothing to fly
    return Setpoint(pos, vel, acc)


def decode_local(msg) -> Setpoint:
    if msg.coordinate_frame not in LOCAL_FRAMES:
        raise SetpointError("wrong_frame")
    fields = (msg.x, msg.y, msg.z), (msg.vx, msg.vy, msg.vz), (msg.afx, msg.afy, msg.afz)
    _no_nan_in_used(msg.type_mask, *fields)
    return from_fields(msg.type_mask, *fields)


def decode_global(msg, geodetic_to_ned, home_alt: float) -> Setpoint:
    """SET_POSITION_TARGET_GLOBAL_INT; ``geodetic_to_ned(lat, lon, alt_amsl)`` → local NED."""
    if msg.coordinate_frame not in GLOBAL_FRAMES:
        raise SetpointError("wrong_frame")
    mask = int(msg.type_mask)
    pos = (math.nan,) * 3
    if (mask & IGNORE_POS) != IGNORE_POS:
        if not (-900_000_000 <= msg.lat_int <= 900_000_000 and -1_800_000_000 <= msg.lon_int <= 1_800_000_000):
            raise SetpointError("out_of_range")
        alt = float(msg.alt)
        if not math.isfinite(alt):
            raise SetpointError("non_finite")
        if msg.coordinate_frame == mavlink.MAV_FRAME_GLOBAL_RELATIVE_ALT_INT:
            alt += home_alt
        pos = tuple(geodetic_to_ned(msg.lat_int * 1e-7, msg.lon_int * 1e-7, alt))
    _no_nan_in_used(mask, (0.0, 0.0, msg.alt), (msg.vx, msg.vy, msg.vz), (msg.afx, msg.afy, msg.afz))
    return from_fields(mask, pos, (msg.vx, msg.vy, msg.vz), (msg.afx, msg.afy, msg.afz))


def _no_nan_in_used(mask: int, pos, vel, acc) -> None:
    for first, values in ((0, pos), (3, vel), (6, acc)):
        for axis, v in enumerate(values):
            if not mask & (1 << (first + axis)) and not math.isfinite(float(v)):
                raise SetpointError("non_finite")


@dataclass
class Gains:
    """MPC_* parameters (PX4 names and meaning, point-mass values)."""
    xy_p: float = 0.95
    z_p: float = 1.0
    xy_vel_p: float = 1.8
    z_vel_p: float = 4.0
    xy_vel_max: float = 12.0
    z_vel_max_up: float = 3.0
    z_vel_max_dn: float = 1.5


def track(sp: Setpoint, r_ned: np.ndarray, v_ned: np.ndarray, gains: Gains, drag: float) -> np.ndarray:
    """The NED acceleration that flies setpoint ``sp`` from state (r, v)."""
    p = np.array([gains.xy_p, gains.xy_p, gains.z_p])
    kv = np.array([gains.xy_vel_p, gains.xy_vel_p, gains.z_vel_p])
    v_sp = np.where(np.isnan(sp.velocity), 0.0, sp.velocity)
    has_pos = ~np.isnan(sp.position)
    v_sp = v_sp + np.where(has_pos, p * (np.where(has_pos, sp.position, 0.0) - r_ned), 0.0)
    # Velocity limits as PX4 applies them: horizontal norm, up (−z) and down (+z) separately.
    h = math.hypot(v_sp[0], v_sp[1])
    if h > gains.xy_vel_max:
        v_sp[:2] *= gains.xy_vel_max / h
    v_sp[2] = min(max(v_sp[2], -gains.z_vel_max_up), gains.z_vel_max_dn)
    has_vel = has_pos | ~np.isnan(sp.velocity)
    acc = np.where(np.isnan(sp.acceleration), 0.0, sp.acceleration)
    acc = acc + np.where(has_vel, kv * (v_sp - v_ned) + drag * v_ned, 0.0)
    return acc


def brake_or_hold(hold_ned: np.ndarray | None, r_ned: np.ndarray, v_ned: np.ndarray, gains: Gains,
                  drag: float) -> np.ndarray:
    """HOLD: brake to a stop (velocity setpoint 0), then hold the point where it stopped."""
    if hold_ned is None:
        return track(Setpoint(np.full(3, math.nan), np.zeros(3), np.full(3, math.nan)), r_ned, v_ned, gains, drag)
    return track(Setpoint(hold_ned, np.zeros(3), np.full(3, math.nan)), r_ned, v_ned, gains, drag)


def land(hold_xy: np.ndarray, r_ned: np.ndarray, v_ned: np.ndarray, gains: Gains, drag: float,
         speed: float) -> np.ndarray:
    """LAND: hold the horizontal position, descend at ``speed`` (MPC_LAND_SPEED) to contact."""
    sp = Setpoint(np.array([hold_xy[0], hold_xy[1], math.nan]), np.array([0.0, 0.0, speed]), np.full(3, math.nan))
    return track(sp, r_ned, v_ned, gains, drag)
