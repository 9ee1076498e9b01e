"""Each run's Zenoh telemetry as MCAP beside telemetry.jsonl: the same samples, read back with the
`mcap` package's own reader, JSON messages on channels with JSON-Schema schemas."""

import json
from collections import Counter

import pytest
from mcap.reader import make_reader

from gcs import mcaplog, recorder
from roost.errors import InputError
from tests.sitl_support import SITL_SCENARIOS, RoostUp


def _jsonl_counts(path):
    names = [recorder.split_key(json.loads(line)["key"])[1] for line in path.read_text().splitlines()]
    return Counter(names)


def test_a_run_writes_the_same_samples_to_mcap_as_to_jsonl(tmp_path):
    with RoostUp(tmp_path, SITL_SCENARIOS / "sitl_short.yaml") as up:
        code, _, err = up.wait()
    assert code in (0, 1), err
    jsonl = up.run_dir / recorder.TELEMETRY
    path = up.run_dir / mcaplog.MCAP
    counts = _jsonl_counts(jsonl)
    assert counts["clock"] > 100 and counts["truth/drone"] > 100
    with open(path, "rb") as f:
        reader = make_reader(f)
        summary = reader.get_summary()
        json_channels = {cid for cid, c in summary.channels.items() if c.message_encoding == "json"}
        n_json = sum(n for cid, n in summary.statistics.channel_message_counts.items() if cid in json_channels)
        assert n_json == sum(counts.values())
        assert {summary.schemas[c.schema_id].encoding for cid, c in summary.channels.items()
                if cid in json_channels} == {"jsonschema"}
        by_topic = Counter(c.topic for _, c, _ in reader.iter_messages() if c.message_encoding == "json")
        meta = [m for m in reader.iter_metadata()]
    print(f"telemetry.jsonl {sum(counts.values())} samples, telemetry.mcap {summary.statistics.message_count} "
          f"messages on {len(summary.channels)} channels")
    assert by_topic == counts
    assert meta[0].name == "roost" and meta[0].metadata["run"] == up.run
    # the payloads are the published ones, and the schema names every field of them
    read = mcaplog.read(path)
    first = recorder.read(jsonl)["truth/drone"][0]
    first.pop("_wall")
    assert read["truth/drone"][0] == first
    schema = json.loads(next(s for s in summary.schemas.values() if s.name == "roost.truth.drone").data)
    assert set(schema["properties"]) == set(first)
    # and Foxglove's typed channels beside them, for its Map and 3D panels
    typed = {topic: (name, enc) for topic, (name, enc, n) in mcaplog.schemas(path).items() if n > 0 and enc != "jsonschema"}
    assert typed == {"/aircraft/truth": ("foxglove.LocationFix", "protobuf"),
                     "/aircraft/predicted": ("foxglove.LocationFix", "protobuf"),
                     "/drone/truth": ("foxglove.LocationFix", "protobuf"),
                     "/drone/estimate": ("foxglove.LocationFix", "protobuf"),
                     "/pad/predicted": ("foxglove.LocationFix", "protobuf"),
                     "/tf": ("foxglove.FrameTransforms", "protobuf"),
                     "/scene": ("foxglove.SceneUpdate", "protobuf")}


def test_schema_of_is_nullable_json_types():
    schema = mcaplog.schema_of({"t": 1, "ok": True, "name": "x", "v": [1.0], "q": {"a": 1}, "none": None})
    types = {k: v.get("type") for k, v in schema["properties"].items()}
    assert types == {"t": ["number", "null"], "ok": ["boolean", "null"], "name": ["string", "null"],
                     "v": ["array", "null"], "q": ["object", "null"], "none": None}


def _written(path, samples):
    log = mcaplog.McapLog(path, "r1")
    for name, payload, wall in samples:
        log.write(name, payload, json.dumps(payload).encode(), wall)
    log.close()
    return path.read_bytes()


def test_records_read_back_the_samples_in_the_order_written_and_a_cut_file_is_one_line(tmp_path):
    # a late sample (an older t after a newer one) and interleaved channels: the order is the file's
    samples = [("clock", {"t": 0.1 * (k % 7)}, 1.8e9 + 0.001 * k) for k in range(3000)]
    samples[10:10] = [("truth/drone", {"t": 0.5, "position": [1.0, 2.0, 3.0]}, 1.8e9 + 5.0)]
    data = _written(tmp_path / "t.mcap", samples)
    got = mcaplog.records(tmp_path / "t.mcap")
    assert [(k, p) for k, p, _ in got] == [(f"roost/r1/{n}", p) for n, p, _ in samples]
    # the log time is integer nanoseconds: the wall comes back to within a microsecond
    assert [w for *_, w in got] == pytest.approx([w for *_, w in samples], abs=1e-6, rel=0)
    cut = tmp_path / "cut.mcap"
    for size in (0, 8, 100, len(data) // 2, len(data) - 20, len(data) - 1):
        cut.write_bytes(data[:size])
        with pytest.raises(InputError) as exc:
            mcaplog.records(cut)
        assert str(exc.value).startswith(f"{cut}: not a complete MCAP file") and "\n" not in str(exc.value), size
    with pytest.raises(InputError, match="cannot read the telemetry"):
        mcaplog.records(tmp_path / "absent.mcap")
