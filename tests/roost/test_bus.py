"""The Zenoh bus of a process: payload encoding, the order of its samples and its last ones."""

import json
import math
import os
import pstats

import numpy as np

from roost import bus, proc, udp
from tests.support import wait_until


def _slow_encode(payload: dict) -> bytes:
    return json.dumps(bus._clean(payload), separators=(",", ":")).encode()


def test_encode_is_the_cleaned_json_with_and_without_non_finite_numbers():
    finite = {"t": 1.5, "x": np.arange(6.0), "P": np.eye(3), "flag": np.bool_(True), "n": np.int64(7),
              "f": np.float64(2.25), "pair": (1, 2.0), "nested": {"a": [np.float32(0.5)]}}
    odd = {"t": math.nan, "x": np.array([np.inf, 1.0]), "nested": {"a": [np.float64("-inf")]}}
    for payload in (finite, odd):
        assert bus.encode(payload) == _slow_encode(payload)
    assert json.loads(bus.encode(odd)) == {"t": None, "x": [None, 1.0], "nested": {"a": [None]}}


def test_samples_arrive_in_order_and_close_lets_the_last_ones_out():
    endpoint = f"tcp/127.0.0.1:{udp.free_port(kind=1)}"
    router = bus.open_router(endpoint)
    got: list[tuple[str, int]] = []
    try:
        listener = bus.Bus(bus.open_client(endpoint), "r1")
        for name in ("truth/drone", "events", "clock"):
            listener.subscribe(name, lambda key, p: got.append((key.split("/", 2)[2], p["k"])))
        talker = bus.Bus(bus.open_client(endpoint), "r1")
        # the subscriptions have reached the router once a probe, subscribed last, gets through
        probes: list = []
        listener.subscribe("aircraft/ack", lambda key, p: probes.append(p))
        assert wait_until(lambda: talker.put("aircraft/ack", {"t": 0.0}) or probes, 10, poll=0.05)
        sent = []
        for k in range(300):
            name = ("truth/drone", "events")[k % 2]
            talker.put(name, {"t": 0.02 * k, "k": k})
            sent.append((name, k))
        talker.put("clock", {"t": 6.0, "k": 300})
        talker.close()   # the last samples put just before closing still reach the subscriber
        wait_until(lambda: len(got) >= 301, 10)
        listener.close()
    finally:
        router.close()
    assert sorted(got, key=lambda g: g[1]) == sent + [("clock", 300)]
    for name in ("truth/drone", "events"):   # each key's samples in the order they were put
        assert [g for g in got if g[0] == name] == [x for x in sent if x[0] == name]


def test_samples_nobody_waits_for_go_together_and_unpack_to_each_one_in_order(monkeypatch):
    """Within the batch window a key's samples wait and go as one Zenoh sample, the first after a
    window without one at once (one window for every key); a sample put ``now`` takes its key's waiting ones along, ahead of it; a key outside
    BATCHED is never held back; each subscriber gets every payload, in the order put."""
    monkeypatch.setattr(bus, "BATCH_WINDOW", 3600.0)   # nothing goes for the window's sake here
    endpoint = f"tcp/127.0.0.1:{udp.free_port(kind=1)}"
    router = bus.open_router(endpoint)
    raw: list[tuple[str, bytes]] = []
    got: list[tuple[str, int]] = []
    try:
        listener = bus.Bus(bus.open_client(endpoint), "r1")
        for name in ("truth/drone", "clock", "events"):
            listener.subscribe(name, lambda key, p: got.append((key.split("/", 2)[2], p["k"])))
        sub = listener.session.declare_subscriber(
            bus.key("r1", "**"), lambda s: raw.append((str(s.key_expr).split("/", 2)[2], s.payload.to_bytes())))
        talker = bus.Bus(bus.open_client(endpoint), "r1")
        probes: list = []
        listener.subscribe("aircraft/ack", lambda key, p: probes.append(p))
        assert wait_until(lambda: talker.put("aircraft/ack", {"t": 0.0}) or probes, 10, poll=0.05)
        raw.clear()
        for k in range(40):
            talker.put("truth/drone", {"t": 0.1 * k, "k": k})
        for k in range(40, 43):
            talker.put("clock", {"t": 0.1 * k, "k": k})
        talker.put("clock", {"t": 4.3, "k": 43}, now=True)   # the aircraft's tick: a peer waits for it
        talker.put("events", {"t": 4.3, "k": 44})
        talker.put("truth/drone", {"t": 4.4, "k": 45})        # waits: the window has not passed
        assert wait_until(lambda: len(got) >= 45, 10)
        assert ("truth/drone", 45) not in got
        talker.close()                                        # lets it out
        assert wait_until(lambda: len(got) >= 46, 10)
        sub.undeclare()
        listener.close()
    finally:
        router.close()
    assert [g for g in got if g[0] == "truth/drone"] == [("truth/drone", k) for k in [*range(40), 45]]
    assert [g for g in got if g[0] == "clock"] == [("clock", k) for k in range(40, 44)]
    assert [g for g in got if g[0] == "events"] == [("events", 44)]
    samples = [(name, data.count(b"\n") + 1) for name, data in raw if name != "aircraft/ack"]
    # the first at once, and it opens the one window of every key; the clock put now after the truth
    # that waited, with the three clocks that did: a process's samples keep their order around the
    # ones a peer waits for
    assert samples == [("truth/drone", 1), ("truth/drone", 39), ("clock", 4), ("events", 1), ("truth/drone", 1)]


def test_objects_reads_one_object_a_batch_and_refuses_the_rest():
    one, two = bus.encode({"t": 1.0, "x": [1, 2]}), bus.encode({"t": 1.1, "s": "a"})
    assert bus.objects(one) == [(one.decode(), {"t": 1.0, "x": [1, 2]})]
    assert [obj for _text, obj in bus.objects(one + b"\n" + two)] == [{"t": 1.0, "x": [1, 2]}, {"t": 1.1, "s": "a"}]
    assert bus.objects(b'{\n  "t": 2.0\n}') == [('{"t":2.0}', {"t": 2.0})]   # one object over several lines
    for hostile in (b"\xff not json", b"[1, 2]", one + b"\n[1]", one + b"\n{", b""):
        assert bus.objects(hostile) == []
    # a line separator inside a string (JSON allows it raw) would cut a JSON Lines record: escaped
    text, obj = bus.objects('{"s": "a\u2028b"}'.encode())[0]
    assert obj == {"s": "a\u2028b"} and "\u2028" not in text and len(text.splitlines()) == 1


def test_profile_dir_writes_the_process_statistics(tmp_path, monkeypatch):
    monkeypatch.setenv("ROOST_PROFILE_DIR", str(tmp_path / "prof"))

    def body(args):
        return sum(range(1000)) and 3

    assert proc._profiled("roost-test", body, None) == 3
    stats = pstats.Stats(str(tmp_path / "prof" / "roost-test.prof"))
    assert any(func[2] == "body" for func in stats.stats)
    monkeypatch.delenv("ROOST_PROFILE_DIR")
    assert proc._profiled("roost-test", body, None) == 3 and len(os.listdir(tmp_path / "prof")) == 1


def _hold_tokens(endpoint: str, credentials: str, run: str) -> None:
    """A process logged in as the aircraft: its own token, and one under the guidance service's name."""
    import time

    b = bus.Bus(bus.open_client(endpoint, "aircraft", credentials), run)
    b.declare_alive("aircraft")
    b.session.liveliness().declare_token(bus.key(run, "alive/guidance/forged"))
    time.sleep(600)   # until killed


def test_a_token_lives_with_its_process_stopped_or_not_and_only_under_its_own_name(tmp_path):
    """A process's liveliness token is held while it runs and while it is stopped (SIGSTOP: a process
    starved of CPU looks the same to the router), and is withdrawn when it is killed; a token under
    another user's name is refused by the router's access control."""
    import signal
    import time

    from tests.support import start_process

    run = "r1"
    creds = bus.write_credentials(tmp_path / "bus", run)
    endpoint = f"tcp/127.0.0.1:{udp.free_port(kind=1)}"
    router = bus.open_router(endpoint, creds, run)
    try:
        drone = bus.Bus(bus.open_client(endpoint, "drone", creds), run)
        aircraft, guidance = drone.watch_alive("aircraft"), drone.watch_alive("guidance")
        assert not aircraft.gone and not aircraft.seen   # nobody yet: not known gone
        child = start_process(_hold_tokens, endpoint, str(creds), run)
        assert wait_until(lambda: aircraft.held, 10)
        assert aircraft.held == {bus.key(run, f"alive/aircraft/{child.pid}")}
        os.kill(child.pid, signal.SIGSTOP)
        time.sleep(1.5)
        stopped = aircraft.held
        os.kill(child.pid, signal.SIGCONT)
        child.kill()
        assert wait_until(lambda: aircraft.gone, 10)
        drone.close()
    finally:
        router.close()
    assert stopped == {bus.key(run, f"alive/aircraft/{child.pid}")}
    assert not guidance.seen and not guidance.gone   # the forged token never reached the drone
