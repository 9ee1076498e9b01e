"""Flooders for the flood tests and studies/flood_start.py: a plain sendto loop in a process of its own."""

from __future__ import annotations

import socket
import time

import numpy as np

from roost import wire


def flood_pool(seed: int = 3) -> list[bytes]:
    """Random 60-byte datagrams and unsigned SET_POSITION_TARGET_LOCAL_NED as the guidance service (1/191)."""
    g = np.random.default_rng(seed)
    mav = wire.new_mav(wire.GUIDANCE_SYSID, wire.GUIDANCE_COMPID)
    out = []
    for k in range(64):
        out.append(g.bytes(60))
        out.append(wire.setpoint(k / 50.0, [8.0, -8.0, 8.0]).pack(mav))
        mav.seq = (mav.seq + 1) % 256
    return out


def flood(targets: list[tuple[str, int]], stop, sent, seed: int = 3) -> None:
    """Send the pool round robin to ``targets`` as fast as sendto goes, until ``stop`` is set; ``sent``
    (a shared value) counts the datagrams the kernel took."""
    pool = flood_pool(seed)
    sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    k, n = 0, 0
    while not stop.is_set():
        for addr in targets:
            try:
                sock.sendto(pool[k % len(pool)], addr)
                n += 1
            except OSError:   # nobody listening yet (ICMP refused): keep going
                pass
        k += 1
        if k % 256 == 0:
            sent.value = n
    sent.value = n
    sock.close()


def wait_until(cond, timeout: float) -> bool:
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        if cond():
            return True
        time.sleep(0.02)
    return False
