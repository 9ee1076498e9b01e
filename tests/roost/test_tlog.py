"""The .tlog writer: MAVProxy's format, read back by pymavlink's own log reader and by roost.tlog.read."""

import subprocess
import sys
import textwrap

import pytest
from pymavlink import mavutil
from pymavlink.dialects.v10 import common as mav1
from pymavlink.dialects.v20 import common as mav2

from roost import tlog, wire
from roost.errors import InputError


def _packets():
    """(sysid, type, bytes) of a mixed stream: two senders, long and short messages."""
    drone, aircraft = wire.new_mav(1, 1), wire.new_mav(2, 1)
    hb_d = wire.heartbeat(mav2.MAV_TYPE_OCTOROTOR, mav2.MAV_AUTOPILOT_GENERIC)
    hb_a = wire.heartbeat(mav2.MAV_TYPE_FIXED_WING, mav2.MAV_AUTOPILOT_GENERIC)
    out = []
    for k in range(20):
        out.append((1, "HEARTBEAT", hb_d.pack(drone)))
        out.append((2, "HEARTBEAT", hb_a.pack(aircraft)))
        out.append((2, "ATTITUDE", wire.attitude(0.1 * k, 0.01 * k).pack(aircraft)))
    for m in wire.statustexts(mav2.MAV_SEVERITY_NOTICE, "LANDED: miss 1.21 m at 0.25 m/s " * 3, 7):
        out.append((1, "STATUSTEXT", m.pack(drone)))
    return out


def test_pymavlink_reads_back_every_record_with_its_timestamp(tmp_path):
    packets = _packets()
    stamps = iter(1.7e9 + 0.25 * i for i in range(len(packets)))
    path = tmp_path / "x.tlog"
    w = tlog.TlogWriter(path, clock=lambda: next(stamps))
    for _sys, _type, data in packets:
        w.write(data)
    w.close()
    log = mavutil.mavlink_connection(str(path))
    seen = []
    while (m := log.recv_msg()) is not None:
        seen.append((m.get_srcSystem(), m.get_type(), round(m._timestamp, 6)))
    assert seen == [(s, ty, round(1.7e9 + 0.25 * i, 6)) for i, (s, ty, _d) in enumerate(packets)]
    ours = [(m.get_srcSystem(), m.get_type(), round(t, 6)) for t, m in tlog.read(path)]
    assert ours == seen


def test_the_packets_of_one_datagram_are_one_write_and_one_record_each(tmp_path):
    """write_packets (a received datagram's messages) gives the records write gives one by one, with
    the datagram's one timestamp, in a single write(2)."""
    packets = [data for _s, _t, data in _packets()]
    one, many = tmp_path / "one.tlog", tmp_path / "many.tlog"
    w = tlog.TlogWriter(one, clock=lambda: 1.7e9)
    for data in packets:
        w.write(data)
    w.close()
    w = tlog.TlogWriter(many, clock=lambda: 1.7e9)
    writes = []
    real = w._f.write
    w._f.write = lambda b: writes.append(len(b)) or real(b)
    w.write_packets(packets)
    w.close()
    assert many.read_bytes() == one.read_bytes() and w.records == len(packets)
    assert writes == [len(one.read_bytes())]


def test_packet_length_of_v1_v2_and_signed_frames():
    v1 = mav1.MAVLink(None, srcSystem=1, srcComponent=1)
    signed = mav2.MAVLink(None, srcSystem=1, srcComponent=191)
    signed.signing.secret_key = bytes(range(32))
    signed.signing.sign_outgoing = True
    frames = [mav1.MAVLink_heartbeat_message(2, 0, 0, 0, 4, 3).pack(v1),
              wire.setpoint(1.0, [0.1, 0.2, 0.3]).pack(wire.new_mav(1, 191)),
              wire.setpoint(1.0, [0.1, 0.2, 0.3]).pack(signed)]
    assert [f[0] for f in frames] == [0xFE, 0xFD, 0xFD]
    assert len(frames[2]) == len(frames[1]) + 13
    assert [tlog.packet_length(f[:3]) for f in frames] == [len(f) for f in frames]
    assert tlog.packet_length(b"\x00\x01\x02") is None


def test_a_log_cut_mid_record_reads_up_to_the_cut(tmp_path):
    packets = _packets()
    path = tmp_path / "cut.tlog"
    w = tlog.TlogWriter(path, clock=lambda: 1.0)
    for _s, _t, data in packets:
        w.write(data)
    w.close()
    raw = path.read_bytes()
    path.write_bytes(raw[:-5])
    assert len(list(tlog.read(path))) == len(packets) - 1


def test_nothing_logged_is_lost_when_the_writer_is_killed(tmp_path):
    path = tmp_path / "killed.tlog"
    child = textwrap.dedent(f"""
        import sys, time
        from roost import tlog, wire
        w = tlog.TlogWriter({str(path)!r})
        mav = wire.new_mav(1, 1)
        for k in range(100000):
            w.write(wire.attitude(0.01 * k, 0.0).pack(mav))
            print(k + 1, flush=True)
            if k + 1 == 57:
                time.sleep(60)
    """)
    p = subprocess.Popen([sys.executable, "-c", child], stdout=subprocess.PIPE, text=True)
    try:
        for line in p.stdout:
            if int(line) == 57:
                break
        p.kill()          # SIGKILL: no atexit, no close, no flush
    finally:
        p.wait(10)
    assert [m.get_type() for _t, m in tlog.read(path)] == ["ATTITUDE"] * 57


def test_unwritable_path_is_an_input_error(tmp_path):
    (tmp_path / "file").write_text("")
    with pytest.raises(InputError, match="cannot write the tlog"):
        tlog.open_writer(tmp_path / "file" / "x.tlog")
    assert tlog.open_writer(None) is None
