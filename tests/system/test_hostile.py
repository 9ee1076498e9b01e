"""Under attack: forged setpoints from another process, and a flood of hostile datagrams at every UDP
port of every process, during `roost up` runs. Nothing crashes, everything is counted, and the
landing is the one the in-process closed loop flies."""

from __future__ import annotations

import socket
import time
from pathlib import Path

import numpy as np
import pytest

from harness import closedloop
from roost import scenario, signing, tlog, udp, wire
from tests.reliability_support import process_ports
from tests.sitl_support import SITL_SCENARIOS, Processes, RoostUp, free_env
from tests.support import PROCESSES, start_process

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
        if k % 2 == 0:
            # ~12 000 forged/s on an idle machine, a few thousand when the suite's other tests load it:
            # either way a flood, which the drone reads on its budget and the kernel's queue takes the rest.
            time.sleep(0.0006)


def test_forged_setpoints_are_refused_and_the_landing_is_unchanged(tmp_path):
    """Start the short scenario with a signed link; from another process, flood the drone with forged
    setpoints — unsigned, signed with a wrong key (timestamp far in the future), and replays of the
    guidance service's own signed frames wiretapped from its log; expect them refused and counted,
    ≥ 10 000 forged in all, and the very landing of the in-process closed loop (0 obeyed)."""
    scn = scenario.load(SHORT)
    ref = closedloop.run(scn)
    env = free_env()
    env[signing.ENV_KEY] = KEY.hex()
    stop, sent = PROCESSES.Event(), PROCESSES.Array("l", 3)
    with RoostUp(tmp_path, SHORT, "--speedup", "10", env=env) as up:   # ~6 s of wall: long enough a flood
        spoofer = start_process(_spoof, udp.parse_endpoint(env["ROOST_DRONE_UDP"]), str(up.run_dir / "guidance.tlog"),
                                stop, sent)
        try:
            rc, out, err = up.wait(timeout=150)
        finally:
            stop.set()
            spoofer.join(5)
        s = up.summary
    forged = list(sent)
    rejected = s["links"]["drone"]["guidance"]["rejected"]
    print(f"forged sent: unsigned {forged[0]}, wrong key {forged[1]}, replayed {forged[2]}; drone refused: "
          f"{rejected}; setpoints flown {s['setpoints_accepted']} of "
          f"{s['processes']['drone']['ticks']} ticks")
    assert rc == 0 and s["outcome"] == "landed", (out, err)
    # The guidance service's ids from any address but its own are refused from their bytes while it
    # speaks (wrong_address, roost.intake), before the signature layer; what is not read in time is
    # the kernel's overflow. Signature kinds are the signing tests' (test_signing.py, test_intake.py).
    kinds = ("unsigned", "bad_signature", "replayed", "wrong_address", "overflow", "unread")
    refused = sum(rejected.get(k, 0) for k in kinds)
    assert rejected["wrong_address"] > 0
    assert refused >= 10_000      # forged setpoints that reached the drone during the run (more were sent)
    # 0 forged setpoints obeyed: the drone flew exactly the guidance service's commands
    assert s["touchdown_time"] == pytest.approx(ref.verdict.t, abs=1e-9)
    assert s["miss_distance"] == pytest.approx(ref.verdict.miss_distance, abs=1e-9)
    assert s["setpoints_accepted"] == s["processes"]["drone"]["ticks"]


# --- a flood of hostile datagrams at every port --------------------------------------------------------


def _hostile_pools(seed: int = 6) -> dict[str, list[bytes]]:
    """Per kind of port, datagrams no process may act on: garbage, broken frames, and well-formed
    frames (some signed with the run's key, as an insider would) carrying wrong or absurd content."""
    g = np.random.default_rng(seed)
    insider = wire.new_mav(wire.GUIDANCE_SYSID, wire.GUIDANCE_COMPID)
    signing.enable(insider, KEY, 9)                       # its own signing stream: cannot shadow the real one
    drone_insider = wire.new_mav(wire.DRONE_SYSID, wire.DRONE_COMPID)
    signing.enable(drone_insider, KEY, 9)
    outsider = wire.new_mav(wire.GUIDANCE_SYSID, wire.GUIDANCE_COMPID)
    signing.enable(outsider, WRONG, 0)
    plain_aircraft = wire.new_mav(wire.AIRCRAFT_SYSID, wire.AIRCRAFT_COMPID)
    stranger = wire.new_mav(5, 1)

    def sp(**kw):
        m = wire.setpoint(1.0, [0.0, 0.0, 0.0])
        for k, v in kw.items():
            setattr(m, k, v)
        return m

    def broken(frame: bytes) -> list[bytes]:
        bad_crc = bytearray(frame)
        bad_crc[-14 if frame[2] & 1 else -1] ^= 0x5A
        unknown = bytearray(frame)
        unknown[7:10] = (0xEE, 0xEE, 0x00)
        return [frame[: len(frame) // 2], bytes(bad_crc), bytes(unknown), frame[:3]]

    garbage = [g.bytes(int(n)) for n in g.integers(1, 300, 40)]
    garbage += [bytes([0xFD]) + g.bytes(int(n)) for n in g.integers(1, 60, 20)]   # start marker, then noise
    nan, inf = float("nan"), float("inf")
    setpoints = [sp(afx=nan), sp(afy=inf), sp(afz=-inf), sp(afx=1e6), sp(afy=-3e38), sp(target_system=9),
                 sp(target_component=0), sp(coordinate_frame=M.MAV_FRAME_BODY_NED), sp(coordinate_frame=200),
                 sp(type_mask=0), sp(type_mask=0xFFFF)]
    drone = garbage + [_pack(insider, m) for m in setpoints for _ in range(3)]
    drone += [_pack(outsider, wire.setpoint(1.0, [1, 1, 1])), _pack(wire.new_mav(1, 191), wire.setpoint(1.0, [1, 1, 1]))]
    drone += broken(_pack(insider, sp(afx=nan))) + broken(_pack(outsider, sp()))
    gpi = M.MAVLink_global_position_int_message
    aircraft = garbage + [
        _pack(plain_aircraft, gpi(1000, 0, 0, 0, 0, 0, 0, 0, 40000)),                 # hdg out of range
        _pack(plain_aircraft, gpi(1000, 2_000_000_000, 0, 0, 0, 0, 0, 0, 100)),      # lat out of range
        _pack(plain_aircraft, gpi(1000, 422936000, -837166000, 2_000_000_000, 0, 0, 0, 0, 100)),   # 2000 km up
        _pack(stranger, gpi(1000, 422936000, -837166000, 350000, 0, 0, 0, 0, 100)),  # wrong sender
        _pack(stranger, wire.heartbeat(M.MAV_TYPE_FIXED_WING, M.MAV_AUTOPILOT_GENERIC)),
    ] + broken(_pack(plain_aircraft, gpi(1000, 0, 0, 0, 0, 0, 0, 0, 40000)))
    gps = M.MAVLink_gps_raw_int_message
    guidance_link = garbage + [
        _pack(drone_insider, gps(1, 0, 422936000, -837166000, 350000, 0xFFFF, 0xFFFF, 0xFFFF, 0xFFFF, 255)),  # no fix
        _pack(drone_insider, gps(1, 3, 2_000_000_000, 0, 0, 0xFFFF, 0xFFFF, 0xFFFF, 0xFFFF, 255)),
        _pack(wire.new_mav(1, 1), wire.tick_marker(1.0)),                                                 # unsigned
        _pack(insider, wire.tick_marker(1.0)),                                                            # not the drone
    ] + broken(_pack(drone_insider, wire.tick_marker(1.0)))
    return {"drone": drone, "aircraft_port": aircraft, "guidance_link": guidance_link, "aircraft_socket": garbage}


def _flood(targets: list[tuple[tuple[str, int], list[bytes]]], total: int, stop, sent) -> None:
    sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    k = 0
    while not stop.is_set() and sent.value < total:
        for addr, pool in targets:
            try:
                sock.sendto(pool[k % len(pool)], addr)
                sent.value += 1
            except OSError:
                pass
        k += 1
        if k % 64 == 0:
            time.sleep(0.001)   # a flood, a little short of the fastest, so that other tests run beside it


def test_100000_hostile_datagrams_at_every_port_change_nothing(tmp_path):
    """Start the short scenario (paced at 4x so the flood lasts); find every UDP port of the drone,
    guidance and aircraft processes; send ≥ 100 000 hostile datagrams across them; expect LANDED,
    every process alive to the end, and the datagrams counted as rejects."""
    scn = scenario.load(SHORT)
    ref = closedloop.run(scn)
    env = free_env()
    env[signing.ENV_KEY] = KEY.hex()
    stop, sent = PROCESSES.Event(), PROCESSES.Value("l", 0)
    pools = _hostile_pools()
    with RoostUp(tmp_path, SHORT, "--speedup", "4", env=env) as up:
        ports = process_ports(up.run, lambda: up.proc.poll() is None, 30.0)
        drone_port = udp.parse_endpoint(env["ROOST_DRONE_UDP"])[1]
        aircraft_port = udp.parse_endpoint(env["ROOST_GUIDANCE_UDP"])[1]
        assert drone_port in ports["drone"] and aircraft_port in ports["guidance"], ports
        targets = [(("127.0.0.1", p), pools["drone"]) for p in ports["drone"]]
        targets += [(("127.0.0.1", p), pools["aircraft_port"] if p == aircraft_port else pools["guidance_link"])
                    for p in ports["guidance"]]
        targets += [(("127.0.0.1", p), pools["aircraft_socket"]) for p in ports["aircraft"]]
        flood = start_process(_flood, targets, 110_000, stop, sent)
        try:
            rc, out, err = up.wait(timeout=150)
        finally:
            stop.set()
            flood.join(5)
        s = up.summary
    counted = {proc: sum(sum(link["rejected"].values()) for link in links.values())
               for proc, links in s["links"].items()}
    print(f"hostile datagrams sent {sent.value} to ports {ports}; rejects counted {counted}; "
          f"outcome {s['outcome']} ({s.get('reason')}), miss {s['miss_distance']} m (in-process "
          f"{ref.verdict.miss_distance:.3f} m); setpoints accepted {s.get('setpoints_accepted')}")
    assert rc == 0 and s["outcome"] == "landed", (out, err)
    assert sent.value >= 100_000
    assert set(s["processes"]) == {"drone", "guidance", "aircraft"}   # all three lived to report
    assert sum(counted.values()) >= 90_000
    assert all(counted[p] > 0 for p in ("drone", "guidance", "aircraft"))
    assert s["miss_distance"] <= scn.aircraft.pad_radius


def test_an_insider_speaking_as_the_drone_from_elsewhere_does_not_end_the_hellos(tmp_path):
    """The guidance service greets the drone (HEARTBEAT every 0.2 s of wall) until it hears it; heard
    from another address, even with the link key and the drone's ids, it is not the drone: the hellos
    go on, or the drone would never learn where the guidance service is (seen as a run that never
    started under the 100 000-datagram flood)."""
    env = free_env()
    env[signing.ENV_KEY] = KEY.hex()
    drone = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    drone.bind(udp.parse_endpoint(env["ROOST_DRONE_UDP"]))
    insider = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    mav = wire.new_mav(0, 0)
    signing.enable(mav, KEY, 1)
    forger = wire.new_mav(wire.DRONE_SYSID, wire.DRONE_COMPID)
    signing.enable(forger, KEY, 9)
    gps = M.MAVLink_gps_raw_int_message(1, 0, 422936000, -837166000, 350000, 0xFFFF, 0xFFFF, 0xFFFF, 0xFFFF, 255)

    def hellos(seconds: float) -> list:
        out, end = [], time.monotonic() + seconds
        drone.settimeout(0.1)
        while time.monotonic() < end:
            try:
                data, addr = drone.recvfrom(4096)
            except socket.timeout:
                continue
            out += [(m.get_type(), addr) for m in mav.parse_buffer(data) or []]
        return out

    def hellos_until_one(seconds: float) -> list:
        end = time.monotonic() + seconds
        while time.monotonic() < end:
            got = hellos(0.3)
            if got:
                return got[:1]
        return []

    with Processes(env) as ps:
        ps.start("roost-router")
        ps.start("roost-guidance", str(SHORT))
        first = hellos_until_one(20.0)
        assert first and first[0][0] == "HEARTBEAT", ps.output("roost-guidance")
        guidance = first[0][1]
        for _ in range(20):
            insider.sendto(_pack(forger, gps), guidance)
            time.sleep(0.01)
        later = hellos(1.5)
        insider.close()
        drone.close()
    assert sum(kind == "HEARTBEAT" for kind, _a in later) >= 4, later   # 0.2 s apart, still greeting
