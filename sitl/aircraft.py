"""`roost-aircraft`: the aircraft simulator process (docs/protocol.md). A shell around sitl.aircraft_sim.

On each `clock` tick (in Zenoh's callback thread, which has it already) it puts on the wire every
broadcast that is due (AircraftSim.due), to the guidance service and to the ground-station port,
then publishes `aircraft/ack` so the drone SITL, which waits for that ack only at ticks where it
knows something is due, can go on in lockstep.

What goes on the wire, from sysid 2 / compid 1:
- HEARTBEAT at 1 Hz of sim time, MAV_TYPE_FIXED_WING, until t_comms_loss;
- at each history sample time, GLOBAL_POSITION_INT whose lat/lon/alt and hdg carry the noisy
  (x, y, z, ψ) and whose time_boot_ms is the sample time, and ATTITUDE with yaw = the noisy ψ.
  The velocity fields carry the noisy ground velocity when the scenario gives its noise
  (history.noise_std.vx, vy, vz), else 0: broadcasting the aircraft's true speed would hand the
  estimator a parameter it must estimate. Roll and pitch are the aircraft's own (0 for the level
  kinematic loiters; a JSBSim aircraft's bank and pitch, which the estimator does not use).
With a fleet key (roost.signing) every broadcast is signed, on the aircraft's own link id, so the
guidance service can refuse forged history; without one they go out unsigned (and say so on stderr).
After t_comms_loss it is silent on MAVLink and keeps publishing `truth/aircraft` (10 Hz of sim time).
A repeated clock tick (the drone retries when an ack is late) is acked again and sends nothing new.
"""

from __future__ import annotations

import math
import sys
import threading
import time

from roost import proc, signing, wire
from roost.bus import COUNTERS_PERIOD, Bus, open_client
from roost.frames import local_frame
from roost.intake import GuardedSocket
from sitl.aircraft_sim import AircraftSim, Heartbeat

PROG = "roost-aircraft"
TRUTH_PERIOD = 0.1   # s of sim time between truth/aircraft samples
FINAL_CLOCK_WAIT = 2.0   # s of wall time, at most, for the clocks put before the verdict


def build_parser():
    return proc.parser(PROG, "the aircraft simulator: flies the circle, broadcasts until comms loss")


def main(argv: list[str] | None = None) -> int:
    return proc.main(PROG, build_parser, run, argv)


def _clock(payload: dict) -> tuple[int, float] | None:
    tick, t = payload.get("tick"), payload.get("t")
    if isinstance(tick, int) and isinstance(t, (int, float)) and math.isfinite(t):
        return tick, float(t)
    return None


def run(args) -> int:
    scn, seed, run_name = proc.load_scenario(args)
    frame = local_frame(scn.origin)
    sim = AircraftSim(scn, seed)
    guidance, gcs = proc.endpoint(args, "guidance_udp"), proc.endpoint(args, "gcs_udp")
    sock = GuardedSocket(wire.AIRCRAFT_SYSID, wire.AIRCRAFT_COMPID, peer="guidance", expect_nothing=True,
                         bind=proc.source(args, "aircraft_src"))
    signer = signing.enable(sock.mav, signing.fleet_key_from(None, scn.link.fleet_key_file), signing.AIRCRAFT_LINK_ID)
    if signer is None:
        print(f"{PROG}: warning: no fleet key ({signing.FLEET_ENV_KEY_FILE}, {signing.FLEET_ENV_KEY} or "
              "link.fleet_key_file): broadcasting unsigned, anyone can forge the history", file=sys.stderr, flush=True)
    bus = Bus(open_client(args.zenoh, "aircraft"), run_name)
    bus.declare_alive("aircraft")   # the drone waits for our acks as long as this process lives
    hb = wire.heartbeat(wire.mavlink.MAV_TYPE_FIXED_WING, wire.mavlink.MAV_AUTOPILOT_GENERIC)
    truth_every = proc.Every(TRUTH_PERIOD)
    counters_every = proc.Every(COUNTERS_PERIOD)
    busy = proc.BusyClock()
    lock = threading.Lock()
    state = {"tick": -1, "t": 0.0, "open": True}

    def on_clock(tick: int, t: float) -> None:
        w0 = time.perf_counter()
        if tick <= state["tick"]:
            bus.put("aircraft/ack", {"t": t, "tick": tick})
            return
        state["tick"], state["t"] = tick, t
        due = sim.due(t)
        if due and signer is not None:
            signer.catch_up()
        for m in due:
            msgs = [hb] if isinstance(m, Heartbeat) else [
                wire.global_position(frame, m.t, m.y[:3], m.y[4:7] if m.y.size >= 7 else (0.0, 0.0, 0.0),
                                     psi=float(m.y[3])),
                wire.attitude(m.t, float(m.y[3]), *map(float, sim.path.attitude([m.t])[0, :2]))]
            sock.broadcast(msgs, ((guidance, "guidance"), (gcs, "gcs")))
        if due:
            bus.put("aircraft/ack", {"t": t, "tick": tick})
        # Nobody should talk to us: whatever arrives on our socket is counted (and ignored).
        for _msg, _addr in sock.drain():
            sock.reject("unexpected")
        if truth_every.due(t):
            pos, vel, psi = sim.truth(t)
            bus.put("truth/aircraft", {"t": t, "position": pos, "velocity": vel, "psi": psi})
        if counters_every.due(t):
            bus.put("counters/aircraft", {"t": t, "links": sock.stats()})
        busy.ticks += 1
        busy.busy += time.perf_counter() - w0

    def on_sample(_key: str, payload: dict) -> None:
        # In Zenoh's own thread, which is awake already: handing each clock to the main thread would
        # add a thread's wake-up to every ack the drone waits for.
        tick_t = _clock(payload)
        with lock:
            if tick_t is not None and state["open"]:
                on_clock(*tick_t)

    stop = threading.Event()
    last = {"tick": -1}   # the drone's last clock before its verdict

    def on_event(_key: str, payload: dict) -> None:
        if payload.get("name") == "verdict":
            tick = payload.get("clock_tick")
            last["tick"] = tick if isinstance(tick, int) else -1
            stop.set()

    bus.subscribe("clock", on_sample)
    bus.subscribe("events", on_event)
    try:
        while not stop.wait(0.2):   # a short wait: signals are handled between two
            pass
        # The clocks put before the verdict may come after it (another subscription): handled first,
        # so that the truth goes to the end of the flight.
        deadline = time.perf_counter() + FINAL_CLOCK_WAIT
        while state["tick"] < last["tick"] and time.perf_counter() < deadline:
            time.sleep(0.005)
    finally:
        with lock:
            state["open"] = False
            sock.count_queued()
            bus.put("stats/aircraft", {"t": state["t"], "links": sock.stats(), **busy.as_dict()})
        bus.close()
        sock.close()
    return 0


if __name__ == "__main__":
    sys.exit(main())
