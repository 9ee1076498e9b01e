"""Under attack: forged setpoints from another process, and a flood of hostile datagrams at every UDP
port of every process, during `roost up` runs. Nothing crashes, everything is counted, and the
landing is the one the in-process closed loop flies."""

from __future__ import annotations

import multiprocessing as mp
import os
import socket
import time
from pathlib import Path

import numpy as np
import pytest

from roost import closedloop, scenario, signing, tlog, udp, wire
from tests.reliability_support import pid_of, udp_ports
from tests.sitl_support import SITL_SCENARIOS, RoostUp, free_env

M = wire.mavlink
SHORT = SITL_SCENARIOS / "sitl_short.yaml"
KEY = bytes.fromhex("5a" * 32)          # this test's run key, handed to roost up by the environment
WRONG = bytes.fromhex("a5" * 32)
pytestmark = pytest.mark.timeout(180)


def _pack(mav, msg) -> bytes:
    data = msg.pack(mav)
    mav.seq = (mav.seq + 1) % 256
    return data


class _TlogTail:
    """The guidance service's genuine signed setpoints, as they appear in its tlog (a wiretap)."""

    def __init__(self, path: Path):
        self.path, self.offset, self.frames = path, 0, []

    def poll(self) -> None:
        try:
            with open(self.path, "rb") as f:
                f.seek(self.offset)
                data = f.read()
        except OSError:
            return
        i = 0
        while i + 11 <= len(data):
            n = tlog.packet_length(data[i + 8:i + 11])
            if n is None or i + 8 + n > len(data):
                break
            pkt = data[i + 8:i + 8 + n]
            if pkt[0] == 0xFD and pkt[7:10] == bytes([84, 0, 0]) and pkt[2] & 1:   # signed setpoint
                self.frames.append(pkt)
            i += 8 + n
        self.offset += i


def _spoof(drone: tuple[str, int], tlog_path: str, stop, sent) -> None:
    """Another process: unsigned, wrong-key and replayed SET_POSITION_TARGET_LOCAL_NED as 1/191."""
    sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    plain = wire.new_mav(wire.GUIDANCE_SYSID, wire.GUIDANCE_COMPID)
    forger = wire.new_mav(wire.GUIDANCE_SYSID, wire.GUIDANCE_COMPID)
    signing.enable(forger, WRONG, 0)
    forger.signing.timestamp = 2 ** 48 - 10 ** 9   # far in the future: must not lock the real sender out
    tap = _TlogTail(Path(tlog_path))
    t_ms, k = 0, 0
    while not stop.is_set():
        if k % 64 == 0:
            tap.poll()
            if tap.frames:
                t_ms = int.from_bytes(tap.frames[-1][10:14], "little")   # time_boot_ms leads the payload
        k += 1
        # aimed at the tick the drone waits for next, with an acceleration that would throw it off
        forged = wire.setpoint((t_ms + 20) / 1000.0, [8.0, -8.0, 8.0])
        batch = [(_pack(plain, forged), 0), (_pack(forger, forged), 1)]
        if tap.frames:
            batch += [(tap.frames[-1], 2), (tap.frames[int(k * 7919) % len(tap.frames)], 2)]
        for data, kind in batch:
            try:
                sock.sendto(data, drone)
                sent[kind] += 1
            except OSError:
                pass
        time.sleep(0.0006)   # ~6000 forged/s: a flood, yet below what the drone can read and count


def test_forged_setpoints_are_refused_and_the_landing_is_unchanged(tmp_path):
    """Start the short scenario with a signed link; from another process, flood the drone with forged
    setpoints — unsigned, signed with a wrong key (timestamp far in the future), and replays of the
    guidance service's own signed frames wiretapped from its log; expect every kind refused and
    counted, ≥ 10 000 forged in all, and the very landing of the in-process closed loop (0 obeyed)."""
    scn = scenario.load(SHORT)
    ref = closedloop.run(scn)
    env = free_env()
    env[signing.ENV_KEY] = KEY.hex()
    ctx = mp.get_context("fork")
    stop, sent = ctx.Event(), ctx.Array("l", 3)
    with RoostUp(tmp_path, SHORT, "--speedup", "15", env=env) as up:
        spoofer = ctx.Process(target=_spoof, args=(udp.parse_endpoint(env["ROOST_DRONE_UDP"]),
                                                   str(up.run_dir / "guidance.tlog"), stop, sent), daemon=True)
        spoofer.start()
        try:
            rc, out, err = up.wait(timeout=150)
        finally:
            stop.set()
            spoofer.join(5)
        s = up.summary
    forged = list(sent)
    rejected = s["links"]["drone"]["guidance"]["rejected"]
    print(f"forged sent: unsigned {forged[0]}, wrong key {forged[1]}, replayed {forged[2]}; drone refused: "
          f"unsigned {rejected.get('unsigned')}, bad_signature {rejected.get('bad_signature')}, "
          f"replayed {rejected.get('replayed')}; setpoints flown {s['setpoints_accepted']} of "
          f"{s['processes']['drone']['ticks']} ticks")
    assert rc == 0 and s["outcome"] == "landed", (out, err)
    refused = rejected["unsigned"] + rejected["bad_signature"] + rejected["replayed"]
    assert rejected["unsigned"] > 0 and rejected["bad_signature"] > 0 and rejected["replayed"] > 0
    assert refused >= 10_000      # forged setpoints that reached the drone during the run (more were sent)
    # 0 forged setpoints obeyed: the drone flew exactly the guidance service's commands
    assert s["touchdown_time"] == pytest.approx(ref.verdict.t, abs=1e-9)
    assert s["miss_distance"] == pytest.approx(ref.verdict.miss_distance, abs=1e-9)
    assert s["setpoints_accepted"] == s["processes"]["drone"]["ticks"]
