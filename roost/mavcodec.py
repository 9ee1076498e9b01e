"""The per-tick MAVLink 2 messages packed and parsed at the cost of their bytes, the same bytes as pymavlink's.

pymavlink's generic path builds a header object, a bytearray, a CRC object and a fresh SHA-256 per
frame, and its parser walks a datagram frame by frame through a shared buffer: at the lockstep's
rates that is most of what a process does per tick. Here the messages sent every tick are packed
and parsed with the layouts of pymavlink's own generated classes (their ``unpacker`` struct, field
order, array lengths and ``crc_extra``, read from the classes, not restated), the X.25 checksum
comes from ``fastcrc`` (the C implementation pymavlink itself uses when installed), and signing
hashes with a copy of one SHA-256 already fed the key.

Everything else goes to pymavlink unchanged: other messages, MAVLink 1, datagrams that are not a
clean run of MAVLink 2 frames (garbage, truncation, a frame length that overruns) and frames with
unknown incompatibility flags. What comes out is what pymavlink gives for the same bytes: the same
frames (tests/roost/test_mavcodec.py compares them byte for byte), the same message objects with the same
fields, header, buffer and signed flag, the same refusals, and the same counters on the codec.
"""

from __future__ import annotations

import hashlib
import struct
from operator import attrgetter, itemgetter

from fastcrc.crc16 import mcrf4xx   # X.25 (MCRF4XX) CRC-16: MAVLink's checksum
from pymavlink.dialects.v20 import common as mavlink

# The messages of a lockstep tick and of the streams at their rates (docs/protocol.md).
FAST_MESSAGES = ("SET_POSITION_TARGET_LOCAL_NED", "GPS_RAW_INT", "SYSTEM_TIME", "GLOBAL_POSITION_INT", "ATTITUDE",
                 "HEARTBEAT", "BATTERY_STATUS", "LOCAL_POSITION_NED", "LANDING_TARGET")

_V2 = mavlink.PROTOCOL_MARKER_V2
_SIGNED = mavlink.MAVLINK_IFLAG_SIGNED
_SIG_LEN = mavlink.MAVLINK_SIGNATURE_BLOCK_LEN
_HEADER = struct.Struct("<BBBBBBBHB")   # magic, len, incompat, compat, seq, sysid, compid, msgid low 16, high 8
_HEADER_LEN = _HEADER.size
_STAMP = struct.Struct("<BQ")          # link id and the 48-bit timestamp (the first 7 bytes of these 9)


class _Layout:
    """One message type as pymavlink's generated class defines it."""

    def __init__(self, cls):
        self.cls = cls
        self.msgid = cls.id
        self.crc_extra = bytes([cls.crc_extra])
        self.struct = cls.unpacker                 # pymavlink's own precompiled struct.Struct
        self.size = cls.unpacker.size
        lengths = list(cls.lengths)                # per wire-order field: 1, or the array length
        names = list(cls.ordered_fieldnames)       # wire order (largest types first)
        if any(c in cls.unpacker.format for c in "sc"):
            raise ValueError(f"{cls.msgname}: character fields are not handled here")
        self.wire_fields = list(zip(names, lengths))
        self.plain = all(n == 1 for n in lengths)
        # The constructor's arguments (definition order) as (offset, length) in the unpacked tuple.
        starts = [sum(lengths[:i]) for i in range(len(lengths))]
        self.args = [(starts[o], lengths[o]) for o in cls.orders]
        self.fields = attrgetter(*names)
        self.in_order = itemgetter(*(i for i, _ in self.args))
        # The attributes the constructor sets besides the fields (header, buffers, type name...): a
        # message is made by filling in a blank instance, which is the constructor's work without
        # its Python call per attribute. tests/roost/test_mavcodec.py compares the objects attribute by attribute.
        sample = cls(*[0 if n == 1 else [0] * n for _, n in self.args])
        self.fieldnames = list(cls.fieldnames)
        self.base = {k: v for k, v in vars(sample).items() if k not in self.fieldnames}

    def payload(self, msg) -> bytes:
        if self.plain:
            return self.struct.pack(*self.fields(msg))
        values = []
        for (_, n), v in zip(self.wire_fields, self.fields(msg)):
            if n == 1:
                values.append(v)
            else:
                values.extend(v[i] for i in range(n))   # as the generated pack: exactly n elements
        return self.struct.pack(*values)

    def message(self, body: memoryview):
        """The message object of a payload (zero-extended to full size, as MAVLink 2 truncates)."""
        if len(body) < self.size:
            body = bytes(body) + bytes(self.size - len(body))
        t = self.struct.unpack_from(body)
        values = self.in_order(t) if self.plain else [t[i] if n == 1 else list(t[i:i + n]) for i, n in self.args]
        m = object.__new__(self.cls)
        d = m.__dict__
        d.update(self.base)
        d.update(zip(self.fieldnames, values))
        return m


LAYOUTS: dict[int, _Layout] = {
    lay.msgid: lay for lay in (_Layout(mavlink.mavlink_map[getattr(mavlink, "MAVLINK_MSG_ID_" + name)])
                               for name in FAST_MESSAGES)}

# By class, not by msg.id: BATTERY_STATUS has a field of its own named ``id`` (the battery's).
_BY_CLASS = {lay.cls: lay for lay in LAYOUTS.values()}

_keyed: dict[bytes, "hashlib._Hash"] = {}


def _keyed_sha256(key: bytes):
    """A SHA-256 already fed ``key``: each signature is a .copy() of it, not a hash of key + frame anew."""
    h = _keyed.get(key)
    if h is None:
        h = _keyed[key] = hashlib.sha256(key)
    return h


def signature(key: bytes, signed_part) -> bytes:
    """The 6-byte MAVLink 2 signature of everything before it (header … link id and timestamp)."""
    h = (_keyed.get(key) or _keyed_sha256(key)).copy()   # a frame or two per tick each way: no call more
    h.update(signed_part)
    return h.digest()[:6]


# --- out -----------------------------------------------------------------------------------------------


def pack(msg, mav) -> bytes:
    """``msg.pack(mav)``: the frame, with ``mav``'s seq, ids and signing (the timestamp counts up by one
    per frame signed); pymavlink's own pack for any message not in FAST_MESSAGES."""
    lay = _BY_CLASS.get(type(msg))
    if lay is None:
        return msg.pack(mav)
    payload = lay.payload(msg).rstrip(b"\0") or b"\0"   # MAVLink 2 drops trailing zeros, keeps one byte
    s = mav.signing
    sign = s.sign_outgoing
    frame = _HEADER.pack(_V2, len(payload), _SIGNED if sign else 0, 0, mav.seq, mav.srcSystem, mav.srcComponent,
                         lay.msgid & 0xFFFF, lay.msgid >> 16) + payload
    crc = mcrf4xx(lay.crc_extra, mcrf4xx(frame[1:], 0xFFFF))
    frame += crc.to_bytes(2, "little")
    if sign:
        frame += _STAMP.pack(s.link_id, s.timestamp)[:7]
        frame += signature(s.secret_key, frame)
        s.timestamp += 1
    return frame


# --- in ------------------------------------------------------------------------------------------------


def _frames(data: bytes) -> list[tuple[int, int]] | None:
    """(start, end) of each frame when ``data`` is MAVLink 2 frames back to back and nothing else, else None."""
    out, i, n = [], 0, len(data)
    while i < n:
        if data[i] != _V2 or n - i < 3:
            return None
        end = i + _HEADER_LEN + data[i + 1] + 2 + (_SIG_LEN if data[i + 2] & _SIGNED else 0)
        if end > n:
            return None
        out.append((i, end))
        i = end
    return out


def parse(mav, data: bytes) -> list | None:
    """The messages (pymavlink's MAVLink_bad_data and MAVLink_unknown included) of one datagram, as
    ``mav.parse_buffer`` gives them for a fresh buffer; None when the datagram is not a clean run of
    MAVLink 2 frames (the caller gives it to pymavlink)."""
    spans = _frames(data)
    if spans is None:
        return None
    mav.total_bytes_received += len(data)
    out = []
    for i, end in spans:
        frame = bytearray(data[i:end])
        m = _decode(mav, frame) if frame[2] & ~_SIGNED == 0 and frame[7] | frame[8] << 8 | frame[9] << 16 in LAYOUTS \
            else _pymavlink_decode(mav, frame)
        mav.total_packets_received += 1
        if mav.callback is not None and mav.callback_args is not None and mav.callback_kwargs is not None:
            mav.callback(m, *mav.callback_args, **mav.callback_kwargs)   # as pymavlink's parse_char
        out.append(m)
    return out


def _pymavlink_decode(mav, frame: bytearray):
    # As pymavlink's parse_char does with a frame it has cut out, robust parsing on.
    try:
        if frame[2] & ~_SIGNED:
            raise mavlink.MAVError("invalid incompat_flags 0x%x 0x%x %u" % (frame[2], frame[0], len(frame)))
        return mav.decode(frame)
    except mavlink.MAVError as reason:
        mav.total_receive_errors += 1
        return mavlink.MAVLink_bad_data(frame, reason.message)


def _decode(mav, frame: bytearray):
    """mav.decode for a LAYOUTS message, its checks in pymavlink's order: CRC, then signature."""
    _magic, mlen, incompat, compat, seq, sysid, compid, lo, hi = _HEADER.unpack_from(frame)
    msgid = lo | hi << 16
    lay = LAYOUTS[msgid]
    sig_len = _SIG_LEN if incompat & _SIGNED else 0
    body_end = _HEADER_LEN + mlen
    crc = frame[body_end] | frame[body_end + 1] << 8
    view = memoryview(frame)
    if crc != mcrf4xx(lay.crc_extra, mcrf4xx(view[1:body_end], 0xFFFF)) and not mavlink.MAVLINK_IGNORE_CRC:
        want = mcrf4xx(lay.crc_extra, mcrf4xx(view[1:body_end], 0xFFFF))
        mav.total_receive_errors += 1
        return mavlink.MAVLink_bad_data(frame, "invalid MAVLink CRC in msgID %u 0x%04x should be 0x%04x"
                                        % (msgid, crc, want))
    s = mav.signing
    sig_ok = False
    if sig_len:
        s.sig_count += 1
    if s.secret_key is not None:
        accept = False
        if sig_len:
            sig_ok = accept = mav.check_signature(frame, sysid, compid)
            if sig_ok:
                s.goodsig_count += 1
            else:
                s.badsig_count += 1
            if not accept and s.allow_unsigned_callback is not None:
                accept = s.allow_unsigned_callback(mav, msgid)
                if accept:
                    s.unsigned_count += 1
                else:
                    s.reject_count += 1
        elif s.allow_unsigned_callback is not None:
            accept = s.allow_unsigned_callback(mav, msgid)
            if accept:
                s.unsigned_count += 1
            else:
                s.reject_count += 1
        if not accept:
            mav.total_receive_errors += 1
            return mavlink.MAVLink_bad_data(frame, "Invalid signature")
    m = lay.message(view[_HEADER_LEN:body_end][:lay.size])
    m._signed = sig_ok
    if sig_ok:
        m._link_id = frame[-13]
    m._msgbuf = frame
    m._payload = frame[6:body_end]   # sic: pymavlink's decode takes the payload from byte 6 for MAVLink 2 too
    m._crc = crc
    m._header = mavlink.MAVLink_header(msgid, incompat, compat, mlen, seq, sysid, compid)
    return m
