"""roost.mavcodec against pymavlink, for every message it handles, both ways, signed and unsigned:
the same bytes on encode, the same message objects on decode, and (hypothesis) the same accepted
messages and the same refusals, by kind and in order, for corrupted, truncated and mixed datagrams
and for the signing refusals (wrong key, replay, unsigned), with the same signing state after."""

from __future__ import annotations

import re
import struct
from unittest import mock

import pytest
from hypothesis import HealthCheck, given, settings, strategies as st

from roost import mavcodec, signing, wire

M = wire.mavlink
KEY = bytes(range(32))
OTHER = bytes(range(1, 33))
FUZZ = settings(max_examples=200, deadline=None, derandomize=True, suppress_health_check=[HealthCheck.too_slow])
NAMES = mavcodec.FAST_MESSAGES

_INTS = {c: (-(1 << (8 * struct.calcsize(c) - 1)), (1 << (8 * struct.calcsize(c) - 1)) - 1) for c in "bhiq"}
_INTS.update({c: (0, (1 << (8 * struct.calcsize(c))) - 1) for c in "BHIQ"})


def _codes(fmt: str) -> list[str]:
    """Per element of the unpacked tuple, its struct code ("<iih10H" → i, i, h, H × 10)."""
    return [c for n, c in re.findall(r"(\d*)([a-zA-Z])", fmt) for _ in range(int(n or 1))]


def _value(code: str):
    if code in "fd":
        # float32 values only (a float field holds one; pymavlink rounds any other the same way too)
        return st.floats(width=32, allow_nan=False) | st.sampled_from([float("inf"), float("-inf"), -0.0, 0.0])
    lo, hi = _INTS[code]
    return st.integers(lo, hi) | st.sampled_from([0, lo, hi])


def message(name: str):
    """A strategy for messages of type ``name`` with any values their fields can hold."""
    lay = mavcodec.LAYOUTS[getattr(M, "MAVLINK_MSG_ID_" + name)]
    codes = _codes(lay.struct.format)
    args = [_value(codes[i]) if n == 1 else st.lists(_value(codes[i]), min_size=n, max_size=n) for i, n in lay.args]
    return st.tuples(*args).map(lambda a: lay.cls(*a))


any_message = st.sampled_from(NAMES).flatmap(message)


def _mavs(signed: bool, sysid=wire.GUIDANCE_SYSID, compid=wire.GUIDANCE_COMPID):
    """Two identical codecs: one packs through pymavlink, one through mavcodec."""
    pair = [wire.new_mav(sysid, compid) for _ in range(2)]
    for mav in pair:
        mav.seq = 17
        if signed:
            signing.enable(mav, KEY, signing.GUIDANCE_LINK_ID)
            mav.signing.timestamp = 0x1234_5678_9A
    return pair


def _pymavlink_parse(mav, data: bytes):
    with mock.patch.object(mavcodec, "parse", lambda _mav, _data: None):
        return wire.parse_datagram(mav, data)


def _same_message(a, b) -> None:
    assert type(a) is type(b)
    assert a.to_dict() == b.to_dict() or repr(a.to_dict()) == repr(b.to_dict())   # NaN ≠ NaN, same repr
    assert list(vars(a)) == list(vars(b))   # the same attributes, in the same order
    for attr, value in vars(b).items():
        if attr != "_header" and attr not in b.get_fieldnames():
            assert getattr(a, attr) == value, attr
    assert vars(a._header) == vars(b._header)


def _receiver(key: bytes | None):
    mav = wire.new_mav(wire.DRONE_SYSID, wire.DRONE_COMPID)
    if key is not None:
        signing.enable(mav, key, signing.DRONE_LINK_ID, accept_unsigned={M.MAVLINK_MSG_ID_HEARTBEAT}.__contains__)
        mav.signing.timestamp = 0
    return mav


def _state(mav) -> tuple:
    s = mav.signing
    return (mav.total_packets_received, mav.total_receive_errors, mav.total_bytes_received, s.timestamp,
            dict(s.stream_timestamps), s.sig_count, s.goodsig_count, s.badsig_count, s.unsigned_count, s.reject_count)


def _agree(data: bytes, key: bytes | None, before: list[bytes] = ()) -> tuple[list, list[str]]:
    """mavcodec's and pymavlink's parse of ``data`` (after ``before`` on both) agree in every respect."""
    ours, theirs = _receiver(key), _receiver(key)
    for earlier in before:
        wire.parse_datagram(ours, earlier)
        _pymavlink_parse(theirs, earlier)
    got, want = wire.parse_datagram(ours, data), _pymavlink_parse(theirs, data)
    assert got[1] == want[1]
    assert len(got[0]) == len(want[0])
    for a, b in zip(*(got[0], want[0])):
        _same_message(a, b)
    assert _state(ours) == _state(theirs)
    return got


@pytest.mark.parametrize("name", NAMES)
@pytest.mark.parametrize("signed", [False, True], ids=["unsigned", "signed"])
def test_every_message_packs_to_pymavlinks_bytes_and_parses_to_its_message(name, signed):
    @settings(FUZZ, max_examples=40)
    @given(st.lists(message(name), min_size=1, max_size=3))
    def check(msgs):
        theirs, ours = _mavs(signed)
        frames = []
        for m in msgs:
            want = m.pack(theirs)
            got = mavcodec.pack(m, ours)
            assert got == want
            assert ours.signing.timestamp == theirs.signing.timestamp
            frames.append(got)
            for mav in (theirs, ours):
                mav.seq = (mav.seq + 1) % 256
        msgs_in, rejects = _agree(b"".join(frames), KEY if signed else None)
        assert rejects == [] and len(msgs_in) == len(msgs)
        assert [m.get_msgbuf() for m in msgs_in] == frames
        assert all(m.get_signed() == signed for m in msgs_in)
    check()


def test_the_fast_path_is_taken_for_its_messages_only():
    out = wire.new_mav(wire.GUIDANCE_SYSID, wire.GUIDANCE_COMPID)
    fast = wire.setpoint(1.0, [0.5, 0.0, -1.0]).pack(out)
    with mock.patch.object(mavcodec, "_pymavlink_decode", side_effect=AssertionError("slow path")):
        assert len(mavcodec.parse(_receiver(None), fast)) == 1
    other = wire.statustexts(M.MAV_SEVERITY_INFO, "hello", 1)[0]
    assert mavcodec.pack(other, wire.new_mav(1, 191)) == other.pack(wire.new_mav(1, 191))   # pymavlink's own
    assert mavcodec.parse(_receiver(None), fast + b"\x00") is None          # trailing garbage: pymavlink's
    assert mavcodec.parse(_receiver(None), fast[:-1]) is None               # truncated: pymavlink's
    assert mavcodec.parse(_receiver(None), wire.setpoint(1.0, [0, 0, 0]).pack(out, force_mavlink1=True)) is None


def _datagram(draw, key_out: bytes | None) -> bytes:
    mav = wire.new_mav(wire.GUIDANCE_SYSID, wire.GUIDANCE_COMPID)
    if key_out is not None:
        signing.enable(mav, key_out, signing.GUIDANCE_LINK_ID)
        mav.signing.timestamp = draw(st.integers(1, 2 ** 40))
    msgs = draw(st.lists(any_message | st.sampled_from(wire.statustexts(M.MAV_SEVERITY_INFO, "x" * 60, 3)),
                         min_size=1, max_size=4))
    frames = []
    for m in msgs:
        frames.append(m.pack(mav))
        mav.seq = (mav.seq + 1) % 256
    return b"".join(frames)


@FUZZ
@given(st.data())
def test_corrupted_datagrams_get_pymavlinks_verdict(data):
    key_in = data.draw(st.sampled_from([None, KEY]), label="receiver key")
    key_out = data.draw(st.sampled_from([None, KEY, OTHER]), label="sender key")
    frame = bytearray(_datagram(data.draw, key_out))
    for _ in range(data.draw(st.integers(0, 3), label="mutations")):
        i = data.draw(st.integers(0, len(frame) - 1))
        frame[i] = data.draw(st.integers(0, 255))
    cut = data.draw(st.integers(0, len(frame)), label="cut")
    _agree(bytes(frame[:cut]), key_in)


@FUZZ
@given(st.data())
def test_signing_refusals_and_replays_are_pymavlinks_and_roosts(data):
    """Replays, stale new streams and wrong keys, after earlier authentic traffic: the same refusals
    (roost.signing: the hash is checked before a stream's timestamp moves) and the same state."""
    earlier = [_datagram(data.draw, KEY) for _ in range(data.draw(st.integers(0, 3), label="earlier"))]
    again = data.draw(st.sampled_from(earlier), label="replayed") if earlier else b""
    now = _datagram(data.draw, data.draw(st.sampled_from([KEY, OTHER, None]), label="key"))
    _agree(again + now, KEY, earlier)


def test_signature_is_the_key_then_the_frame_hashed():
    import hashlib
    part = bytes(range(40))
    assert mavcodec.signature(KEY, part) == hashlib.sha256(KEY + part).digest()[:6]
    assert mavcodec.signature(OTHER, part) == hashlib.sha256(OTHER + part).digest()[:6]
