"""The Zenoh recorder: one JSON line per sample, hostile payloads dropped, a cut last line skipped."""

import json

from gcs import recorder
from roost import bus, udp
from tests.support import wait_until


def test_every_sample_of_the_run_and_nothing_else_is_recorded(tmp_path):
    endpoint = f"tcp/127.0.0.1:{udp.free_port(kind=1)}"
    router = bus.open_router(endpoint)
    try:
        path = tmp_path / "run" / recorder.TELEMETRY
        rec = recorder.Recorder(router, "r1", path)
        pub = bus.open_client(endpoint)
        try:
            for k in range(20):
                pub.put("roost/r1/clock", bus.encode({"t": 0.02 * k, "tick": k}))
            pub.put("roost/r1/guidance/nav", bus.encode({"t": 0.4, "x": [float("nan")] * 6}))
            # a batch (roost.bus.Bus.put): one record per object
            pub.put("roost/r1/guidance/plan", b"\n".join(bus.encode({"t": 0.4 + 0.1 * k, "k": k}) for k in range(3)))
            pub.put("roost/r1/events", b"\xff not json")
            pub.put("roost/r1/events", b"[1, 2]")
            pub.put("roost/other/clock", bus.encode({"t": 9.0}))
            wait_until(lambda: rec.records + rec.dropped >= 26, timeout=10)
        finally:
            pub.close()
        rec.close()
    finally:
        router.close()
    assert rec.records == 24 and rec.dropped == 2
    lines = [json.loads(line) for line in path.read_text().splitlines()]
    assert [r["key"] for r in lines] == ["roost/r1/clock"] * 20 + ["roost/r1/guidance/nav"] + ["roost/r1/guidance/plan"] * 3
    assert [r["payload"]["k"] for r in lines[21:]] == [0, 1, 2] and len({r["wall"] for r in lines[21:]}) == 1
    assert [r["payload"]["tick"] for r in lines[:20]] == list(range(20))
    assert lines[20]["payload"]["x"] == [None] * 6
    # A recorder killed mid-line leaves half a record: reading skips it.
    path.write_text(path.read_text() + '{"key": "roost/r1/clock", "payl')
    data = recorder.read(path)
    assert len(data["clock"]) == 20 and data["clock"][3]["t"] == 0.06 and "_wall" in data["clock"][3]


def test_split_key():
    assert recorder.split_key("roost/r1/truth/drone") == ("r1", "truth/drone")
    assert recorder.split_key("roost/r1") is None and recorder.split_key("other/r1/clock") is None
