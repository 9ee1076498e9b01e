"""`roost-drone`: the drone SITL process (docs/protocol.md). A shell around sitl.world.DroneWorld.

It owns the sim clock and runs the lockstep schedule of harness.closedloop.run, one control tick k at
sim time t at a time:

1. publish `clock` {t, tick: k} (at the ticks where the aircraft has something due, and at 10 Hz of
   sim time for the aircraft's truth and the monitor: a Zenoh put per tick would cost more than
   the physics);
2. if the aircraft has broadcasts due at t (known from a private AircraftSim of the same scenario and
   seed: the schedule, not the data), wait for `aircraft/ack` {tick: k}, republishing the clock while
   waiting, so the aircraft's datagrams are in the guidance service's socket before step 5;
3. at the battery-low event, STATUSTEXT (WARNING) and BATTERY_STATUS with charge_state LOW;
4. when a fix is due, GPS_RAW_INT (3-D fix, time_usec = sim µs, vel/cog/eph/epv unknown);
5. the tick markers: SYSTEM_TIME with time_boot_ms = sim ms of t, and of each following tick up to
   the next one that brings the guidance service input (roost.lockstep, sitl.lookahead), in the same
   datagram as the fix; a tick already covered by such a request sends nothing;
6. wait for the SET_POSITION_TARGET_LOCAL_NED whose time_boot_ms is that of t (type_mask 3135,
   MAV_FRAME_LOCAL_NED, from 1/191 to 1/1: anything else is counted by kind and ignored), keeping
   those of the later ticks asked for, then world.command(u, t) and world.advance().

The guidance service is whoever sends valid setpoints/heartbeats as 1/191 to our port: we answer that
address (PX4's offboard convention). While waiting in step 6 the drone repeats the markers of the
asked ticks still without a setpoint every MARKER_RETRY of wall time (a lost marker or setpoint costs a retry; the guidance service answers a
repeat with the same setpoint). A wall-clock timeout (--command-timeout) keeps a dead guidance service
from hanging the world: the drone then waits only --lost-wait per tick (until it hears a setpoint
again) and the world's failsafe flies (hold the last setpoint 0.5 s of sim time, climb clear, brake
to hover). Only setpoints signed with the link key are taken (roost.signing). ``--speedup N`` paces
the same lockstep at N × wall time; ``max`` runs it as fast as the processes allow.

Ground stations (--gcs-udp) get HEARTBEAT, SYS_STATUS, BATTERY_STATUS at 1 Hz, GLOBAL_POSITION_INT,
LOCAL_POSITION_NED and ATTITUDE at 10 Hz of sim time (true state: this is the simulator speaking),
GPS_RAW_INT, and STATUSTEXT for every event. The verdict goes out as STATUSTEXT and on `events`,
then `stats/drone`, and the process exits 0.
"""

from __future__ import annotations

import argparse
import math
import sys
import threading
import time

import numpy as np

from roost import lockstep, proc, signing, wire
from roost.bus import Bus, open_client
from roost.frames import local_frame
from roost.udp import MavSocket
from sitl.aircraft_sim import AircraftSim
from sitl.judge import LANDED
from sitl.lookahead import InputSchedule
from sitl.world import DroneWorld

PROG = "roost-drone"
TELEMETRY_PERIOD = 0.1   # s of sim time: position telemetry and truth/drone
STATUS_PERIOD = 1.0      # s of sim time: heartbeat, SYS_STATUS, BATTERY_STATUS
ACK_RETRY = 0.05         # s of wall time between clock republications while waiting for the aircraft
LOST_ACK_WAIT = 0.01     # s of wall time per due tick once the aircraft has not acked (an ack takes ~1 ms)
MARKER_RETRY = 0.004     # s of wall time between repeats of the tick marker while waiting for its setpoint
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


def build_parser():
    p = proc.parser(PROG, "the drone SITL: sim clock, dynamics, GPS, battery, failsafe, judge")
    p.add_argument("--speedup", type=_speedup, default=_speedup(proc.env_or("speedup", "max")), metavar="N|max",
                   help=f"sim seconds per wall second, or max (env {proc.ENV['speedup']})")
    p.add_argument("--command-timeout", type=float, default=0.5, metavar="S",
                   help="wall seconds to wait for a tick's setpoint before flying on without it")
    p.add_argument("--lost-wait", type=float, default=0.005, metavar="S",
                   help="wall seconds to wait per tick while the guidance service is silent (0.005: 4x real "
                        "time at 50 Hz), so a restarting service finds the world seconds on, not minutes")
    p.add_argument("--startup-timeout", type=float, default=60.0, metavar="S",
                   help="wall seconds to wait for the guidance service and the aircraft at start")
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

    def wait(self, tick: int, timeout: float, retry) -> bool:
        deadline = time.perf_counter() + timeout
        with self._cond:
            while tick not in self._acked:
                left = deadline - time.perf_counter()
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
        self.schedule = AircraftSim(self.scn, seed)
        self.inputs = InputSchedule(self.scn, seed, 1.0 / self.scn.sim.control_rate_hz, STATUS_PERIOD)
        self.ahead = lockstep.Ahead()
        self.gcs = proc.endpoint(args, "gcs_udp")
        self.sock = MavSocket(wire.DRONE_SYSID, wire.DRONE_COMPID, peer="guidance", bind=proc.endpoint(args, "drone_udp"))
        # Only signed setpoints fly (roost.signing); without a key the link is open, and we say so.
        self.signer = signing.enable(self.sock.mav, signing.key_from(None, self.scn.link.signing_key_file), 1)
        if self.signer is None:
            print(f"{PROG}: warning: no signing key ({signing.ENV_KEY_FILE}, {signing.ENV_KEY} or "
                  "link.signing_key_file): accepting unsigned setpoints", file=sys.stderr, flush=True)
        self.setpoints_accepted = 0
        self.setpoint_requests = 0
        self.bus = Bus(open_client(args.zenoh), run_name)
        self.acks = AckWaiter()
        self.bus.subscribe("aircraft/ack", self.acks.on_ack)
        self.guidance: tuple[str, int] | None = None   # learnt from its packets
        self.guidance_lost = False
        self.aircraft_lost = False
        self.t_battery_low: float | None = None
        self.busy = proc.BusyClock()
        self.telemetry = proc.Every(TELEMETRY_PERIOD)
        self.status = proc.Every(STATUS_PERIOD)
        self.hb = wire.heartbeat(M.MAV_TYPE_OCTOROTOR, M.MAV_AUTOPILOT_GENERIC)
        g = self.scn.drone.gps.noise_cov
        self.h_acc_mm = int(round(1000 * math.sqrt(0.5 * (g[0, 0] + g[1, 1]))))
        self.v_acc_mm = int(round(1000 * math.sqrt(g[2, 2])))
        self.n_text = 0
        self.was_failsafe = False
        self._waited = 0.0   # wall s spent blocked on the aircraft and the guidance service (not busy)

    # --- messages in -------------------------------------------------------------------------------

    def _handle(self, msg, addr, want_ms: int | None) -> np.ndarray | None:
        """Learn the guidance service's address; keep a setpoint for an asked tick; return u if msg is
        the setpoint for tick ``want_ms``."""
        kind = msg.get_type()
        if kind == "HEARTBEAT":
            if wire.sender(msg) == (wire.GUIDANCE_SYSID, wire.GUIDANCE_COMPID):
                self.guidance = addr
            return None
        if kind != "SET_POSITION_TARGET_LOCAL_NED":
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

    def _wait_setpoint(self, t: float) -> np.ndarray | None:
        want = wire.time_ms(t)
        timeout = min(self.args.lost_wait, self.args.command_timeout) if self.guidance_lost else self.args.command_timeout
        now = time.perf_counter()
        deadline, retry = now + timeout, now + MARKER_RETRY
        while True:
            now = time.perf_counter()
            left = deadline - now
            if now >= retry:
                # A lost marker or setpoint costs one retry, not the timeout: the guidance service
                # answers a repeated marker with the setpoint it already computed for that tick.
                self.sock.send_all([wire.tick_marker_ms(ms) for ms in self.ahead.missing()], self.guidance, "guidance")
                retry = now + MARKER_RETRY
            # Every message of the datagram: the setpoints of the later ticks asked for come with this one.
            for msg, addr in self.sock.recv(max(0.0, min(left, retry - now))):
                self._handle(msg, addr, want)
            u = self.ahead.get(want)
            if u is not None:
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
            self._event(t, "guidance_timeout", f"no setpoint within {self.args.command_timeout:g} s wall: "
                                               "flying on, failsafe after 0.5 s")
        return None

    def wait_for_guidance(self) -> None:
        deadline = time.perf_counter() + self.args.startup_timeout
        while self.guidance is None and time.perf_counter() < deadline:
            for msg, addr in self.sock.recv(0.2):
                self._handle(msg, addr, None)

    # --- messages out ------------------------------------------------------------------------------

    def _to_all(self, msgs) -> None:
        self.sock.send_all(msgs, self.guidance, "guidance")
        self.sock.send_all(msgs, self.gcs, "gcs")

    def _event(self, t: float, name: str, text: str, severity: int = M.MAV_SEVERITY_INFO, **extra) -> None:
        self.n_text += 1
        self._to_all(wire.statustexts(severity, text, self.n_text))
        self.bus.put("events", {"t": t, "source": "drone", "name": name, "text": text, **extra})

    def _telemetry(self, t: float, publish: bool, gcs: list) -> None:
        w = self.world
        if self.status.due(t):
            # The battery state goes to the guidance service every second, not only at the event:
            # on a lossy link one lost datagram must not cost the landing.
            self.sock.send_all([self.hb, wire.battery_status(w.battery(), self.t_battery_low is not None)],
                               self.guidance, "guidance")
            pct = w.battery()
            gcs += [self.hb, wire.sys_status(pct), wire.battery_status(pct, self.t_battery_low is not None)]
            self.bus.put("counters/drone", {"t": t, "links": self.sock.stats()})   # 1 Hz, with the heartbeat
        if publish:
            x = w.x
            psi = math.atan2(x[4], x[3]) if math.hypot(x[3], x[4]) > 0.1 else 0.0
            gcs += [wire.global_position(self.frame, t, x[:3], x[3:], psi), wire.local_position(t, x),
                    wire.attitude(t, psi)]
            self.bus.put("truth/drone", {"t": t, "position": x[:3], "velocity": x[3:], "u": w.effective_command(),
                                         "failsafe": w.failsafe, "battery": w.battery()})
        self.sock.send_all(gcs, self.gcs, "gcs")
        if w.failsafe and not self.was_failsafe:
            self._event(t, "failsafe", "command lost: braking to hover", M.MAV_SEVERITY_WARNING)
        self.was_failsafe = w.failsafe

    # --- the lockstep ------------------------------------------------------------------------------

    def tick(self, k: int) -> object:
        w = self.world
        t = w.t
        aircraft_due = bool(self.schedule.due(t))
        publish = self.telemetry.due(t)
        if aircraft_due or publish:
            self.bus.put("clock", {"t": t, "tick": k})
        if aircraft_due:
            timeout = self.args.startup_timeout if k == 0 else self.args.command_timeout
            if self.aircraft_lost:
                timeout = min(LOST_ACK_WAIT, timeout)   # a short look each time, so a returning aircraft is found
            w0 = time.perf_counter()
            acked = self.acks.wait(k, timeout, lambda: self.bus.put("clock", {"t": t, "tick": k}))
            self._waited += time.perf_counter() - w0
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
        inputs = []
        gcs = []
        if fix is not None:
            gps = wire.gps_raw(self.frame, t, fix, self.h_acc_mm, self.v_acc_mm)
            inputs.append(gps)
            gcs.append(gps)
        ms = wire.time_ms(t)
        if inputs or self.t_battery_low == t or not self.ahead.covers(ms):
            # One request for this tick and every following one without input (roost.lockstep).
            dt = 1.0 / self.scn.sim.control_rate_hz
            ticks = [wire.time_ms(t + (j - k) * dt) for j in lockstep.span(k, self.inputs.due)]
            self.ahead.ask(ticks)
            self.setpoint_requests += 1
            self.sock.send_all(inputs + [wire.tick_marker_ms(m) for m in ticks], self.guidance, "guidance")
        self._telemetry(t, publish, gcs)   # while the guidance service thinks
        u = self.ahead.get(ms)
        if u is None:
            w0 = time.perf_counter()
            u = self._wait_setpoint(t)
            self._waited += time.perf_counter() - w0
        self.ahead.flown(ms)
        if u is not None:
            self.setpoints_accepted += 1
            w.command(u, t)
        return w.advance()

    def run(self) -> int:
        self.wait_for_guidance()
        if self.guidance is None:
            self._event(0.0, "guidance_timeout", "no guidance service heartbeat at start: flying without it")
            self.guidance_lost = True
        speedup = self.args.speedup
        wall0 = time.perf_counter()
        k = 0
        verdict = None
        while verdict is None:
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
        self.finish(verdict, time.perf_counter() - wall0)
        return 0

    def finish(self, verdict, wall: float) -> None:
        v = verdict.as_dict()
        text = verdict.outcome.upper()
        if verdict.miss_distance is not None:
            text += f": miss {verdict.miss_distance:.2f} m at {verdict.relative_speed:.2f} m/s, t={verdict.t:.2f} s"
        if verdict.reason:
            text += f" ({verdict.reason})"
        severity = M.MAV_SEVERITY_NOTICE if verdict.outcome == LANDED else M.MAV_SEVERITY_CRITICAL
        self._event(verdict.t, "verdict", text, severity, **{k: v[k] for k in
                                                             ("outcome", "miss_distance", "relative_speed", "reason")})
        self.bus.put("stats/drone", {"t": verdict.t, "links": self.sock.stats(), "t_battery_low": self.t_battery_low,
                                     "setpoints_accepted": self.setpoints_accepted, "signed": self.signer is not None,
                                     "setpoint_requests": self.setpoint_requests,
                                     "verdict": v, "sim_time": self.world.t, "run_wall_time": wall,
                                     **self.busy.as_dict()})

    def close(self) -> None:
        time.sleep(0.05)   # let the router take the last samples before the session goes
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
