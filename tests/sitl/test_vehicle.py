"""The drone as a MAVLink vehicle, in-process (sitl.vehicle): modes as PX4 and pymavlink decode them,
commands and their acks, the signing policy, parameters that take effect, the empty mission, offboard
setpoints as PX4 reads their type masks, and the vehicle's own controller flying them."""

from __future__ import annotations

import math

import numpy as np
import pytest
from pymavlink import mavutil

from roost import signing, wire
from roost.frames import local_frame, mission_to_ned
from roost.scenario import load
from sitl.vehicle import control, modes
from sitl.vehicle.protocol import CAPABILITIES, UNSIGNED_OK, Vehicle
from sitl.world import DroneWorld

M = wire.mavlink
KEY = bytes(range(32))
GCS = ("127.0.0.1", 14550)


def _vehicle(scenario1, lockstep=False, keyed=True):
    scn = scenario1 if not isinstance(scenario1, (str, bytes)) and hasattr(scenario1, 'drone') else load(scenario1)
    world = DroneWorld(scn, 1)
    return Vehicle(world, local_frame(scn.origin), lockstep=lockstep, keyed=keyed), world


def _codec(key: bytes | None, sysid=245, compid=190):
    mav = wire.new_mav(sysid, compid)
    if key is not None:
        signing.enable(mav, key, 3)
    return mav


def _through_link(msg, sender_key: bytes | None):
    """msg as the drone's link receives it: packed by a client (signed or not), parsed by the keyed link."""
    client = _codec(sender_key)
    link = wire.new_mav(1, 1)
    signing.enable(link, KEY, 1, accept_unsigned=UNSIGNED_OK.__contains__)
    msgs, rejects = wire.parse_datagram(link, msg.pack(client))
    return msgs[0] if msgs else rejects


def _command(cmd, *params, key=KEY):
    p = list(params) + [0.0] * (7 - len(params))
    return _through_link(M.MAVLink_command_long_message(1, 1, cmd, 0, *p), key)


def _ack(replies):
    acks = [m for m in replies if m.get_type() == "COMMAND_ACK"]
    assert len(acks) == 1, replies
    return acks[0]


@pytest.mark.parametrize("mode,px4,mavproxy", [(modes.HOLD, (4, 3), "LOITER"), (modes.OFFBOARD, (6, 0), "OFFBOARD"),
                                               (modes.LAND, (4, 6), "LAND")])
def test_modes_encode_as_px4_and_pymavlink_decodes_them(mode, px4, mavproxy):
    cm = modes.custom_mode(mode)
    assert ((cm >> 16) & 0xFF, (cm >> 24) & 0xFF) == px4
    hb = M.MAVLink_heartbeat_message(M.MAV_TYPE_OCTOROTOR, M.MAV_AUTOPILOT_PX4, modes.base_mode(mode, True), cm, 4, 3)
    assert mavutil.mode_string_v10(hb) == mavproxy
    assert modes.from_custom(*px4) == mode and modes.from_custom_mode(cm) == mode
    # what MAVProxy's `mode LOITER` sends (pymavlink's PX4 map) is the mode we fly
    base, main, sub = mavutil.px4_map[mavproxy]
    assert modes.from_custom(main, sub) == mode and base & M.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED


def test_heartbeat_autopilot_version_and_status(scenario1):
    v, w = _vehicle(scenario1)
    hb = v.heartbeat()
    assert hb.autopilot == M.MAV_AUTOPILOT_PX4 and hb.type == M.MAV_TYPE_OCTOROTOR
    assert hb.base_mode & M.MAV_MODE_FLAG_SAFETY_ARMED and mavutil.mode_string_v10(hb) == "LOITER"
    replies, _ = v.handle(_command(M.MAV_CMD_REQUEST_MESSAGE, M.MAVLINK_MSG_ID_AUTOPILOT_VERSION, key=None), 0.0, GCS)
    assert _ack(replies).result == M.MAV_RESULT_ACCEPTED
    av = replies[1]
    assert av.get_type() == "AUTOPILOT_VERSION" and av.capabilities == CAPABILITIES
    # truthful bits: what we handle is claimed, what we do not is not
    assert av.capabilities & M.MAV_PROTOCOL_CAPABILITY_SET_POSITION_TARGET_LOCAL_NED
    assert av.capabilities & M.MAV_PROTOCOL_CAPABILITY_COMMAND_INT
    assert not av.capabilities & (M.MAV_PROTOCOL_CAPABILITY_SET_ATTITUDE_TARGET | M.MAV_PROTOCOL_CAPABILITY_FTP
                                  | M.MAV_PROTOCOL_CAPABILITY_MISSION_FENCE | M.MAV_PROTOCOL_CAPABILITY_TERRAIN)
    assert v.extended_sys_state().landed_state == M.MAV_LANDED_STATE_IN_AIR
    home, _ = v.handle(_command(M.MAV_CMD_REQUEST_MESSAGE, M.MAVLINK_MSG_ID_HOME_POSITION, key=None), 0.0, GCS)
    assert home[1].get_type() == "HOME_POSITION"
    assert np.allclose(wire.position_from_fields(v.frame, home[1].latitude, home[1].longitude, home[1].altitude),
                       w.x[:3], atol=0.02)
    ts, _ = v.handle(_through_link(M.MAVLink_timesync_message(0, 123456), None), 2.5, GCS)
    assert ts[0].ts1 == 123456 and ts[0].tc1 == int(2.5e9)
    unknown, _ = v.handle(_command(M.MAV_CMD_DO_SET_ROI_LOCATION, key=KEY), 0.0, GCS)
    assert _ack(unknown).result == M.MAV_RESULT_UNSUPPORTED
    w.battery_low_sent = True
    ss = v.sys_status()
    assert ss.onboard_control_sensors_present & M.MAV_SYS_STATUS_SENSOR_BATTERY
    assert not ss.onboard_control_sensors_health & M.MAV_SYS_STATUS_SENSOR_BATTERY


def test_unsigned_flight_commands_denied_and_counted_signed_obeyed(scenario1):
    v, w = _vehicle(scenario1)
    assert _through_link(M.MAVLink_set_position_target_local_ned_message(
        0, 1, 1, M.MAV_FRAME_LOCAL_NED, 0b110111111000, 0, 0, -100, 0, 0, 0, 0, 0, 0, 0, 0), None) == ["unsigned"]
    replies, kind = v.handle(_command(M.MAV_CMD_NAV_LAND, key=None), 0.0, GCS)
    assert _ack(replies).result == M.MAV_RESULT_DENIED and kind == "unsigned_command" and v.mode == modes.HOLD
    replies, kind = v.handle(_command(M.MAV_CMD_COMPONENT_ARM_DISARM, 1, key=None), 0.0, GCS)
    assert _ack(replies).result == M.MAV_RESULT_DENIED
    set_mode = _through_link(M.MAVLink_set_mode_message(1, M.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED,
                                                        modes.custom_mode(modes.LAND)), None)
    replies, kind = v.handle(set_mode, 0.0, GCS)
    assert _ack(replies).result == M.MAV_RESULT_DENIED and v.mode == modes.HOLD
    ps = _through_link(M.MAVLink_param_set_message(1, 1, b"COM_OF_LOSS_T", 5.0, M.MAV_PARAM_TYPE_REAL32), None)
    hold = w.command_hold
    replies, kind = v.handle(ps, 0.0, GCS)
    assert replies[0].param_value == pytest.approx(hold) and w.command_hold == hold and kind == "unsigned_param_set"
    assert v.denied == {"unsigned_command": 3, "unsigned_param_set": 1}
    # a wrong key is no key
    assert _through_link(M.MAVLink_command_long_message(1, 1, M.MAV_CMD_NAV_LAND, 0, 0, 0, 0, 0, 0, 0, 0),
                         bytes(32)) == ["bad_signature"]
    # signed: obeyed
    replies, kind = v.handle(_command(M.MAV_CMD_NAV_LAND), 0.0, GCS)
    assert _ack(replies).result == M.MAV_RESULT_ACCEPTED and kind is None and v.mode == modes.LAND
    assert v.extended_sys_state().landed_state == M.MAV_LANDED_STATE_LANDING
    replies, _ = v.handle(_command(M.MAV_CMD_DO_SET_MODE, M.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED, 4, 3), 0.0, GCS)
    assert _ack(replies).result == M.MAV_RESULT_ACCEPTED and v.mode == modes.HOLD
    # in the air: arming is accepted (armed already), disarming refused as PX4 does without force
    assert _ack(v.handle(_command(M.MAV_CMD_COMPONENT_ARM_DISARM, 1), 0.0, GCS)[0]).result == M.MAV_RESULT_ACCEPTED
    assert _ack(v.handle(_command(M.MAV_CMD_COMPONENT_ARM_DISARM, 0), 0.0, GCS)[0]).result == M.MAV_RESULT_DENIED
    assert v.armed
    # insecure: the same unsigned command is obeyed
    v2, _ = _vehicle(scenario1, keyed=False)
    plain = wire.new_mav(245, 190)
    msg = wire.parse_datagram(wire.new_mav(1, 1), M.MAVLink_command_long_message(
        1, 1, M.MAV_CMD_NAV_LAND, 0, 0, 0, 0, 0, 0, 0, 0).pack(plain))[0][0]
    assert _ack(v2.handle(msg, 0.0, GCS)[0]).result == M.MAV_RESULT_ACCEPTED and v2.mode == modes.LAND


def test_offboard_only_while_setpoints_stream(scenario1):
    v, w = _vehicle(scenario1)
    offboard = (M.MAV_CMD_DO_SET_MODE, M.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED, modes.MAIN_OFFBOARD, 0)
    assert _ack(v.handle(_command(*offboard), 0.0, GCS)[0]).result == M.MAV_RESULT_TEMPORARILY_REJECTED
    sp = _through_link(M.MAVLink_set_position_target_local_ned_message(
        0, 1, 1, M.MAV_FRAME_LOCAL_NED, 0b110111111000, 0, 0, -100, 0, 0, 0, 0, 0, 0, 0, 0), KEY)
    assert v.handle(sp, 0.0, GCS) == ([], None)
    assert _ack(v.handle(_command(*offboard), 0.1, GCS)[0]).result == M.MAV_RESULT_ACCEPTED
    assert v.mode == modes.OFFBOARD
    # the stream stops: past COM_OF_LOSS_T the failsafe takes over, and the mode says HOLD
    assert w.command_hold == 1.0   # free-running: PX4's COM_OF_LOSS_T default
    while w.t < w.command_hold + 0.2:
        cmd = v.control(w.t, None)
        if cmd is not None:
            w.command(*cmd)
        w.advance()
    v.control(w.t, None)
    assert w.failsafe and v.mode == modes.HOLD


def test_parameters_list_read_set_take_effect(scenario1):
    v, w = _vehicle(scenario1)
    replies, _ = v.handle(_through_link(M.MAVLink_param_request_list_message(1, 1), None), 0.0, GCS)
    n = len(v.params)
    assert [m.param_index for m in replies] == list(range(n)) and {m.param_count for m in replies} == {n}
    names = {m.param_id for m in replies}
    assert {"COM_OF_LOSS_T", "MPC_ACC_MAX", "MPC_LAND_SPEED", "FS_CLIMB_T"} <= names and len(names) == n
    assert all(m.param_type == M.MAV_PARAM_TYPE_REAL32 for m in replies)
    acc = next(m for m in replies if m.param_id == "MPC_ACC_MAX")
    assert acc.param_value == pytest.approx(w.accel_limit)
    read, _ = v.handle(_through_link(M.MAVLink_param_request_read_message(1, 1, b"", 2), None), 0.0, GCS)
    assert read[0].param_index == 2
    read, _ = v.handle(_through_link(M.MAVLink_param_request_read_message(1, 1, b"FS_CLIMB_T", -1), None), 0.0, GCS)
    assert read[0].param_id == "FS_CLIMB_T"
    for name, value, attr in (("COM_OF_LOSS_T", 1.25, "command_hold"), ("MPC_ACC_MAX", 2.0, "accel_limit"),
                              ("FS_CLIMB_T", 1.0, "failsafe_climb_time")):
        ps = _through_link(M.MAVLink_param_set_message(1, 1, name.encode(), value, M.MAV_PARAM_TYPE_REAL32), KEY)
        echo, kind = v.handle(ps, 0.0, GCS)
        assert kind is None and echo[0].param_value == pytest.approx(value) and getattr(w, attr) == pytest.approx(value)
    bad = _through_link(M.MAVLink_param_set_message(1, 1, b"MPC_ACC_MAX", 1e9, M.MAV_PARAM_TYPE_REAL32), KEY)
    assert v.handle(bad, 0.0, GCS)[0][0].param_value == pytest.approx(2.0) and w.accel_limit == 2.0
    # the set acceleration limit is what the world flies
    w.command(np.array([10.0, 0.0, 0.0]), 0.0)
    assert np.linalg.norm(w.effective_command()) == pytest.approx(2.0)


def test_empty_mission(scenario1):
    v, _ = _vehicle(scenario1)
    replies, _ = v.handle(_through_link(M.MAVLink_mission_request_list_message(1, 1, 0), None), 0.0, GCS)
    assert replies[0].get_type() == "MISSION_COUNT" and replies[0].count == 0
    assert (replies[0].target_system, replies[0].target_component) == (245, 190)
    up, _ = v.handle(_through_link(M.MAVLink_mission_count_message(1, 1, 3, 0), KEY), 0.0, GCS)
    assert up[0].type == M.MAV_MISSION_NO_SPACE
    clear, _ = v.handle(_through_link(M.MAVLink_mission_clear_all_message(1, 1, 0), KEY), 0.0, GCS)
    assert clear[0].type == M.MAV_MISSION_ACCEPTED
    clear, kind = v.handle(_through_link(M.MAVLink_mission_clear_all_message(1, 1, 0), None), 0.0, GCS)
    assert clear[0].type == M.MAV_MISSION_DENIED and kind == "unsigned_mission"


IGN_VEL_ACC_YAW = 0b1101_1111_1000   # position only (and yaw ignored)


@pytest.mark.parametrize("mask,ok", [
    (IGN_VEL_ACC_YAW, True),               # position
    (0b1101_1100_0111, True),               # velocity
    (0b1100_0011_1111, True),               # acceleration (the lockstep's own)
    (0b1101_1100_0000, True),               # position + velocity feed-forward
    (0b0000_0000_0000, True),               # everything
    (0b1101_1111_1111, False),              # nothing
    (0b1110_0011_1111, False),              # acceleration as force
    (0b1101_1111_1100, False),              # x position only: y and z have nothing to fly
])
def test_type_masks_as_px4_reads_them(mask, ok):
    fields = (1.0, 2.0, -3.0), (0.5, 0.0, 0.0), (0.0, 0.1, 0.0)
    if ok:
        sp = control.from_fields(mask, *fields)
        assert np.isnan(sp.position[0]) == bool(mask & 1) and np.isnan(sp.velocity[2]) == bool(mask & 32)
    else:
        with pytest.raises(control.SetpointError):
            control.from_fields(mask, *fields)


def test_nan_is_refused_where_used_and_ignored_where_masked():
    def sp(mask, x):
        return M.MAVLink_set_position_target_local_ned_message(0, 1, 1, M.MAV_FRAME_LOCAL_NED, mask, x, 0, 0,
                                                               0, 0, 0, 0, 0, 0, 0, 0)
    with pytest.raises(control.SetpointError, match="non_finite"):
        control.decode_local(sp(IGN_VEL_ACC_YAW, math.nan))
    assert np.isnan(control.decode_local(sp(0b1101_1100_0111, math.nan)).position).all()   # velocity only
    with pytest.raises(control.SetpointError, match="wrong_frame"):
        control.decode_local(M.MAVLink_set_position_target_local_ned_message(
            0, 1, 1, M.MAV_FRAME_BODY_FRD, IGN_VEL_ACC_YAW, 0, 0, 0, 0, 0, 0, 0, 0, 0, 0, 0))


def test_global_int_setpoint_is_the_same_point_as_local(scenario1):
    v, w = _vehicle(scenario1)
    target_mission = w.x[:3] + np.array([30.0, -20.0, 5.0])
    lat, lon, alt = wire.position_fields(v.frame, target_mission)
    msg = _through_link(M.MAVLink_set_position_target_global_int_message(
        0, 1, 1, M.MAV_FRAME_GLOBAL_INT, IGN_VEL_ACC_YAW, lat, lon, alt / 1000.0, 0, 0, 0, 0, 0, 0, 0, 0), KEY)
    assert v.handle(msg, 0.0, GCS) == ([], None)
    assert np.allclose(v.setpoint.position, mission_to_ned(target_mission), atol=0.02)
    rel = _through_link(M.MAVLink_set_position_target_global_int_message(
        0, 1, 1, M.MAV_FRAME_GLOBAL_RELATIVE_ALT_INT, IGN_VEL_ACC_YAW, lat, lon, alt / 1000.0 - v.frame.alt,
        0, 0, 0, 0, 0, 0, 0, 0), KEY)
    v.handle(rel, 0.0, GCS)
    assert np.allclose(v.setpoint.position, mission_to_ned(target_mission), atol=0.02)


def _fly(v, w, seconds, each=None):
    end = w.t + seconds
    while w.t < end - 1e-9:
        if each is not None:
            each(w.t)
        cmd = v.control(w.t, None)
        if cmd is not None:
            w.command(*cmd)
        w.advance()


@pytest.mark.parametrize("frame_mask", ["position", "velocity"])
def test_the_vehicle_flies_offboard_position_and_velocity_setpoints(scenario1, frame_mask):
    """Free-running: a position setpoint 40 m off is reached within 1 m and held; a velocity setpoint
    is flown at that velocity (the vehicle's own controller closes the loop)."""
    v, w = _vehicle(scenario1)
    start = mission_to_ned(w.x[:3])
    target = start + np.array([40.0, -25.0, 10.0])
    if frame_mask == "position":
        args = (IGN_VEL_ACC_YAW, *target, 0, 0, 0)
    else:
        args = (0b1101_1100_0111, 0, 0, 0, 2.0, -1.0, 0.0)
    sp = M.MAVLink_set_position_target_local_ned_message(0, 1, 1, M.MAV_FRAME_LOCAL_NED, args[0], *args[1:],
                                                         0, 0, 0, 0, 0)

    def stream(t):
        v.handle(_through_link(sp, KEY), t, GCS)
    stream(0.0)
    assert v.set_mode(modes.OFFBOARD, 0.0) == M.MAV_RESULT_ACCEPTED
    _fly(v, w, 40.0, stream)
    assert v.mode == modes.OFFBOARD and not w.failsafe
    if frame_mask == "position":
        errs = []
        _fly(v, w, 10.0, lambda t: (stream(t), errs.append(np.linalg.norm(mission_to_ned(w.x[:3]) - target))))
        assert max(errs) < 1.0, max(errs)
    else:
        assert np.allclose(mission_to_ned(w.x[3:]), [2.0, -1.0, 0.0], atol=0.3)


def test_hold_stops_and_land_descends_at_the_land_speed(scenario1):
    v, w = _vehicle(scenario1)
    _fly(v, w, 40.0)
    assert v.mode == modes.HOLD and np.linalg.norm(w.x[3:]) < 0.3
    held = w.x[:3].copy()
    _fly(v, w, 10.0)
    assert np.linalg.norm(w.x[:3] - held) < 0.5
    v.set_mode(modes.LAND, w.t)
    _fly(v, w, 15.0)
    assert w.x[5] == pytest.approx(-v.land_speed, abs=0.1) and np.linalg.norm(w.x[3:5]) < 0.2
