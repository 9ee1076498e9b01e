"""The Zenoh telemetry of a run as MCAP, so that Foxglove and PlotJuggler open a run directly.

One channel per key name (``clock``, ``truth/drone``, ``guidance/plan``, ...), JSON messages (the
very payload published on Zenoh), each channel with a JSON Schema inferred from its first sample (the
field names and types a viewer lists before it has parsed anything). ``log_time`` is the wall time the
recorder received the sample (ns), ``publish_time`` the sample's sim time ``t`` (ns; 0 without one),
so a viewer can plot against either. The file's metadata record ``roost`` names the run.

Beside the JSON channels, :meth:`McapLog.add_typed` writes Foxglove's typed channels (protobuf:
LocationFix with covariance, FrameTransforms, SceneUpdate; made by gcs.foxglove_msgs.frames from the
same samples at the end of the run), so that Foxglove's Map and 3D panels open the file ready to view
(docs/web.md) and the recording costs the run nothing more while it flies.

The file is complete only once :meth:`McapLog.close` has written its summary; ``telemetry.jsonl``
beside it is the record that survives a killed run.
"""

from __future__ import annotations

import json
import math
import struct
from pathlib import Path

from mcap.writer import CompressionType, Writer

from roost.errors import InputError

MCAP = "telemetry.mcap"
PROFILE = ""                 # no ROS profile: plain JSON messages
_JSON_TYPES = ((bool, "boolean"), (int, "integer"), (float, "number"), (str, "string"), (list, "array"),
               (dict, "object"))


def schema_of(payload: dict) -> dict:
    """A JSON Schema for payloads shaped like ``payload``: its keys with their JSON types (nullable,
    since a non-finite float is published as null)."""
    props = {}
    for name, value in payload.items():
        kind = next((k for py, k in _JSON_TYPES if isinstance(value, py)), None)
        if kind == "integer":
            kind = "number"      # a float field that happened to be whole in the first sample
        props[name] = {"type": [kind, "null"]} if kind else {}
    return {"type": "object", "properties": props}


class McapLog:
    """Appends samples ``(name, payload, wall)`` to an MCAP file; not thread-safe (the recorder locks)."""

    def __init__(self, path: str | Path, run: str):
        self.path = Path(path)
        self._f = open(self.path, "wb")
        self._w = Writer(self._f, compression=CompressionType.LZ4, chunk_size=256 * 1024)
        self._w.start(profile=PROFILE, library="roost")
        self._w.add_metadata("roost", {"run": run})
        self._channels: dict[str, int] = {}
        self._seq: dict[str, int] = {}
        self.messages = 0

    def write(self, name: str, payload: dict, data: bytes, wall: float) -> None:
        channel = self._channels.get(name)
        if channel is None:
            schema = self._w.register_schema(name=f"roost.{name.replace('/', '.')}", encoding="jsonschema",
                                             data=json.dumps(schema_of(payload)).encode())
            channel = self._channels[name] = self._w.register_channel(topic=name, message_encoding="json",
                                                                      schema_id=schema)
        t = payload.get("t")
        sim_ns = int(t * 1e9) if isinstance(t, (int, float)) and math.isfinite(t) and t >= 0 else 0
        seq = self._seq[name] = self._seq.get(name, -1) + 1
        self._w.add_message(channel, log_time=int(wall * 1e9), data=data, publish_time=sim_ns, sequence=seq)
        self.messages += 1

    def add_typed(self, frames) -> int:
        """Typed channels: ``frames`` yields (wall, t, [(topic, message)]), each message a
        foxglove-sdk message (its schema from ``get_schema()``, its bytes from ``encode()``).
        Returns the messages written."""
        n = 0
        typed: dict[str, int] = {}
        for wall, t, messages in frames:
            for topic, msg in messages:
                channel = typed.get(topic)
                if channel is None:
                    sch = type(msg).get_schema()
                    sid = self._w.register_schema(name=sch.name, encoding=sch.encoding, data=sch.data)
                    channel = typed[topic] = self._w.register_channel(topic=topic, message_encoding=sch.encoding,
                                                                      schema_id=sid)
                seq = self._seq[topic] = self._seq.get(topic, -1) + 1
                self._w.add_message(channel, log_time=int(wall * 1e9), data=msg.encode(),
                                    publish_time=int(max(t, 0.0) * 1e9), sequence=seq)
                n += 1
        self.messages += n
        return n

    def close(self) -> None:
        if self._f.closed:
            return
        self._w.finish()
        self._f.close()


def records(path: str | Path) -> list[tuple[str, dict, float]]:
    """(key, payload, wall) of every message of the JSON channels, in the order written, which is the
    recorded order (what gcs.recorder.records reads from telemetry.jsonl): ``key`` is
    ``roost/<run>/<topic>`` with the run named by the metadata record, ``wall`` the log time (s).
    InputError naming the file when it is unreadable or not a complete MCAP (a run killed before its
    recorder closed the file has no summary; telemetry.jsonl beside it keeps the samples)."""
    from mcap.exceptions import McapError
    from mcap.reader import make_reader
    try:
        f = open(path, "rb")
    except OSError as exc:
        raise InputError(f"{path}: cannot read the telemetry: {exc.strerror or exc}") from None
    try:
        with f:
            reader = make_reader(f)
            run = next((m.metadata.get("run") for m in reader.iter_metadata() if m.name == "roost"), None)
            out = [(channel.topic, json.loads(message.data), message.log_time / 1e9)
                   for _schema, channel, message in reader.iter_messages(log_time_order=False)
                   if channel.message_encoding == "json"]
    except (McapError, EOFError, OSError, ValueError, KeyError, RuntimeError, struct.error) as exc:
        # what the mcap reader (and LZ4 under it) raise on a file cut short or damaged (OSError: a
        # seek before the start, to a footer that is not there)
        # what the mcap reader (and LZ4 under it) raise on a file cut short or damaged
        raise InputError(f"{path}: not a complete MCAP file ({type(exc).__name__}: {exc})".replace("\n", " ")) from None
    if not run:
        raise InputError(f"{path}: no 'roost' metadata record naming the run: not a telemetry.mcap of roost up")
    return [(f"roost/{run}/{topic}", payload, wall) for topic, payload, wall in out]


def read(path: str | Path) -> dict[str, list[dict]]:
    """Payloads of the JSON channels by channel, in log order (what a viewer shows); for tests and
    scripts (the typed channels: :func:`schemas`)."""
    from mcap.reader import make_reader
    out: dict[str, list[dict]] = {}
    with open(path, "rb") as f:
        for _schema, channel, message in make_reader(f).iter_messages(log_time_order=True):
            if channel.message_encoding == "json":
                out.setdefault(channel.topic, []).append(json.loads(message.data))
    return out


def schemas(path: str | Path) -> dict[str, tuple[str, str, int]]:
    """topic → (schema name, schema encoding, messages) of every channel in the file's summary."""
    from mcap.reader import make_reader
    with open(path, "rb") as f:
        summary = make_reader(f).get_summary()
    counts = summary.statistics.channel_message_counts if summary.statistics else {}
    return {c.topic: (summary.schemas[c.schema_id].name, summary.schemas[c.schema_id].encoding,
                      counts.get(cid, 0)) for cid, c in summary.channels.items()}
