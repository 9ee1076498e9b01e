"""Cost per frame of the per-tick MAVLink messages: pymavlink against roost.mavcodec, pack and parse,
signed and unsigned, interleaved in the same process (A, B, A, B ...; the best of the rounds), timed
by the thread's CPU clock, so a loaded machine's descheduling is not in it. Parse is wire.parse_datagram of a one-frame
datagram, pymavlink's path forced for A; the signed parse verifies with roost.signing's check.

    .venv/bin/python bench/bench_codec.py [--rounds 7] [--number 2000]
"""

from __future__ import annotations

import argparse
import os
import time
import timeit
from contextlib import nullcontext
from unittest import mock

from roost import mavcodec, signing, wire

M = wire.mavlink
KEY = bytes(range(32))


def _mav(sysid: int, compid: int, signed: bool, link_id: int = signing.GUIDANCE_LINK_ID):
    mav = wire.new_mav(sysid, compid)
    if signed:
        signing.enable(mav, KEY, link_id)
    return mav


def samples() -> dict[str, object]:
    """One message of each type as the processes send it (roost.wire's builders where there is one)."""
    lay = {name: mavcodec.LAYOUTS[getattr(M, "MAVLINK_MSG_ID_" + name)] for name in mavcodec.FAST_MESSAGES}
    out = {"SET_POSITION_TARGET_LOCAL_NED": wire.setpoint(12.34, [0.5, -1.25, 0.75]),
           "SYSTEM_TIME": wire.tick_marker(12.34),
           "BATTERY_STATUS": wire.battery_status(71.0, False),
           "HEARTBEAT": wire.heartbeat(M.MAV_TYPE_QUADROTOR, M.MAV_AUTOPILOT_GENERIC)}
    for name, layout in lay.items():   # the others with every field non-zero, as a moving vehicle's are
        if name not in out:
            out[name] = layout.cls(*[7 if n == 1 else [7] * n for _, n in layout.args])
    return out


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--rounds", type=int, default=7)
    ap.add_argument("--number", type=int, default=2000)
    args = ap.parse_args()
    print(f"load average {os.getloadavg()[0]:.2f} on {os.cpu_count()} cores; CPU µs per frame, best of {args.rounds} "
          f"interleaved rounds of {args.number}")
    print(f"{'message':<31}{'':>9}{'pack: pymavlink':>17}{'mavcodec':>10}{'ratio':>7}"
          f"{'parse: pymavlink':>18}{'mavcodec':>10}{'ratio':>7}")
    slow = mock.patch.object(mavcodec, "parse", lambda _mav, _data: None)
    for name, msg in samples().items():
        for signed in (False, True):
            a, b = _mav(1, 191, signed), _mav(1, 191, signed)
            frame = mavcodec.pack(msg, b)
            rx_a, rx_b = _mav(1, 1, signed, signing.DRONE_LINK_ID), _mav(1, 1, signed, signing.DRONE_LINK_ID)
            # The replay check would refuse the same frame twice: forget the stream before each parse.
            def parse_a():
                rx_a.signing.stream_timestamps.clear()
                wire.parse_datagram(rx_a, frame)

            def parse_b():
                rx_b.signing.stream_timestamps.clear()
                wire.parse_datagram(rx_b, frame)

            fns = (lambda: msg.pack(a), lambda: mavcodec.pack(msg, b), parse_a, parse_b)
            t = [float("inf")] * 4
            for _ in range(args.rounds):
                for i, f in enumerate(fns):
                    with slow if f is parse_a else nullcontext():   # A parses through pymavlink
                        t[i] = min(t[i], timeit.timeit(f, number=args.number, timer=time.thread_time) / args.number * 1e6)
            print(f"{name:<31}{'signed' if signed else 'unsigned':>9}{t[0]:17.1f}{t[1]:10.1f}{t[0] / t[1]:7.2f}"
                  f"{t[2]:18.1f}{t[3]:10.1f}{t[2] / t[3]:7.2f}")


if __name__ == "__main__":
    main()
