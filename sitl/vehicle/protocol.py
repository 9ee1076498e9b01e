"""The drone as a MAVLink vehicle (1/1, MAV_AUTOPILOT_PX4): state, commands, parameters, mission, streams.

Pure: the drone process hands each received message to :meth:`Vehicle.handle` with the sim time, the
sender's address and whether the link checked its signature, and sends the replies it gets back to
that address; it asks :meth:`Vehicle.streams_due` what telemetry is due where, and
:meth:`Vehicle.control` what to fly. Nothing here touches a socket or a clock.

Signing policy (where the link has a key): what changes the flight (arming, modes, land/takeoff,
parameter sets, mission uploads, setpoints) is obeyed only from signed frames; an unsigned one is
answered (COMMAND_ACK DENIED, the unchanged PARAM_VALUE, MISSION_ACK DENIED) and counted; requests
that only read (parameters, mission list, messages, home, timesync, message intervals for the
requester's own link) are answered to anyone. ``UNSIGNED_OK`` is the set of message ids the link lets
through unsigned so that they can be answered; unsigned setpoints never get past the link.
"""

from __future__ import annotations

import math
from collections import Counter
from dataclasses import dataclass

import numpy as np
from pymavlink.dialects.v20 import common as mavlink

from roost import wire
from roost.frames import ned_to_mission, mission_to_ned
from sitl.vehicle import control, modes
from sitl.vehicle.params import Param, ParamTable, param_id

M = mavlink
SYSID, COMPID = wire.DRONE_SYSID, wire.DRONE_COMPID
ROOST_VERSION = (0, 1, 0)
FORCE_DISARM = 21196   # PX4/ArduPilot magic in COMPONENT_ARM_DISARM param2

UNSIGNED_OK = frozenset({
    M.MAVLINK_MSG_ID_HEARTBEAT, M.MAVLINK_MSG_ID_COMMAND_LONG, M.MAVLINK_MSG_ID_COMMAND_INT,
    M.MAVLINK_MSG_ID_SET_MODE, M.MAVLINK_MSG_ID_PARAM_REQUEST_LIST, M.MAVLINK_MSG_ID_PARAM_REQUEST_READ,
    M.MAVLINK_MSG_ID_PARAM_SET, M.MAVLINK_MSG_ID_MISSION_REQUEST_LIST, M.MAVLINK_MSG_ID_MISSION_REQUEST_INT,
    M.MAVLINK_MSG_ID_MISSION_REQUEST, M.MAVLINK_MSG_ID_MISSION_ACK, M.MAVLINK_MSG_ID_MISSION_COUNT,
    M.MAVLINK_MSG_ID_MISSION_CLEAR_ALL, M.MAVLINK_MSG_ID_TIMESYNC, M.MAVLINK_MSG_ID_SYSTEM_TIME,
    M.MAVLINK_MSG_ID_PING, M.MAVLINK_MSG_ID_REQUEST_DATA_STREAM,
})

# Commands that change the flight: obeyed only signed where the link has a key.
FLIGHT_COMMANDS = frozenset({M.MAV_CMD_COMPONENT_ARM_DISARM, M.MAV_CMD_DO_SET_MODE, M.MAV_CMD_NAV_LAND,
                             M.MAV_CMD_NAV_TAKEOFF})
READ_COMMANDS = frozenset({M.MAV_CMD_REQUEST_MESSAGE, M.MAV_CMD_SET_MESSAGE_INTERVAL,
                           M.MAV_CMD_GET_MESSAGE_INTERVAL, M.MAV_CMD_GET_HOME_POSITION,
                           M.MAV_CMD_REQUEST_AUTOPILOT_CAPABILITIES})

CAPABILITIES = (M.MAV_PROTOCOL_CAPABILITY_MAVLINK2 | M.MAV_PROTOCOL_CAPABILITY_COMMAND_INT
                | M.MAV_PROTOCOL_CAPABILITY_PARAM_FLOAT | M.MAV_PROTOCOL_CAPABILITY_MISSION_INT
                | M.MAV_PROTOCOL_CAPABILITY_SET_POSITION_TARGET_LOCAL_NED
                | M.MAV_PROTOCOL_CAPABILITY_SET_POSITION_TARGET_GLOBAL_INT)

# Default streams of every client link (s of sim time between messages); GPS_RAW_INT goes at each fix.
DEFAULT_STREAMS = {"HEARTBEAT": 1.0, "SYS_STATUS": 1.0, "BATTERY_STATUS": 1.0, "EXTENDED_SYS_STATE": 1.0,
                   "GLOBAL_POSITION_INT": 0.1, "LOCAL_POSITION_NED": 0.1, "ATTITUDE": 0.1}
STREAMABLE = {"HEARTBEAT": M.MAVLINK_MSG_ID_HEARTBEAT, "SYS_STATUS": M.MAVLINK_MSG_ID_SYS_STATUS,
              "BATTERY_STATUS": M.MAVLINK_MSG_ID_BATTERY_STATUS,
              "EXTENDED_SYS_STATE": M.MAVLINK_MSG_ID_EXTENDED_SYS_STATE,
              "GLOBAL_POSITION_INT": M.MAVLINK_MSG_ID_GLOBAL_POSITION_INT,
              "LOCAL_POSITION_NED": M.MAVLINK_MSG_ID_LOCAL_POSITION_NED, "ATTITUDE": M.MAVLINK_MSG_ID_ATTITUDE,
              "HOME_POSITION": M.MAVLINK_MSG_ID_HOME_POSITION, "SYSTEM_TIME": M.MAVLINK_MSG_ID_SYSTEM_TIME}
STREAM_BY_ID = {v: k for k, v in STREAMABLE.items()}
MIN_INTERVAL = 0.001   # s: faster requests are served at this
MAX_CLIENTS = 8        # client links kept at once (a flood of addresses must not grow the table)


def vehicle_params() -> list[Param]:
    return [
        Param("COM_OF_LOSS_T", 0.5, 0.1, 60.0, "s", "offboard loss: setpoints older than this trigger the failsafe"),
        Param("FS_CLIMB_SPD", 1.0, 0.0, 5.0, "m/s", "failsafe: climb rate of the climb-clear phase"),
        Param("FS_CLIMB_T", 3.0, 0.0, 30.0, "s", "failsafe: duration of the climb-clear phase"),
        Param("FS_BRAKE_GAIN", 1.0, 0.1, 10.0, "1/s", "failsafe: deceleration gain of the brake to hover"),
        Param("MPC_ACC_MAX", 1.0, 0.1, 50.0, "m/s^2", "acceleration limit (norm of the commanded acceleration)"),
        Param("MPC_LAND_SPEED", 0.7, 0.1, 5.0, "m/s", "LAND: descent (touchdown) speed"),
        Param("MPC_XY_P", 0.95, 0.0, 5.0, "1/s", "position controller: horizontal position gain"),
        Param("MPC_Z_P", 1.0, 0.0, 5.0, "1/s", "position controller: vertical position gain"),
        Param("MPC_XY_VEL_P_ACC", 1.8, 0.0, 10.0, "1/s", "velocity controller: horizontal gain"),
        Param("MPC_Z_VEL_P_ACC", 4.0, 0.0, 20.0, "1/s", "velocity controller: vertical gain"),
        Param("MPC_XY_VEL_MAX", 12.0, 0.1, 40.0, "m/s", "position controller: horizontal speed limit"),
        Param("MPC_Z_VEL_MAX_UP", 3.0, 0.1, 10.0, "m/s", "position controller: climb speed limit"),
        Param("MPC_Z_VEL_MAX_DN", 1.5, 0.1, 10.0, "m/s", "position controller: descent speed limit"),
    ]


@dataclass
class Client:
    """A link the vehicle streams to: intervals by message name, next due sim time by name."""
    defaults: bool
    intervals: dict
    due: dict
    gps: bool = True
    last_heard: float = 0.0


class Vehicle:
    """The vehicle's MAVLink state machine over a DroneWorld (read for state, commanded via control())."""

    def __init__(self, world, frame, *, lockstep: bool, keyed: bool):
        self.world = world
        self.frame = frame
        self.lockstep = lockstep
        self.keyed = keyed
        self.armed = True          # the scenario starts in the air
        # Lockstep: the setpoint stream answering the drone's ticks is the offboard control from the
        # start (Roost's extension); free-running, an offboard client must ask for OFFBOARD.
        self.mode = modes.OFFBOARD if lockstep else modes.HOLD
        self.failsafe_hold = False   # HOLD entered by the offboard-loss failsafe (the world flies it)
        self.hold_ned: np.ndarray | None = None
        self.land_xy: np.ndarray | None = None
        self.setpoint: control.Setpoint | None = None
        self.t_setpoint: float | None = None
        self.landed = False
        self.gains = control.Gains()
        self.land_speed = 0.7
        self.home_mission = np.array(world.x[:3], float)
        self.params = ParamTable(vehicle_params())
        p = self.params
        p.values[p.index["MPC_ACC_MAX"]] = float(world.accel_limit)   # the scenario's, not a generic default
        if not lockstep:
            # Free-running, PX4's default: a wall-clock hiccup of the offboard computer must not trip
            # the failsafe; the lockstep keeps the world's 0.5 s, which its determinism is built on.
            p.values[p.index["COM_OF_LOSS_T"]] = 1.0
        p.bind("COM_OF_LOSS_T", lambda v: setattr(world, "command_hold", v))
        p.bind("FS_CLIMB_SPD", lambda v: setattr(world, "failsafe_climb", v))
        p.bind("FS_CLIMB_T", lambda v: setattr(world, "failsafe_climb_time", v))
        p.bind("FS_BRAKE_GAIN", lambda v: setattr(world, "brake_gain", v))
        p.bind("MPC_ACC_MAX", lambda v: setattr(world, "accel_limit", v))
        p.bind("MPC_LAND_SPEED", lambda v: setattr(self, "land_speed", v))
        for name, attr in (("MPC_XY_P", "xy_p"), ("MPC_Z_P", "z_p"), ("MPC_XY_VEL_P_ACC", "xy_vel_p"),
                           ("MPC_Z_VEL_P_ACC", "z_vel_p"), ("MPC_XY_VEL_MAX", "xy_vel_max"),
                           ("MPC_Z_VEL_MAX_UP", "z_vel_max_up"), ("MPC_Z_VEL_MAX_DN", "z_vel_max_dn")):
            p.bind(name, lambda v, a=attr: setattr(self.gains, a, v))
        self.clients: dict = {}
        # The earliest sim time a stream of any client is due (-inf: look): at 50 Hz ticks and 10 Hz
        # streams most ticks have none, and a look at every client's every stream costs more than the
        # tick's arithmetic. Whatever may change a client's streams sets it back to -inf.
        self._stream_next = -math.inf
        self.denied = Counter()     # unsigned flight-affecting input, by kind
        self.text: list[tuple[int, str]] = []   # STATUSTEXTs for the process to send (severity, text)
        g = world.scn.drone.gps.noise_cov
        self.h_acc_mm = int(round(1000 * math.sqrt(0.5 * (g[0, 0] + g[1, 1]))))
        self.v_acc_mm = int(round(1000 * math.sqrt(g[2, 2])))

    # --- state -------------------------------------------------------------------------------------

    def set_mode(self, mode: str, t: float, why: str = "") -> int:
        """A MAV_RESULT for a request to fly ``mode``."""
        if mode == modes.OFFBOARD and not self._streaming(t):
            return M.MAV_RESULT_TEMPORARILY_REJECTED   # PX4: offboard only while setpoints stream
        if mode != self.mode:
            self.text.append((M.MAV_SEVERITY_INFO, f"mode {mode}" + (f" ({why})" if why else "")))
            self._heartbeat_now()
        self.mode = mode
        self.failsafe_hold = False
        r = mission_to_ned(self.world.x[:3])
        self.hold_ned = None
        self.land_xy = r[:2].copy()
        return M.MAV_RESULT_ACCEPTED

    def _heartbeat_now(self) -> None:
        # A mode change is announced at once, not at the next 1 Hz heartbeat: an offboard client
        # that lost the mode to the failsafe asks for it back without waiting a second.
        self._stream_next = -math.inf
        for c in self.clients.values():
            if "HEARTBEAT" in c.intervals:
                c.due["HEARTBEAT"] = -math.inf

    def _streaming(self, t: float) -> bool:
        return self.t_setpoint is not None and t - self.t_setpoint <= self.world.command_hold

    def landed_state(self) -> int:
        if self.landed:
            return M.MAV_LANDED_STATE_ON_GROUND
        return M.MAV_LANDED_STATE_LANDING if self.mode == modes.LAND else M.MAV_LANDED_STATE_IN_AIR

    def on_verdict(self, landed: bool) -> None:
        """The judge's verdict: on the pad the vehicle is landed and disarms (PX4 auto-disarm)."""
        self.landed = landed
        if landed:
            self.armed = False

    # --- flying ------------------------------------------------------------------------------------

    def control(self, t: float, u_lockstep: np.ndarray | None) -> tuple[np.ndarray, float] | None:
        """(u in the mission frame, its time for the world's offboard-loss clock) to command this tick, or
        None to let the world fly on (the last setpoint within COM_OF_LOSS_T, else its failsafe).

        ``u_lockstep``: the setpoint answering this tick (lockstep only)."""
        w = self.world
        # Lockstep: the world's own clock of the last setpoint says; free-running: the last valid setpoint's.
        lost = w.failsafe if self.lockstep else not self._streaming(t)
        if lost and self.mode == modes.OFFBOARD:
            self.mode, self.failsafe_hold = modes.HOLD, True
            self._heartbeat_now()
            self.text.append((M.MAV_SEVERITY_WARNING, "offboard lost: failsafe HOLD (climb clear, brake)"))
        if self.lockstep and u_lockstep is not None:
            self.t_setpoint = t
            if self.failsafe_hold:   # the tick stream is back: the lockstep resumes offboard
                self.mode, self.failsafe_hold = modes.OFFBOARD, False
            if self.mode == modes.OFFBOARD:
                return u_lockstep, t
        if self.failsafe_hold:
            if not self.lockstep and not w.failsafe:
                return self.setpoint_u(), self.t_setpoint   # the world's clock sees the loss too
            return None   # the world's failsafe flies
        r, v = mission_to_ned(w.x[:3]), mission_to_ned(w.x[3:])
        drag = w.model.drag
        if self.mode == modes.OFFBOARD:
            if self.lockstep or self.setpoint is None:
                return None
            return self.setpoint_u(), self.t_setpoint
        if self.mode == modes.LAND:
            return ned_to_mission(control.land(self.land_xy, r, v, self.gains, drag, self.land_speed)), t
        if self.hold_ned is None and float(np.linalg.norm(v)) < 0.3:
            self.hold_ned = r.copy()
        return ned_to_mission(control.brake_or_hold(self.hold_ned, r, v, self.gains, drag)), t

    def setpoint_u(self) -> np.ndarray:
        """The mission-frame acceleration that flies the last offboard setpoint from the current state."""
        w = self.world
        if self.setpoint.accel_only:
            return ned_to_mission(self.setpoint.acceleration)
        r, v = mission_to_ned(w.x[:3]), mission_to_ned(w.x[3:])
        return ned_to_mission(control.track(self.setpoint, r, v, self.gains, w.model.drag))

    # --- messages in -------------------------------------------------------------------------------

    def _for_us(self, msg) -> bool:
        ts = getattr(msg, "target_system", SYSID)
        tc = getattr(msg, "target_component", COMPID)
        return ts in (0, SYSID) and tc in (0, COMPID)

    def _obeyed(self, msg, kind: str) -> bool:
        if not self.keyed or msg.get_signed():
            return True
        self.denied[kind] += 1
        return False

    def handle(self, msg, t: float, addr, peer_is_lockstep_guidance: bool = False) -> tuple[list, str | None]:
        """(replies to the sender, reject kind or None) for one message."""
        kind = msg.get_type()
        self._stream_next = -math.inf   # a request may add a client or change its streams
        self._heard(addr, t, kind == "HEARTBEAT" and not peer_is_lockstep_guidance)
        if kind in ("COMMAND_LONG", "COMMAND_INT"):
            return self._command(msg, t, addr)
        if kind == "SET_MODE":
            if msg.target_system != SYSID:
                return [], None
            if not self._obeyed(msg, "unsigned_command"):
                return [self._ack(msg, M.MAV_CMD_DO_SET_MODE, M.MAV_RESULT_DENIED)], "unsigned_command"
            mode = modes.from_custom_mode(msg.custom_mode) if msg.base_mode & M.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED else None
            result = M.MAV_RESULT_DENIED if mode is None else self.set_mode(mode, t, "SET_MODE")
            return [self._ack(msg, M.MAV_CMD_DO_SET_MODE, result)], None
        if kind.startswith("PARAM_"):
            return self._param(msg, kind)
        if kind.startswith("MISSION_"):
            return self._mission(msg, kind)
        if kind == "TIMESYNC":
            if msg.tc1 == 0:   # a request; tc1 != 0 is someone's answer
                return [M.MAVLink_timesync_message(int(t * 1e9), msg.ts1)], None
            return [], None
        if kind in ("SET_POSITION_TARGET_LOCAL_NED", "SET_POSITION_TARGET_GLOBAL_INT"):
            return [], self._setpoint(msg, kind, t)
        return [], None

    def _target(self, msg) -> tuple[int, int]:
        return msg.get_srcSystem(), msg.get_srcComponent()

    def _setpoint(self, msg, kind: str, t: float) -> str | None:
        if (msg.target_system, msg.target_component) not in ((SYSID, COMPID), (SYSID, 0)):
            return "wrong_target"
        if not self._obeyed(msg, "unsigned_setpoint"):
            return "unsigned_setpoint"
        try:
            if kind == "SET_POSITION_TARGET_LOCAL_NED":
                sp = control.decode_local(msg)
            else:
                sp = control.decode_global(msg, self.frame.geodetic_to_ned, self.frame.alt)
        except control.SetpointError as e:
            return e.kind
        self.setpoint, self.t_setpoint = sp, t
        return None

    # commands --------------------------------------------------------------------------------------

    def _ack(self, msg, command: int, result: int):
        return M.MAVLink_command_ack_message(command, result, 0, 0, *self._target(msg))

    def _command(self, msg, t: float, addr) -> tuple[list, str | None]:
        if not self._for_us(msg):
            return [], None
        cmd = int(msg.command)
        p = [msg.param1, msg.param2, msg.param3, msg.param4]
        if cmd in FLIGHT_COMMANDS and not self._obeyed(msg, "unsigned_command"):
            return [self._ack(msg, cmd, M.MAV_RESULT_DENIED)], "unsigned_command"
        extra: list = []
        if cmd == M.MAV_CMD_COMPONENT_ARM_DISARM:
            if p[0] == 1:
                # Armed in the air from the start; once landed on the aircraft there is no take-off.
                result = M.MAV_RESULT_DENIED if self.landed else M.MAV_RESULT_ACCEPTED
            elif p[0] == 0:
                # In the air PX4 refuses a disarm unless forced; a point mass has no motors to stop.
                result = M.MAV_RESULT_DENIED if not self.landed else M.MAV_RESULT_ACCEPTED
                if self.landed:
                    self.armed = False
            else:
                result = M.MAV_RESULT_DENIED
        elif cmd == M.MAV_CMD_DO_SET_MODE:
            mode = modes.from_custom(p[1], p[2]) if int(p[0]) & M.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED else None
            result = M.MAV_RESULT_DENIED if mode is None else self.set_mode(mode, t, "commanded")
        elif cmd == M.MAV_CMD_NAV_LAND:
            result = self.set_mode(modes.LAND, t, "commanded")
        elif cmd == M.MAV_CMD_NAV_TAKEOFF:
            result = M.MAV_RESULT_DENIED   # already in the air, where the scenario starts
        elif cmd == M.MAV_CMD_SET_MESSAGE_INTERVAL:
            result = self._set_interval(addr, int(p[0]), p[1], t)
        elif cmd == M.MAV_CMD_GET_MESSAGE_INTERVAL:
            name = STREAM_BY_ID.get(int(p[0]))
            c = self.clients.get(addr)
            interval = c.intervals.get(name) if c is not None and name else None
            us = -1 if interval is None else int(round(interval * 1e6))
            extra = [M.MAVLink_message_interval_message(int(p[0]), us)] if name else []
            result = M.MAV_RESULT_ACCEPTED if name else M.MAV_RESULT_DENIED
        elif cmd in (M.MAV_CMD_REQUEST_MESSAGE, M.MAV_CMD_REQUEST_AUTOPILOT_CAPABILITIES,
                     M.MAV_CMD_GET_HOME_POSITION):
            msg_id = {M.MAV_CMD_REQUEST_AUTOPILOT_CAPABILITIES: M.MAVLINK_MSG_ID_AUTOPILOT_VERSION,
                      M.MAV_CMD_GET_HOME_POSITION: M.MAVLINK_MSG_ID_HOME_POSITION}.get(cmd, int(p[0]))
            m = self.message(msg_id, t)
            extra = [] if m is None else [m]
            result = M.MAV_RESULT_ACCEPTED if m is not None else M.MAV_RESULT_DENIED
        else:
            result = M.MAV_RESULT_UNSUPPORTED
        # The ack first: a client waiting on it must not time out behind the data it asked for.
        return [self._ack(msg, cmd, result), *extra], None

    # parameters ------------------------------------------------------------------------------------

    def param_value(self, i: int):
        p = self.params.params[i]
        return M.MAVLink_param_value_message(p.name.encode(), self.params.values[i], M.MAV_PARAM_TYPE_REAL32,
                                             len(self.params), i)

    def _param(self, msg, kind: str) -> tuple[list, str | None]:
        if not self._for_us(msg):
            return [], None
        if kind == "PARAM_REQUEST_LIST":
            return [self.param_value(i) for i in range(len(self.params))], None
        if kind == "PARAM_REQUEST_READ":
            i = self.params.find(param_id(msg.param_id), msg.param_index)
            return ([] if i is None else [self.param_value(i)]), None
        if kind == "PARAM_SET":
            name = param_id(msg.param_id)
            i = self.params.find(name)
            if i is None:
                return [], None
            if not self._obeyed(msg, "unsigned_param_set"):
                return [self.param_value(i)], "unsigned_param_set"
            if self.params.set(name, float(msg.param_value)):
                self.text.append((M.MAV_SEVERITY_INFO, f"param {name} = {self.params[name]:g}"))
            return [self.param_value(i)], None
        return [], None

    # mission: the vehicle stores none; an empty mission is listed, and only an empty one is taken --------

    def _mission(self, msg, kind: str) -> tuple[list, str | None]:
        if not self._for_us(msg):
            return [], None
        mtype = getattr(msg, "mission_type", M.MAV_MISSION_TYPE_MISSION)
        tgt = self._target(msg)
        if kind == "MISSION_REQUEST_LIST":
            return [M.MAVLink_mission_count_message(*tgt, 0, mtype)], None
        if kind in ("MISSION_REQUEST_INT", "MISSION_REQUEST"):
            return [M.MAVLink_mission_ack_message(*tgt, M.MAV_MISSION_INVALID_SEQUENCE, mtype)], None
        if kind in ("MISSION_COUNT", "MISSION_CLEAR_ALL"):
            if not self._obeyed(msg, "unsigned_mission"):
                return [M.MAVLink_mission_ack_message(*tgt, M.MAV_MISSION_DENIED, mtype)], "unsigned_mission"
            ok = kind == "MISSION_CLEAR_ALL" or msg.count == 0
            result = M.MAV_MISSION_ACCEPTED if ok else M.MAV_MISSION_NO_SPACE
            return [M.MAVLink_mission_ack_message(*tgt, result, mtype)], None
        return [], None

    # --- messages out ------------------------------------------------------------------------------

    def heartbeat(self):
        state = M.MAV_STATE_CRITICAL if self.failsafe_hold else M.MAV_STATE_ACTIVE
        if self.landed:
            state = M.MAV_STATE_STANDBY
        return M.MAVLink_heartbeat_message(M.MAV_TYPE_OCTOROTOR, M.MAV_AUTOPILOT_PX4,
                                           modes.base_mode(self.mode, self.armed), modes.custom_mode(self.mode),
                                           state, 3)

    def sys_status(self):
        w = self.world
        pct = w.battery()
        s = M
        present = (s.MAV_SYS_STATUS_SENSOR_3D_GYRO | s.MAV_SYS_STATUS_SENSOR_3D_ACCEL | s.MAV_SYS_STATUS_SENSOR_GPS
                   | s.MAV_SYS_STATUS_SENSOR_ANGULAR_RATE_CONTROL | s.MAV_SYS_STATUS_SENSOR_ATTITUDE_STABILIZATION
                   | s.MAV_SYS_STATUS_SENSOR_Z_ALTITUDE_CONTROL | s.MAV_SYS_STATUS_SENSOR_XY_POSITION_CONTROL
                   | s.MAV_SYS_STATUS_SENSOR_MOTOR_OUTPUTS | s.MAV_SYS_STATUS_SENSOR_BATTERY
                   | s.MAV_SYS_STATUS_PREARM_CHECK)
        enabled = present if self.armed else present & ~s.MAV_SYS_STATUS_SENSOR_MOTOR_OUTPUTS
        health = present
        if any(a <= w.t < b for a, b in w.scn.drone.gps.dropouts):
            health &= ~s.MAV_SYS_STATUS_SENSOR_GPS
        if w.battery_low_sent:
            health &= ~s.MAV_SYS_STATUS_SENSOR_BATTERY
        return M.MAVLink_sys_status_message(present, enabled, health, 0,
                                            wire.battery_cells_mv(pct) * wire.BATTERY_CELLS, -1, int(round(pct)),
                                            0, 0, 0, 0, 0, 0)

    def extended_sys_state(self):
        return M.MAVLink_extended_sys_state_message(M.MAV_VTOL_STATE_UNDEFINED, self.landed_state())

    def home_position(self, t: float):
        lat, lon, alt = wire.position_fields(self.frame, self.home_mission)
        n = mission_to_ned(self.home_mission)
        return M.MAVLink_home_position_message(lat, lon, alt, *n.tolist(), [1.0, 0.0, 0.0, 0.0], 0.0, 0.0, 0.0,
                                               int(round(t * 1e6)))

    def autopilot_version(self):
        major, minor, patch = ROOST_VERSION
        sw = (major << 24) | (minor << 16) | (patch << 8) | M.FIRMWARE_VERSION_TYPE_DEV
        return M.MAVLink_autopilot_version_message(CAPABILITIES, sw, 0, 0, 0, [0] * 8, [0] * 8, [0] * 8, 0, 0, 0,
                                                   [0] * 18)

    def message(self, msg_id: int, t: float):
        """The message ``msg_id`` now (REQUEST_MESSAGE and streams), or None if we do not produce it."""
        w = self.world
        x = w.x
        if msg_id == M.MAVLINK_MSG_ID_AUTOPILOT_VERSION:
            return self.autopilot_version()
        if msg_id == M.MAVLINK_MSG_ID_HOME_POSITION:
            return self.home_position(t)
        if msg_id == M.MAVLINK_MSG_ID_HEARTBEAT:
            return self.heartbeat()
        if msg_id == M.MAVLINK_MSG_ID_SYS_STATUS:
            return self.sys_status()
        if msg_id == M.MAVLINK_MSG_ID_BATTERY_STATUS:
            return wire.battery_status(w.battery(), w.battery_low_sent)
        if msg_id == M.MAVLINK_MSG_ID_EXTENDED_SYS_STATE:
            return self.extended_sys_state()
        if msg_id == M.MAVLINK_MSG_ID_SYSTEM_TIME:
            return M.MAVLink_system_time_message(0, wire.time_ms(t))
        psi = math.atan2(x[4], x[3]) if math.hypot(x[3], x[4]) > 0.1 else 0.0
        if msg_id == M.MAVLINK_MSG_ID_GLOBAL_POSITION_INT:
            return wire.global_position(self.frame, t, x[:3], x[3:], psi)
        if msg_id == M.MAVLINK_MSG_ID_LOCAL_POSITION_NED:
            return wire.local_position(t, x)
        if msg_id == M.MAVLINK_MSG_ID_ATTITUDE:
            return wire.attitude(t, psi)
        return None

    # streams ----------------------------------------------------------------------------------------

    def add_client(self, addr, t: float, defaults: bool = True) -> None:
        if addr in self.clients or addr is None:
            return
        self._stream_next = -math.inf
        if len(self.clients) >= MAX_CLIENTS:
            del self.clients[min(self.clients, key=lambda a: self.clients[a].last_heard)]
        intervals = dict(DEFAULT_STREAMS) if defaults else {}
        self.clients[addr] = Client(defaults, intervals, {name: t for name in intervals}, gps=defaults, last_heard=t)

    def _heard(self, addr, t: float, is_heartbeat: bool) -> None:
        c = self.clients.get(addr)
        if c is not None:
            c.last_heard = t
        elif is_heartbeat:
            self.add_client(addr, t)

    def _set_interval(self, addr, msg_id: int, interval_us: float, t: float) -> int:
        if msg_id == M.MAVLINK_MSG_ID_GPS_RAW_INT:
            self.add_client(addr, t, defaults=False)
            self.clients[addr].gps = interval_us != -1
            return M.MAV_RESULT_ACCEPTED
        name = STREAM_BY_ID.get(msg_id)
        if name is None or not math.isfinite(interval_us):
            return M.MAV_RESULT_DENIED
        self.add_client(addr, t, defaults=False)
        c = self.clients[addr]
        if interval_us == -1:
            c.intervals.pop(name, None)
        elif interval_us == 0:
            if name in DEFAULT_STREAMS:
                c.intervals[name] = DEFAULT_STREAMS[name]
            else:
                c.intervals.pop(name, None)
        elif interval_us > 0:
            c.intervals[name] = max(MIN_INTERVAL, interval_us * 1e-6)
        else:
            return M.MAV_RESULT_DENIED
        c.due[name] = t
        return M.MAV_RESULT_ACCEPTED

    def streams_due(self, t: float, fix_msg=None) -> list[tuple[object, list]]:
        """[(address, messages)] due at sim time t; ``fix_msg`` (GPS_RAW_INT of a fix now) to those who take it."""
        if fix_msg is None and t + 1e-9 < self._stream_next:
            return []
        out = []
        cache: dict = {}
        soonest = math.inf
        for addr, c in self.clients.items():
            # the fix first: a client taking its tick from LOCAL_POSITION_NED has the fix of that tick
            msgs = [fix_msg] if fix_msg is not None and c.gps else []
            for name, interval in c.intervals.items():
                due = c.due.get(name, t)
                if t + 1e-9 >= due:
                    due = t if due == -math.inf else due
                    m = cache.get(name)
                    if m is None:
                        m = cache[name] = self.message(STREAMABLE[name], t)
                    msgs.append(m)
                    # the next multiple of the interval after t (no drift, no burst after a stall)
                    c.due[name] = due + interval * max(1, math.floor((t + 1e-9 - due) / interval) + 1)
                soonest = min(soonest, c.due.get(name, -math.inf))
            if msgs:
                out.append((addr, msgs))
        self._stream_next = soonest
        return out
