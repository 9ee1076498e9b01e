"""`roost-guidance`: the guidance service process (docs/protocol.md). A shell around guidance_service.core.

No maths here: it decodes MAVLink, feeds GuidanceCore in the order of harness.closedloop.run, and puts
the core's answers on the wire and on Zenoh.

- As 1/191 (MAV_TYPE_ONBOARD_CONTROLLER) it sends HEARTBEAT to the drone SITL (--drone-udp) until
  the drone answers from that address, so the drone learns ours, then at 1 Hz of sim time. In the
  lockstep only that address is the drone (roost.intake's peer_address): a keyed sender elsewhere
  speaking with the drone's ids neither ends the hellos nor takes the drone's place on our socket.
- It listens for the aircraft (--guidance-udp) but reads that socket only when a tick marker arrives,
  the first of each datagram from the drone: the drone sends the marker (SYSTEM_TIME, time_boot_ms =
  sim ms) after the aircraft has acked its broadcasts of the tick, and a request's later markers are
  ticks without any (roost.lockstep), so draining the socket then gives exactly the messages
  closedloop.run feeds.
- At the marker of sim time t: aircraft messages → core.on_aircraft_heartbeat/sample(t, ...), then
  the battery-low event (BATTERY_STATUS charge_state ≥ LOW), then the GPS fix (GPS_RAW_INT), then
  the relative sensor's LANDING_TARGET frames (guidance_service.target_intake: refusals counted by
  kind on the drone link) → core.on_relative_fix(t, fix), then u = core.tick(t) → SET_POSITION_TARGET_LOCAL_NED answering that tick (same time_boot_ms). A datagram
  may carry the markers of several ticks (roost.lockstep): each is handled in turn, and their
  answers go back together in one datagram (with whatever else the ticks had for the drone, in
  order), so the drone wakes once per request, not once per tick; a marker of a tick already
  answered gets the same answer again.
- Publishes guidance/estimate when the estimate changes, guidance/nav and guidance/plan at 10 Hz of
  sim time, each core event on `events` and as STATUSTEXT (to the drone and the ground station).
- Never subscribes to truth/**: only `events`, to learn the verdict, after which it exits.
"""

from __future__ import annotations

import itertools
import math
import os
import sys
import threading
import time

from guidance_service import journal
from guidance_service.core import GuidanceConfig, GuidanceCore
from guidance_service.offboard import OffboardLink
from guidance_service.target_intake import TargetIntake, core_nav
from roost import lockstep, proc, signing, wire
from roost.bus import Bus, open_client
from roost.frames import local_frame
from roost.intake import GuardedSocket
from roost.udp import MavSocket

PROG = "roost-guidance"
PUBLISH_PERIOD = 0.1       # s of sim time: guidance/nav and guidance/plan
KEEPALIVE_PERIOD = 0.05    # s of wall time: free-running, the last setpoint is repeated this often...
KEEPALIVE_FOR = 1.0        # ...for at most this long after the last fresh one (a hung loop still trips the failsafe)
KEEPALIVE_LINK_ID = 3      # its own signing stream (roost.signing link ids 0-2 are taken)
HELLO_PERIOD = 0.2         # s of wall time between heartbeats until the drone answers
M = wire.mavlink


def build_parser():
    p = proc.parser(PROG, "the guidance service: history, comms-loss detection, estimate, filter, landing")
    p.add_argument("--journal", metavar="FILE", default=os.environ.get("ROOST_GUIDANCE_JOURNAL") or None,
                   help="append history and state here (fsync'd) and resume from it after a crash "
                        "(env ROOST_GUIDANCE_JOURNAL; see guidance_service.journal)")
    p.add_argument("--realtime", action="store_true", default=proc.env_flag("realtime"),
                   help="no tick markers: fly any offboard-capable autopilot on the vehicle's own time "
                        f"(guidance_service.offboard; env {proc.ENV['realtime']})")
    proc.add_insecure(p)
    return p


def main(argv: list[str] | None = None) -> int:
    return proc.main(PROG, build_parser, run, argv)


class Service:
    def __init__(self, args):
        self.scn, _seed, run_name = proc.load_scenario(args)
        self.frame = local_frame(self.scn.origin)
        self.core = GuidanceCore(GuidanceConfig.from_scenario(self.scn))
        resumed = journal.read(args.journal) if args.journal else None
        restored = resumed is not None and journal.restore(self.core, resumed)
        last_stamp = ((resumed or {}).get("state") or {}).get("signing_timestamp") or 0
        # Each peer's datagrams first, on a socket of their own: a flood cannot starve the lockstep.
        self.aircraft = GuardedSocket(wire.GUIDANCE_SYSID, wire.GUIDANCE_COMPID, peer="aircraft",
                                      bind=proc.endpoint(args, "guidance_udp"),
                                      senders={(wire.AIRCRAFT_SYSID, wire.AIRCRAFT_COMPID)},
                                      peer_address=proc.source(args, "aircraft_src"), connect_now=True)
        if restored:   # announced once the aircraft's port is bound: what is sent to it from now on is heard
            print(f"{PROG}: resumed from {args.journal}: {len(resumed['samples'])} samples, "
                  f"state at t={self.core.resumed_from}", file=sys.stderr, flush=True)
        # With a fleet key only the aircraft's signed broadcasts reach the core: forged, replayed and
        # unsigned ones are counted by kind on the aircraft link, and do not count as hearing it.
        self.fleet = signing.enable(self.aircraft.mav, signing.fleet_key_from(None, self.scn.link.fleet_key_file),
                                    signing.GUIDANCE_LINK_ID)
        if self.fleet is not None and resumed is not None:
            self.fleet.remember(resumed["heard"])
        self.drone_addr = proc.endpoint(args, "drone_udp")
        # In the lockstep the drone SITL answers from the port we send to: only that address may
        # become the peer. Free-running, any offboard autopilot may answer from a port of its own.
        self.drone = GuardedSocket(wire.GUIDANCE_SYSID, wire.GUIDANCE_COMPID, peer="drone",
                                   bind=proc.source(args, "guidance_src"),
                                   senders={(wire.DRONE_SYSID, wire.DRONE_COMPID)},
                                   peer_address=None if args.realtime else self.drone_addr)
        # Past anything the killed process may have signed after its last journal record.
        self.signer = signing.enable(self.drone.mav, proc.link_key(PROG, args, self.scn), signing.GUIDANCE_LINK_ID,
                                     start_timestamp=last_stamp + journal.SIGNING_MARGIN if last_stamp else 0)
        self.journal = journal.JournalWriter(args.journal, resumed) if args.journal else None
        if self.fleet is None:
            print(f"{PROG}: warning: no fleet key ({signing.FLEET_ENV_KEY_FILE}, {signing.FLEET_ENV_KEY} or "
                  "link.fleet_key_file): taking unsigned aircraft broadcasts, which anyone can forge",
                  file=sys.stderr, flush=True)
        self.setpoint = None          # the answer to the last tick
        self.answers = lockstep.Answers()   # recent answers by tick, repeated if the drone asks again
        self.repeats = 0
        self.gcs = proc.endpoint(args, "gcs_udp")
        self.bus = Bus(open_client(args.zenoh, "guidance"), run_name)
        self.bus.declare_alive("guidance")   # the drone waits for us as long as this process lives
        self.verdict = threading.Event()
        self.t_verdict: float | None = None
        self.bus.subscribe("events", self._on_event)
        self.hb = wire.heartbeat(M.MAV_TYPE_ONBOARD_CONTROLLER, M.MAV_AUTOPILOT_INVALID)
        self.heartbeat = proc.Every(1.0)
        self.publish = proc.Every(PUBLISH_PERIOD)
        self.t = -1.0                 # sim time of the last tick handled
        self.battery_low = False      # announced since the last tick
        self.fix = None               # (t_fix, r) received since the last tick
        self.targets: list = []       # LANDING_TARGET readings received since the last tick
        self.intake = TargetIntake(self.scn.drone.target_sensor)
        self.n_events = 0
        self.n_history = 0      # aircraft samples already on guidance/history
        self.fit = None
        self.busy = proc.BusyClock()
        self.link = OffboardLink(self.scn.sim.control_rate_hz) if args.realtime else None
        self.target = (wire.DRONE_SYSID, wire.DRONE_COMPID)
        self.outbox: list = []   # for the drone, sent by _flush when the datagram's markers are handled
        self._aircraft_read = False   # the aircraft's socket read for this datagram of the drone's

    def _flush(self) -> None:
        """The answers first, then the ticks' Zenoh samples (held by the bus meanwhile)."""
        self.drone.send_all(self.outbox, self.drone_addr)
        self.outbox = []
        self.bus.release()

    def _on_event(self, _key: str, payload: dict) -> None:
        if payload.get("name") == "verdict" and payload.get("source") == "drone":
            t = payload.get("t")
            self.t_verdict = float(t) if isinstance(t, (int, float)) else None
            self.verdict.set()

    # --- inputs ------------------------------------------------------------------------------------

    def _from_drone(self, msg) -> None:
        kind = msg.get_type()
        try:
            if kind == "SYSTEM_TIME" and self.link is None:
                t = wire.decode_tick(msg)
                again = self.answers.get(msg.time_boot_ms) if t <= self.t else None
                if again is not None:
                    self.repeats += 1   # our answer (or its marker) was lost: the same answer again
                    self.outbox.append(again)
                    return
                if t <= self.t:
                    raise wire.Reject("stale")
                self._tick(t)
            elif kind == "GPS_RAW_INT":
                self.fix = wire.decode_gps(self.frame, msg)
            elif kind == "LANDING_TARGET":
                self.targets.append(wire.decode_landing_target(msg))
            elif kind == "BATTERY_STATUS":
                self.battery_low = self.battery_low or wire.is_battery_low(msg)
        except wire.Reject as r:
            self.drone.reject(r.kind)

    def _from_aircraft(self, msg, t: float) -> None:
        kind = msg.get_type()
        try:
            if kind == "HEARTBEAT":
                wire.expect_sender(msg, wire.AIRCRAFT_SYSID, wire.AIRCRAFT_COMPID)
                self.core.on_aircraft_heartbeat(t)
            elif kind == "GLOBAL_POSITION_INT":
                t_sample, y = wire.decode_aircraft_sample(self.frame, msg)
                self.core.on_aircraft_sample(t, t_sample, y)
        except wire.Reject as r:
            self.aircraft.reject(r.kind)

    # --- the tick ----------------------------------------------------------------------------------

    def _tick(self, t: float) -> None:
        w0 = time.perf_counter()
        self.t = t
        if not self._aircraft_read:
            for msg, _addr in self.aircraft.drain():
                self._from_aircraft(msg, t)
            # In the lockstep the aircraft's broadcasts of a tick are acked before the drone sends the
            # request that starts with that tick, and a request's later ticks bring none: its socket
            # is read once per datagram of markers (a read of an empty socket costs three recvfrom).
            self._aircraft_read = self.link is None
        if self.battery_low:
            self.core.on_battery_low(t)
            self.battery_low = False
        if self.fix is not None:
            self.core.on_gps(*self.fix)
            self.fix = None
        for reading in self.targets:
            try:
                self.core.on_relative_fix(t, self.intake.accept(t, reading, core_nav(self.core)))
            except wire.Reject as r:
                self.drone.reject(r.kind)
        self.targets = []
        u = self.core.tick(t)
        self.setpoint = wire.setpoint(t, u, self.target)
        self.answers.add(wire.time_ms(t), self.setpoint)
        self.outbox.append(self.setpoint)
        if self.journal is not None:
            self.journal.sync(self.core, t, self.signer.timestamp if self.signer else None,
                              self.fleet.heard() if self.fleet else None)
        self._publish(t)
        self.busy.ticks += 1
        self.busy.busy += time.perf_counter() - w0

    def _publish(self, t: float) -> None:
        if self.heartbeat.due(t):
            self.outbox.append(self.hb)
            self.drone.send(self.hb, self.gcs, "gcs")
            counters = {"t": t, "links": {**self.drone.stats(), **self.aircraft.stats()}}
            if self.intake.spec is not None:
                counters["relative_fixes"] = {"accepted": self.intake.accepted, "refused": dict(self.intake.refused)}
            self.bus.put("counters/guidance", counters)
        core = self.core
        for ev in core.events[self.n_events:]:
            self.n_events += 1
            severity = M.MAV_SEVERITY_WARNING if ev.name in ("comms_loss", "estimate_failed", "history_inconsistent") else M.MAV_SEVERITY_INFO
            texts = wire.statustexts(severity, ev.text, self.n_events)
            self.outbox += texts
            self.drone.send_all(texts, self.gcs, "gcs")
            self.bus.put("events/guidance", {"t": ev.t, "source": "guidance", "name": ev.name, "text": ev.text})
        if core.fit is not None and core.fit is not self.fit:
            self.fit = core.fit
            self.bus.put("guidance/estimate", core.estimate_message(t))
        if self.publish.due(t):
            self.bus.put("guidance/nav", core.nav_message(t))
            self.bus.put("guidance/plan", core.plan_message(t))
            if len(core.samples) > self.n_history:
                # the broadcasts as received, for the ground station's plan view (new ones only)
                new = list(itertools.islice(core.samples.items(), self.n_history, None))
                self.n_history = len(core.samples)
                self.bus.put("guidance/history", {"t": t, "samples": [[k / 1000.0, *y[:4].tolist()] for k, y in new]})

    # --- the loop ----------------------------------------------------------------------------------

    def run(self) -> int:
        if self.link is not None:
            return self._run_offboard()
        heard = False
        next_hello = 0.0
        while not self.verdict.is_set():
            if not heard and time.perf_counter() >= next_hello:
                self.drone.send(self.hb, self.drone_addr)
                next_hello = time.perf_counter() + HELLO_PERIOD
            msgs = self.drone.recv(HELLO_PERIOD if not heard else 0.5)
            self.bus.hold()
            self._aircraft_read = False
            for msg, addr in msgs:
                if wire.sender(msg) != (wire.DRONE_SYSID, wire.DRONE_COMPID):
                    self.drone.reject("wrong_sender")
                    continue
                # Heard only from the drone's own address: a keyed sender elsewhere that speaks with
                # the drone's ids must not end the hellos before the drone has learnt where we are.
                heard = heard or self.drone.may_be_peer(addr)
                self._from_drone(msg)
            self._flush()
        if self.t_verdict is not None:
            self.core.on_landed(self.t_verdict)
        return 0

    def _keepalive(self, stop: threading.Event) -> None:
        """Free-running: repeat the last setpoint while a long tick computes (the rendezvous plan takes
        hundreds of ms of wall time), as MAVSDK's offboard plugin streams its last setpoint: the vehicle
        must not take a busy guidance service for a lost one."""
        sock = MavSocket(wire.GUIDANCE_SYSID, wire.GUIDANCE_COMPID, peer="drone")
        if self.signer is not None:
            signing.enable(sock.mav, self.signer.key, KEEPALIVE_LINK_ID)
        try:
            while not stop.wait(KEEPALIVE_PERIOD):
                sp, fresh = self.setpoint, self._fresh
                if sp is not None and KEEPALIVE_PERIOD <= time.perf_counter() - fresh <= KEEPALIVE_FOR:
                    sock.send(sp, self.drone_addr)
                    self.keepalives += 1
        finally:
            sock.close()

    def _run_offboard(self) -> int:
        """No tick markers: discover the vehicle, arm it, stream setpoints, switch it to offboard, and
        run the core at each control tick of the vehicle's time (guidance_service.offboard)."""
        link = self.link
        stop = threading.Event()
        self._fresh, self.keepalives = -math.inf, 0
        threading.Thread(target=self._keepalive, args=(stop,), daemon=True).start()
        try:
            return self._offboard_loop(link)
        finally:
            stop.set()

    def _offboard_loop(self, link) -> int:
        next_hello = 0.0
        while not self.verdict.is_set():
            now = time.perf_counter()
            if now >= next_hello:   # 1 Hz of wall time until a tick gives us the vehicle's time
                self.drone.send(self.hb, self.drone_addr)
                next_hello = now + 1.0
            self.drone.send_all(link.requests(now), self.drone_addr)
            for msg, _addr in self.drone.recv(0.05):
                t = link.on_message(msg)
                if link.vehicle is None or wire.sender(msg) != link.vehicle:
                    continue
                self.target = link.vehicle
                self._from_drone(msg)
                if t is not None and t > self.t:
                    self._tick(t)
                    self._fresh = time.perf_counter()
                    link.sent_setpoint(t)
                    next_hello = math.inf   # heartbeats now go at 1 Hz of the vehicle's time (_publish)
                self._flush()   # an autopilot's own time: each tick's setpoint at once
        if self.t_verdict is not None:
            self.core.on_landed(self.t_verdict)
        return 0

    def stats(self) -> dict:
        c = self.core
        return {"t": self.t, "links": {**self.drone.stats(), **self.aircraft.stats()},
                "t_comms_loss_detected": c.t_comms_lost, "t_battery_low": c.t_battery_low,
                "predicted_miss_sigma": c.predicted_sigma,
                "estimate": c.fit.as_dict() if c.fit is not None else None,
                "history_check": c.history_check.as_dict() if c.history_check is not None else None,
                "rejected_samples": c.rejected_samples, "setpoint_repeats": self.repeats,
                "relative_fixes": {"accepted": self.intake.accepted, "refused": dict(self.intake.refused)},
                "keepalive_setpoints": getattr(self, "keepalives", 0),
                "signed": self.signer is not None, "fleet_signed": self.fleet is not None, **self.busy.as_dict()}

    def close(self) -> None:
        self.aircraft.count_queued()
        self.drone.count_queued()
        self.bus.put("stats/guidance", self.stats())
        if self.journal is not None:
            self.journal.close()
        self.bus.close()
        self.aircraft.close()
        self.drone.close()


def run(args) -> int:
    service = Service(args)
    try:
        return service.run()
    finally:
        service.close()


if __name__ == "__main__":
    sys.exit(main())
