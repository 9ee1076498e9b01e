"""The MAVLink layer (roost.wire, roost.udp): values survive the wire exactly as the in-process closed
loop quantises them, and hostile input is counted by kind, never raised."""

from __future__ import annotations

import select

import numpy as np
import pytest

from roost import lockstep, signing, udp, wire
from roost.errors import InputError
from roost.frames import local_frame
from tests.sitl_support import hostile_datagrams

M = wire.mavlink


@pytest.fixture
def frame(scenario1):
    return local_frame(scenario1.origin)


def _roundtrip(msg, src=(1, 1), dst=(1, 1)):
    """Pack as ``src``, parse as ``dst``: the one decoded message."""
    data = msg.pack(wire.new_mav(*src))
    msgs, rejects = wire.parse_datagram(wire.new_mav(*dst), data)
    assert rejects == [] and len(msgs) == 1
    return msgs[0]


def test_setpoint_decodes_to_the_closed_loops_quantised_command():
    rng = np.random.default_rng(4)
    edges = [[0.0, -0.0, 1e-40], [-1e-40, 99.99999999, -99.9999999], [1.0 + 2 ** -30, -(1.0 + 2 ** -24), 7.0]]
    for u in [*rng.normal(0.0, 5.0, size=(50, 3)), *np.array(edges)]:
        msg = _roundtrip(wire.setpoint(12.34, u), src=(wire.GUIDANCE_SYSID, wire.GUIDANCE_COMPID))
        t, got = wire.decode_setpoint(msg)
        assert t == 12.34
        np.testing.assert_array_equal(got, wire.quantize_accel(u))
        assert np.array_equal(np.signbit(got), np.signbit(wire.quantize_accel(u)))
        assert msg.type_mask == 3135 and msg.coordinate_frame == M.MAV_FRAME_LOCAL_NED
        assert msg.afz == pytest.approx(-u[2], rel=1e-6, abs=1e-6)   # NED: afz = −u_z


def test_gps_and_aircraft_sample_decode_to_the_closed_loops_quantised_values(frame):
    rng = np.random.default_rng(5)
    for _ in range(30):
        r = rng.uniform(-3000, 3000, 3)
        t = float(rng.uniform(0, 400))
        t_fix, got = wire.decode_gps(frame, _roundtrip(wire.gps_raw(frame, t, r)))
        np.testing.assert_array_equal(got, wire.quantize_position(frame, r))
        assert abs(t_fix - t) <= 5e-7   # time_usec: sim µs
        y = np.array([*r, rng.uniform(-np.pi, np.pi)])
        msg = _roundtrip(wire.global_position(frame, t, y[:3], psi=y[3]), src=(2, 1))
        ts, ya = wire.decode_aircraft_sample(frame, msg)
        ts_ref, y_ref = wire.quantize_aircraft_sample(frame, t, y)
        assert ts == ts_ref
        np.testing.assert_array_equal(ya, y_ref)


def test_long_statustext_goes_out_in_chunks_that_reassemble():
    text = "rendezvous planned: T=28.3 s, touchdown at t=168.3 s, predicted miss sigma 1.59 m"
    parts = wire.statustexts(M.MAV_SEVERITY_INFO, text, ident=7)
    assert len(parts) == 2 and len({p.id for p in parts}) == 1 and parts[0].id != 0
    decoded = [_roundtrip(p) for p in parts]
    assert [d.chunk_seq for d in decoded] == [0, 1]
    assert "".join(d.text for d in decoded) == text
    assert wire.statustexts(M.MAV_SEVERITY_INFO, "LANDED")[0].id == 0


@pytest.mark.parametrize("target", ["drone", "aircraft"])
def test_every_hostile_datagram_is_counted_under_its_kind(target, frame):
    cases = hostile_datagrams()[target]
    sysid, compid = (wire.DRONE_SYSID, wire.DRONE_COMPID) if target == "drone" else (1, 191)
    sock = udp.MavSocket(sysid, compid, peer="peer")
    try:
        for data, kind in cases:
            before = dict(sock.link("peer").rejected)
            for msg, _ in sock._in(data, ("127.0.0.1", 1)):
                try:
                    if target == "drone":
                        wire.decode_setpoint(msg)
                    elif msg.get_type() == "HEARTBEAT":
                        wire.expect_sender(msg, wire.AIRCRAFT_SYSID, wire.AIRCRAFT_COMPID)
                    else:
                        wire.decode_aircraft_sample(frame, msg)
                except wire.Reject as r:
                    sock.reject(r.kind)
            after = sock.link("peer").rejected
            grew = {k for k in after if after[k] != before.get(k, 0)}
            assert grew == {kind}, (kind, grew)
    finally:
        sock.close()


def test_a_valid_message_after_a_truncated_one_is_not_swallowed():
    mav = wire.new_mav(1, 1)
    good = wire.tick_marker(1.0).pack(wire.new_mav(1, 1))
    msgs, rejects = wire.parse_datagram(mav, good[:7])
    assert msgs == [] and rejects == ["truncated"]
    msgs, rejects = wire.parse_datagram(mav, good)
    assert rejects == [] and [m.get_type() for m in msgs] == ["SYSTEM_TIME"]


def test_several_messages_in_one_datagram_are_all_decoded_and_counted():
    a = udp.MavSocket(1, 1, peer="x", bind=("127.0.0.1", 0))
    b = udp.MavSocket(1, 191, peer="y")
    try:
        frame_msgs = [wire.tick_marker(0.02 * k) for k in range(5)]
        b.send_all(frame_msgs, a.sock.getsockname())
        got = a.recv(2.0)
        assert [m.time_boot_ms for m, _ in got] == [20 * k for k in range(5)]
        assert [m.get_seq() for m, _ in got] == list(range(5))
        assert b.link("y").sent == 5 and a.link("x").received == 5
    finally:
        a.close()
        b.close()


def test_a_long_batch_goes_in_datagrams_that_a_network_does_not_fragment():
    """MAX_AHEAD signed setpoints (one request's answers) overflow one Ethernet frame: they go out in
    as few datagrams as fit in udp.DATAGRAM_BUDGET bytes each, every frame whole, in order."""
    a = udp.MavSocket(1, 1, peer="x", bind=("127.0.0.1", 0))
    b = udp.MavSocket(1, 191, peer="y")
    signing.enable(b.mav, bytes(range(32)), 0)
    try:
        n = lockstep.MAX_AHEAD
        b.send_all([wire.setpoint(0.02 * k, [0.0, 0.0, 1.0]) for k in range(n)], a.sock.getsockname())
        sizes, got = [], []
        while len(got) < n:
            ready, _, _ = select.select([a.sock], [], [], 2.0)
            assert ready, got
            data, _addr = a.sock.recvfrom(udp.MAX_DATAGRAM)
            sizes.append(len(data))
            msgs, rejects = wire.parse_datagram(a.mav, data)
            assert rejects == []
            got += [m.time_boot_ms for m in msgs]
        frame = len(wire.setpoint(0.0, [0.0, 0.0, 1.0]).pack(wire.new_mav(1, 191))) + 13   # + signature
        assert got == [20 * k for k in range(n)]
        assert max(sizes) <= udp.DATAGRAM_BUDGET
        assert len(sizes) == -(-n * frame // (udp.DATAGRAM_BUDGET // frame * frame))
        assert b.link("y").sent == n
    finally:
        a.close()
        b.close()


@pytest.mark.parametrize("text", ["localhost", "127.0.0.1:0", "127.0.0.1:70000", ":14550", "host:port"])
def test_bad_endpoints_are_input_errors_naming_the_option(text):
    with pytest.raises(InputError, match="--gcs-udp"):
        udp.parse_endpoint(text, "--gcs-udp")
