"""`roost-drone`: the drone SITL process (docs/protocol.md). A shell around sitl.world.DroneWorld.

It owns the sim clock and runs the lockstep schedule of harness.closedloop.run, one control tick k at
sim time t at a time:

1. publish `clock` {t, tick: k} (at the ticks where the aircraft has something due, and at 10 Hz of
   sim time for the aircraft's truth and the monitor: a Zenoh put per tick would cost more than
   the physics);
2. if the aircraft has broadcasts due at t (known from a private AircraftSim of the same scenario and
   seed: the schedule, not the data), wait for `aircraft/ack` {tick: k}, republishing the clock while
   waiting, so the aircraft's datagrams are in the guidance service's socket before step 5; that
   clock went ahead, once the request before tick k was answered (Drone._clock_ahead), so the ack
   is usually there or on its way;
3. at the battery-low event, STATUSTEXT (WARNING) and BATTERY_STATUS with charge_state LOW;
4. when a fix is due, GPS_RAW_INT (3-D fix, time_usec = sim µs, vel/cog/eph/epv unknown), then the
   relative sensor's frames arriving at t (drone.target_sensor; sitl.target_sensor), each a
   LANDING_TARGET in MAV_FRAME_BODY_FRD with time_usec = its measurement's sim µs, and once a second
   HEARTBEAT and BATTERY_STATUS (charge_state LOW from the event on);
5. the tick markers: SYSTEM_TIME with time_boot_ms = sim ms of t, and of each following tick up to
   the next one that brings the guidance service input (roost.lockstep, sitl.lookahead), in the same
   datagram as the fix; a tick already covered by such a request sends nothing;
6. wait for the SET_POSITION_TARGET_LOCAL_NED whose time_boot_ms is that of t (type_mask 3135,
   MAV_FRAME_LOCAL_NED, from 1/191 to 1/1: anything else is counted by kind and ignored), keeping
   those of the later ticks asked for, then world.command(u, t) and world.advance().

Every message that is not the lockstep's setpoint goes to sitl.vehicle.protocol.Vehicle, the drone
as a MAVLink vehicle (modes, commands, parameters, mission, streams; docs/vehicle.md), and its
replies go back to the sender. ``--realtime`` drops the lockstep: the world runs paced by the wall
clock (× ``--speedup``), the aircraft is not waited for after the first tick, and in OFFBOARD the
vehicle flies the latest valid setpoint of any signed sender, as PX4 does.

The guidance service is whoever sends valid setpoints/heartbeats as 1/191 to our port: we answer that
address (PX4's offboard convention). While waiting in step 6 the drone repeats the markers of the
asked ticks still without a setpoint after a retry timeout adapted to the measured round trips
(roost.lockstep.RetryTimer: at least MARKER_RETRY, doubled at each repeat), so a lost marker or
setpoint costs a retry (the guidance service answers a repeat with the same setpoint) and a late
one on a loaded machine does not. A dead guidance service must not hang the world, and a live one
starved of CPU must not be taken for dead (the run would no longer be the in-process loop's): so
the drone waits for a setpoint as long as the guidance service's process lives, which its Zenoh
liveliness token tells (roost.bus: the router withdraws it when the process exits or is killed,
and keeps it while the process is stopped or waiting for a CPU), up to --stall-timeout (30 s wall,
for a process alive but hung); once the token is gone, only --command-timeout (0.5 s wall). Then it
waits only --lost-wait per tick (until it hears a setpoint again) and the world's failsafe flies
(hold the last setpoint 0.5 s of sim time, climb clear, brake to hover). The aircraft's acks are
waited for the same way, on the aircraft's token. As PX4's lockstep SITL, which waits for each
step's actuator outputs, the lockstep is then deterministic on a loaded machine. Only setpoints signed with the link key are taken (roost.signing). ``--speedup N`` paces
the same lockstep at N × wall time; ``max`` runs it as fast as the processes allow.

Ground stations (--gcs-udp), and every other address that sends a HEARTBEAT, get the vehicle's
streams (HEARTBEAT, SYS_STATUS, BATTERY_STATUS, EXTENDED_SYS_STATE at 1 Hz, GLOBAL_POSITION_INT,
LOCAL_POSITION_NED and ATTITUDE at 10 Hz of sim time, true state: this is the simulator speaking;
SET_MESSAGE_INTERVAL changes them per link), GPS_RAW_INT, and STATUSTEXT for every event. The verdict goes out as STATUSTEXT and on `events`,
then `stats/drone`, and the process exits 0.
"""

from __future__ import annotations

import argparse
import copy
import math
import sys
import threading
import time

import numpy as np

from roost import lockstep, proc, signing, wire
from roost.bus import Bus, open_client
from roost.frames import local_frame
from roost.intake import GuardedSocket
from sitl.aircraft_sim import AircraftSim
from sitl.judge import LANDED
from sitl.vehicle.protocol import UNSIGNED_OK, Vehicle
from sitl.lookahead import InputSchedule
from sitl.world import DroneWorld

PROG = "roost-drone"
TELEMETRY_PERIOD = 0.1   # s of sim time: position telemetry and truth/drone
STATUS_PERIOD = 1.0      # s of sim time: heartbeat, SYS_STATUS, BATTERY_STATUS
ACK_RETRY = 0.05         # s of wall time between clock republications while waiting for the aircraft
LOST_ACK_WAIT = 0.01     # s of wall time per due tick once the aircraft has not acked (an ack takes ~1 ms)
MAX_BEHIND = 0.05        # s of wall time a free-running world may fall behind its clock before it slips
REACH_SPEED = 50.0       # m/s beyond the drone's present speed: the lookahead's bound on where it can be
REACH_MARGIN = 20.0      # m more, on top of the sensor's max_range
MARKER_RETRY = 0.004     # s of wall time: the shortest wait before the tick markers are repeated
MARKER_RETRY_MAX = 0.1   # s of wall time: the longest (several repeats still fit in --command-timeout)
LIVENESS_LOOK = 0.1      # s of wall time: the longest wait before a peer's liveliness is looked at again
M = wire.mavlink


def _speedup(text: str) -> float:
    if str(text).strip().lower() == "max":
        return math.inf
    try:
        value = float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"must be a number or 'max', got {text!r}") from None
    if not (value > 0 and math.isfinite(value)):
        raise argparse.ArgumentTypeError(f"must be > 0 or 'max', got {text!r}")
    return value


def _wall_seconds(text: str) -> float:
    try:
        value = float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"must be a number of seconds, got {text!r}") from None
    if not (value > 0 and math.isfinite(value)):
        raise argparse.ArgumentTypeError(f"must be > 0 s, got {text!r}")
    return value


def build_parser():
    p = proc.parser(PROG, "the drone SITL: sim clock, dynamics, GPS, battery, failsafe, judge")
    p.add_argument("--speedup", type=_speedup, default=_speedup(proc.env_or("speedup", "max")), metavar="N|max",
                   help=f"sim seconds per wall second, or max (env {proc.ENV['speedup']})")
    p.add_argument("--command-timeout", type=_wall_seconds, default=0.5, metavar="S",
                   help="wall seconds to wait for a tick's setpoint (or the aircraft's ack) before flying on "
                        "without it, once that process's liveliness token is gone (it exited or was killed)")
    p.add_argument("--stall-timeout", type=_wall_seconds, default=30.0, metavar="S",
                   help="the same while the process lives (its token held: stopped, starved of CPU, or hung)")
    p.add_argument("--lost-wait", type=float, default=0.005, metavar="S",
                   help="wall seconds to wait per tick while the guidance service is silent (0.005: 4x real "
                        "time at 50 Hz), so a restarting service finds the world seconds on, not minutes")
    p.add_argument("--startup-timeout", type=float, default=60.0, metavar="S",
                   help="wall seconds to wait for the guidance service and the aircraft at start")
    p.add_argument("--realtime", action="store_true", default=proc.env_flag("realtime"),
                   help=f"free-running: no tick markers, the world paced by the wall clock x --speedup "
                        f"(env {proc.ENV['realtime']})")
    p.add_argument("--offboard-wait", type=float, default=None, metavar="S",
                   help="wall seconds to wait at start for a heartbeat on the offboard port "
                        "(default --startup-timeout; 0 with no guidance service)")
    proc.add_insecure(p)
    return p


def main(argv: list[str] | None = None) -> int:
    return proc.main(PROG, build_parser, run, argv)


class AckWaiter:
    """The aircraft's acks, from the Zenoh callback thread to the lockstep loop."""

    def __init__(self):
        self._cond = threading.Condition()
        self._acked: set[int] = set()

    def on_ack(self, _key: str, payload: dict) -> None:
        tick = payload.get("tick")
        if isinstance(tick, int):
            with self._cond:
                self._acked.add(tick)
                self._cond.notify_all()

    def wait(self, tick: int, timeout, retry) -> bool:
        """Wait for the ack of ``tick`` until ``timeout()`` wall s have passed (looked at again at
        every retry: it shrinks when the aircraft's process goes), calling ``retry()`` every ACK_RETRY."""
        start = time.perf_counter()
        with self._cond:
            while tick not in self._acked:
                left = start + timeout() - time.perf_counter()
                if left <= 0:
                    return False
                if not self._cond.wait(min(left, ACK_RETRY)):
                    retry()
            self._acked.discard(tick)
            return True


class Drone:
    def __init__(self, args):
        self.scn, seed, run_name = proc.load_scenario(args)
        self.args = args
        self.frame = local_frame(self.scn.origin)
        self.world = DroneWorld(self.scn, seed)
        # One control period of a throwaway world, so that the compiled kernels are loaded (or
        # compiled) now, not in the first period of the flight, which a wall clock may be pacing.
        DroneWorld(self.scn, seed).advance()
        self.schedule = AircraftSim(self.scn, seed)
        self.inputs = InputSchedule(self.scn, seed, 1.0 / self.scn.sim.control_rate_hz, STATUS_PERIOD,
                                    self._pad_in_reach)
        self.ahead = lockstep.Ahead()
        self.retry = lockstep.RetryTimer(MARKER_RETRY, MARKER_RETRY_MAX)
        self._asked_at: float | None = None   # wall time of the request in flight, until its first answer
        self._repeated = False                # whether its markers were repeated
        self.marker_repeats = 0
        self.gcs = proc.endpoint(args, "gcs_udp")
        # The guidance service's datagrams first, on a socket of their own: a flood cannot starve the
        # lockstep; ground stations and everyone else on a budget (roost.intake).
        self.sock = GuardedSocket(wire.DRONE_SYSID, wire.DRONE_COMPID, peer="guidance",
                                  bind=proc.endpoint(args, "drone_udp"),
                                  learn_from={(wire.GUIDANCE_SYSID, wire.GUIDANCE_COMPID)},
                                  peer_address=proc.source(args, "guidance_src"), connect_now=True)
        # Only signed input changes the flight (roost.signing); read-only requests pass unsigned to be
        # answered, unsigned commands to be denied. Without a key the link is open, by explicit opt-in only.
        self.signer = signing.enable(self.sock.mav, proc.link_key(PROG, args, self.scn), signing.DRONE_LINK_ID,
                                     accept_unsigned=UNSIGNED_OK.__contains__)
        if args.realtime and not math.isfinite(args.speedup):
            raise proc.InputError("--realtime needs a finite --speedup (the wall clock paces the world)")
        self.vehicle = Vehicle(self.world, self.frame, lockstep=not args.realtime, keyed=self.signer is not None)
        self.vehicle.add_client(self.gcs, 0.0)   # the ground-station port gets the default streams
        self.setpoints_accepted = 0
        self.setpoint_requests = 0
        self.bus = Bus(open_client(args.zenoh, "drone"), run_name)
        self.acks = AckWaiter()
        self.bus.subscribe("aircraft/ack", self.acks.on_ack)
        self.alive = {name: self.bus.watch_alive(name) for name in ("guidance", "aircraft")}
        self.guidance: tuple[str, int] | None = None   # learnt from its packets
        self.guidance_lost = False
        self.aircraft_lost = False
        self.t_battery_low: float | None = None
        self.busy = proc.BusyClock()
        self.telemetry = proc.Every(TELEMETRY_PERIOD)
        self.status = proc.Every(STATUS_PERIOD)
        self.h_acc_mm, self.v_acc_mm = self.vehicle.h_acc_mm, self.vehicle.v_acc_mm
        self.n_text = 0
        self.was_failsafe = False
        self._waited = 0.0   # wall s spent blocked on the aircraft and the guidance service (not busy)
        self.aircraft_waits, self.aircraft_waited = 0, 0.0   # the aircraft's acks waited for, and the wall s
        self._clocked = -1         # the last tick whose clock was put (ahead of it: _clock_ahead)
        self._clock_checked = 0    # the request last looked at for it
        self.clocks_ahead = 0      # the aircraft's ticks clocked ahead
        self.slipped = 0.0   # free-running: wall s the clock slipped behind the wall clock

    def _pad_in_reach(self, m: int) -> bool:
        """Whether the relative sensor may see the pad at tick m: the true pad at m against the drone
        now, allowing the drone REACH_SPEED m/s more than its present speed, and REACH_MARGIN m, for
        the time between. Far beyond anything a multirotor does in the lockstep's ≤ 0.5 s ahead (plus
        the latency), so a frame never arrives at a tick the schedule called empty."""
        w = self.world
        t_m = m / self.scn.sim.control_rate_hz
        pad, _ = w.judge.aircraft.pad_at(t_m, w.judge.pad_offset)
        reach = self.scn.drone.target_sensor.max_range + REACH_MARGIN
        reach += (float(np.linalg.norm(w.x[3:])) + REACH_SPEED) * abs(t_m - w.t)
        return float(np.linalg.norm(pad - w.x[:3])) <= reach

    # --- messages in -------------------------------------------------------------------------------

    def _handle(self, msg, addr, want_ms: int | None) -> np.ndarray | None:
        """Learn the guidance service's address; keep a setpoint for an asked tick; return u if msg is
        the setpoint for tick ``want_ms``."""
        kind = msg.get_type()
        ours = wire.sender(msg) == (wire.GUIDANCE_SYSID, wire.GUIDANCE_COMPID)
        if kind == "HEARTBEAT" and ours and (self.signer is None or msg.get_signed()):
            self.guidance = addr   # a restarted guidance service comes from a new port; forged ones do not move it
        if kind != "SET_POSITION_TARGET_LOCAL_NED" or self.args.realtime:
            self._to_vehicle(msg, addr, lockstep_guidance=ours and not self.args.realtime)
            return None
        try:
            t_cmd, u = wire.decode_setpoint(msg)
        except wire.Reject as r:
            self.sock.reject(r.kind)
            return None
        if want_ms is None or not self.ahead.offer(msg.time_boot_ms, u):
            self.sock.reject("stale")
            return None
        self.guidance = addr   # only an answer to our own tick moves the address (unsigned links can be forged)
        return u if msg.time_boot_ms == want_ms else None

    def _patience(self, peer: str) -> float:
        """Wall s to wait for ``peer``'s answer: --stall-timeout while its process lives (its liveliness
        token held, or never on the bus), --command-timeout once the token is gone (roost.bus)."""
        return self.args.command_timeout if self.alive[peer].gone else self.args.stall_timeout

    def _wait_setpoint(self, t: float) -> np.ndarray | None:
        want = wire.time_ms(t)
        start = time.perf_counter()
        retry = (start if self._asked_at is None else self._asked_at) + self.retry.timeout()
        while True:
            timeout = min(self.args.lost_wait, self.args.command_timeout) if self.guidance_lost else self._patience("guidance")
            now = time.perf_counter()
            left = start + timeout - now
            if now >= retry:
                # A lost marker or setpoint costs one retry, not the timeout: the guidance service
                # answers a repeated marker with the setpoint it already computed for that tick.
                self.sock.send_all([wire.tick_marker_ms(ms) for ms in self.ahead.missing()], self.guidance, "guidance")
                self.marker_repeats += 1
                self._repeated = True
                self.retry.backoff()
                retry = now + self.retry.timeout()
            # Every message of the datagram: the setpoints of the later ticks asked for come with this one.
            for msg, addr in self.sock.recv(max(0.0, min(left, retry - now, LIVENESS_LOOK))):
                self._handle(msg, addr, want)
            u = self.ahead.get(want)
            if u is not None:
                if self._asked_at is not None:   # the request's round trip, for the retry timeout
                    self.retry.answered(time.perf_counter() - self._asked_at, self._repeated)
                    self._asked_at = None
                if self.guidance_lost:
                    self.guidance_lost = False
                    self._event(t, "guidance_restored", "guidance service heard again")
                return u
            if left <= 0:
                break
        # Non-blocking pass: a setpoint may be queued behind what we read.
        for msg, addr in self.sock.drain():
            self._handle(msg, addr, want)
        u = self.ahead.get(want)
        if u is not None:
            return u
        if not self.guidance_lost:
            self.guidance_lost = True
            why = "guidance service gone" if self.alive["guidance"].gone else "guidance service alive but silent"
            self._event(t, "guidance_timeout", f"{why}: no setpoint within {timeout:g} s wall: "
                                               "flying on, failsafe after 0.5 s")
        return None

    def _to_vehicle(self, msg, addr, lockstep_guidance: bool = False) -> None:
        replies, kind = self.vehicle.handle(msg, self.world.t, addr, lockstep_guidance)
        peer = "gcs" if addr == self.gcs else "guidance"
        if kind is not None:
            self.sock.reject(kind, "guidance")   # counted where it was received
        elif msg.get_type().startswith("SET_POSITION_TARGET"):
            self.setpoints_accepted += 1
        if replies:
            self.sock.send_all(replies, addr, peer)
        self._vehicle_texts()

    def _vehicle_texts(self) -> None:
        while self.vehicle.text:
            severity, text = self.vehicle.text.pop(0)
            self._event(self.world.t, "vehicle", text, severity)

    def wait_for_guidance(self) -> None:
        wait = self.args.startup_timeout if self.args.offboard_wait is None else self.args.offboard_wait
        deadline = time.perf_counter() + wait
        next_hb = 0.0
        while self.guidance is None and time.perf_counter() < deadline:
            if time.perf_counter() >= next_hb:   # ground stations see the vehicle before its clock starts
                self.sock.send(self.vehicle.heartbeat(), self.gcs, "gcs")
                next_hb = time.perf_counter() + 1.0
            for msg, addr in self.sock.recv(min(0.2, max(0.0, deadline - time.perf_counter()))):
                self._handle(msg, addr, None)
                if self.args.realtime and msg.get_type() == "HEARTBEAT" and addr != self.gcs:
                    self.guidance = self.guidance or addr   # free-running: any offboard client will do

    # --- messages out ------------------------------------------------------------------------------

    def _to_all(self, msgs) -> None:
        sent = {self.gcs}
        self.sock.send_all(msgs, self.gcs, "gcs")
        for addr in [self.guidance, *self.vehicle.clients]:
            if addr is not None and addr not in sent:
                sent.add(addr)
                self.sock.send_all(msgs, addr, "guidance")

    def _event(self, t: float, name: str, text: str, severity: int = M.MAV_SEVERITY_INFO, **extra) -> None:
        self.n_text += 1
        self._to_all(wire.statustexts(severity, text, self.n_text))
        self.bus.put("events", {"t": t, "source": "drone", "name": name, "text": text, **extra})

    def _landing_target(self, t: float, f) -> object:
        """The frame's LANDING_TARGET, and the frame with its truth (outlier or not) on
        ``truth/target_sensor`` for the recorder (telemetry.jsonl, the MCAP) and the monitor."""
        msg = wire.landing_target(f.t, f.r_ned, f.q, f.kind)
        self.bus.put("truth/target_sensor", {"t": t, "t_measured": f.t, "kind": f.kind, "outlier": f.outlier,
                                             "frame": "BODY_FRD", "xyz": [msg.x, msg.y, msg.z], "q": list(msg.q),
                                             "r_ned": f.r_ned})
        return msg

    def _status(self) -> list:
        """The heartbeat and the battery state, for the lockstep's guidance service every second, not
        only at the event: on a lossy link one lost datagram must not cost the landing. (Free-running,
        an offboard client has the vehicle's streams.)"""
        if self.guidance in self.vehicle.clients:   # it has the vehicle's own streams
            return []
        return [self.vehicle.heartbeat(), wire.battery_status(self.world.battery(), self.t_battery_low is not None)]

    def _telemetry(self, t: float, publish: bool, fix_msg, status: bool) -> None:
        w = self.world
        if status:
            self.bus.put("counters/drone", {"t": t, "links": self.sock.stats()})   # 1 Hz, with the heartbeat
        if publish:
            x = w.x
            self.bus.put("truth/drone", {"t": t, "position": x[:3], "velocity": x[3:], "u": w.effective_command(),
                                         "failsafe": w.failsafe, "battery": w.battery(), "mode": self.vehicle.mode})
        for addr, msgs in self.vehicle.streams_due(t, fix_msg):
            self.sock.send_all(msgs, addr, "gcs" if addr == self.gcs else "guidance")
        if w.failsafe and not self.was_failsafe:
            self._event(t, "failsafe", "command lost: braking to hover", M.MAV_SEVERITY_WARNING)
        self.was_failsafe = w.failsafe

    # --- the lockstep ------------------------------------------------------------------------------

    def tick(self, k: int) -> object:
        w = self.world
        t = w.t
        aircraft_due = bool(self.schedule.due(t))
        publish = self.telemetry.due(t)
        if not aircraft_due:
            self.bus.hold()   # nobody waits for this tick's samples: put once the request is out
        if (aircraft_due or publish) and k > self._clocked:   # not sent ahead (_clock_ahead)
            # waited for only where the aircraft has something due; the others may wait (roost.bus.BATCHED)
            self.bus.put("clock", {"t": t, "tick": k}, now=aircraft_due)
            self._clocked = k
        if aircraft_due and not (self.args.realtime and k > 0):   # free-running: only the first tick waits
            def timeout() -> float:
                if self.aircraft_lost:   # a short look each time, so a returning aircraft is found
                    return min(LOST_ACK_WAIT, self.args.command_timeout)
                return self.args.startup_timeout if k == 0 else self._patience("aircraft")
            w0 = time.perf_counter()
            acked = self.acks.wait(k, timeout, lambda: self.bus.put("clock", {"t": t, "tick": k}, now=True))
            waited = time.perf_counter() - w0
            self._waited += waited
            self.aircraft_waits += 1
            self.aircraft_waited += waited
            if acked and self.aircraft_lost:
                self.aircraft_lost = False
                self._event(t, "aircraft_restored", "aircraft simulator acking again: lockstep restored")
            elif not acked:
                if not self.aircraft_lost:
                    self.aircraft_lost = True
                    self._event(t, "aircraft_timeout", "no ack from the aircraft simulator: going on without it")
        if w.battery_low_due():
            self.t_battery_low = t
            self._to_all([wire.battery_status(w.battery(), True)])
            self._event(t, "battery_low", f"battery low ({w.battery():.0f}%): landing", M.MAV_SEVERITY_WARNING)
        fix = w.gps_fix()
        gps = None if fix is None else wire.gps_raw(self.frame, t, fix, self.h_acc_mm, self.v_acc_mm)
        targets = [self._landing_target(t, f) for f in w.target_frames()]
        status = self.status.due(t)
        if self.args.realtime:
            self.sock.send_all(targets, self.guidance, "guidance")
            self.bus.release()
            self._telemetry(t, publish, gps, status)
            self._serve_until(self.wall0 + (t + w.control_dt) / self.args.speedup)
            return self._fly(t, None)
        # The status goes in the request of its tick, before the markers (sitl.lookahead flags that
        # tick): a datagram and a round trip of its own would cost more than the two messages.
        inputs = ([] if gps is None else [gps]) + targets + (self._status() if status else [])
        ms = wire.time_ms(t)
        if inputs or self.t_battery_low == t or not self.ahead.covers(ms):
            # One request for this tick and every following one without input (roost.lockstep).
            dt = 1.0 / self.scn.sim.control_rate_hz
            ticks = [wire.time_ms(t + (j - k) * dt) for j in lockstep.span(k, self.inputs.due)]
            self.ahead.ask(ticks)
            self.setpoint_requests += 1
            self.sock.send_all(inputs + [wire.tick_marker_ms(m) for m in ticks], self.guidance, "guidance")
            self._asked_at, self._repeated = time.perf_counter(), False
        self.bus.release()
        self._telemetry(t, publish, gps, status)   # while the guidance service thinks
        u = self.ahead.get(ms)
        if u is None:
            w0 = time.perf_counter()
            u = self._wait_setpoint(t)
            self._waited += time.perf_counter() - w0
        if u is not None and self.setpoint_requests > self._clock_checked:
            self._clock_checked = self.setpoint_requests
            self._clock_ahead(k)
        self.ahead.flown(ms)
        if u is not None:
            self.setpoints_accepted += 1
        return self._fly(t, u)

    def _clock_ahead(self, k: int) -> None:
        """With every tick of the request in flight answered, the guidance service has read the
        aircraft's socket for the last time before the tick that follows the request, where the next
        request starts and its next read is. If the aircraft has broadcasts due there, that tick's
        clock goes now, and the 10 Hz clocks before it (in order: the aircraft's truth follows them),
        so that its ack is on its way while the drone flies the request's ticks, not waited for after."""
        asked = self.ahead.asked
        if not asked or asked[0] != wire.time_ms(self.world.t) or self.ahead.missing():
            return
        w = self.world
        last = k + len(asked)   # the tick after the request
        if self.schedule.next_time() > w.time_at(last) + 1e-9:
            return
        probe = copy.copy(self.telemetry)   # which of the ticks between put the clock at 10 Hz
        ticks = [m for m in range(k + 1, last) if probe.due(w.time_at(m))] + [last]
        for m in ticks:
            self.bus.put("clock", {"t": w.time_at(m), "tick": m}, now=m == last)
        self._clocked = last
        self.clocks_ahead += 1

    def _fly(self, t: float, u) -> object:
        cmd = self.vehicle.control(t, u)   # the lockstep's setpoint in OFFBOARD, else the vehicle's own
        self._vehicle_texts()
        if cmd is not None:
            self.world.command(*cmd)
        return self.world.advance()

    def _serve_until(self, deadline: float) -> None:
        """Free-running: answer whatever arrives until this tick's wall deadline."""
        while True:
            left = deadline - time.perf_counter()
            for msg, addr in (self.sock.recv(left) if left > 0 else self.sock.drain()):
                self._handle(msg, addr, None)
            if left <= 0:
                return

    def run(self) -> int:
        self.wait_for_guidance()
        if self.guidance is None and not self.args.realtime:
            self._event(0.0, "guidance_timeout", "no guidance service heartbeat at start: flying without it")
            self.guidance_lost = True
        speedup = self.args.speedup
        wall0 = self.wall0 = time.perf_counter()
        k = 0
        verdict = None
        while verdict is None:
            if k == 1:
                wall0 = self.wall0 = time.perf_counter() - self.world.t / speedup   # after the aircraft's first ack
            w0 = time.perf_counter()
            waited0 = self._waited
            verdict = self.tick(k)
            k += 1
            self.busy.ticks += 1
            self.busy.busy += (time.perf_counter() - w0) - (self._waited - waited0)
            if math.isfinite(speedup):
                lag = wall0 + self.world.t / speedup - time.perf_counter()
                if lag > 0:
                    time.sleep(lag)
                elif self.args.realtime and lag < -MAX_BEHIND:
                    # Descheduled (a loaded machine): slip the clock rather than race to catch up, or
                    # the world would fly seconds of sim time in milliseconds without any input.
                    self.slipped += -lag
                    wall0 = self.wall0 = time.perf_counter() - self.world.t / speedup
        self.finish(verdict, time.perf_counter() - wall0 + self.slipped)
        return 0

    def finish(self, verdict, wall: float) -> None:
        v = verdict.as_dict()
        self.vehicle.on_verdict(verdict.outcome == LANDED)
        for _ in range(3):   # landed, disarmed: said a few times, the process is about to go
            self._to_all([self.vehicle.heartbeat(), self.vehicle.extended_sys_state()])
            time.sleep(0.05)
        text = verdict.outcome.upper()
        if verdict.miss_distance is not None:
            text += f": miss {verdict.miss_distance:.2f} m at {verdict.relative_speed:.2f} m/s, t={verdict.t:.2f} s"
        if verdict.reason:
            text += f" ({verdict.reason})"
        severity = M.MAV_SEVERITY_NOTICE if verdict.outcome == LANDED else M.MAV_SEVERITY_CRITICAL
        # clock_tick: the last clock put, which the aircraft handles before it stops (its truth to the end)
        self._event(verdict.t, "verdict", text, severity, clock_tick=self._clocked,
                    **{k: v[k] for k in ("outcome", "miss_distance", "relative_speed", "reason")})
        self.sock.count_queued()
        sensor = self.world.target_sensor
        extra = {} if sensor is None else {"target_sensor": {"slots": sensor.slots, "detections": sensor.detections,
                                                             "outliers": sensor.outliers}}
        self.bus.put("stats/drone", {**extra, "t": verdict.t, "links": self.sock.stats(), "t_battery_low": self.t_battery_low,
                                     "setpoints_accepted": self.setpoints_accepted, "signed": self.signer is not None,
                                     "setpoint_requests": self.setpoint_requests, "marker_repeats": self.marker_repeats,
                                     "denied_unsigned": dict(self.vehicle.denied), "realtime": self.args.realtime,
                                     "clock_slipped": self.slipped, "aircraft_waits": self.aircraft_waits,
                                     "clocks_ahead": self.clocks_ahead,
                                     "aircraft_waited": self.aircraft_waited,
                                     "verdict": v, "sim_time": self.world.t, "run_wall_time": wall,
                                     **self.busy.as_dict()})

    def close(self) -> None:
        self.bus.close()
        self.sock.close()


def run(args) -> int:
    drone = Drone(args)
    try:
        return drone.run()
    finally:
        drone.close()


if __name__ == "__main__":
    sys.exit(main())
