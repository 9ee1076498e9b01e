"""The guidance service's journal: what it must not forget if it is killed, and how it resumes.

A JSON Lines file (``<run dir>/guidance.journal.jsonl`` under `roost up`), appended and flushed
record by record, so everything written before a ``kill -9`` is there afterwards (the kernel holds
it; a torn last line is skipped), and fsync'd by a thread of its own moments later, so a lost
machine loses at most those moments: an fsync costs milliseconds, and the lockstep must not wait
for the disk. Records, each with ``k`` (kind) and ``t`` (sim s):

- ``sample``: one aircraft history sample, once (``ms``: its time key, ``y``: [x, y, z, ψ]);
- ``state``: the core's own state at a change (comms loss, battery low, a new phase) and every
  ``STATE_PERIOD`` of sim time: t_last_aircraft, t_comms_lost, t_battery_low, phase, the filter's
  x̂ and P at t, and the signing timestamp of the drone link; with the filter's disturbance state
  (x̂ = [r̂; v̂; d̂]) also ``wind_accel``, the fitted wind's C_d w that d̂ is the remainder of;
- ``heard``: with a fleet key, the newest authentic signing timestamp of each aircraft stream
  (``streams``: [link id, sysid, compid, stamp]), whenever it moved on. A restarted service takes
  them up, so a recording of the aircraft's broadcasts replayed at it is refused as a replay, not
  heard as the aircraft talking again (which would end comms loss). A frame taken in the tick of
  the kill, before its record, is the one a replay could still pass: one message, once.

Resuming (:func:`restore`) rebuilds the history exactly, so the circle estimate — a deterministic
function of the samples — is the one the killed process had. The filter restarts from the last
journaled x̂ with P inflated by ``INFLATE_POSITION`` and ``INFLATE_VELOCITY`` (the drone flew the
failsafe, not our last command, while we were down) and converges again on the next GPS fixes. The
landing is not resumed mid-plan. If the drone was landing and within ``NEAR_PAD`` of the predicted
pad, the core resumes in the descent, riding on the predicted pad: the inflated σ makes it climb to
approach height + 3σ and wait there (the core's σ rule) until the fixes bring σ down, then it
descends — braking to a fixed point there would throw it into the aircraft. Otherwise the core goes
back to ``hold`` where the filter says it is, and the next battery-low status from the drone (it
repeats it every second) plans a fresh rendezvous once σ is back under the core's threshold.
"""

from __future__ import annotations

import json
import math
import os
import threading
from pathlib import Path

import numpy as np

from guidance_service import landing

JOURNAL_NAME = "guidance.journal.jsonl"
STATE_PERIOD = 1.0          # s of sim time between state records without a change
INFLATE_POSITION = 25.0     # m² added to each position variance on resume (σ 5 m)
INFLATE_VELOCITY = 25.0     # (m/s)² added to each velocity variance on resume (σ 5 m/s)
NEAR_PAD = 30.0             # m, horizontal: closer than this to the predicted pad, resume riding on it
SIGNING_MARGIN = 1_000_000  # signing timestamp units (10 µs): a restart signs past what it may have sent unjournaled


def _finite_or_none(x):
    return x if x is None or math.isfinite(x) else None


class JournalWriter:
    """Appends what changed in a GuidanceCore since the last call; every record is flushed at once
    and fsync'd in the background (module docstring)."""

    def __init__(self, path: str | Path, already: dict | None = None):
        self.path = Path(path)
        self._f = open(self.path, "a", encoding="utf-8")
        self._samples: set[int] = set(already.get("samples", {})) if already else set()
        self._n_seen = -1   # len(core.samples) at the last sync
        self._last_key = None
        self._t_state = -math.inf
        self._heard: dict = dict(already.get("heard", {})) if already else {}
        self.records = 0
        self._dirty = threading.Event()
        self._closing = False
        self._syncer = threading.Thread(target=self._sync_loop, name="journal-fsync", daemon=True)
        self._syncer.start()

    def _write(self, record: dict) -> None:
        self._f.write(json.dumps(record, separators=(",", ":"), allow_nan=False) + "\n")
        self._f.flush()
        self._dirty.set()
        self.records += 1

    def _sync_loop(self) -> None:
        while not self._closing:
            self._dirty.wait()
            self._dirty.clear()
            try:
                os.fsync(self._f.fileno())
            except (OSError, ValueError):   # closed under us at the end of the run
                return

    def sync(self, core, t: float, signing_timestamp: int | None = None, heard: dict | None = None) -> None:
        if heard and heard != self._heard:
            self._write({"k": "heard", "t": t, "streams": [[*k, int(v)] for k, v in sorted(heard.items())]})
            self._heard = dict(heard)
        if len(core.samples) != self._n_seen:   # the history only grows: a new sample is a new length
            for ms in sorted(set(core.samples) - self._samples):
                self._write({"k": "sample", "t": t, "ms": int(ms), "y": [float(v) for v in core.samples[ms]]})
                self._samples.add(ms)
            self._n_seen = len(core.samples)
        key = (core.t_comms_lost, core.t_battery_low, core.lander.phase)
        if key != self._last_key or t - self._t_state >= STATE_PERIOD - 1e-9:
            self._write(state_record(core, t, signing_timestamp))
            self._last_key, self._t_state = key, t

    def close(self) -> None:
        self._closing = True
        self._dirty.set()
        self._syncer.join(timeout=5.0)
        os.fsync(self._f.fileno())
        self._f.close()


def state_record(core, t: float, signing_timestamp: int | None = None) -> dict:
    out = {"k": "state", "t": t, "t_last_aircraft": core.t_last_aircraft, "t_comms_lost": core.t_comms_lost,
           "t_battery_low": core.t_battery_low, "phase": core.lander.phase, "t_kf": core.t_kf,
           "x": core.kf.x.tolist(), "P": core.kf.P.tolist(), "signing_timestamp": signing_timestamp}
    if core.estimates_disturbance:   # d̂ is relative to the fitted wind's C_d w: keep them together
        out["wind_accel"] = core.disturbance.tolist()
    return out


def read(path: str | Path) -> dict:
    """{"samples": {ms: y}, "state": last state record or None, "heard": {stream: newest stamp},
    "records": n, "torn": bool}."""
    out = {"samples": {}, "state": None, "heard": {}, "records": 0, "torn": False}
    try:
        lines = Path(path).read_text(encoding="utf-8").splitlines()
    except FileNotFoundError:
        return out
    for line in lines:
        try:
            rec = json.loads(line)
        except ValueError:
            out["torn"] = True   # only a write cut short by the kill can leave this, at the end
            continue
        out["records"] += 1
        if rec.get("k") == "sample":
            out["samples"].setdefault(int(rec["ms"]), np.array(rec["y"], float))
        elif rec.get("k") == "state":
            out["state"] = rec
        elif rec.get("k") == "heard":
            for *stream, stamp in rec.get("streams", []):
                key = tuple(int(v) for v in stream)
                out["heard"][key] = max(int(stamp), out["heard"].get(key, 0))
    return out


def restore(core, journal: dict) -> bool:
    """Put a fresh GuidanceCore back where the journal left it; False when there is nothing to resume."""
    state = journal.get("state")
    if not journal.get("samples") and state is None:
        return False
    core.samples.update(journal["samples"])
    if state is None:
        return True
    core.t_last_aircraft = _finite_or_none(state.get("t_last_aircraft"))
    core.t_comms_lost = _finite_or_none(state.get("t_comms_lost"))
    x, P = np.array(state["x"], float), np.array(state["P"], float)
    n = core.kf.x.size
    wind_accel = np.array(state.get("wind_accel", [0.0, 0.0, 0.0]), float)
    if x.shape == (n,) and P.shape == (n, n) and np.all(np.isfinite(x)) and np.all(np.isfinite(P)) \
            and wind_accel.shape == (3,) and np.all(np.isfinite(wind_accel)):
        core.kf.x = x
        core.kf.P = P + np.diag([INFLATE_POSITION] * 3 + [INFLATE_VELOCITY] * 3 + [0.0] * (n - 6))
        if core.estimates_disturbance:   # the refit below moves d̂ by what its wind changes from this
            core.disturbance = wind_accel
        core.t_kf = float(state["t_kf"])
        core.lander.hold_point = x[:3].copy()   # hold where we are, not back at the start point
    if core.t_comms_lost is not None and core.samples:
        core.refit(core.t_kf)
    core.resumed_from = float(state["t"])
    if state.get("phase") in (landing.RENDEZVOUS, landing.DESCENT) and core.fit is not None:
        t = core.resumed_from
        pad, _, _ = core.fit.state_at(t)
        if float(np.linalg.norm(core.kf.x[:2] - pad[:2])) < NEAR_PAD:
            lander = core.lander
            lander.path, lander.phase, lander.t_descent = core.fit, landing.DESCENT, t
            lander.h_descent = float(core.kf.x[2] - pad[2] - lander.cfg.pad_offset)
            lander._held = True   # from that height, up: never the descent it would have flown meanwhile
            core.t_battery_low = _finite_or_none(state.get("t_battery_low"))
    return True
