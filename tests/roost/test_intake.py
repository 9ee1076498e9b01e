"""roost.intake: the genuine peer first under a flood, refusals from the bytes, every datagram counted."""

from __future__ import annotations

import socket
import time

import pytest

from roost import signing, udp, wire
from roost.errors import InputError
from roost.intake import GuardedSocket, precheck

KEY = bytes(range(32))
WRONG = bytes(range(1, 33))
M = wire.mavlink


def _pack(mav, msg) -> bytes:
    data = msg.pack(mav)
    mav.seq = (mav.seq + 1) % 256
    return data


def _signed(key=KEY, ids=(wire.GUIDANCE_SYSID, wire.GUIDANCE_COMPID)):
    mav = wire.new_mav(*ids)
    signing.enable(mav, key, 0)
    return mav


def test_precheck_refuses_from_the_bytes_what_they_show():
    rx = wire.new_mav(wire.DRONE_SYSID, wire.DRONE_COMPID)
    signer = signing.enable(rx, KEY, 1)
    senders = {(wire.GUIDANCE_SYSID, wire.GUIDANCE_COMPID)}
    good = _pack(_signed(), wire.setpoint(1.0, [0, 0, 1]))
    two = good + _pack(_signed(), wire.setpoint(1.02, [0, 0, 1]))
    tampered = bytearray(good)
    tampered[12] ^= 1
    cases = [(b"", "unparsable"), (b"\x00hello", "unparsable"), (good[:20], "truncated"),
             (good + b"\x00", "unparsable"), (good + good[:5], "truncated"),
             (_pack(_signed(ids=(7, 1)), wire.setpoint(1.0, [0, 0, 1])), "wrong_sender"),
             (_pack(wire.new_mav(1, 191), wire.setpoint(1.0, [0, 0, 1])), "unsigned"),
             (_pack(_signed(WRONG), wire.setpoint(1.0, [0, 0, 1])), "bad_signature"),
             (bytes(tampered), "bad_signature"), (good, None), (two, None)]
    for data, kind in cases:
        assert precheck(data, senders, signer)[0] == kind, (data, kind)
    bad_pair = _pack(_signed(WRONG), wire.setpoint(1.0, [0, 0, 1])) + _pack(_signed(WRONG), wire.tick_marker(1.0))
    assert precheck(bad_pair, senders, signer) == ("bad_signature", 2)     # a refused datagram counts its frames
    # what the signer takes unsigned passes the bytes (its content is then pymavlink's to parse)
    signer.accept_unsigned = lambda msg_id: msg_id == M.MAVLINK_MSG_ID_HEARTBEAT
    hb = _pack(wire.new_mav(1, 191), wire.heartbeat(M.MAV_TYPE_GCS, 8))
    assert precheck(hb, senders, signer) == (None, 0)
    assert precheck(good, None, None) == (None, 0) and precheck(good, {(9, 9)}, None) == ("wrong_sender", 1)


def _flood(port: int, n: int, data: bytes) -> socket.socket:
    s = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    for _ in range(n):
        s.sendto(data, ("127.0.0.1", port))
    return s


def test_the_peer_comes_first_and_every_datagram_is_counted():
    """A guarded drone port learns the guidance service from its first signed datagram; then 20 000
    forged datagrams as 1/191 from another socket are queued ahead of the peer's next one: recv returns
    the peer's at once, and refused + overflow + still queued is exactly what was sent."""
    port = udp.free_port()
    rx = GuardedSocket(wire.DRONE_SYSID, wire.DRONE_COMPID, peer="guidance", bind=("127.0.0.1", port), burst=64)
    signing.enable(rx.mav, KEY, 1)
    tx = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    tx.bind(("127.0.0.1", 0))
    guidance = _signed()
    try:
        tx.sendto(_pack(guidance, wire.heartbeat(M.MAV_TYPE_ONBOARD_CONTROLLER, 8)), ("127.0.0.1", port))
        msgs = rx.recv(1.0)
        assert [m.get_type() for m, _ in msgs] == ["HEARTBEAT"] and rx.peer_addr == tx.getsockname()
        forged = _pack(_signed(WRONG), wire.setpoint(2.0, [8, 8, 8]))
        hostile = _flood(port, 20_000, forged)
        tx.sendto(_pack(guidance, wire.setpoint(2.0, [0, 0, 1])), ("127.0.0.1", port))
        t0 = time.perf_counter()
        msgs = rx.recv(1.0)
        assert [m.get_type() for m, _ in msgs] == ["SET_POSITION_TARGET_LOCAL_NED"], msgs
        assert time.perf_counter() - t0 < 0.5     # not after the flood (generous: a busy machine)
        drained = rx.drain()                      # within the budget: at most ``burst`` datagrams read
        assert drained == []
        rx.count_queued()
        rejected = rx.stats()["guidance"]["rejected"]
        assert sum(rejected.values()) == 20_000, rejected
        # the peer's ids from another address while it speaks: refused from the bytes, like a bad signature
        assert set(rejected) <= {"wrong_address", "bad_signature", "overflow"} and rejected["wrong_address"] > 0
        hostile.close()
    finally:
        tx.close()
        rx.close()


def test_an_unbound_guarded_socket_has_a_port_and_a_taken_port_still_fails():
    a = GuardedSocket(wire.GUIDANCE_SYSID, wire.GUIDANCE_COMPID, peer="drone")
    try:
        assert a.local[1] > 0
        port = udp.free_port()
        b = GuardedSocket(wire.DRONE_SYSID, wire.DRONE_COMPID, peer="guidance", bind=("127.0.0.1", port))
        try:
            with pytest.raises(InputError, match="cannot listen on UDP"):
                udp.MavSocket(9, 9, peer="x", bind=("127.0.0.1", port))
            with pytest.raises(InputError, match="cannot listen on UDP"):
                GuardedSocket(9, 9, peer="x", bind=("127.0.0.1", port))
        finally:
            b.close()
    finally:
        a.close()


def test_nobody_may_talk_to_a_socket_that_expects_nothing():
    rx = GuardedSocket(wire.AIRCRAFT_SYSID, wire.AIRCRAFT_COMPID, peer="guidance", expect_nothing=True, burst=16)
    s = _flood(rx.local[1], 100, _pack(wire.new_mav(1, 1), wire.heartbeat(M.MAV_TYPE_GCS, 8)))
    try:
        time.sleep(0.05)
        assert rx.drain() == []
        rx.count_queued()
        rejected = rx.stats()["guidance"]["rejected"]
        assert rejected == {"unexpected": 100}
    finally:
        s.close()
        rx.close()


def test_a_relayed_copy_of_a_genuine_frame_does_not_move_the_peer():
    """Signatures authenticate content, not the address: a genuine signed frame re-sent from another
    address while the peer speaks is refused (wrong_address) and the peer stays where it was."""
    port = udp.free_port()
    rx = GuardedSocket(wire.DRONE_SYSID, wire.DRONE_COMPID, peer="guidance", bind=("127.0.0.1", port))
    signing.enable(rx.mav, KEY, 1)
    tx, relay = socket.socket(socket.AF_INET, socket.SOCK_DGRAM), socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    tx.bind(("127.0.0.1", 0))
    guidance = _signed()
    try:
        tx.sendto(_pack(guidance, wire.heartbeat(M.MAV_TYPE_ONBOARD_CONTROLLER, 8)), ("127.0.0.1", port))
        assert rx.recv(1.0) and rx.peer_addr == tx.getsockname()
        fresh = _pack(guidance, wire.setpoint(3.0, [0, 0, 1]))
        relay.sendto(fresh, ("127.0.0.1", port))            # the copy arrives first, from elsewhere
        time.sleep(0.01)
        tx.sendto(fresh, ("127.0.0.1", port))
        msgs = rx.recv(1.0)
        assert [(m.get_type(), a) for m, a in msgs] == [("SET_POSITION_TARGET_LOCAL_NED", tx.getsockname())]
        assert rx.drain() == [] and rx.peer_addr == tx.getsockname()
        assert rx.stats()["guidance"]["rejected"] == {"wrong_address": 1}
    finally:
        tx.close()
        relay.close()
        rx.close()


def test_a_known_peer_address_is_the_only_one_that_becomes_the_peer():
    """The guidance service sends to the drone's known port: an insider holding the link's key who
    speaks first, from elsewhere, must not take the peer's socket (it then refused the genuine drone
    as wrong_address for seconds, and the lockstep flew without setpoints)."""
    drone, insider = socket.socket(socket.AF_INET, socket.SOCK_DGRAM), socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    drone.bind(("127.0.0.1", 0))
    insider.bind(("127.0.0.1", 0))
    rx = GuardedSocket(wire.GUIDANCE_SYSID, wire.GUIDANCE_COMPID, peer="drone",
                       senders={(wire.DRONE_SYSID, wire.DRONE_COMPID)}, peer_address=drone.getsockname())
    signing.enable(rx.mav, KEY, 1)
    port = rx.local[1]
    try:
        forged = _pack(_signed(ids=(wire.DRONE_SYSID, wire.DRONE_COMPID)), wire.tick_marker(1.0))
        insider.sendto(forged, ("127.0.0.1", port))
        assert [a for _m, a in rx.recv(1.0)] == [insider.getsockname()]   # taken in, as any signed frame
        assert rx.peer_sock is None                                          # but not as the peer
        genuine = _signed(ids=(wire.DRONE_SYSID, wire.DRONE_COMPID))
        genuine.signing.link_id = 2
        drone.sendto(_pack(genuine, wire.tick_marker(1.02)), ("127.0.0.1", port))
        assert [a for _m, a in rx.recv(1.0)] == [drone.getsockname()]
        assert rx.peer_addr == drone.getsockname()
    finally:
        drone.close()
        insider.close()
        rx.close()


def test_what_the_peer_sent_before_its_socket_opened_is_read_first_in_order():
    """Frames queued at the listen socket before the peer socket opened are older than what then
    arrives on it: read in order, none is taken for a replay."""
    port = udp.free_port()
    rx = GuardedSocket(wire.DRONE_SYSID, wire.DRONE_COMPID, peer="guidance", bind=("127.0.0.1", port))
    signing.enable(rx.mav, KEY, 1)
    tx = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    tx.bind(("127.0.0.1", 0))
    guidance = _signed()
    try:
        for k in range(5):   # all queued at the listen socket: the first opens the peer socket
            tx.sendto(_pack(guidance, wire.setpoint(k / 50, [0, 0, 1])), ("127.0.0.1", port))
        time.sleep(0.02)
        got = [m.time_boot_ms for m, _ in rx.recv(1.0)]
        tx.sendto(_pack(guidance, wire.setpoint(5 / 50, [0, 0, 1])), ("127.0.0.1", port))   # on the peer socket
        time.sleep(0.02)
        while len(got) < 6:
            msgs = rx.recv(0.5)
            assert msgs, got
            got += [m.time_boot_ms for m, _ in msgs]
        assert got == [0, 20, 40, 60, 80, 100] and rx.peer_addr == tx.getsockname()
        assert rx.stats()["guidance"]["rejected"] == {}
    finally:
        tx.close()
        rx.close()


def test_a_configured_peer_keeps_its_socket_while_silent_and_a_keyed_relay_never_takes_it():
    """The drone knows where the guidance service sends from (--guidance-src): its socket is connected
    to that address before anything arrives, so a flood queues apart from the first datagram; and while
    the service is silent (a restart) longer than PEER_SILENCE, a sender elsewhere holding the link key
    gets none of its frames in as the service's (``wrong_address``, from the bytes) and never takes
    the slot; the service's own next frame is read at once."""
    from roost import intake

    guidance, relay = socket.socket(socket.AF_INET, socket.SOCK_DGRAM), socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    guidance.bind(("127.0.0.1", 0))
    relay.bind(("127.0.0.1", 0))
    rx = GuardedSocket(wire.DRONE_SYSID, wire.DRONE_COMPID, peer="guidance", bind=("127.0.0.1", udp.free_port()),
                       learn_from={(wire.GUIDANCE_SYSID, wire.GUIDANCE_COMPID)},
                       peer_address=guidance.getsockname(), connect_now=True)
    signing.enable(rx.mav, KEY, 1)
    try:
        assert rx.peer_addr == guidance.getsockname() and rx.peer_sock is not None   # before any datagram
        sender = _signed()
        guidance.sendto(_pack(sender, wire.heartbeat(M.MAV_TYPE_ONBOARD_CONTROLLER, 8)), rx.local)
        assert [a for _m, a in rx.recv(1.0)] == [guidance.getsockname()]
        time.sleep(intake.PEER_SILENCE + 0.2)   # the guidance service restarting
        insider = _signed()
        insider.signing.link_id = 7
        for k in range(5):
            relay.sendto(_pack(insider, wire.setpoint(1.0 + k / 50, [8.0, 0.0, 0.0])), rx.local)
        got = []
        for _ in range(5):
            got += rx.recv(0.2)
        assert got == [] and rx.stats()["guidance"]["rejected"] == {"wrong_address": 5}
        assert rx.peer_addr == guidance.getsockname()                     # the slot stays the service's
        guidance.sendto(_pack(sender, wire.heartbeat(M.MAV_TYPE_ONBOARD_CONTROLLER, 8)), rx.local)
        assert [a for _m, a in rx.recv(1.0)] == [guidance.getsockname()]
    finally:
        guidance.close()
        relay.close()
        rx.close()
