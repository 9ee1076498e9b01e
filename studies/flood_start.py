"""Floods that start before `roost up` (or during it), from one sender process or two, each run against
a clean run of the same scenario and seed just before it.

Each flooder is a process of its own running a plain sendto loop (tests/flooders.py: random 60-byte
datagrams and unsigned SET_POSITION_TARGET_LOCAL_NED as 1/191) at the drone's port and the guidance
service's aircraft port, given explicitly so that the flood can start before the launcher does
(``--start before``) or once the run directory appears (``--start during``). Printed per run: the
verdict (bit for bit the clean run's?), the aircraft's broadcasts heard of those sent, the refusals
by kind at both ports (``overflow``: the kernel's drops at the listening socket's full queue, the
flood's; ``overflow_peer``: its drops at the connected peer sockets, the only place a genuine
datagram could be lost, summed over every link of every process), setpoints flown per tick, the
real-time factor against that of the clean run just before it, which must be at least a third of
it, the CPU time per tick of the drone and the guidance service (their own work, apart from the
CPU they got), and the drone's timeouts (its guidance_timeout and aircraft_timeout events: it gave
up waiting for a peer, which it does only once the peer's process is gone, or after
--stall-timeout of wall time; sitl/drone.py).

    .venv/bin/python studies/flood_start.py [--scenario scenarios/scenario1.yaml] [--flooders 1|2]
                                            [--runs 5] [--start before|during]
"""

from __future__ import annotations

import argparse
import json
import multiprocessing as mp
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT))

from gcs import recorder
from roost import udp
from tests.flooders import flood, wait_until
from tests.sitl_support import RoostUp, free_env


def one_run(scenario: str, flooders: int, start: str | None, tmp: Path) -> tuple[dict, int]:
    env = free_env()
    targets = [udp.parse_endpoint(env["ROOST_DRONE_UDP"]), udp.parse_endpoint(env["ROOST_GUIDANCE_UDP"])]
    ctx = mp.get_context("fork")
    stop = ctx.Event()
    counts = [ctx.Value("l", 0, lock=False) for _ in range(flooders if start else 0)]
    procs = [ctx.Process(target=flood, args=(targets, stop, c, 3 + i), daemon=True) for i, c in enumerate(counts)]
    if start == "before":
        for p in procs:
            p.start()
        time.sleep(0.5)
    try:
        with RoostUp(tmp, scenario, env=env) as up:
            if start == "during":
                wait_until(lambda: (up.run_dir / "guidance.log").exists(), 60.0)
                for p in procs:
                    p.start()
            rc, out, err = up.wait(timeout=900)
            s = up.summary
            # the drone giving up on a peer: with every peer alive, a wait beyond --stall-timeout
            events = recorder.read(up.run_dir / recorder.TELEMETRY)["events"]
            s["drone_timeouts"] = sum(e.get("name") in ("guidance_timeout", "aircraft_timeout") for e in events)
    finally:
        stop.set()
        for p in procs:
            p.join(10)
    return s, sum(c.value for c in counts)


def describe(s: dict) -> dict:
    return {"outcome": s["outcome"], "touchdown_time": s["touchdown_time"], "miss_distance": s["miss_distance"],
            "aircraft_sent": s["links"]["aircraft"]["guidance"]["sent"],
            "aircraft_heard": s["links"]["guidance"]["aircraft"]["received"],
            "setpoints": s["setpoints_accepted"], "ticks": s["processes"]["drone"]["ticks"],
            "cpu_us_per_tick": {p: round(s["processes"][p]["cpu_us_per_tick"]) for p in ("drone", "guidance")},
            "rtf": s["realtime_factor"], "drone_timeouts": s["drone_timeouts"], "overflow_peer": sum(
                link.get("rejected", {}).get("overflow_peer", 0) for links in s["links"].values() for link in links.values())}


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--scenario", default=str(ROOT / "scenarios" / "scenario1.yaml"))
    ap.add_argument("--flooders", type=int, default=1)
    ap.add_argument("--runs", type=int, default=5)
    ap.add_argument("--start", choices=("before", "during"), default="before")
    args = ap.parse_args()
    with tempfile.TemporaryDirectory() as tmp:
        first = None
        same = 0
        for k in range(args.runs):
            # A clean run just before each flooded one: on a shared machine the CPU a run gets changes
            # several-fold within minutes, so each flooded run is compared with its own neighbour.
            clean, _ = one_run(args.scenario, 0, None, Path(tmp) / f"clean{k}")
            c = describe(clean)
            first = first or c
            s, sent = one_run(args.scenario, args.flooders, args.start, Path(tmp) / f"run{k}")
            d = describe(s)
            identical = all(d[key] == first[key] == c[key] for key in ("outcome", "touchdown_time", "miss_distance"))
            same += (identical and d["aircraft_heard"] == d["aircraft_sent"] and d["setpoints"] == d["ticks"]
                     and d["overflow_peer"] == 0 and d["drone_timeouts"] == 0 and d["rtf"] >= c["rtf"] / 3)
            rejected = {p: s["links"][p][peer]["rejected"] for p, peer in (("drone", "guidance"), ("guidance", "aircraft"))}
            print(f"clean {k + 1}:", json.dumps(c), flush=True)
            print(f"run {k + 1}: {args.flooders} flooder(s) from {args.start}, {sent} datagrams sent; identical "
                  f"{identical}; heard {d['aircraft_heard']} of {d['aircraft_sent']} broadcasts; setpoints "
                  f"{d['setpoints']} for {d['ticks']} ticks; real-time factor {d['rtf']:.2f} against {c['rtf']:.2f} "
                  f"clean just before ({d['rtf'] / c['rtf']:.2f}); CPU µs per tick {d['cpu_us_per_tick']} against "
                  f"{c['cpu_us_per_tick']}; genuine datagrams dropped (overflow_peer) {d['overflow_peer']}; "
                  f"drone timeouts (guidance_timeout, aircraft_timeout) {d['drone_timeouts']}; "
                  f"refused {json.dumps(rejected)}", flush=True)
        print(f"{same} of {args.runs} runs the clean run's verdict bit for bit, every broadcast heard, a setpoint "
              f"for every tick, no genuine datagram dropped, no drone timeout, a real-time factor at least 1/3 of "
              f"the clean run's just before", flush=True)
    return 0 if same == args.runs else 1


if __name__ == "__main__":
    sys.exit(main())
