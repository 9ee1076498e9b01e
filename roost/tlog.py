"""Telemetry logs (.tlog) as MAVProxy writes them: per record an 8-byte big-endian timestamp (µs since
the Unix epoch, wall clock) followed by one raw MAVLink packet. pymavlink's mavlogdump.py, MAVExplorer
and MAVProxy's replay read them unchanged.

A process calls :meth:`TlogWriter.write` from the one function its datagrams pass through
(roost.udp.MavSocket), once per MAVLink packet: a datagram holding several packets is written as
several records, because a reader expects a timestamp before every packet.
"""

from __future__ import annotations

import struct
import time
from pathlib import Path
from typing import Callable, Iterator

from roost import wire
from roost.errors import InputError

_STAMP = struct.Struct(">Q")
_V1, _V2 = 0xFE, 0xFD
_SIGNED = 0x01            # MAVLink 2 incompat_flags: a 13-byte signature follows the checksum


class TlogWriter:
    """Appends records to a .tlog; every record reaches the file before write() returns, so a process
    killed mid-run loses nothing it has logged (the file is unbuffered: one write(2) per record, or
    per datagram for :meth:`write_frames`)."""

    def __init__(self, path: str | Path, clock: Callable[[], float] = time.time):
        self.path = Path(path)
        self.path.parent.mkdir(parents=True, exist_ok=True)
        self._f = open(self.path, "ab", buffering=0)
        self._clock = clock
        self.records = 0

    def write(self, packet: bytes, t: float | None = None) -> None:
        self.write_packets((packet,), t)

    def write_packets(self, packets, t: float | None = None) -> None:
        """Several packets (those parsed from one datagram) as one record each, in one write(2)."""
        stamp = _STAMP.pack(int((self._clock() if t is None else t) * 1e6))
        records = [part for packet in packets for part in (stamp, bytes(packet))]
        if records:
            self._f.write(b"".join(records))
            self.records += len(records) // 2

    def write_frames(self, data: bytes, t: float | None = None) -> None:
        """Several MAVLink packets back to back (one datagram) as one record each."""
        stamp = _STAMP.pack(int((self._clock() if t is None else t) * 1e6))
        records, i = [], 0
        while i < len(data):
            n = packet_length(data[i:i + 3])
            if n is None or i + n > len(data):
                break   # not ours to log: only well-formed packets go in a tlog
            records += (stamp, data[i:i + n])
            i += n
        if records:
            self._f.write(b"".join(records))
            self.records += len(records) // 2

    def close(self) -> None:
        self._f.close()


def open_writer(path: str | Path | None) -> TlogWriter | None:
    """A writer for ``path``, or None when no log was asked for; an unwritable path is an InputError."""
    if path is None or str(path) == "":
        return None
    try:
        return TlogWriter(path)
    except OSError as exc:
        raise InputError(f"cannot write the tlog {path}: {exc.strerror or exc}") from None


def packet_length(head: bytes) -> int | None:
    """Length of the MAVLink packet whose first 3 bytes are ``head``, or None if it is not one."""
    if len(head) < 3:
        return None
    if head[0] == _V1:
        return 6 + head[1] + 2
    if head[0] == _V2:
        return 10 + head[1] + 2 + (13 if head[2] & _SIGNED else 0)
    return None


def read(path: str | Path) -> Iterator[tuple[float, object]]:
    """(wall time, parsed message) of every record; stops at the first record that is not a complete
    MAVLink packet (a log cut short by a kill ends there)."""
    mav = wire.new_mav(0, 0)
    with open(path, "rb") as f:
        data = f.read()
    i = 0
    while i + _STAMP.size + 3 <= len(data):
        (stamp,) = _STAMP.unpack_from(data, i)
        n = packet_length(data[i + 8:i + 11])
        if n is None or i + 8 + n > len(data):
            return
        msgs, _ = wire.parse_datagram(mav, data[i + 8:i + 8 + n])
        for m in msgs:
            yield stamp / 1e6, m
        i += 8 + n
