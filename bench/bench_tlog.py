"""What flight logging costs a process: roost.tlog per packet against the loopback sendto it rides on.

Every packet a process sends is also written to its .tlog (unbuffered, one write(2) per record, so
that a killed process loses nothing). This prints the cost per packet of that write, and of the
datagram path of MavSocket.send_all with three packets per datagram, against a loopback UDP sendto
of the same bytes measured in the same run (best of several repeats, to shrug off a loaded machine).

    .venv/bin/python bench/bench_tlog.py
"""

from __future__ import annotations

import socket
import tempfile
import time
from pathlib import Path

from roost import tlog, wire
from roost.frames import local_frame
from roost.scenario import load

ROOT = Path(__file__).resolve().parent.parent
PACKETS = 20000
REPEATS = 5


def _packets() -> list[bytes]:
    scn = load(ROOT / "scenarios" / "scenario1.yaml")
    frame = local_frame(scn.origin)
    mav = wire.new_mav(wire.DRONE_SYSID, wire.DRONE_COMPID)
    out = []
    for k in range(PACKETS):
        t = 0.02 * k
        out.append(wire.global_position(frame, t, [13.0 + t, 12.0, 112.0], [1.0, 0.0, 0.0], 0.1).pack(mav))
    return out


def _best(fn) -> float:
    best = float("inf")
    for _ in range(REPEATS):
        t0 = time.perf_counter()
        fn()
        best = min(best, time.perf_counter() - t0)
    return best / PACKETS


def main() -> None:
    packets = _packets()
    rx = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    rx.bind(("127.0.0.1", 0))
    rx.setblocking(False)
    tx = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    addr = rx.getsockname()

    def send() -> None:
        for p in packets:
            tx.sendto(p, addr)
            try:
                rx.recv(65535)      # keep the receive buffer from filling (drops would make sendto cheaper)
            except BlockingIOError:
                pass

    with tempfile.TemporaryDirectory() as d:
        writer = tlog.TlogWriter(Path(d) / "bench.tlog")

        def log() -> None:
            for p in packets:
                writer.write(p)

        triples = [b"".join(packets[i:i + 3]) for i in range(0, PACKETS, 3)]

        def log_frames() -> None:
            for d3 in triples:
                writer.write_frames(d3)

        base = _best(send)
        per_packet = _best(log)
        per_frame = _best(log_frames)
        writer.close()
    rx.close()
    tx.close()
    print(f"loopback sendto + recv (baseline)   {1e6 * base:7.2f} µs/packet")
    print(f"tlog write, one packet per record   {1e6 * per_packet:7.2f} µs/packet   ratio {per_packet / base:5.2f}")
    print(f"tlog write_frames, 3 per datagram   {1e6 * per_frame:7.2f} µs/packet   ratio {per_frame / base:5.2f}")


if __name__ == "__main__":
    main()
