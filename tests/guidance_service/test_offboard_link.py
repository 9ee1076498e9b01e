"""The guidance service's offboard link to any autopilot (guidance_service.offboard), in-process:
discovery by heartbeat, ticks from the vehicle's time, interval requests until acknowledged, and arm
and OFFBOARD (PX4) or GUIDED (ArduPilot) only once setpoints have streamed."""

from __future__ import annotations

import pytest

from guidance_service.offboard import STREAM_BEFORE_SWITCH, OffboardLink
from roost import wire
from sitl.vehicle import modes

M = wire.mavlink


def _from(msg, sysid: int, compid: int):
    mav = wire.new_mav(sysid, compid)
    return wire.parse_datagram(wire.new_mav(1, 191), msg.pack(mav))[0][0]


def _hb(autopilot=M.MAV_AUTOPILOT_PX4, mav_type=M.MAV_TYPE_QUADROTOR, armed=False, custom=0, sysid=1, compid=1):
    base = M.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED | (M.MAV_MODE_FLAG_SAFETY_ARMED if armed else 0)
    return _from(M.MAVLink_heartbeat_message(mav_type, autopilot, base, custom, 4, 3), sysid, compid)


def _lpn(t: float, sysid=1):
    return _from(M.MAVLink_local_position_ned_message(wire.time_ms(t), 0, 0, 0, 0, 0, 0), sysid, 1)


def _commands(msgs):
    return [(m.command, m.param1, m.param2, m.param3) for m in msgs if m.get_type() == "COMMAND_LONG"]


def test_discovery_takes_the_first_autopilot_not_a_ground_station_or_companion():
    link = OffboardLink(50)
    link.on_message(_hb(M.MAV_AUTOPILOT_INVALID, M.MAV_TYPE_GCS, sysid=255, compid=190))
    link.on_message(_hb(M.MAV_AUTOPILOT_INVALID, M.MAV_TYPE_ONBOARD_CONTROLLER, sysid=1, compid=191))
    assert link.vehicle is None and link.requests(0.0) == []
    link.on_message(_hb(sysid=3))
    link.on_message(_hb(sysid=4))
    assert link.vehicle == (3, 1)
    assert link.on_message(_lpn(1.0, sysid=4)) is None   # another vehicle's time is not ours


def test_ticks_are_the_control_periods_of_the_vehicles_time():
    link = OffboardLink(50)
    link.on_message(_hb())
    ticks = [link.on_message(_lpn(t)) for t in (0.0, 0.01, 0.02, 0.021, 0.06, 0.06)]
    assert ticks == [0.0, None, 0.02, None, 0.06, None]
    gps = _from(M.MAVLink_gps_raw_int_message(int(0.1e6), 3, 0, 0, 0, 0xFFFF, 0xFFFF, 0xFFFF, 0xFFFF, 255), 1, 1)
    assert link.on_message(gps) is None and link.t_vehicle == pytest.approx(0.1)   # time, but no tick of its own
    assert link.on_message(_lpn(0.1)) == pytest.approx(0.1)


@pytest.mark.parametrize("autopilot,mode", [(M.MAV_AUTOPILOT_PX4, (modes.MAIN_OFFBOARD, 0)),
                                            (M.MAV_AUTOPILOT_ARDUPILOTMEGA, (4, 0))])
def test_intervals_then_arm_and_offboard_only_once_setpoints_stream(autopilot, mode):
    link = OffboardLink(50)
    link.on_message(_hb(autopilot))
    first = _commands(link.requests(0.0))
    assert {c[1] for c in first} == {M.MAVLINK_MSG_ID_LOCAL_POSITION_NED, M.MAVLINK_MSG_ID_BATTERY_STATUS,
                                     M.MAVLINK_MSG_ID_GPS_RAW_INT}
    assert next(c for c in first if c[1] == M.MAVLINK_MSG_ID_LOCAL_POSITION_NED)[2] == pytest.approx(20_000)
    assert link.requests(0.5) == []                 # not before the retry period
    assert len(_commands(link.requests(1.0))) == 3  # unanswered: asked again
    link.on_message(_from(M.MAVLink_command_ack_message(M.MAV_CMD_SET_MESSAGE_INTERVAL, M.MAV_RESULT_ACCEPTED), 1, 1))
    n = round(STREAM_BEFORE_SWITCH * 50)
    for k in range(n):                              # ticks 0 .. n-1: streaming, not yet long enough
        link.on_message(_lpn(k * 0.02))
        link.sent_setpoint(k * 0.02)
        assert link.requests(2.0 + 0.2 * k) == []
    t, wall = n * 0.02, 2.0 + 0.2 * n
    link.on_message(_lpn(t))
    link.sent_setpoint(t)
    asked = _commands(link.requests(wall))
    assert (M.MAV_CMD_COMPONENT_ARM_DISARM, 1.0, 0.0, 0.0) in asked
    assert (M.MAV_CMD_DO_SET_MODE, float(M.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED), *map(float, mode)) in asked
    custom = modes.custom_mode(modes.OFFBOARD) if autopilot == M.MAV_AUTOPILOT_PX4 else 4
    link.on_message(_hb(autopilot, armed=True, custom=custom))
    assert link.in_offboard and link.requests(wall + 1.0) == []
    # a failsafe takes the mode away: asked again
    link.on_message(_hb(autopilot, armed=True, custom=modes.custom_mode(modes.HOLD) if custom != 4 else 5))
    assert [c[0] for c in _commands(link.requests(wall + 2.0))] == [M.MAV_CMD_DO_SET_MODE]
