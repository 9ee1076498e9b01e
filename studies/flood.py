"""A flood at the processes' UDP ports during `roost up`, against the same run without it.

One sender process, as fast as it can (no pacing), sends garbage, unsigned frames and frames signed
with a wrong key, each with the sender ids the port expects, round robin to the drone's port and
the guidance service's two ports (``--all``: the aircraft's too). It starts once the guidance
service has journaled its first aircraft sample (the links are up) and stops ``--stop-before``
sim seconds before the clean run's touchdown, so every datagram it sent has reached a port before
the processes count what is still queued and stop. Printed: the clean and the flooded verdict
(identical?), setpoints flown per tick, the real-time factors and their ratio, datagrams sent
against those the processes counted (read and refused by kind, plus the kernel's drops at a full
queue, which the processes read as ``overflow``).

    .venv/bin/python studies/flood.py [--scenario scenarios/scenario1.yaml] [--all] [--total N]
"""

from __future__ import annotations

import argparse
import json
import os
import socket
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT))

from roost import signing, udp, wire
from guidance_service.journal import JOURNAL_NAME
from tests.reliability_support import journal_samples, last_state, process_ports
from tests.sitl_support import RoostUp, free_env
from tests.support import PROCESSES, start_process

M = wire.mavlink
WRONG = bytes.fromhex("a5" * 32)


def _frames(sysid: int, compid: int, msgs) -> list[bytes]:
    plain = wire.new_mav(sysid, compid)
    wrong = wire.new_mav(sysid, compid)
    signing.enable(wrong, WRONG, 0)
    out = []
    for m in msgs:
        for mav in (plain, wrong):
            out.append(m.pack(mav))
            mav.seq = (mav.seq + 1) % 256
    return out


def pools(seed: int = 16) -> dict[str, list[bytes]]:
    g = np.random.default_rng(seed)
    garbage = [g.bytes(int(n)) for n in g.integers(1, 120, 16)] + [b"\xfd" + g.bytes(int(n)) for n in g.integers(8, 60, 8)]
    gpi = M.MAVLink_global_position_int_message(1000, 422936000, -837166000, 350000, 100000, 0, 0, 0, 9000)
    return {
        "drone": garbage + _frames(wire.GUIDANCE_SYSID, wire.GUIDANCE_COMPID,
                                   [wire.setpoint(1.0, [8.0, -8.0, 8.0]), wire.heartbeat(M.MAV_TYPE_ONBOARD_CONTROLLER, 8)]),
        "aircraft_port": garbage + _frames(wire.AIRCRAFT_SYSID, wire.AIRCRAFT_COMPID,
                                           [gpi, wire.heartbeat(M.MAV_TYPE_FIXED_WING, 0)]),
        "drone_link": garbage + _frames(wire.DRONE_SYSID, wire.DRONE_COMPID, [wire.tick_marker(1.0)]),
        "aircraft": garbage + _frames(9, 9, [wire.heartbeat(M.MAV_TYPE_GCS, 8)]),
    }


def flood(targets, total: int, go, stop, sent) -> None:
    """As fast as one process can: round robin over (addr, pool) until ``stop`` or ``total`` sent."""
    s = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    go.wait()
    n, k, errors = 0, 0, 0
    plan = [(addr, pool[i % len(pool)]) for i in range(64) for addr, pool in targets]
    while not stop.is_set() and n < total:
        for addr, data in plan:
            try:
                s.sendto(data, addr)
                n += 1
            except OSError:
                errors += 1
        k += 1
        if k % 16 == 0:
            sent.value = n
    sent.value = n


def one_run(scenario: str, flood_args: dict | None, stop_at: float | None) -> tuple[dict, int, float, dict]:
    env = free_env()
    go, stop, sent = PROCESSES.Event(), PROCESSES.Event(), PROCESSES.Value("q", 0)
    ports: dict[str, list[int]] = {}
    t_start = None
    with tempfile.TemporaryDirectory() as d:
        with RoostUp(Path(d), scenario, env=env) as up:
            proc = None
            if flood_args is not None:
                # The flood starts once the history is being journaled: the run is in its lockstep.
                ports = process_ports(up.run, lambda: up.proc.poll() is None, 60.0, poll=0.01,
                                      ready=lambda: (up.run_dir / JOURNAL_NAME).exists()
                                      and bool(journal_samples(up.run_dir)))
                aircraft_port = udp.parse_endpoint(env["ROOST_GUIDANCE_UDP"])[1]
                p = pools()
                targets = [(("127.0.0.1", q), p["drone"]) for q in ports["drone"]]
                targets += [(("127.0.0.1", q), p["aircraft_port"] if q == aircraft_port else p["drone_link"])
                            for q in ports["guidance"]]
                if flood_args["all"]:
                    targets += [(("127.0.0.1", q), p["aircraft"]) for q in ports["aircraft"]]
                proc = start_process(flood, targets, flood_args["total"], go, stop, sent)
                go.set()
                t_start = time.perf_counter()
                while up.proc.poll() is None and proc.is_alive():
                    st = last_state(up.run_dir)
                    if stop_at is not None and st is not None and st["t"] >= stop_at:
                        break
                    time.sleep(0.01)
                stop.set()
                proc.join(10)
            up.wait(timeout=1800)
            s = up.summary if up.summary_path.exists() else {}
    return s, int(sent.value), (time.perf_counter() - t_start) if t_start else 0.0, ports


def counted(s: dict) -> dict:
    out = {}
    for proc, links in (s.get("links") or {}).items():
        for peer, c in links.items():
            for kind, n in c.get("rejected", {}).items():
                if kind in ("stale", "send_error"):   # the lockstep's own, not the flood's
                    continue
                out[f"{proc}.{peer}.{kind}"] = n
    return out


def main() -> int:
    ap = argparse.ArgumentParser()
    ap.add_argument("--scenario", default=str(ROOT / "scenarios" / "scenario1.yaml"))
    ap.add_argument("--all", action="store_true", help="flood the aircraft's port too")
    ap.add_argument("--total", type=int, default=10 ** 9, help="stop after this many datagrams")
    ap.add_argument("--stop-before", type=float, default=3.0, help="sim s before the clean touchdown")
    args = ap.parse_args()
    load = os.getloadavg()
    clean, _, _, _ = one_run(args.scenario, None, None)
    stop_at = clean["touchdown_time"] - args.stop_before
    hit, sent, flood_wall, ports = one_run(args.scenario, {"all": args.all, "total": args.total}, stop_at)
    c = counted(hit)
    same = all(hit.get(k) == clean.get(k) for k in ("outcome", "touchdown_time", "miss_distance",
                                                   "touchdown_relative_speed", "t_comms_loss_detected"))
    print(f"load average {load[0]:.1f} {load[1]:.1f} {load[2]:.1f} (2 cores, shared)")
    for name, s in (("clean", clean), ("flooded", hit)):
        print(f"  {name:<8} {s.get('outcome')}: touchdown {s.get('touchdown_time')}, miss {s.get('miss_distance')}, "
              f"setpoints {s.get('setpoints_accepted')} of {s['processes']['drone']['ticks']} ticks, "
              f"real-time factor {s.get('realtime_factor'):.2f}")
    print(f"  verdict identical to the clean run: {same}")
    print(f"  real-time factor flooded / clean: {hit['realtime_factor'] / clean['realtime_factor']:.3f}")
    print(f"  flood: {sent} datagrams in {flood_wall:.1f} s wall ({sent / max(flood_wall, 1e-9):.0f}/s) to ports {ports}")
    print(f"  counted by the processes: {sum(c.values())} ({json.dumps(c)})")
    print(f"  sent - counted: {sent - sum(c.values())}")
    return 0 if same else 1


if __name__ == "__main__":
    sys.exit(main())
