"""The Zenoh telemetry of a run as JSON Lines: one record per payload, ``{"key", "wall", "payload"}``.

``key`` is the full key expression (``roost/<run>/<name>``), ``wall`` the Unix time the recorder
received it, ``payload`` the sample's JSON object (one record per object of a batch: roost.bus).
Each line is flushed as it is written, so a killed run keeps everything recorded up to the kill;
:func:`read` skips a last line cut in half.
Beside it, the same samples go to ``telemetry.mcap`` (gcs.mcaplog) for Foxglove and PlotJuggler.
"""

from __future__ import annotations

import json
import threading
import time
from collections import defaultdict
from pathlib import Path

from gcs.mcaplog import McapLog
from roost import bus
from roost.errors import InputError

TELEMETRY = "telemetry.jsonl"


class Recorder:
    """Subscribes to ``roost/<run>/**`` on ``session`` and appends every sample to ``path`` and, with
    ``mcap`` (the default), to the MCAP file of the same name beside it."""

    def __init__(self, session, run: str, path: str | Path, *, mcap: bool = True):
        self.path = Path(path)
        self.path.parent.mkdir(parents=True, exist_ok=True)
        # One recorder per run: a reused run directory starts a fresh file. Line-buffered: flushed per record.
        self._f = open(self.path, "w", encoding="utf-8", buffering=1)
        self._lock = threading.Lock()
        self.records = 0
        self.dropped = 0       # samples whose payload is not a JSON object
        self.mcap = McapLog(self.path.with_suffix(".mcap"), run) if mcap else None
        self._sub = session.declare_subscriber(bus.key(run, "**"), self._on)

    def _on(self, sample) -> None:
        found = bus.objects(sample.payload.to_bytes())
        if not found:
            self.dropped += 1
            return
        key, wall = str(sample.key_expr), time.time()
        # The payloads' own text (roost.bus.objects), not parsed and written again: one record per
        # object of a batch, all with the wall time the batch came.
        head = f'{{"key":{json.dumps(key)},"wall":{wall!r},"payload":'
        lines = "".join(f"{head}{text}}}\n" for text, _obj in found)
        with self._lock:
            if not self._f.closed:
                self._f.write(lines)
                self.records += len(found)
                if self.mcap is not None:
                    name = (split_key(key) or (None, key))[1]
                    for text, obj in found:
                        self.mcap.write(name, obj, text.encode(), wall)

    def close(self, typed=None) -> None:
        """``typed``: records → frames of typed messages (gcs.foxglove_msgs.frames), added to the
        MCAP before it is finished."""
        try:
            self._sub.undeclare()
        except Exception:
            pass
        with self._lock:
            self._f.close()
            if self.mcap is not None:
                if typed is not None and self.records:
                    self.mcap.add_typed(typed(records(self.path)))
                self.mcap.close()


def split_key(key: str) -> tuple[str, str] | None:
    """``roost/<run>/<name...>`` → (run, name), or None for a key outside the roost tree."""
    parts = key.split("/", 2)
    if len(parts) < 3 or parts[0] != "roost" or not parts[1] or not parts[2]:
        return None
    return parts[1], parts[2]


def records(path: str | Path) -> list[tuple[str, dict, float]]:
    """(key, payload, wall) of every well-formed record, in recorded order; InputError if the file
    is missing."""
    try:
        text = Path(path).read_text(encoding="utf-8")
    except OSError as exc:
        raise InputError(f"{path}: cannot read the telemetry: {exc.strerror or exc}") from None
    out = []
    for line in text.splitlines():
        try:
            rec = json.loads(line)
        except ValueError:
            continue          # a line cut short when the recorder was killed
        if not isinstance(rec, dict) or not isinstance(rec.get("payload"), dict):
            continue
        key = str(rec.get("key", ""))
        if split_key(key) is None:
            continue
        wall = rec.get("wall")
        out.append((key, rec["payload"], float(wall) if isinstance(wall, (int, float)) else 0.0))
    return out


def read(path: str | Path) -> dict[str, list[dict]]:
    """Payloads by name of the file's :func:`records` (:func:`by_name`). InputError if the file is missing."""
    return by_name(records(path))


def by_name(recs) -> dict[str, list[dict]]:
    """Payloads by name (``truth/drone``, ``events``, ...) of records (key, payload, wall) in recorded
    order, each with its ``wall`` time added as ``_wall``; the guidance service's ``events/guidance``
    join the drone's ``events``, in recorded order."""
    out: dict[str, list[dict]] = defaultdict(list)
    for key, payload, wall in recs:
        name = split_key(key)[1]
        out["events" if name.startswith("events/") else name].append(dict(payload, _wall=wall))
    return dict(out)
