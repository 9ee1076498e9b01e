"""Flight modes and PX4's encoding of them (px4_custom_mode.h).

The vehicle identifies as MAV_AUTOPILOT_PX4, so ground stations and MAVSDK decode HEARTBEAT.custom_mode
as PX4 does: bits 16-23 the main mode, bits 24-31 the sub-mode of AUTO. HOLD is PX4's AUTO.LOITER
(MAVSDK calls it Hold, MAVProxy LOITER), LAND is AUTO.LAND, OFFBOARD is main mode 6.
"""

from __future__ import annotations

from pymavlink.dialects.v20 import common as mavlink

# px4_custom_mode.h
MAIN_MANUAL, MAIN_ALTCTL, MAIN_POSCTL, MAIN_AUTO, MAIN_ACRO, MAIN_OFFBOARD, MAIN_STABILIZED = 1, 2, 3, 4, 5, 6, 7
SUB_AUTO_READY, SUB_AUTO_TAKEOFF, SUB_AUTO_LOITER, SUB_AUTO_MISSION, SUB_AUTO_RTL, SUB_AUTO_LAND = 1, 2, 3, 4, 5, 6

HOLD, OFFBOARD, LAND = "HOLD", "OFFBOARD", "LAND"
MODES = (HOLD, OFFBOARD, LAND)

_ENCODING = {HOLD: (MAIN_AUTO, SUB_AUTO_LOITER), OFFBOARD: (MAIN_OFFBOARD, 0), LAND: (MAIN_AUTO, SUB_AUTO_LAND)}
_BY_NUMBER = {v: k for k, v in _ENCODING.items()}


def custom_mode(mode: str) -> int:
    main, sub = _ENCODING[mode]
    return (main << 16) | (sub << 24)


def base_mode(mode: str, armed: bool) -> int:
    """The MAV_MODE_FLAGs PX4 sets beside its custom mode (QGroundControl and MAVProxy read ARMED here)."""
    flags = mavlink.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED | mavlink.MAV_MODE_FLAG_STABILIZE_ENABLED
    flags |= mavlink.MAV_MODE_FLAG_GUIDED_ENABLED | mavlink.MAV_MODE_FLAG_AUTO_ENABLED
    if armed:
        flags |= mavlink.MAV_MODE_FLAG_SAFETY_ARMED
    return flags


def from_custom(main: int, sub: int) -> str | None:
    """The mode of a (main, sub) pair as DO_SET_MODE param2/param3 give it; None if we do not fly it.

    PX4 ignores the sub-mode outside AUTO; a main mode AUTO with sub-mode 0 is not a mode."""
    main, sub = int(main), int(sub)
    if main == MAIN_OFFBOARD:
        return OFFBOARD
    return _BY_NUMBER.get((main, sub))


def from_custom_mode(value: int) -> str | None:
    """The mode of a 32-bit custom_mode (SET_MODE.custom_mode, HEARTBEAT.custom_mode)."""
    value = int(value)
    return from_custom((value >> 16) & 0xFF, (value >> 24) & 0xFF)
