"""Link faults: loss, duplication, reordering and delay with jitter, seeded, on any UDP link.

The scheduling is pure (:class:`FaultQueue`: datagrams in with a time, datagrams out when due, all
decisions drawn from one ``numpy`` generator), so the very same model runs in two places:

- :class:`UdpRelay`, a thread that sits between two endpoints of a real link (``roost up
  --link-faults``, tests), in wall seconds;
- the in-process closed loop (``harness.closedloop.run(..., faults=...)``), in sim seconds.

Per datagram: it is lost with probability ``loss``; otherwise it goes out after ``delay`` +
U(−``jitter``, +``jitter``) (never negative), plus, with probability ``reorder``, an extra U(0,
``hold``) that lets later datagrams overtake it; with probability ``dup`` a second copy follows,
scheduled the same way on its own draws. The spec text is the ``--link-faults`` syntax:
``loss=0.2,dup=0.05,reorder=0.1,delay=0.01,jitter=0.005[,hold=0.02]`` (any subset; seconds).
"""

from __future__ import annotations

import heapq
import math
import select
import socket
import threading
import time
from collections import Counter
from dataclasses import dataclass, fields

import numpy as np

from roost.errors import InputError

_PROBABILITIES = ("loss", "dup", "reorder")
_DURATIONS = ("delay", "jitter", "hold")
MAX_DURATION = 10.0   # s: a longer delay is a dead link, not a fault to inject


@dataclass(frozen=True)
class FaultSpec:
    loss: float = 0.0
    dup: float = 0.0
    reorder: float = 0.0
    delay: float = 0.0     # s
    jitter: float = 0.0    # s, half-width of the uniform jitter
    hold: float = 0.02     # s, the most a reordered datagram is held back beyond its delay

    @property
    def active(self) -> bool:
        return any(getattr(self, k) > 0 for k in _PROBABILITIES) or self.delay > 0 or self.jitter > 0

    def as_text(self) -> str:
        return ",".join(f"{f.name}={getattr(self, f.name):g}" for f in fields(self))

    @classmethod
    def parse(cls, text: str, what: str = "--link-faults") -> "FaultSpec":
        """``"loss=0.2,dup=0.05"`` → FaultSpec; anything else is an InputError naming the bad part."""
        values: dict[str, float] = {}
        if not isinstance(text, str) or not text.strip():
            raise InputError(f"{what}: expected NAME=VALUE[,NAME=VALUE...] with names "
                             f"{', '.join(_PROBABILITIES + _DURATIONS)}, got {text!r}")
        for part in text.split(","):
            name, sep, raw = part.strip().partition("=")
            name = name.strip()
            if not sep or name not in _PROBABILITIES + _DURATIONS:
                raise InputError(f"{what}: {part.strip()!r}: expected NAME=VALUE with NAME one of "
                                 f"{', '.join(_PROBABILITIES + _DURATIONS)}")
            if name in values:
                raise InputError(f"{what}: {name}: given twice")
            try:
                value = float(raw)
            except ValueError:
                raise InputError(f"{what}: {name}: must be a number, got {raw.strip()!r}") from None
            if name in _PROBABILITIES and not 0.0 <= value <= 1.0:
                raise InputError(f"{what}: {name}: must be a probability in [0, 1], got {raw.strip()}")
            if name in _DURATIONS and not (math.isfinite(value) and 0.0 <= value <= MAX_DURATION):
                raise InputError(f"{what}: {name}: must be seconds in [0, {MAX_DURATION:g}], got {raw.strip()}")
            values[name] = value
        if values.get("loss", 0.0) >= 1.0:
            raise InputError(f"{what}: loss: must be < 1 (a link that loses everything is no link), got 1")
        return cls(**values)


class FaultQueue:
    """The faulty link's pure schedule: ``push(t, item)``, then ``pop_due(t)`` in release order."""

    def __init__(self, spec: FaultSpec, gen: np.random.Generator):
        self.spec = spec
        self.gen = gen
        self._heap: list = []
        self._n = 0
        self.counts: Counter = Counter()

    def _release_time(self, t: float) -> float:
        s, g = self.spec, self.gen
        dt = s.delay + (g.uniform(-s.jitter, s.jitter) if s.jitter > 0 else 0.0)
        if s.reorder > 0 and g.random() < s.reorder:
            dt += g.uniform(0.0, s.hold)
            self.counts["reordered"] += 1
        return t + max(0.0, dt)

    def push(self, t: float, item) -> None:
        s, g = self.spec, self.gen
        self.counts["in"] += 1
        if s.loss > 0 and g.random() < s.loss:
            self.counts["lost"] += 1
            return
        copies = 2 if (s.dup > 0 and g.random() < s.dup) else 1
        if copies == 2:
            self.counts["duplicated"] += 1
        for _ in range(copies):
            heapq.heappush(self._heap, (self._release_time(t), self._n, item))
            self._n += 1

    def pop_due(self, t: float) -> list:
        out = []
        while self._heap and self._heap[0][0] <= t:
            out.append(heapq.heappop(self._heap)[2])
        self.counts["out"] += len(out)
        return out

    def next_due(self) -> float | None:
        return self._heap[0][0] if self._heap else None

    def __len__(self) -> int:
        return len(self._heap)


class UdpRelay:
    """A faulty UDP link between clients and one target, in a thread.

    Clients send to ``listen``; each datagram goes (through the forward FaultQueue) to ``target``
    from the relay's own socket. Whatever the target sends back to that socket goes (through the
    reverse FaultQueue) to the client that sent last — the target's "answer the sender" convention
    keeps working. ``mirror``, if set, gets an unfaulted copy of every forward datagram (a wiretap,
    for the replay test).
    """

    def __init__(self, listen: tuple[str, int], target: tuple[str, int], spec: FaultSpec, seed: int,
                 name: str = "link", mirror: tuple[str, int] | None = None):
        from roost import rng
        self.name, self.target, self.mirror = name, target, mirror
        self.front = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        try:
            self.front.bind(listen)
        except OSError as exc:
            self.front.close()
            raise InputError(f"relay {name}: cannot listen on UDP {listen[0]}:{listen[1]}: "
                             f"{exc.strerror or exc}") from None
        self.back = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        self.back.bind((listen[0], 0))
        self.fwd = FaultQueue(spec, rng.stream(seed, f"relay.{name}.forward"))
        self.rev = FaultQueue(spec, rng.stream(seed, f"relay.{name}.reverse"))
        self.client: tuple[str, int] | None = None
        self.send_errors = 0
        self._stop = threading.Event()
        self._thread = threading.Thread(target=self._run, name=f"relay-{name}", daemon=True)
        self._t0 = time.monotonic()

    @property
    def address(self) -> tuple[str, int]:
        return self.front.getsockname()

    @property
    def endpoint(self) -> str:
        """``host:port`` where the link's sender must send (the relay's front)."""
        host, port = self.address
        return f"{host}:{port}"

    def start(self) -> "UdpRelay":
        self._thread.start()
        return self

    def _now(self) -> float:
        return time.monotonic() - self._t0

    def _send(self, sock: socket.socket, data: bytes, addr) -> None:
        try:
            sock.sendto(data, addr)
        except OSError:
            self.send_errors += 1

    def _run(self) -> None:
        socks = [self.front, self.back]
        while not self._stop.is_set():
            due = [d for d in (self.fwd.next_due(), self.rev.next_due()) if d is not None]
            wait = 0.05 if not due else max(0.0, min(min(due) - self._now(), 0.05))
            try:
                ready, _, _ = select.select(socks, [], [], wait)
            except (OSError, ValueError):
                return   # sockets closed under us: stopping
            for s in ready:
                try:
                    data, addr = s.recvfrom(65535)
                except OSError:
                    continue
                if s is self.front:
                    self.client = addr
                    if self.mirror is not None:
                        self._send(self.back, data, self.mirror)
                    self.fwd.push(self._now(), data)
                else:
                    self.rev.push(self._now(), data)
            now = self._now()
            for data in self.fwd.pop_due(now):
                self._send(self.back, data, self.target)
            if self.client is not None:
                for data in self.rev.pop_due(now):
                    self._send(self.front, data, self.client)

    def stats(self) -> dict:
        return {"forward": dict(self.fwd.counts), "reverse": dict(self.rev.counts), "send_errors": self.send_errors}

    def close(self) -> None:
        self._stop.set()
        if self._thread.is_alive():
            self._thread.join(timeout=1.0)
        self.front.close()
        self.back.close()
