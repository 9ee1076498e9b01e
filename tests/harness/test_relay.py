"""The fault-injecting relay: its spec syntax, its schedule's statistics, and the UDP relay itself."""

from __future__ import annotations

import select
import socket
import time

import numpy as np
import pytest

from roost.errors import InputError
from harness.relay import FaultQueue, FaultSpec, UdpRelay


def test_spec_parses_the_cli_syntax():
    s = FaultSpec.parse("loss=0.2,dup=0.05,reorder=0.1,delay=0.01,jitter=0.005")
    assert (s.loss, s.dup, s.reorder, s.delay, s.jitter, s.hold) == (0.2, 0.05, 0.1, 0.01, 0.005, 0.02)
    assert FaultSpec.parse(s.as_text()) == s
    assert FaultSpec.parse(" loss = 0.3 ").loss == 0.3 and not FaultSpec().active


@pytest.mark.parametrize("text, message", [
    ("", "expected NAME=VALUE"),
    ("drop=0.1", "'drop=0.1': expected NAME=VALUE with NAME one of loss"),
    ("loss", "'loss': expected NAME=VALUE"),
    ("loss=x", "loss: must be a number, got 'x'"),
    ("loss=1.5", "loss: must be a probability in [0, 1], got 1.5"),
    ("loss=1", "loss: must be < 1"),
    ("delay=-1", "delay: must be seconds in [0, 10], got -1"),
    ("jitter=nan", "jitter: must be seconds in [0, 10], got nan"),
    ("dup=0.1,dup=0.2", "dup: given twice"),
])
def test_spec_errors_are_one_line_naming_the_part(text, message):
    with pytest.raises(InputError) as exc:
        FaultSpec.parse(text)
    assert str(exc.value).startswith("--link-faults: ") and message in str(exc.value)
    assert "\n" not in str(exc.value)


def _run(spec: FaultSpec, n: int, seed: int = 7, period: float = 0.001):
    q = FaultQueue(spec, np.random.default_rng(seed))
    out = []
    for i in range(n):
        t = i * period
        q.push(t, (i, t))
        out += [(i, t0, t) for i, t0 in q.pop_due(t)]
    out += [(i, t0, float("inf")) for i, t0 in q.pop_due(float("inf"))]
    return q, out


def test_loss_and_duplication_rates_match_the_spec():
    n = 20_000
    q, out = _run(FaultSpec(loss=0.2, dup=0.05), n)
    lost, dup = q.counts["lost"], q.counts["duplicated"]
    # binomial 4σ bands
    assert abs(lost - 0.2 * n) < 4 * np.sqrt(n * 0.2 * 0.8)
    kept = n - lost
    assert abs(dup - 0.05 * kept) < 4 * np.sqrt(kept * 0.05 * 0.95)
    assert len(out) == kept + dup
    ids = [i for i, _, _ in out]
    assert len(set(ids)) == kept and ids == sorted(ids)   # no reordering asked for: FIFO


def test_delay_jitter_and_reorder_stay_within_their_bounds():
    spec = FaultSpec(delay=0.01, jitter=0.004, reorder=0.2, hold=0.03)
    q, out = _run(spec, 5000, period=0.0005)
    lags = np.array([t_out - t0 for _, t0, t_out in out if np.isfinite(t_out)])
    assert lags.min() >= spec.delay - spec.jitter - 1e-12
    assert lags.max() <= spec.delay + spec.jitter + spec.hold + 0.0005 + 1e-12
    ids = np.array([i for i, _, _ in out])
    overtaken = np.sum(np.diff(ids) < 0)
    assert overtaken > 0.1 * len(ids)
    assert abs(q.counts["reordered"] - 0.2 * 5000) < 4 * np.sqrt(5000 * 0.16)


def test_same_seed_same_schedule():
    spec = FaultSpec(loss=0.3, dup=0.1, reorder=0.3, jitter=0.002)
    assert _run(spec, 2000, seed=3)[1] == _run(spec, 2000, seed=3)[1]
    assert _run(spec, 2000, seed=3)[1] != _run(spec, 2000, seed=4)[1]


def test_udp_relay_carries_both_ways_with_faults():
    import threading

    target = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    target.bind(("127.0.0.1", 0))
    target.settimeout(0.5)
    client = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    client.bind(("127.0.0.1", 0))
    relay = UdpRelay(("127.0.0.1", 0), target.getsockname(), FaultSpec(loss=0.25, dup=0.1), seed=5).start()
    got_target: list[int] = []

    def echo():   # answer the sender (the relay's back socket), as the drone SITL does
        while True:
            try:
                data, addr = target.recvfrom(64)
            except (socket.timeout, OSError):
                return
            got_target.append(int.from_bytes(data, "big"))
            target.sendto(data, addr)

    server = threading.Thread(target=echo)
    server.start()
    try:
        n, got_client = 400, 0

        def answers(wait: float) -> int:
            k = 0
            while select.select([client], [], [], wait)[0]:
                client.recvfrom(64)
                k += 1
            return k

        for i in range(n):
            client.sendto(i.to_bytes(4, "big"), relay.address)
            got_client += answers(0.0)   # read as they come: loss must be the relay's, not a full buffer's
            time.sleep(0.0002)
        got_client += answers(0.5)
        server.join()
        fwd, rev = relay.stats()["forward"], relay.stats()["reverse"]
        assert fwd["in"] == n and len(got_target) == fwd["out"] == n - fwd["lost"] + fwd["duplicated"]
        assert abs(fwd["lost"] - 0.25 * n) < 4 * np.sqrt(n * 0.25 * 0.75)
        assert len(set(got_target)) == n - fwd["lost"]
        assert rev["in"] == fwd["out"] and got_client == rev["out"] > 0
    finally:
        relay.close()
        target.close()
        client.close()
