"""An append-only JSON-lines file that survives being killed.

Every record is one line, written, flushed and fsync'd before ``append`` returns, so after a crash
(kill -9, power loss) the file holds every record appended before it, and at most one torn line at
the end: the one being written. ``read`` returns the whole records and drops such a tail; a bad
line anywhere else is damage, not a crash, and is reported. ``Writer`` on an existing file first
cuts a torn tail off, so the next record starts on a line of its own.
"""

from __future__ import annotations

import json
import os
from pathlib import Path

from roost.errors import InputError


class LogError(InputError):
    """A results file damaged somewhere other than a torn last line."""


def read(path: str | Path) -> tuple[list[dict], int]:
    """(records, length in bytes of the whole-record prefix of the file)."""
    path = Path(path)
    try:
        data = path.read_bytes()
    except FileNotFoundError:
        return [], 0
    records, good = [], 0
    for i, line in enumerate(data.splitlines(keepends=True)):
        if not line.endswith(b"\n"):
            break                           # the torn tail: the record being written at the crash
        if line.strip():
            try:
                rec = json.loads(line)
            except ValueError:
                raise LogError(f"{path}: line {i + 1}: not a JSON record") from None
            if not isinstance(rec, dict):
                raise LogError(f"{path}: line {i + 1}: not a JSON object")
            records.append(rec)
        good += len(line)
    return records, good


class Writer:
    def __init__(self, path: str | Path):
        self.path = Path(path)
        _, good = read(self.path)
        self._f = open(self.path, "ab")
        if self._f.tell() > good:
            self._f.truncate(good)
            self._f.seek(good)
            os.fsync(self._f.fileno())

    def append(self, record: dict) -> None:
        self._f.write(json.dumps(record, separators=(",", ":")).encode() + b"\n")
        self._f.flush()
        os.fsync(self._f.fileno())

    def close(self) -> None:
        self._f.close()

    def __enter__(self) -> "Writer":
        return self

    def __exit__(self, *exc) -> None:
        self.close()
