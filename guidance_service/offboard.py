"""The guidance service's side of an offboard link to any MAVLink autopilot (no tick markers).

Pure: told each message from the vehicle and the wall time, it says what to send. What it assumes is
only MAVLink's and PX4's documented conventions:

- the vehicle is the first sender of a HEARTBEAT whose autopilot is not MAV_AUTOPILOT_INVALID and
  whose type is not a ground station or an onboard controller;
- its time is that of its messages (LOCAL_POSITION_NED / ATTITUDE / SYSTEM_TIME time_boot_ms,
  GPS_RAW_INT time_usec); the control ticks are the multiples of 1/control_rate of that time;
- it streams LOCAL_POSITION_NED at the control rate and BATTERY_STATUS when asked with
  MAV_CMD_SET_MESSAGE_INTERVAL (re-asked each second of wall time until acknowledged);
- it is armed with MAV_CMD_COMPONENT_ARM_DISARM and put in offboard control with MAV_CMD_DO_SET_MODE
  once setpoints have streamed for STREAM_BEFORE_SWITCH of its time (PX4: custom main mode 6, OFFBOARD; ArduPilot: GUIDED, custom mode 4), both
  repeated each OFFBOARD_RETRY of wall time until the heartbeat shows it (a failsafe may leave the
  mode: it is asked again);
- it flies SET_POSITION_TARGET_LOCAL_NED acceleration setpoints (type_mask 3135, MAV_FRAME_LOCAL_NED).
"""

from __future__ import annotations

import math

from pymavlink.dialects.v20 import common as mavlink

M = mavlink
NOT_VEHICLES = (M.MAV_TYPE_GCS, M.MAV_TYPE_ONBOARD_CONTROLLER, M.MAV_TYPE_GIMBAL, M.MAV_TYPE_CAMERA,
                M.MAV_TYPE_ADSB)
PX4_OFFBOARD = (6, 0)
ARDUPILOT_GUIDED = (4, 0)
REQUEST_RETRY = 1.0      # wall s between repeats of an unacknowledged interval request
OFFBOARD_RETRY = 0.1     # wall s between arm / mode requests while the vehicle is not armed in offboard
STREAM_BEFORE_SWITCH = 1.0   # s of the vehicle's time of streamed setpoints before asking for offboard


class OffboardLink:
    def __init__(self, control_rate_hz: float):
        self.rate = float(control_rate_hz)
        self.vehicle: tuple[int, int] | None = None
        self.autopilot: int | None = None
        self.armed = False
        self.custom_mode: int | None = None
        self.t_vehicle: float | None = None
        self.last_k: int | None = None
        self.setpoints_sent = 0
        self.t_first_setpoint: float | None = None
        self._pending: dict[int, float] = {}   # message id -> wall time of the last interval request
        self._acked: set[int] = set()
        self._next_arm = 0.0
        self._next_mode = 0.0

    @property
    def offboard_mode(self) -> tuple[int, int]:
        return ARDUPILOT_GUIDED if self.autopilot == M.MAV_AUTOPILOT_ARDUPILOTMEGA else PX4_OFFBOARD

    @property
    def in_offboard(self) -> bool:
        if self.custom_mode is None:
            return False
        main = (self.custom_mode >> 16) & 0xFF if self.autopilot != M.MAV_AUTOPILOT_ARDUPILOTMEGA else self.custom_mode
        return main == self.offboard_mode[0]

    def streams(self) -> dict[int, float]:
        """Message id -> interval (µs of the vehicle's time) to ask for."""
        return {M.MAVLINK_MSG_ID_LOCAL_POSITION_NED: 1e6 / self.rate, M.MAVLINK_MSG_ID_BATTERY_STATUS: 1e6,
                M.MAVLINK_MSG_ID_GPS_RAW_INT: 0.0}

    def on_message(self, msg) -> float | None:
        """Update from one message of the link; the sim time of a control tick now due, or None."""
        kind = msg.get_type()
        src = (msg.get_srcSystem(), msg.get_srcComponent())
        if kind == "HEARTBEAT":
            if self.vehicle is None and msg.autopilot != M.MAV_AUTOPILOT_INVALID and msg.type not in NOT_VEHICLES:
                self.vehicle, self.autopilot = src, msg.autopilot
            if src == self.vehicle:
                self.armed = bool(msg.base_mode & M.MAV_MODE_FLAG_SAFETY_ARMED)
                self.custom_mode = msg.custom_mode
            return None
        if src != self.vehicle:
            return None
        if kind == "COMMAND_ACK" and msg.command == M.MAV_CMD_SET_MESSAGE_INTERVAL:
            if msg.result == M.MAV_RESULT_ACCEPTED:
                self._acked.update(self._pending)   # acks do not say which message: all asked so far
            return None
        t = None
        if kind in ("LOCAL_POSITION_NED", "ATTITUDE", "SYSTEM_TIME", "GLOBAL_POSITION_INT"):
            t = msg.time_boot_ms / 1000.0
        elif kind == "GPS_RAW_INT":
            t = msg.time_usec / 1e6
        if t is None or not math.isfinite(t):
            return None
        if self.t_vehicle is None or t > self.t_vehicle:
            self.t_vehicle = t
        k = math.floor(self.t_vehicle * self.rate + 1e-6)
        if kind == "GPS_RAW_INT" or (self.last_k is not None and k <= self.last_k):
            return None   # a fix is an input of the tick its time falls in, not a tick of its own
        self.last_k = k
        return k / self.rate

    def sent_setpoint(self, t: float) -> None:
        self.setpoints_sent += 1
        if self.t_first_setpoint is None:
            self.t_first_setpoint = t

    def requests(self, wall: float) -> list:
        """What to send the vehicle now (interval requests, arm, offboard), beside the setpoints."""
        if self.vehicle is None:
            return []
        ts, tc = self.vehicle
        out = []
        for msg_id, interval in self.streams().items():
            if msg_id in self._acked:
                continue
            if wall - self._pending.get(msg_id, -math.inf) >= REQUEST_RETRY:
                self._pending[msg_id] = wall
                out.append(M.MAVLink_command_long_message(ts, tc, M.MAV_CMD_SET_MESSAGE_INTERVAL, 0, msg_id,
                                                          interval, 0, 0, 0, 0, 0))
        if self.t_first_setpoint is None or self.t_vehicle - self.t_first_setpoint < STREAM_BEFORE_SWITCH:
            return out   # PX4 takes offboard only from a client whose setpoints already stream
        if not self.armed and wall >= self._next_arm:
            self._next_arm = wall + OFFBOARD_RETRY
            out.append(M.MAVLink_command_long_message(ts, tc, M.MAV_CMD_COMPONENT_ARM_DISARM, 0, 1, 0, 0, 0, 0, 0, 0))
        if not self.in_offboard and wall >= self._next_mode:
            self._next_mode = wall + OFFBOARD_RETRY
            main, sub = self.offboard_mode
            out.append(M.MAVLink_command_long_message(ts, tc, M.MAV_CMD_DO_SET_MODE, 0,
                                                      M.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED, main, sub, 0, 0, 0, 0))
        return out
