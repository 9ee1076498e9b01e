"""CPU per Zenoh sample: a publisher and a subscriber session through a router, as `roost up` runs them.

One process holds the three (an embedded router and two client sessions on loopback, roost.bus), so
its CPU clock (every thread: Zenoh's own and the subscriber's callback) counts the whole path of a
sample once: encoded and put, routed, received, decoded. The samples are spread out in time, as a
run's are (``--gap`` wall s between puts), so each one wakes the threads it passes through, as in a
run at --speedup max. The payload is truth/drone's. ``--subscribers N`` adds subscribers (a run's
`clock` reaches the aircraft and the recorder, most keys only the recorder). Each round runs twice,
interleaved: every put a Zenoh sample of its own (a batch window of 0), and with roost.bus's
BATCH_WINDOW, the samples of up to that much wall time in one; the CPU is per put either way.

    .venv/bin/python bench/bench_bus.py [--samples 5000] [--gap 0.0005] [--subscribers 1] [--rounds 3]
"""

from __future__ import annotations

import argparse
import os
import resource
import socket
import threading
import time

from roost import bus
from roost.bus import Bus, open_client, open_router
from roost.udp import free_port

PAYLOAD = {"t": 12.34, "position": [1.0, 2.0, -110.0], "velocity": [0.1, -0.2, 0.3], "u": [0.5, 0.25, 9.8],
           "failsafe": False, "battery": 87.5, "mode": "OFFBOARD"}


def cpu() -> float:
    r = resource.getrusage(resource.RUSAGE_SELF)
    return r.ru_utime + r.ru_stime


def one_round(endpoint: str, samples: int, gap: float, subscribers: int) -> tuple[float, int]:
    """(CPU s per sample, samples received by the last subscriber)."""
    pub = Bus(open_client(endpoint, "drone"), "bench")
    subs = [Bus(open_client(endpoint, "observer"), "bench") for _ in range(subscribers)]
    got = [0] * subscribers
    done = threading.Event()

    def on(i):
        def _on(_key, _payload):
            got[i] += 1
            if i == subscribers - 1 and got[i] == samples:
                done.set()
        return _on

    for i, s in enumerate(subs):
        s.subscribe("truth/drone", on(i))
    pub.put("truth/drone", PAYLOAD)   # the publisher declared and the route set up before the clock starts
    time.sleep(0.5)
    got[:] = [0] * subscribers
    c0 = cpu()
    for _ in range(samples):
        pub.put("truth/drone", PAYLOAD)
        time.sleep(gap)
    pub.flush()   # the last batch
    done.wait(30.0)
    used = cpu() - c0
    for b in (pub, *subs):
        b.close(linger=0.0)
    return used / samples, got[-1]


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--samples", type=int, default=5000)
    ap.add_argument("--gap", type=float, default=0.0005, help="wall s between puts")
    ap.add_argument("--subscribers", type=int, default=1)
    ap.add_argument("--rounds", type=int, default=3)
    args = ap.parse_args()
    endpoint = f"tcp/127.0.0.1:{free_port(kind=socket.SOCK_STREAM)}"
    router = open_router(endpoint)
    time.sleep(0.3)
    # The gaps' own cost (time.sleep's wake-ups), measured alone, is taken off.
    c0 = cpu()
    for _ in range(args.samples):
        time.sleep(args.gap)
    idle = (cpu() - c0) / args.samples
    print(f"load average {os.getloadavg()[0]:.2f} on {os.cpu_count()} cores; {args.samples} samples, "
          f"{args.gap * 1e6:.0f} µs apart, {args.subscribers} subscriber(s); the gaps alone {idle * 1e6:.1f} µs each")
    windows = (0.0, bus.BATCH_WINDOW)
    per: dict[float, list[float]] = {w: [] for w in windows}
    for i in range(args.rounds):
        for window in windows:
            bus.BATCH_WINDOW = window
            s, got = one_round(endpoint, args.samples, args.gap, args.subscribers)
            per[window].append(s - idle)
            print(f"round {i + 1}, batch window {1e3 * window:g} ms: {got} of {args.samples} received, "
                  f"{1e6 * (s - idle):.0f} µs of CPU per put (publisher, router, subscribers)")
    for window in windows:
        print(f"batch window {1e3 * window:g} ms: best {1e6 * min(per[window]):.0f}, worst "
              f"{1e6 * max(per[window]):.0f} µs of CPU per put")
    router.close()


if __name__ == "__main__":
    main()
