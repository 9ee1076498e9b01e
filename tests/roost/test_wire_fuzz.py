"""Fuzzing the wire parsers (hypothesis): arbitrary bytes, mutated frames, and well-formed messages
carrying wrong or absurd fields. Nothing may raise but ``wire.Reject``; what is accepted is exactly
what the fields say; every refused frame is counted under a known kind."""

from __future__ import annotations

import math
import warnings

import numpy as np
from hypothesis import HealthCheck, given, settings, strategies as st

from roost import signing, wire
from roost.frames import local_frame, mission_to_ned, ned_to_mission
from roost.scenario import Origin

M = wire.mavlink
FRAME = local_frame(Origin(42.2936, -83.7166, 250.0))
KINDS = {"unparsable", "truncated", "bad_crc", "unknown_id", "malformed", "wrong_sender", "wrong_target",
         "wrong_frame", "wrong_type_mask", "non_finite", "out_of_range", "no_fix", *signing.KINDS}
FUZZ = settings(max_examples=400, deadline=None, derandomize=True, suppress_health_check=[HealthCheck.too_slow])

floats = st.floats(allow_nan=True, allow_infinity=True, width=32)
u8, u16 = st.integers(0, 255), st.integers(0, 0xFFFF)
i32 = st.integers(-2 ** 31, 2 ** 31 - 1)


def _pack(msg, sysid=wire.GUIDANCE_SYSID, compid=wire.GUIDANCE_COMPID) -> bytes:
    return msg.pack(wire.new_mav(sysid, compid))


def _parse(data: bytes, mav=None):
    mav = mav or wire.new_mav(wire.DRONE_SYSID, wire.DRONE_COMPID)
    msgs, rejects = wire.parse_datagram(mav, data)
    assert set(rejects) <= KINDS, rejects
    return msgs, rejects


@FUZZ
@given(st.binary(max_size=600))
def test_arbitrary_bytes_never_raise(data):
    _parse(data)


@FUZZ
@given(st.data())
def test_mutated_and_truncated_frames_never_raise_and_are_not_taken_for_good(data):
    good = _pack(wire.setpoint(3.0, [1.0, 2.0, -0.5]))
    frame = bytearray(good)
    for _ in range(data.draw(st.integers(1, 4), label="mutations")):
        i = data.draw(st.integers(0, len(frame) - 1))
        frame[i] = data.draw(u8.filter(lambda b, old=frame[i]: b != old))
    cut = data.draw(st.integers(0, len(frame)), label="cut")
    msgs, rejects = _parse(bytes(frame[:cut]))
    # The CRC covers every byte after the start marker: no changed or shortened frame gets through
    # (the odds of a CRC-16 collision over these few hundred cases are ~1e-3), and each is counted.
    assert msgs == []
    assert bool(rejects) == (cut > 0)


@FUZZ
@given(sender=st.tuples(u8, u8), target=st.tuples(u8, u8), frame=u8, mask=u16,
       a=st.tuples(floats, floats, floats), t_ms=st.integers(0, 2 ** 32 - 1))
def test_setpoint_decoder_accepts_only_what_the_contract_allows(sender, target, frame, mask, a, t_ms):
    m = M.MAVLink_set_position_target_local_ned_message(t_ms, target[0], target[1], frame, mask,
                                                        0, 0, 0, 0, 0, 0, a[0], a[1], a[2], 0, 0)
    msgs, rejects = _parse(_pack(m, *sender))
    assert len(msgs) == 1 and rejects == []
    try:
        t, u = wire.decode_setpoint(msgs[0])
    except wire.Reject as r:
        assert r.kind in KINDS
        ok = (sender == (1, 191) and target == (1, 1) and frame == M.MAV_FRAME_LOCAL_NED
              and mask == wire.TYPE_MASK_ACCEL_ONLY and all(math.isfinite(x) and abs(x) <= wire.ABSURD_ACCEL
                                                              for x in a))
        assert not ok, r.kind
        return
    assert sender == (1, 191) and target == (1, 1) and frame == M.MAV_FRAME_LOCAL_NED
    assert mask == wire.TYPE_MASK_ACCEL_ONLY
    assert np.all(np.isfinite(u)) and np.max(np.abs(u)) <= wire.ABSURD_ACCEL
    np.testing.assert_array_equal(u, wire.accel_from_ned(*np.float32(a)))
    assert t == t_ms / 1000.0


@FUZZ
@given(sender=st.tuples(u8, u8), lat=i32, lon=i32, alt=i32, hdg=u16, t_ms=st.integers(0, 2 ** 32 - 1))
def test_aircraft_sample_decoder_refuses_what_is_not_a_fix_of_this_scenario(sender, lat, lon, alt, hdg, t_ms):
    m = M.MAVLink_global_position_int_message(t_ms, lat, lon, alt, 0, 0, 0, 0, hdg)
    (msg,), _ = _parse(_pack(m, *sender))
    try:
        t, y = wire.decode_aircraft_sample(FRAME, msg)
    except wire.Reject as r:
        assert r.kind in KINDS
        return
    assert sender == (wire.AIRCRAFT_SYSID, wire.AIRCRAFT_COMPID) and hdg <= 35999
    assert np.all(np.isfinite(y)) and np.linalg.norm(y[:3]) <= wire.ABSURD_DISTANCE
    assert -math.pi < y[3] <= math.pi and t == t_ms / 1000.0


@FUZZ
@given(sender=st.tuples(u8, u8), fix=u8, lat=i32, lon=i32, alt=i32, t_us=st.integers(0, 2 ** 64 - 1))
def test_gps_decoder_refuses_no_fix_and_absurd_positions(sender, fix, lat, lon, alt, t_us):
    m = M.MAVLink_gps_raw_int_message(t_us, fix, lat, lon, alt, 0xFFFF, 0xFFFF, 0xFFFF, 0xFFFF, 255)
    (msg,), _ = _parse(_pack(m, *sender))
    try:
        t, r = wire.decode_gps(FRAME, msg)
    except wire.Reject as rej:
        assert rej.kind in KINDS
        return
    assert sender == (wire.DRONE_SYSID, wire.DRONE_COMPID) and fix >= M.GPS_FIX_TYPE_3D_FIX
    assert np.all(np.isfinite(r)) and np.linalg.norm(r) <= wire.ABSURD_DISTANCE and math.isfinite(t)


@FUZZ
@given(st.lists(st.sampled_from(["good", "garbage", "cut", "crc"]), min_size=1, max_size=8), st.binary(max_size=40))
def test_a_datagram_of_many_frames_yields_exactly_its_intact_ones(parts, junk):
    mav_out = wire.new_mav(wire.GUIDANCE_SYSID, wire.GUIDANCE_COMPID)
    data, n_good = b"", 0
    for k, part in enumerate(parts):
        f = bytearray(wire.setpoint(0.02 * k, [0.1 * k, 0, 0]).pack(mav_out))
        if part == "good":
            n_good += 1
        elif part == "garbage":
            f = bytearray(junk.replace(b"\xfd", b"\x00").replace(b"\xfe", b"\x00"))
        elif part == "cut":
            f = f[: len(f) // 2]
        else:
            f[-1] ^= 0xFF
        data += bytes(f)
    msgs, _ = _parse(data)
    # a cut frame may swallow the start of the next one, never produce a false one
    assert len(msgs) <= n_good
    assert all(m.get_type() == "SET_POSITION_TARGET_LOCAL_NED" for m in msgs)
    if "cut" not in parts:
        assert len(msgs) == n_good


doubles = st.floats(allow_nan=True, allow_infinity=True, width=64)


@FUZZ
@given(u=st.tuples(doubles, doubles, doubles))
def test_the_fields_built_without_numpy_scalars_are_numpys_to_the_bit(u):
    """The setpoint's float32 fields, its decode and GLOBAL_POSITION_INT's velocity, as the hot path
    builds them from Python floats, against numpy's arithmetic on the same values: NaN, infinities,
    float32 overflow and subnormals included."""
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", RuntimeWarning)   # numpy's float32 overflow to inf, both sides
        want = mission_to_ned(np.array(u, float)).astype(np.float32)
        got = np.array(wire.accel_ned_fields(np.array(u, float)), dtype=np.float32)
        from_list = np.array(wire.accel_ned_fields(list(u)), dtype=np.float32)
    assert got.view(np.uint32).tolist() == want.view(np.uint32).tolist()
    assert from_list.view(np.uint32).tolist() == want.view(np.uint32).tolist()
    afx, afy, afz = (float(a) for a in want)
    np.testing.assert_array_equal(wire.accel_from_ned(afx, afy, afz).view(np.uint64),
                                  ned_to_mission(np.array([afx, afy, afz], float)).view(np.uint64))
    if all(math.isfinite(c) and abs(c) < 1e300 for c in u):
        ned = mission_to_ned(np.array(u, float))
        assert wire.velocity_cms(np.array(u, float)) == tuple(int(round(max(-32767.0, min(32767.0, c * 100.0))))
                                                             for c in ned)
