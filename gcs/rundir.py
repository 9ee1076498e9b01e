"""A recorded run directory, read back as arrays (mission frame, sim seconds).

What `roost up` leaves in a run directory:

| file              | what                                                                       |
|-------------------|----------------------------------------------------------------------------|
| scenario.yaml     | the scenario file used                                                     |
| summary.json      | the run's summary (docs/protocol.md), per-link counters                    |
| telemetry.jsonl   | every Zenoh sample of the run (gcs.recorder)                               |
| telemetry.mcap    | the same samples as MCAP: Foxglove, PlotJuggler, the replay, `roost plot`  |
| <process>.tlog    | every MAVLink packet the process sent or received (roost.tlog)             |
| <process>.log     | the process's stdout/stderr                                                |
"""

from __future__ import annotations

import json
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from gcs import mcaplog, recorder
from roost import tlog, wire
from roost.errors import InputError
from roost.frames import local_frame
from roost.scenario import Scenario, load

SCENARIO, SUMMARY = "scenario.yaml", "summary.json"


@dataclass(frozen=True)
class Series:
    """Samples of one key: times and the named fields stacked as arrays (NaN where missing)."""

    t: np.ndarray
    fields: dict

    def __getitem__(self, name: str) -> np.ndarray:
        return self.fields[name]

    def __len__(self) -> int:
        return len(self.t)


@dataclass(frozen=True)
class Run:
    path: Path
    scenario: Scenario
    summary: dict                  # {} when the run was killed before writing it
    telemetry: dict                # name → list of payloads
    history_t: np.ndarray          # the aircraft samples the guidance service received
    history_y: np.ndarray          # [x, y, z, ψ] rows
    source: str = ""               # the telemetry file read, and why when it is not the MCAP (telemetry_records)

    def series(self, name: str, fields: dict) -> Series:
        """``fields``: output name → (payload key, width); rows sorted by t, duplicates of t dropped."""
        rows = [p for p in self.telemetry.get(name, []) if isinstance(p.get("t"), (int, float))]
        rows.sort(key=lambda p: p["t"])
        keep, seen = [], set()
        for p in rows:
            k = round(float(p["t"]), 6)
            if k not in seen:
                seen.add(k)
                keep.append(p)
        t = np.array([float(p["t"]) for p in keep])
        return Series(t, {out: _column(keep, key, width) for out, (key, width) in fields.items()})

    def events(self) -> list[dict]:
        return sorted(self.telemetry.get("events", []), key=lambda p: p.get("t") or 0.0)

    def final_estimate(self) -> dict | None:
        est = [p for p in self.telemetry.get("guidance/estimate", []) if isinstance(p.get("q"), dict)]
        return est[-1] if est else (self.summary.get("estimate") or None)


def _column(rows: list[dict], key: str, width: int) -> np.ndarray:
    out = np.full((len(rows), width) if width > 1 else len(rows), np.nan)
    for i, p in enumerate(rows):
        v = p.get(key)
        try:
            out[i] = np.asarray(v, float).reshape(out[i].shape) if v is not None else np.nan
        except (TypeError, ValueError):
            pass
    return out


def received_history(path: Path, scn: Scenario) -> tuple[np.ndarray, np.ndarray]:
    """The aircraft's GLOBAL_POSITION_INT samples as the guidance service received them (its tlog),
    decoded by the same wire functions, duplicates of a sample time dropped."""
    frame = local_frame(scn.origin)
    samples: dict[int, np.ndarray] = {}
    log = path / "guidance.tlog"
    if log.exists():
        for _wall, msg in tlog.read(log):
            if msg.get_type() != "GLOBAL_POSITION_INT":
                continue
            try:
                t, y = wire.decode_aircraft_sample(frame, msg)
            except wire.Reject:
                continue
            samples.setdefault(int(round(t * 1000)), y)
    keys = sorted(samples)
    n = scn.history.noise_std.vector.size       # [x, y, z, ψ], and the velocity when it is broadcast
    return np.array(keys, float) / 1000.0, np.array([samples[k][:n] for k in keys]).reshape(-1, n)


def header(path: str | Path, needs: tuple[str | tuple[str, ...], ...] = ()) -> tuple[Scenario, dict]:
    """The scenario and the summary ({} before the run ended) of run directory ``path``; InputError
    naming what is missing, the files ``needs`` too (a tuple of names: one of them), before anything
    is parsed."""
    path = Path(path)
    if not path.is_dir():
        raise InputError(f"{path}: not a run directory (no such directory)")
    for names in (SCENARIO, *needs):
        names = (names,) if isinstance(names, str) else names
        if not any((path / name).is_file() for name in names):
            raise InputError(f"{path}: not a run directory of roost up (no {' nor '.join(names)})")
    scn = load(path / SCENARIO)
    summary: dict = {}
    if (path / SUMMARY).is_file():
        try:
            summary = json.loads((path / SUMMARY).read_text())
        except ValueError as exc:
            raise InputError(f"{path / SUMMARY}: not valid JSON: {exc}") from None
    return scn, summary if isinstance(summary, dict) else {}


def telemetry_records(path: str | Path) -> tuple[str, list[tuple[str, dict, float]]]:
    """The file read and its samples (key, payload, wall) in recorded order: the JSON channels of
    telemetry.mcap, or telemetry.jsonl in a run directory recorded before the MCAP existed.

    A run whose recorder was killed leaves an MCAP without its footer, while every complete line of
    its JSONL still holds: a damaged MCAP beside a JSONL is read from the JSONL, and the name returned
    says why; a damaged MCAP alone is an InputError naming it."""
    path = Path(path)
    jsonl = path / recorder.TELEMETRY
    if (path / mcaplog.MCAP).is_file():
        try:
            return mcaplog.MCAP, mcaplog.records(path / mcaplog.MCAP)
        except InputError as exc:
            if not jsonl.is_file():
                raise
            return f"{recorder.TELEMETRY} ({exc})", recorder.records(jsonl)
    if jsonl.is_file():
        return recorder.TELEMETRY, recorder.records(path / recorder.TELEMETRY)
    raise InputError(f"{path}: not a run directory of roost up (no {' nor '.join(TELEMETRY_FILES)})")


TELEMETRY_FILES = (mcaplog.MCAP, recorder.TELEMETRY)   # what telemetry_records reads, first found


def load_run(path: str | Path) -> Run:
    """The run in directory ``path``, its telemetry read as the replay reads it (telemetry_records:
    the MCAP, else the JSONL); InputError naming what is missing."""
    scn, summary = header(path, needs=(TELEMETRY_FILES,))
    path = Path(path)
    source, records = telemetry_records(path)
    telemetry = recorder.by_name(records)
    if not telemetry.get("truth/drone"):
        raise InputError(f"{path / source.split(' (')[0]}: no truth/drone samples: nothing to plot")
    ht, hy = received_history(path, scn)
    return Run(path, scn, summary, telemetry, ht, hy, source)
