"""The wire contract (docs/protocol.md): MAVLink ids, type masks, endpoints, and the field encodings.

The encodings here are the single definition of what a value becomes on the wire (lat/lon in 1e-7°,
altitude in mm, heading in centidegrees, time in ms, accelerations as float32). The SITL processes
encode and decode through them, and the in-process closed loop passes its values through the same
round trip, so both see bit-identical inputs for the same seed.
"""

from __future__ import annotations

import math
import struct

import numpy as np
from pymavlink.dialects.v20 import common as mavlink  # the generated dialect only, not mavutil

from roost import mavcodec, signing, target
from roost.frames import LocalFrame, ned_to_mission, mission_to_ned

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


def time_us(t: float) -> int:
    """Sim seconds → time_usec."""
    return int(round(t * 1e6))


def tick_time(t: float) -> float:
    """Sim time t as the guidance service reads it off a tick's marker (``decode_tick``): the world's
    t = tick × dt and the marker's ms / 1000 can differ in the last bit, and the in-process loop must
    hand the guidance the same float as the wire does."""
    return time_ms(t) / 1000.0


def fix_time(t: float) -> float:
    """Sim time t as the guidance service reads it off GPS_RAW_INT (``decode_gps``)."""
    return time_us(t) / 1e6


def position_fields(frame: LocalFrame, xyz_mission) -> tuple[int, int, int]:
    """Mission-frame position → (lat 1e-7°, lon 1e-7°, alt mm)."""
    lat, lon, alt = frame.mission_to_geodetic(xyz_mission)
    return int(round(lat * 1e7)), int(round(lon * 1e7)), int(round(alt * 1000.0))


def position_from_fields(frame: LocalFrame, lat_e7: int, lon_e7: int, alt_mm: int) -> np.ndarray:
    return frame.geodetic_to_mission(lat_e7 * 1e-7, lon_e7 * 1e-7, alt_mm * 1e-3)


def heading_cdeg(psi: float) -> int:
    """Heading (rad, any wrap) → centidegrees in [0, 35999] (GLOBAL_POSITION_INT.hdg)."""
    return int(round(math.degrees(psi) * 100.0)) % 36000


def heading_from_cdeg(cdeg: int) -> float:
    """Centidegrees → heading wrapped to (−π, π]."""
    a = math.radians(cdeg / 100.0)
    return a - 2 * math.pi if a > math.pi else a


def accel_ned_float32(u_mission) -> np.ndarray:
    """The mission-frame command as the three float32 NED fields afx, afy, afz (afz = −u_z)."""
    return mission_to_ned(np.asarray(u_mission, float)).astype(np.float32)


_F32X3 = struct.Struct("<3f")


def accel_ned_fields(u_mission) -> tuple[float, float, float]:
    """:func:`accel_ned_float32` as three Python floats, bit for bit (struct and numpy both round
    with C's double → float cast), without numpy scalars: iterating a 3-vector costs microseconds
    per element, more than the rest of a setpoint, and a setpoint is built every tick."""
    x, y, z = u_mission.tolist() if isinstance(u_mission, np.ndarray) else map(float, u_mission)
    try:
        return _F32X3.unpack(_F32X3.pack(x, y, -z))
    except OverflowError:   # beyond float32's range: numpy's inf
        return tuple(float(a) for a in accel_ned_float32(u_mission))


def accel_from_ned(afx: float, afy: float, afz: float) -> np.ndarray:
    return np.array([afx, afy, -afz], dtype=float)   # ned_to_mission, in one allocation


# --- the round trips the in-process closed loop applies ------------------------------------------------


def quantize_position(frame: LocalFrame, xyz_mission) -> np.ndarray:
    return position_from_fields(frame, *position_fields(frame, xyz_mission))


def quantize_aircraft_sample(frame: LocalFrame, t: float, y) -> tuple[float, np.ndarray]:
    """What the guidance service decodes from one GLOBAL_POSITION_INT of the aircraft: [x, y, z, ψ,
    v_x, v_y, v_z] (the velocity 0 when ``y`` carries none, as on the wire)."""
    pos = quantize_position(frame, y[:3])
    vel = quantize_velocity(y[4:7]) if len(y) >= 7 else np.zeros(3)
    return time_ms(t) / 1000.0, np.array([pos[0], pos[1], pos[2], heading_from_cdeg(heading_cdeg(y[3])), *vel])


def velocity_cms(vel_mission) -> tuple[int, int, int]:
    """Mission-frame velocity, m/s → GLOBAL_POSITION_INT's NED vx, vy, vz (cm/s, int16, saturated)."""
    x, y, z = vel_mission.tolist() if isinstance(vel_mission, np.ndarray) else map(float, vel_mission)
    return tuple(int(round(max(-32767.0, min(32767.0, c * 100.0)))) for c in (x, y, -z))


def quantize_velocity(vel_mission) -> np.ndarray:
    return ned_to_mission(np.array(velocity_cms(vel_mission), float) / 100.0)


def quantize_accel(u_mission) -> np.ndarray:
    """The command as the guidance service's setpoint carries it: each component a float32. The NED
    flip on the way (afz = −u_z) is exact, so rounding the mission-frame components is the same bit for
    bit (tests/roost/test_sitl_wire.py decodes the wire's), at a sixth of the cost: it runs every tick."""
    return np.asarray(u_mission, float).astype(np.float32).astype(float)


def finite(*values: float) -> bool:
    return all(map(math.isfinite, values))


# --- the MAVLink message layer ------------------------------------------------------------------------
#
# Builders return pymavlink message objects (the socket layer packs them with its own MAVLink instance,
# so sequence numbers and, later, signing live in one place). Decoders take a parsed message and return
# plain values, or raise Reject naming the kind of hostile or unusable input, which the processes
# count and otherwise ignore.

STATUSTEXT_LEN = 50          # bytes of text per STATUSTEXT; longer texts go out as chunks (MAVLink 2 id/chunk_seq)
UNKNOWN_U16 = 0xFFFF         # GPS_RAW_INT "unknown" for vel, cog, eph, epv
ABSURD_ACCEL = 100.0         # m/s²: no setpoint of a multirotor is beyond 10 g; real commands are clipped by the world
ABSURD_DISTANCE = 100_000.0  # m from the scenario origin: a position beyond it is not a fix of this scenario
BATTERY_CELLS = 6
CELL_FULL_MV, CELL_EMPTY_MV = 4200, 3300


class Reject(Exception):
    """A message (or datagram) that must be ignored; ``kind`` is the counter it goes to."""

    def __init__(self, kind: str, detail: str = ""):
        super().__init__(f"{kind}: {detail}" if detail else kind)
        self.kind = kind


def new_mav(sysid: int, compid: int) -> "mavlink.MAVLink":
    mav = mavlink.MAVLink(None, srcSystem=sysid, srcComponent=compid)
    mav.robust_parsing = True   # bad data comes back as MAVLink_bad_data instead of an exception
    return mav


_BAD_DATA_KINDS = (("CRC", "bad_crc"), ("signature", "bad_signature"), ("prefix", "unparsable"))


def parse_datagram(mav: "mavlink.MAVLink", data: bytes) -> tuple[list, list[str]]:
    """(messages, reject kinds) of one UDP datagram; never raises.

    Each datagram is parsed on its own: a truncated frame at the end of one must not swallow the
    start of the next, so the parser's buffer is reset first.
    """
    mav.buf = bytearray()
    mav.buf_index = 0
    mav.expected_length = mavlink.HEADER_LEN_V1 + 2
    try:
        parsed = mavcodec.parse(mav, data)   # the per-tick messages at the cost of their bytes
        if parsed is None:
            parsed = mav.parse_buffer(bytes(data)) or []
    except Exception:   # robust parsing should not raise; a hostile datagram must never kill the process
        return [], ["unparsable"]
    rejects = ["truncated"] if mav.buf_len() > 0 else []
    msgs = []
    for m in parsed:
        if isinstance(m, mavlink.MAVLink_bad_data):
            reason = str(m.reason)
            kind = next((k for word, k in _BAD_DATA_KINDS if word in reason), "malformed")
            rejects.append(signing.reject_kind(mav) if kind == "bad_signature" else kind)
        elif isinstance(m, mavlink.MAVLink_unknown):
            rejects.append("unknown_id")
        else:
            msgs.append(m)
    return msgs, rejects


def sender(msg) -> tuple[int, int]:
    h = msg._header   # what get_srcSystem() and get_srcComponent() read, without their two calls per message
    return h.srcSystem, h.srcComponent


def expect_sender(msg, sysid: int, compid: int) -> None:
    if sender(msg) != (sysid, compid):
        raise Reject("wrong_sender", f"{msg.get_type()} from {sender(msg)}")


def _finite_or_reject(*values: float) -> None:
    if not finite(*values):
        raise Reject("non_finite")


def _position_or_reject(frame: LocalFrame, lat_e7: int, lon_e7: int, alt_mm: int) -> np.ndarray:
    if not (-900_000_000 <= lat_e7 <= 900_000_000 and -1_800_000_000 <= lon_e7 <= 1_800_000_000):
        raise Reject("out_of_range", "lat/lon")
    r = position_from_fields(frame, lat_e7, lon_e7, alt_mm)
    if not (np.all(np.isfinite(r)) and float(np.linalg.norm(r)) <= ABSURD_DISTANCE):
        raise Reject("out_of_range", "position")
    return r


# builders ------------------------------------------------------------------------------------------


def heartbeat(mav_type: int, autopilot: int, state: int = mavlink.MAV_STATE_ACTIVE):
    base = mavlink.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED
    if mav_type != mavlink.MAV_TYPE_ONBOARD_CONTROLLER:
        base |= mavlink.MAV_MODE_FLAG_GUIDED_ENABLED | mavlink.MAV_MODE_FLAG_SAFETY_ARMED
    return mavlink.MAVLink_heartbeat_message(mav_type, autopilot, base, 0, state, 3)


def statustexts(severity: int, text: str, ident: int = 0) -> list:
    """One STATUSTEXT, or for a text over 50 bytes the MAVLink 2 chunks sharing a non-zero id."""
    raw = text.encode("ascii", "replace")
    if len(raw) <= STATUSTEXT_LEN:
        return [mavlink.MAVLink_statustext_message(severity, raw, 0, 0)]
    ident = (ident % 0xFFFF) + 1
    chunks = [raw[i:i + STATUSTEXT_LEN] for i in range(0, len(raw), STATUSTEXT_LEN)]
    return [mavlink.MAVLink_statustext_message(severity, c, ident, k) for k, c in enumerate(chunks)]


def global_position(frame: LocalFrame, t: float, xyz_mission, vel_mission=(0.0, 0.0, 0.0), psi: float | None = None):
    """GLOBAL_POSITION_INT: lat/lon/alt (AMSL mm), relative_alt above the origin, NED velocity cm/s, hdg cdeg."""
    lat, lon, alt = position_fields(frame, xyz_mission)
    vn, ve, vd = velocity_cms(vel_mission)
    hdg = UNKNOWN_U16 if psi is None else heading_cdeg(psi)
    return mavlink.MAVLink_global_position_int_message(time_ms(t), lat, lon, alt, alt - int(round(frame.alt * 1000.0)),
                                                       vn, ve, vd, hdg)


def attitude(t: float, yaw: float, roll: float = 0.0, pitch: float = 0.0):
    return mavlink.MAVLink_attitude_message(time_ms(t), roll, pitch, yaw, 0.0, 0.0, 0.0)


def local_position(t: float, x_mission):
    n = mission_to_ned(np.asarray(x_mission[:3], float))
    v = mission_to_ned(np.asarray(x_mission[3:6], float))
    return mavlink.MAVLink_local_position_ned_message(time_ms(t), *n.tolist(), *v.tolist())


def gps_raw(frame: LocalFrame, t: float, xyz_mission, h_acc_mm: int = 0, v_acc_mm: int = 0):
    """GPS_RAW_INT: a 3-D fix at sim time t (time_usec = sim µs); velocity, course and DOPs "unknown"."""
    lat, lon, alt = position_fields(frame, xyz_mission)
    return mavlink.MAVLink_gps_raw_int_message(time_us(t), mavlink.GPS_FIX_TYPE_3D_FIX, lat, lon, alt,
                                               UNKNOWN_U16, UNKNOWN_U16, UNKNOWN_U16, UNKNOWN_U16, 255,
                                               0, h_acc_mm, v_acc_mm, 0, 0, 0)


def tick_marker(t: float):
    """SYSTEM_TIME with time_boot_ms = sim ms: "every input of this control tick has been sent"."""
    return tick_marker_ms(time_ms(t))


def tick_marker_ms(ms: int):
    return mavlink.MAVLink_system_time_message(0, ms)


def setpoint(t: float, u_mission, target: tuple[int, int] = (DRONE_SYSID, DRONE_COMPID)):
    """SET_POSITION_TARGET_LOCAL_NED, acceleration only, answering the tick at sim time t."""
    afx, afy, afz = accel_ned_fields(u_mission)
    return mavlink.MAVLink_set_position_target_local_ned_message(
        time_ms(t), target[0], target[1], mavlink.MAV_FRAME_LOCAL_NED, TYPE_MASK_ACCEL_ONLY,
        0.0, 0.0, 0.0, 0.0, 0.0, 0.0, afx, afy, afz, 0.0, 0.0)


def battery_cells_mv(percent: float) -> int:
    return int(round(CELL_EMPTY_MV + (CELL_FULL_MV - CELL_EMPTY_MV) * max(0.0, min(100.0, percent)) / 100.0))


def battery_status(percent: float, low: bool):
    cells = [battery_cells_mv(percent)] * BATTERY_CELLS + [UNKNOWN_U16] * (10 - BATTERY_CELLS)
    state = mavlink.MAV_BATTERY_CHARGE_STATE_LOW if low else mavlink.MAV_BATTERY_CHARGE_STATE_OK
    return mavlink.MAVLink_battery_status_message(0, mavlink.MAV_BATTERY_FUNCTION_ALL, mavlink.MAV_BATTERY_TYPE_LIPO,
                                                  0x7FFF, cells, -1, -1, -1, int(round(percent)), 0, state)


def sys_status(percent: float):
    sensors = mavlink.MAV_SYS_STATUS_SENSOR_GPS | mavlink.MAV_SYS_STATUS_SENSOR_BATTERY
    return mavlink.MAVLink_sys_status_message(sensors, sensors, sensors, 0, battery_cells_mv(percent) * BATTERY_CELLS,
                                              -1, int(round(percent)), 0, 0, 0, 0, 0, 0)


# decoders ------------------------------------------------------------------------------------------


def decode_setpoint(msg, target: tuple[int, int] = (DRONE_SYSID, DRONE_COMPID)) -> tuple[float, np.ndarray]:
    """(sim time of the tick it answers, u in the mission frame) of a guidance setpoint, or Reject."""
    expect_sender(msg, GUIDANCE_SYSID, GUIDANCE_COMPID)
    if (msg.target_system, msg.target_component) != target:
        raise Reject("wrong_target", f"{msg.target_system}/{msg.target_component}")
    if msg.coordinate_frame != mavlink.MAV_FRAME_LOCAL_NED:
        raise Reject("wrong_frame", str(msg.coordinate_frame))
    if msg.type_mask != TYPE_MASK_ACCEL_ONLY:
        raise Reject("wrong_type_mask", str(msg.type_mask))
    _finite_or_reject(msg.afx, msg.afy, msg.afz)
    if max(abs(msg.afx), abs(msg.afy), abs(msg.afz)) > ABSURD_ACCEL:
        raise Reject("out_of_range", "acceleration")
    return msg.time_boot_ms / 1000.0, accel_from_ned(msg.afx, msg.afy, msg.afz)


def decode_aircraft_sample(frame: LocalFrame, msg) -> tuple[float, np.ndarray]:
    """(sample time, [x, y, z, ψ, v_x, v_y, v_z]) of the aircraft's GLOBAL_POSITION_INT, or Reject."""
    expect_sender(msg, AIRCRAFT_SYSID, AIRCRAFT_COMPID)
    if msg.hdg > 35999:
        raise Reject("out_of_range", "hdg")
    r = _position_or_reject(frame, msg.lat, msg.lon, msg.alt)
    v = ned_to_mission(np.array([msg.vx, msg.vy, msg.vz], float) / 100.0)
    return msg.time_boot_ms / 1000.0, np.array([r[0], r[1], r[2], heading_from_cdeg(msg.hdg), *v])


def decode_gps(frame: LocalFrame, msg) -> tuple[float, np.ndarray]:
    """(fix time, position in the mission frame) of the drone's GPS_RAW_INT, or Reject."""
    expect_sender(msg, DRONE_SYSID, DRONE_COMPID)
    if msg.fix_type < mavlink.GPS_FIX_TYPE_3D_FIX:
        raise Reject("no_fix")
    return msg.time_usec / 1e6, _position_or_reject(frame, msg.lat, msg.lon, msg.alt)


def decode_tick(msg) -> float:
    expect_sender(msg, DRONE_SYSID, DRONE_COMPID)
    return msg.time_boot_ms / 1000.0


def is_battery_low(msg) -> bool:
    expect_sender(msg, DRONE_SYSID, DRONE_COMPID)
    return msg.charge_state >= mavlink.MAV_BATTERY_CHARGE_STATE_LOW


# --- LANDING_TARGET (the relative sensor, roost.target) -----------------------------------------------

TARGET_TYPES = {target.CAMERA: mavlink.LANDING_TARGET_TYPE_VISION_FIDUCIAL,
                target.BEACON: mavlink.LANDING_TARGET_TYPE_RADIO_BEACON}
TARGET_FRAMES = (mavlink.MAV_FRAME_BODY_FRD, mavlink.MAV_FRAME_LOCAL_NED)


def landing_target(t: float, r_ned, q, kind: str):
    """LANDING_TARGET as a companion computer sends it: position_valid 1, x, y, z the pad in
    MAV_FRAME_BODY_FRD at the body attitude ``q`` (w, x, y, z, body → NED; sent in q), time_usec the
    measurement's own time (sim µs), angle_x = atan2(y, z) and angle_y = atan2(−x, z) (ArduPilot's
    reading: the unit vector (−tan angle_y, tan angle_x, 1)), distance |r|. Every float is rounded
    to float32 here, so the message and its in-process twin carry the same values."""
    qf = np.asarray(q, float).astype(np.float32)
    frd = target.quat_to_rot(qf.astype(float)).T @ np.asarray(r_ned, float)
    x, y, z = (float(v) for v in frd.astype(np.float32))
    f32 = lambda v: float(np.float32(v))
    return mavlink.MAVLink_landing_target_message(
        time_us(t), 0, mavlink.MAV_FRAME_BODY_FRD, f32(math.atan2(y, z)), f32(math.atan2(-x, z)),
        f32(math.sqrt(x * x + y * y + z * z)), 0.0, 0.0, x, y, z, [float(v) for v in qf], TARGET_TYPES[kind], 1)


def landing_target_reading(msg) -> tuple[float, int, np.ndarray, np.ndarray, str]:
    """(measurement time s, frame, (x, y, z), q, kind) of a LANDING_TARGET, or Reject: position_valid
    must be 1 (``target_not_valid``), the frame BODY_FRD or LOCAL_NED (``target_frame``), every
    value finite (``non_finite``), within ABSURD_DISTANCE (``out_of_range``), and q a unit
    quaternion in BODY_FRD (``target_bad_q``). The sender is not checked here (see decode_landing_target)."""
    if msg.position_valid != 1:
        raise Reject("target_not_valid")
    if msg.frame not in TARGET_FRAMES:
        raise Reject("target_frame", str(msg.frame))
    q = np.array(msg.q, float)
    _finite_or_reject(msg.x, msg.y, msg.z, *q.tolist())
    xyz = np.array([msg.x, msg.y, msg.z], float)
    if np.abs(xyz).max() > ABSURD_DISTANCE:
        raise Reject("out_of_range", "landing target")
    if msg.frame == mavlink.MAV_FRAME_BODY_FRD and abs(float(q @ q) - 1.0) > 1e-3:
        raise Reject("target_bad_q")
    kind = target.BEACON if msg.type == mavlink.LANDING_TARGET_TYPE_RADIO_BEACON else target.CAMERA
    return msg.time_usec / 1e6, int(msg.frame), xyz, q, kind


def decode_landing_target(msg) -> tuple[float, int, np.ndarray, np.ndarray, str]:
    """:func:`landing_target_reading` of the drone's LANDING_TARGET (from 1/1 only)."""
    expect_sender(msg, DRONE_SYSID, DRONE_COMPID)
    return landing_target_reading(msg)
