"""MAVLink over UDP for the processes: endpoints, one socket with its codec, counters per peer.

Every datagram a process sends or receives passes through :meth:`MavSocket._out` and
:meth:`MavSocket._in`: the one place where a tlog recorder or MAVLink signing hooks in.

Counters, per peer link: ``sent`` (messages sent), ``received`` (well-formed MAVLink messages), and
``rejected`` by kind (garbage, bad CRC, unknown id, wrong sender/target/frame/type_mask, NaN, absurd
values, stale ticks...). A message rejected for its content counts as received and as rejected.
"""

from __future__ import annotations

import select
import socket
from collections import Counter
from dataclasses import dataclass, field

from roost import mavcodec, wire
from roost.errors import InputError

Address = tuple[str, int]
MAX_DATAGRAM = 65535
# Bytes of MAVLink per datagram sent: an Ethernet frame's UDP payload (1500 − 20 − 8), so that a
# datagram crossing a real network is never fragmented (one lost fragment loses it whole). Frames
# beyond it go on in the next datagram.
DATAGRAM_BUDGET = 1472

# The process's flight log (a roost.tlog.TlogWriter), shared by all its sockets; set at start-up by
# roost.proc from --tlog. Every packet sent and every well-formed packet received is logged.
_tlog = None


def log_to(writer) -> None:
    global _tlog
    _tlog = writer


def parse_endpoint(text: str, what: str = "endpoint") -> Address:
    """'host:port' → (host, port); a bad one is an InputError naming ``what``."""
    host, sep, port = str(text).strip().rpartition(":")
    try:
        number = int(port)
    except ValueError:
        number = -1
    if not sep or not host or not 0 < number < 65536:
        raise InputError(f"{what}: must be HOST:PORT with a port in 1..65535, got {text!r}")
    return host, number


def format_endpoint(addr: Address) -> str:
    return f"{addr[0]}:{addr[1]}"


def free_port(kind: int = socket.SOCK_DGRAM, host: str = "127.0.0.1") -> int:
    """A port the OS says is free now (for tests and parallel runs; it may be taken again later)."""
    with socket.socket(socket.AF_INET, kind) as s:
        s.bind((host, 0))
        return s.getsockname()[1]


@dataclass
class LinkStats:
    sent: int = 0
    received: int = 0
    rejected: Counter = field(default_factory=Counter)

    def as_dict(self) -> dict:
        return {"sent": self.sent, "received": self.received, "rejected": dict(self.rejected)}


class MavSocket:
    """A UDP socket speaking MAVLink as one (sysid, compid); optionally bound to listen."""

    def __init__(self, sysid: int, compid: int, peer: str, bind: Address | None = None):
        self.mav = wire.new_mav(sysid, compid)
        self.sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        if bind is not None:
            try:
                self.sock.bind((socket.gethostbyname(bind[0]), bind[1]))
            except OSError as exc:
                raise InputError(f"cannot listen on UDP {format_endpoint(bind)}: {exc.strerror or exc}") from None
        self.peer = peer                     # the link name received datagrams are counted under
        self.links: dict[str, LinkStats] = {}
        self._ips: dict[str, str] = {}

    def link(self, name: str) -> LinkStats:
        s = self.links.get(name)
        if s is None:
            s = self.links[name] = LinkStats()
        return s

    def reject(self, kind: str, peer: str | None = None) -> None:
        self.link(peer or self.peer).rejected[kind] += 1

    # --- out ---------------------------------------------------------------------------------------

    def send(self, msg, addr: Address | None, peer: str | None = None) -> None:
        self.send_all((msg,), addr, peer)

    def send_all(self, msgs, addr: Address | None, peer: str | None = None) -> None:
        """Several messages in one datagram, in order (MAVLink parsers take any number per datagram),
        or in as few as DATAGRAM_BUDGET allows.

        One datagram instead of several: on a loaded 2-core machine each loopback sendto costs tens
        of µs, the largest share of a lockstep tick, and wakes the receiver once, not once per frame.
        """
        if addr is None:
            return
        frames, size = [], 0
        mav = self.mav
        for m in msgs:
            frame = mavcodec.pack(m, mav)
            mav.seq = (mav.seq + 1) % 256
            if frames and size + len(frame) > DATAGRAM_BUDGET:
                self._out(frames, addr, peer or self.peer)
                frames, size = [], 0
            frames.append(frame)
            size += len(frame)
        if frames:
            self._out(frames, addr, peer or self.peer)

    def broadcast(self, msgs, targets) -> None:
        """The same datagram (packed, and signed, once) to each (addr, peer) of ``targets``, as a radio
        broadcast is one transmission: a copy heard at one receiver is a replay at any other."""
        frames = []
        for m in msgs:
            frames.append(mavcodec.pack(m, self.mav))
            self.mav.seq = (self.mav.seq + 1) % 256
        for addr, peer in targets:
            if addr is not None and frames:
                self._out(frames, addr, peer)

    def _resolve(self, addr: Address) -> Address:
        # Once per host, not per datagram (getaddrinfo costs more than the send); failures are not
        # cached, so a compose service whose name is not yet in DNS is found when it appears.
        ip = self._ips.get(addr[0])
        if ip is None:
            ip = self._ips[addr[0]] = socket.gethostbyname(addr[0])
        return ip, addr[1]

    def _out(self, frames: list[bytes], addr: Address, peer: str) -> None:
        """One datagram of packed ``frames``; into the tlog as they are (no need to find them again)."""
        try:
            self.sock.sendto(b"".join(frames), self._resolve(addr))
        except OSError:
            # Nobody listening (ICMP refused), or an unresolvable ground station: the run goes on.
            self.link(peer).rejected["send_error"] += len(frames)
            return
        self.link(peer).sent += len(frames)
        if _tlog is not None:
            _tlog.write_packets(frames)

    # --- in ----------------------------------------------------------------------------------------

    def recv(self, timeout: float | None) -> list[tuple[object, Address]]:
        """Messages of the next datagram (waiting up to ``timeout`` s; None = forever); [] on timeout."""
        if timeout is not None:
            ready, _, _ = select.select([self.sock], [], [], max(0.0, timeout))
            if not ready:
                return []
        try:
            data, addr = self.sock.recvfrom(MAX_DATAGRAM)
        except (BlockingIOError, InterruptedError):
            return []
        except OSError:   # e.g. ECONNREFUSED left behind by an ICMP error on an earlier send
            self.reject("recv_error")
            return []
        return self._in(data, addr)

    def drain(self) -> list[tuple[object, Address]]:
        """Every message already waiting, without blocking."""
        out: list = []
        while True:
            try:
                data, addr = self.sock.recvfrom(MAX_DATAGRAM, socket.MSG_DONTWAIT)
            except (BlockingIOError, InterruptedError):
                return out
            except OSError:
                self.reject("recv_error")
                continue
            out.extend(self._in(data, addr))

    def _in(self, data: bytes, addr: Address) -> list[tuple[object, Address]]:
        msgs, rejects = wire.parse_datagram(self.mav, data)
        stats = self.link(self.peer)
        for kind in rejects:
            stats.rejected[kind] += 1
        stats.received += len(msgs)
        if _tlog is not None and msgs:
            _tlog.write_packets([m.get_msgbuf() for m in msgs])
        return [(m, addr) for m in msgs]

    def stats(self) -> dict:
        return {name: s.as_dict() for name, s in self.links.items()}

    def close(self) -> None:
        self.sock.close()

