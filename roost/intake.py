"""Reception a flood cannot starve: the genuine peer's datagrams first, everyone else's on a budget,
refused before parsing where the bytes allow, and every one counted.

A :class:`GuardedSocket` is a :class:`roost.udp.MavSocket` whose port is served by two sockets:

- the **listen** socket (the port every sender sees). Once a datagram from address A has proved
  genuine (on a signed link: frames whose signatures check; on an unsigned one: any well-formed
  message), and no other peer has spoken for ``PEER_SILENCE``, a second socket is bound to the same
  port and ``connect``-ed to A: the kernel then delivers A's datagrams to it and everyone else's to
  the listen socket, so the peer's datagrams never queue behind a flood. On a signed link, while the
  peer speaks, its ids arriving from any other address are refused (``wrong_address``): a relayed
  copy of a genuine signed frame checks, but proves nothing about where it came from.
- the **peer** socket, read first and in full by :meth:`recv` and :meth:`drain`.

The listen socket is read on a token budget (``rate`` datagrams per wall second, ``burst`` at most):
bounded work per tick whatever arrives. What it does not read waits in the kernel's bounded receive
queue, and what overflows that queue the kernel drops and counts (``SO_MEMINFO``); :meth:`stats`
reports those as ``overflow``, and :meth:`close` counts what is still queued, so every datagram that
reached the port is in the counters. The peer socket's own drops are ``overflow_peer``, apart: the
only count of genuine datagrams lost at the port (0 under every flood measured, docs/security.md). Each datagram read from it is checked on its bytes first
(:func:`precheck`): MAVLink 2 magic and frame lengths (``unparsable``, ``truncated``), sender bytes
(``wrong_sender``), signed flag (``unsigned``, unless the signer takes that message unsigned) and the
signature hash itself (``bad_signature``); only what passes reaches pymavlink's parser (CRC, unknown
id, replay window). A datagram refused from its bytes counts once per frame it holds, as a parsed one
would.
"""

from __future__ import annotations

import hashlib
import hmac
import select
import socket
import struct
import time
from collections import deque

from roost.udp import MAX_DATAGRAM, Address, MavSocket

MAGIC_V2 = 0xFD
HEADER = 10                 # magic, len, incompat, compat, seq, sysid, compid, msgid (3)
SIGNATURE = 13
SO_MEMINFO = 55             # Linux: the socket's memory counters; index 8 is the drops
_MEMINFO = struct.Struct("9I")
RATE = 5000.0               # datagrams per wall second read from the listen socket
BURST = 256
PEER_SILENCE = 2.0          # wall s: a new peer address is taken only after the old one went quiet
PEER_BATCH = 1024           # most datagrams read from the peer socket in one drain
HELD_MAX = 512              # most datagrams taken from the listen queue when a peer socket opens


def precheck(data: bytes, senders, signer, peer_ids=None) -> tuple[str | None, int]:
    """(kind, count): the refusal the bytes of one datagram already show, counted once per frame it
    holds (a datagram is refused whole), or (None, 0) to parse it.

    ``senders``: the (sysid, compid) it may come from (None: anyone); ``signer``: the codec's
    roost.signing.Signer, or None on an unsigned link; ``peer_ids``: ids that speak only from the
    peer's own address (``wrong_address`` from any other).
    """
    n = len(data)
    if n == 0 or data[0] != MAGIC_V2:
        return "unparsable", 1
    i, frames, kind = 0, 0, None
    while i < n:
        if data[i] != MAGIC_V2:
            return kind or "unparsable", max(frames, 1)
        if n - i < HEADER + 2:
            return kind or "truncated", max(frames, 1)
        signed = data[i + 2] & 1
        end = i + HEADER + data[i + 1] + 2 + (SIGNATURE if signed else 0)
        if end > n:
            return kind or "truncated", max(frames, 1)
        frames += 1
        if kind is None:
            ids = (data[i + 5], data[i + 6])
            if senders is not None and ids not in senders:
                kind = "wrong_sender"
            elif peer_ids and ids in peer_ids:
                kind = "wrong_address"
            elif signer is not None:
                if not signed:
                    if not signer.accept_unsigned(data[i + 7] | data[i + 8] << 8 | data[i + 9] << 16):
                        kind = "unsigned"
                elif not hmac.compare_digest(hashlib.sha256(signer.key + data[i:end - 6]).digest()[:6],
                                             data[end - 6:end]):
                    kind = "bad_signature"
        i = end
    return (kind, frames) if kind is not None else (None, 0)


def kernel_drops(sock: socket.socket) -> int:
    try:
        return _MEMINFO.unpack(sock.getsockopt(socket.SOL_SOCKET, SO_MEMINFO, _MEMINFO.size))[8]
    except OSError:
        return 0


class GuardedSocket(MavSocket):
    """A MavSocket that serves its genuine peer first (see the module's docstring).

    ``senders``: the (sysid, compid) pairs that may send to this port (None: any); ``learn_from``: those
    that may become the peer (default: ``senders``; None: any); ``peer_address``: the only address
    that may become the peer, when the peer is the endpoint we send to (a process whose address is
    known need not be learnt, and then a sender that speaks before it — even with the link's key —
    cannot take its place); ``connect_now``: ``peer_address`` is where the peer sends from (its source
    port is configured, not learnt), so its socket is ``connect``-ed before anything arrives: from
    the first datagram a flood at the port queues apart from it, and no sender elsewhere, even with
    the link's key, ever takes its place or gets a frame in as the peer (its ids from any other
    address are ``wrong_address`` at every moment, the peer silent or not); ``expect_nothing``: nobody may send (every datagram is
    counted ``unexpected`` unread, within the budget).
    """

    def __init__(self, sysid: int, compid: int, peer: str, bind: Address | None = None, *,
                 senders=None, learn_from=..., peer_address: Address | None = None,
                 connect_now: bool = False, expect_nothing: bool = False, rate: float = RATE, burst: int = BURST):
        super().__init__(sysid, compid, peer, bind=bind)
        if bind is None:
            self.sock.bind(("0.0.0.0", 0))   # an explicit port now, so that a peer socket can share it
        # Set after bind: a later socket may share the port only if it asks to (our peer socket); a
        # second process binding the same port still fails.
        self.sock.setsockopt(socket.SOL_SOCKET, socket.SO_REUSEADDR, 1)
        self.sock.setblocking(False)
        self.local = self.sock.getsockname()
        self.senders = None if senders is None else frozenset(senders)
        learn_from = senders if learn_from is ... else learn_from
        self.learn_from = None if learn_from is None else frozenset(learn_from)
        self.peer_address = peer_address
        self.expect_nothing = expect_nothing
        self.rate, self.burst = float(rate), float(burst)
        self.tokens, self._t_tokens = float(burst), time.perf_counter()
        self.peer_sock: socket.socket | None = None
        self.peer_addr: Address | None = None
        self.peer_ids: set = set()   # the (sysid, compid) heard from the peer's address
        self._peer_heard = 0.0       # wall time the peer last proved itself
        self._peer_dropped_before = 0   # kernel drops of peer sockets already closed
        self._held: deque = deque()  # the listen queue as it was when the peer socket opened
        # A configured peer is pinned: its ids are its own from any other address at every moment,
        # not only while it speaks, so a sender elsewhere holding the link key gets nothing in while
        # the peer is silent (starting, restarting), and cannot move the signing stream's timestamp
        # ahead of the peer's (which would refuse the peer's next frames as replays).
        self.pinned = connect_now and peer_address is not None
        if self.pinned:
            self._take_peer(self._resolve(peer_address))
            self.peer_ids = set(self.learn_from or ())

    # --- the budget --------------------------------------------------------------------------------

    def _refill(self) -> None:
        now = time.perf_counter()
        self.tokens = min(self.burst, self.tokens + (now - self._t_tokens) * self.rate)
        self._t_tokens = now

    def _listen_wait(self) -> float:
        """Wall s until the listen socket may be read again (0: now)."""
        self._refill()
        need = min(self.burst, 16.0)
        return 0.0 if self.tokens >= 1.0 else (need - self.tokens) / self.rate

    # --- reading -----------------------------------------------------------------------------------

    def _read_peer(self, limit: int) -> list:
        out: list = []
        for _ in range(limit):
            try:
                data, addr = self.peer_sock.recvfrom(MAX_DATAGRAM, socket.MSG_DONTWAIT)
            except (BlockingIOError, InterruptedError):
                break
            except OSError:
                self.reject("recv_error")
                continue
            msgs = self._in(data, addr)
            if msgs:
                self._peer_heard = time.perf_counter()
                self.peer_ids.update((m.get_srcSystem(), m.get_srcComponent()) for m, _ in msgs)
            out.extend(msgs)
        return out

    def _read_listen(self) -> list:
        out: list = []
        self._refill()
        while self.tokens >= 1.0 and not out:
            try:
                data, addr = self.sock.recvfrom(MAX_DATAGRAM)
            except (BlockingIOError, InterruptedError):
                break
            except OSError:
                self.tokens -= 1.0
                self.reject("recv_error")
                continue
            self.tokens -= 1.0
            out.extend(self._from_listen(data, addr))
        return out

    def _from_listen(self, data: bytes, addr: Address) -> list:
        if self.expect_nothing:
            self.reject("unexpected")
            return []
        signer = getattr(self.mav, "roost_signer", None)
        # A frame claiming the peer's ids from elsewhere may be a copy of one the peer sent just now:
        # read the peer's socket first, so the original is taken and the copy is the replay.
        first: list = []
        if (self.peer_sock is not None and addr != self.peer_addr and len(data) > 6
                and (data[5], data[6]) in self.peer_ids):
            first = self._read_peer(PEER_BATCH)
        # On a signed link, while the peer speaks from its own address, its ids from any other are a
        # relay or a forgery: a copy of a genuine signed frame checks, but proves nothing about where it
        # came from. (An unsigned link has nothing to tell them apart by: anyone may speak on it.)
        alive = self.peer_sock is not None and time.perf_counter() - self._peer_heard <= PEER_SILENCE
        guard_ids = (alive or self.pinned) and signer is not None and addr != self.peer_addr   # (queued before the peer socket)
        kind, frames = precheck(data, self.senders, signer, self.peer_ids if guard_ids else None)
        if kind is not None:
            self.link(self.peer).rejected[kind] += frames
            return first
        before = sum(self.link(self.peer).rejected.values())
        msgs = self._in(data, addr)
        if (msgs and not alive and addr != self.peer_addr and sum(self.link(self.peer).rejected.values()) == before
                and (signer is None or data[2] & 1)):   # on a signed link, only signed frames prove a peer
            ids = {(m.get_srcSystem(), m.get_srcComponent()) for m, _ in msgs}
            if (self.learn_from is None or ids <= self.learn_from) and self.may_be_peer(addr):
                self._take_peer(addr)
                self.peer_ids = ids
        return first + msgs

    def may_be_peer(self, addr: Address) -> bool:
        """Whether ``addr`` may become the peer: any address, or only ``peer_address`` when given."""
        if self.peer_address is None:
            return True
        try:
            return tuple(addr) == self._resolve(self.peer_address)
        except OSError:   # not in DNS yet (a compose service starting): nobody is the peer meanwhile
            return False

    def _take_peer(self, addr: Address) -> None:
        """Give ``addr`` a socket of its own on our port (the kernel prefers the connected one)."""
        if self.peer_sock is not None:
            self._peer_dropped_before += kernel_drops(self.peer_sock)
            self.peer_sock.close()
            self.peer_sock = None
        s = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        try:
            s.setsockopt(socket.SOL_SOCKET, socket.SO_REUSEADDR, 1)
            s.bind(self.local)
            s.connect(addr)
            s.setblocking(False)
        except OSError:
            s.close()   # then the peer stays on the listen socket: slower under a flood, still correct
            return
        self.peer_sock, self.peer_addr = s, addr
        self._peer_heard = time.perf_counter()
        # What the peer sent before its socket existed is still queued at the listen socket: take it
        # now, to be read before anything newer (a signed stream must not be read out of order: an
        # older frame after a newer one is a replay). Bounded, as the kernel's queue is.
        for _ in range(HELD_MAX):
            try:
                self._held.append(self.sock.recvfrom(MAX_DATAGRAM, socket.MSG_DONTWAIT))
            except (BlockingIOError, InterruptedError):
                break
            except OSError:
                self.reject("recv_error")

    def _read_held(self, one: bool) -> list:
        out: list = []
        while self._held and not (one and out):
            data, addr = self._held.popleft()
            out.extend(self._from_listen(data, addr))
        return out

    def recv(self, timeout: float | None) -> list:
        """Messages of the next datagram(s), the peer's first; [] once ``timeout`` s passed."""
        deadline = None if timeout is None else time.perf_counter() + max(0.0, timeout)
        while True:
            if self._held:
                out = self._read_held(True)
                if out:
                    return out
            if self.peer_sock is not None:
                out = self._read_peer(1)
                if out:
                    return out
            wait_listen = self._listen_wait()
            if wait_listen == 0.0:
                out = self._read_listen()
                if out:
                    return out
                wait_listen = self._listen_wait()
            left = None if deadline is None else deadline - time.perf_counter()
            if left is not None and left <= 0:
                return []
            socks = [self.peer_sock] if self.peer_sock is not None else []
            if wait_listen == 0.0:
                socks.append(self.sock)
            span = wait_listen if wait_listen > 0 else None
            if left is not None:
                span = left if span is None else min(span, left)
            if socks:
                select.select(socks, [], [], span)
            elif span is not None:
                time.sleep(span)

    def drain(self) -> list:
        """What is waiting: the peer's (up to PEER_BATCH datagrams), then others' within the budget."""
        out = self._read_held(False)
        out += self._read_peer(PEER_BATCH) if self.peer_sock is not None else []
        while self._listen_wait() == 0.0:
            got = self._read_listen()
            if not got:
                if self.tokens >= 1.0:
                    break   # empty (or only refused datagrams, all counted)
                continue
            out.extend(got)
        return out

    # --- counters ----------------------------------------------------------------------------------

    def overflow(self) -> tuple[int, int]:
        """Datagrams the kernel dropped at our port because a queue was full (never read, counted): at
        the listen socket (everyone's but the peer's), and at the peer's own sockets."""
        peer = self._peer_dropped_before + (kernel_drops(self.peer_sock) if self.peer_sock is not None else 0)
        return kernel_drops(self.sock), peer

    def stats(self) -> dict:
        out = super().stats()
        counts = dict(zip(("overflow", "overflow_peer"), self.overflow()))
        if any(counts.values()):
            link = out.setdefault(self.peer, {"sent": 0, "received": 0, "rejected": {}})
            link["rejected"] = {**link["rejected"], **{kind: n for kind, n in counts.items() if n}}
        return out

    def count_queued(self) -> None:
        """Count (by their bytes only) the datagrams still queued at our port, e.g. before stopping."""
        signer = getattr(self.mav, "roost_signer", None)
        while True:
            try:
                data, _addr = self._held.popleft() if self._held else self.sock.recvfrom(MAX_DATAGRAM, socket.MSG_DONTWAIT)
            except (BlockingIOError, InterruptedError):
                return
            except OSError:
                self.reject("recv_error")
                continue
            kind, frames = ("unexpected", 1) if self.expect_nothing else precheck(data, self.senders, signer)
            self.link(self.peer).rejected[kind or "unread"] += max(frames, 1)

    def close(self) -> None:
        if self.peer_sock is not None:
            self.peer_sock.close()
        super().close()
