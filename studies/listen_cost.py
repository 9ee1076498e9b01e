"""What an in-kernel filter on a listening socket could save at most: the CPU time a GuardedSocket
spends reading and refusing a flood's datagrams (recvfrom + roost.intake.precheck) per datagram, and
that at the listening socket's budget (roost.intake.RATE datagrams per wall second) as a share of one
core. A classic BPF filter (SO_ATTACH_FILTER) would drop them in the kernel instead; the kernel's own
receive work per datagram, and the flooders' CPU, it cannot save (docs/security.md, "Floods").

    .venv/bin/python studies/listen_cost.py
"""

from __future__ import annotations

import secrets
import socket
import sys
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent.parent))

from roost import intake, signing, udp, wire
from tests.flooders import flood_pool

QUEUED, REPEATS = 20_000, 5


def main() -> int:
    port = udp.free_port()
    rx = intake.GuardedSocket(wire.DRONE_SYSID, wire.DRONE_COMPID, peer="guidance", bind=("127.0.0.1", port),
                              learn_from={(wire.GUIDANCE_SYSID, wire.GUIDANCE_COMPID)},
                              peer_address=("127.0.0.1", udp.free_port()), connect_now=True, rate=1e9, burst=1e9)
    signing.enable(rx.mav, secrets.token_bytes(32), signing.DRONE_LINK_ID)
    pool = flood_pool()
    tx = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    per = []

    def refused() -> int:
        return sum(v for k, v in rx.stats().get("guidance", {}).get("rejected", {}).items() if k != "overflow")

    for _ in range(REPEATS):
        for k in range(QUEUED):
            tx.sendto(pool[k % len(pool)], ("127.0.0.1", port))
        time.sleep(0.2)
        before = refused()
        t0 = time.process_time()
        rx.drain()
        per.append((time.process_time() - t0) / max(1, refused() - before))
    best = min(per)
    print(f"CPU time to read and refuse one flood datagram: {best * 1e6:.2f} us (best of {REPEATS} drains of a "
          f"queue of up to {QUEUED}); at the budget of {intake.RATE:.0f}/s that is {best * intake.RATE * 100:.1f} % "
          f"of a core; refused {rx.stats()['guidance']['rejected']}")
    tx.close()
    rx.close()
    return 0


if __name__ == "__main__":
    sys.exit(main())
