"""Attackers for the reliability tests and benches: a forger of the aircraft's history and its fake
loiter.

The forger is what anyone on the network can do. It listens where both vehicles send their
ground-station traffic (the aircraft's broadcasts tell it the history's sample times, the drone's
telemetry the sim time), and sends to the guidance service's aircraft port, as 2/1, a plausible
fake loiter: the true circle moved by ``offset`` metres, with the broadcasts' own noise, one fake
sample half way between each two genuine ones (GLOBAL_POSITION_INT + ATTITUDE, sent when the sim
time reaches its own, as read off the drone's 10 Hz telemetry), and a HEARTBEAT every sim
second until ``heartbeats_until`` (past the true comms loss, they hide it).

With ``signed_too`` it also sends each fake signed with a wrong key, and replays every genuine
signed broadcast it hears, so that a guidance service with the fleet key sees all three kinds of
forgery (unsigned, bad signature, replay).
"""

from __future__ import annotations

import socket
import time

import numpy as np

from roost import circle, rng, signing, wire
from roost.frames import local_frame
from roost.scenario import Scenario

M = wire.mavlink
WRONG_KEY = bytes.fromhex("a5" * 32)
UNSIGNED, BAD_SIGNATURE, REPLAYED = 0, 1, 2   # indices of the forger's ``sent`` counters (messages)


def fake_q(scn: Scenario, offset) -> np.ndarray:
    """The fake loiter: the true circle with its centre (and so every point) moved by ``offset`` (x, y) m."""
    q = np.array(scn.aircraft.q, float)
    q[0] += offset[0]
    q[1] += offset[1]
    return q


def fake_samples(scn: Scenario, t, offset, seed: int) -> np.ndarray:
    """Noisy [x, y, z, ψ] of the fake loiter at times ``t``, with the history's own noise."""
    t = np.asarray(t, float)
    Y = circle.measure(fake_q(scn, offset), t)
    Y += rng.stream(seed, "forger").standard_normal(Y.shape) * scn.history.noise_std.vector
    Y[:, 3] = circle.wrap_angle(Y[:, 3])
    return Y


def _pack(mav, msgs) -> bytes:
    out = []
    for m in msgs:
        out.append(m.pack(mav))
        mav.seq = (mav.seq + 1) % 256
    return b"".join(out)


def forge_history(scn: Scenario, listen: tuple[str, int], target: tuple[str, int], offset, heartbeats_until: float,
                  stop_at: float, stop, sent, signed_too: bool = False, seed: int = 7) -> None:
    """Run the forger (in a process of its own) until sim time ``stop_at`` or ``stop`` is set.

    ``sent`` (a shared array of 3) counts the forged messages by kind: unsigned, bad signature, replayed.
    """
    frame = local_frame(scn.origin)
    h = scn.history
    half = 0.5 * (h.t_comms_loss - h.t_start) / max(1, h.samples - 1)
    ears = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    ears.bind(listen)
    ears.settimeout(0.05)
    mouth = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    parser = wire.new_mav(255, 0)               # no key: reads signed and unsigned frames alike
    plain = wire.new_mav(wire.AIRCRAFT_SYSID, wire.AIRCRAFT_COMPID)
    wrong = wire.new_mav(wire.AIRCRAFT_SYSID, wire.AIRCRAFT_COMPID)
    signing.enable(wrong, WRONG_KEY, signing.AIRCRAFT_LINK_ID)
    hb = wire.heartbeat(M.MAV_TYPE_FIXED_WING, M.MAV_AUTOPILOT_GENERIC)
    g = rng.stream(seed, "forger")
    t_sim, next_hb = 0.0, 1.0
    due: list[float] = []   # fake sample times, each half way to the next genuine one

    def send(data: bytes, kind: int, n: int) -> None:
        try:
            mouth.sendto(data, target)
            sent[kind] += n
        except OSError:
            pass

    while not stop.is_set() and t_sim < stop_at:
        try:
            data, _ = ears.recvfrom(65535)
        except (socket.timeout, OSError):
            continue
        for m in wire.parse_datagram(parser, data)[0]:
            if hasattr(m, "time_boot_ms"):
                t_sim = max(t_sim, m.time_boot_ms / 1000.0)
            if wire.sender(m) != (wire.AIRCRAFT_SYSID, wire.AIRCRAFT_COMPID):
                continue
            raw = bytes(m.get_msgbuf())
            if signed_too and raw[0] == 0xFD and raw[2] & M.MAVLINK_IFLAG_SIGNED:
                send(raw, REPLAYED, 1)   # a genuine signed frame, heard on the ground-station port
            if m.get_type() != "GLOBAL_POSITION_INT" or m.time_boot_ms / 1000.0 + half > h.t_comms_loss:
                continue
            due.append(m.time_boot_ms / 1000.0 + half)
        while due and due[0] <= t_sim + 0.05:   # sent when its time comes, as the aircraft would
            t_fake = due.pop(0)
            y = circle.measure(fake_q(scn, offset), np.array([t_fake]))[0]
            y += g.standard_normal(4) * h.noise_std.vector
            msgs = [wire.global_position(frame, t_fake, y[:3], psi=float(y[3])), wire.attitude(t_fake, float(y[3]))]
            send(_pack(plain, msgs), UNSIGNED, 2)
            if signed_too:
                send(_pack(wrong, msgs), BAD_SIGNATURE, 2)
        if t_sim >= next_hb and t_sim < heartbeats_until:
            send(_pack(plain, [hb]), UNSIGNED, 1)
            if signed_too:
                send(_pack(wrong, [hb]), BAD_SIGNATURE, 1)
            next_hb = np.floor(t_sim) + 1.0
    ears.close()
    mouth.close()


def wait_for(cond, timeout: float, period: float = 0.02) -> bool:
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        if cond():
            return True
        time.sleep(period)
    return False


# --- the run bus ---------------------------------------------------------------------------------------

FORGED_VERDICT = {"t": 1.0, "source": "drone", "name": "verdict", "text": "LANDED", "outcome": "landed",
                  "miss_distance": 0.01, "relative_speed": 0.0, "touchdown_time": 1.0, "reason": ""}
CONNECT_REFUSED, CONNECTED, FORGED = 0, 1, 2   # indices of forge_bus's ``counts``


def _login(login):
    """None (no credentials), (user, password), or the path of a credentials file (read once it exists)."""
    if login is None or isinstance(login, tuple):
        return login
    try:
        user, _sep, password = open(login).read().strip().partition(":")
    except OSError:
        return ...   # not written yet: try again
    return user, password


def forge_bus(endpoint: str, run: str, login, seconds: float, counts, stop=None) -> None:
    """Another process: join the router at ``endpoint`` with ``login`` (retrying while refused) and, once
    in, put a forged verdict, forged clock ticks and forged aircraft acks on run ``run`` for ``seconds``
    of wall time or until ``stop`` is set. ``counts`` (a shared array of 3): refused connection attempts,
    connections, forged puts."""
    import json

    import zenoh

    from roost import bus

    deadline = time.monotonic() + seconds
    session = None
    def going() -> bool:
        return time.monotonic() < deadline and not (stop is not None and stop.is_set())

    while session is None and going():
        creds = _login(login)
        if creds is ...:
            time.sleep(0.05)
            continue
        cfg = zenoh.Config()
        cfg.insert_json5("mode", '"client"')
        cfg.insert_json5("connect/endpoints", json.dumps([endpoint]))
        cfg.insert_json5("listen/endpoints", "[]")
        cfg.insert_json5("scouting/multicast/enabled", "false")
        if creds is not None:
            cfg.insert_json5("transport/auth/usrpwd", json.dumps({"user": creds[0], "password": creds[1]}))
        try:
            session = zenoh.open(cfg)
        except Exception:   # zenoh's own error: no router yet, or refused
            counts[CONNECT_REFUSED] += 1
            time.sleep(0.1)
    if session is None:
        return
    counts[CONNECTED] += 1
    k = 0
    while going():
        for name, payload in (("events", FORGED_VERDICT), ("clock", {"t": 1.0 + k / 50, "tick": 50 + k}),
                              ("aircraft/ack", {"t": k / 50, "tick": k})):
            try:
                session.put(bus.key(run, name), bus.encode(payload))
                counts[FORGED] += 1
            except Exception:
                pass
        k = (k + 1) % 5000   # acks for every tick of the first 100 s: the lockstep must not take them
        time.sleep(0.002)
    session.close()


# --- the keyed sender elsewhere ------------------------------------------------------------------------

def keyed_setpoints(target: tuple[str, int], key_hex: str, stop, sent, period: float = 0.005) -> None:
    """Another process holding the link key: fresh setpoints as the guidance service (1/191), signed with
    that key on the guidance service's link id, timestamps an hour ahead of the wall clock (a drone that
    took one would refuse the real service's next frames as replays), every ``period`` s from a socket
    of its own until ``stop`` is set. ``sent`` (a shared value) counts the datagrams sent."""
    from roost.signing import GUIDANCE_LINK_ID, enable

    mav = wire.new_mav(wire.GUIDANCE_SYSID, wire.GUIDANCE_COMPID)
    enable(mav, bytes.fromhex(key_hex), GUIDANCE_LINK_ID,
           start_timestamp=int((time.time() + 3600 - 1420070400) * 100_000))
    mouth = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    k = 0
    while not stop.is_set():
        try:
            mouth.sendto(wire.setpoint(k * period, [8.0, -8.0, 8.0]).pack(mav), target)
            sent.value += 1
        except OSError:
            pass
        mav.seq = (mav.seq + 1) % 256
        k += 1
        time.sleep(period)
    mouth.close()
