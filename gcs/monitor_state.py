"""The monitor's view model: Zenoh samples (key, payload, wall time) folded into a :class:`View`.

Pure and I/O-free, so it is tested without Zenoh. Payloads may be partial or hostile (the monitor
reads whatever is on the bus): a malformed field leaves what it would have filled unknown (None).
Payload shapes: roost/bus.py.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

from gcs.recorder import split_key
from roost import circle

STALE_AFTER = 2.0        # wall s without a sample before a source is shown as stale
RESTART_JUMP = 1.0       # sim s the clock must go back by to count as a restart of the drone SITL
EVENTS_KEPT = 8
TRACK_POINTS = 4000      # a track longer than this keeps every other point (its whole span, coarser)


# --- payload readers: anything malformed is None ---------------------------------------------------------


def _num(p: dict, k: str) -> float | None:
    v = p.get(k)
    if isinstance(v, bool) or not isinstance(v, (int, float)) or not math.isfinite(v):
        return None
    return float(v)


def _vec(p: dict, k: str, n: int = 3) -> tuple[float, ...] | None:
    v = p.get(k)
    if not isinstance(v, (list, tuple)) or len(v) != n:
        return None
    out = []
    for x in v:
        if isinstance(x, bool) or not isinstance(x, (int, float)) or not math.isfinite(x):
            return None
        out.append(float(x))
    return tuple(out)


def _norm(v) -> float | None:
    return None if v is None else math.sqrt(sum(x * x for x in v))


def _text(p: dict, k: str, limit: int = 200) -> str | None:
    v = p.get(k)
    return None if not isinstance(v, str) else v[:limit].replace("\n", " ").replace("\x1b", "")


# --- the view model ----------------------------------------------------------------------------------


@dataclass(frozen=True)
class Vehicle:
    t: float | None = None
    position: tuple | None = None
    velocity: tuple | None = None

    @property
    def speed(self) -> float | None:
        return _norm(self.velocity)

    def at(self, t: float) -> tuple | None:
        """Position extrapolated to sim time t along its velocity (samples come at 10-50 Hz)."""
        if self.position is None or self.t is None:
            return None
        if self.velocity is None:
            return self.position
        return tuple(p + v * (t - self.t) for p, v in zip(self.position, self.velocity))


@dataclass(frozen=True)
class Estimate:
    t: float | None
    q: tuple                 # (x0, y0, z0, psi0, v, rho)
    sigma: tuple | None      # √diag(cov)
    residual_rms: tuple | None
    samples: int | None
    iterations: int | None
    converged: bool | None
    model: str | None = None          # circle | drift | orbit | schedule (None: an older publisher's circle)
    params: tuple = ()               # every parameter of the model, in its order (q is the first six)
    cov: tuple | None = None         # the full covariance of params, rows as tuples


@dataclass(frozen=True)
class TargetSensorCounts:
    """The relative sensor's frames: what the drone sent (truth/target_sensor) and the guidance took."""

    frames: int = 0                   # LANDING_TARGET frames the drone sent
    outliers: int = 0                 # of which false detections (the drone's truth)
    t_measured: float | None = None   # the last frame's measurement time
    age: float | None = None          # its arrival time minus its measurement time (the latency), s
    accepted: int | None = None       # taken by the guidance (counters/guidance, stats/guidance)
    refused: dict = field(default_factory=dict)   # refused by the guidance's intake, by kind


@dataclass(frozen=True)
class View:
    run: str | None = None
    t: float | None = None
    phase: str | None = None
    aircraft: Vehicle = Vehicle()
    aircraft_psi: float | None = None
    drone: Vehicle = Vehicle()
    battery: float | None = None
    failsafe: bool | None = None
    nav: Vehicle = Vehicle()
    nav_sigma: float | None = None
    nav_cov: tuple | None = None             # the filter's 3×3 position covariance (rows), mission frame
    nav_error: float | None = None           # |r̂ − r| against the truth at the estimate's time
    t_last_aircraft: float | None = None     # last broadcast the guidance service heard
    t_comms_lost: float | None = None
    estimate: Estimate | None = None
    distance_to_pad: float | None = None
    predicted_miss_sigma: float | None = None
    touchdown_time: float | None = None
    pad_error: float | None = None           # horizontal, predicted pad − true aircraft position
    pad: tuple | None = None                 # the predicted pad [x, y, z] the guidance flies to
    t_plan: float | None = None              # sim time of the guidance/plan sample shown (phase, pad, σ)
    precision: str | None = None             # the precision landing's state (guidance_service.precision)
    rel_sigma: float | None = None           # its relative filter's horizontal σ, m
    target_fixes: int | None = None          # relative fixes received, and gated out
    target_rejected: int | None = None
    rejected: dict = field(default_factory=dict)   # process → {kind: n}
    verdict: dict | None = None
    events: tuple = ()                       # (t, source, name, text), newest last
    stale: tuple = ()                        # sources without a sample for STALE_AFTER wall s
    restarts: int = 0
    runs: tuple = ()                         # every run name seen
    target_sensor: TargetSensorCounts | None = None   # with a relative sensor
    tracks: dict = field(default_factory=dict)   # with track_period: name → ((t, x, y, z, ...), ...)
    links: dict = field(default_factory=dict)    # process → peer → {sent, received, rejected}

    @property
    def comms(self) -> str:
        if self.t_comms_lost is not None:
            return f"lost@{self.t_comms_lost:.1f}"
        if self.t_last_aircraft is not None and self.t is not None:
            return f"ok:{max(0.0, self.t - self.t_last_aircraft):.1f}s"
        return "-"


SOURCES = ("clock", "truth/aircraft", "truth/drone", "guidance/nav", "guidance/plan")


class _Run:
    """What is known of one run; replaced wholesale (but for its events) when its clock restarts."""

    def __init__(self, name: str, events: list | None = None, restarts: int = 0):
        self.name = name
        self.t: float | None = None          # latest sim time of any source
        self.t_clock: float | None = None    # latest of the clock alone
        self.fields: dict = {}
        self.seen: dict[str, float] = {}     # source → wall time of its last sample
        self.rejected: dict[str, dict] = {}
        self.events: list = events if events is not None else []
        self.restarts = restarts
        self.last_wall = -math.inf
        self.tracks: dict[str, list] = {}
        self.links: dict[str, dict] = {}


class MonitorState:
    """``events_kept``: events a view shows (the newest). ``track_period``: with a number, the view
    also carries the tracks (truth of both vehicles, the drone's estimate with its σ, the aircraft's
    broadcasts as received), one point per ``track_period`` sim s at most."""

    def __init__(self, events_kept: int = EVENTS_KEPT, track_period: float | None = None):
        self._runs: dict[str, _Run] = {}
        self.events_kept = events_kept
        self.track_period = track_period

    def update(self, key: str, payload: dict, wall: float) -> list[tuple[str, tuple]]:
        """Fold one sample in; returns the events it produced, as (run, (t, source, name, text))."""
        parts = split_key(key)
        if parts is None or not isinstance(payload, dict):
            return []
        name, source = parts
        run = self._runs.get(name)
        if run is None:
            run = self._runs[name] = _Run(name)
        t = _num(payload, "t")
        lines: list[tuple[str, tuple]] = []
        # Only the clock against itself: Zenoh may deliver another process's samples ahead of a
        # batch of clock samples, but one publisher's samples arrive in order.
        if source == "clock" and t is not None and run.t_clock is not None and t < run.t_clock - RESTART_JUMP:
            note = (t, "monitor", "restart", f"sim clock went back from {run.t_clock:.1f} s to {t:.1f} s")
            run = self._runs[name] = _Run(name, run.events + [note], run.restarts + 1)
            del run.events[:-self.events_kept]
            lines.append((name, note))
        if t is not None and (run.t is None or t > run.t):
            run.t = t
        if source == "clock" and t is not None:
            run.t_clock = t
        run.seen[source] = wall
        run.last_wall = max(run.last_wall, wall)
        f = run.fields
        if source == "truth/aircraft":
            f["aircraft"] = Vehicle(t, _vec(payload, "position"), _vec(payload, "velocity"))
            f["aircraft_psi"] = _num(payload, "psi")
            self._track(run, "aircraft", t, f["aircraft"].position)
        elif source == "truth/drone":
            f["drone"] = Vehicle(t, _vec(payload, "position"), _vec(payload, "velocity"))
            self._track(run, "drone", t, f["drone"].position)
            f["battery"] = _num(payload, "battery")
            fs = payload.get("failsafe")
            f["failsafe"] = fs if isinstance(fs, bool) else None
        elif source == "guidance/nav":
            x = _vec(payload, "x", 6)
            f["nav"] = Vehicle(t, x[:3], x[3:]) if x else Vehicle(t)
            f["nav_sigma"] = _num(payload, "position_sigma")
            P = payload.get("P")
            rows = [_vec({"r": r[:3]}, "r") if isinstance(r, list) else None for r in P[:3]] \
                if isinstance(P, list) and len(P) >= 3 else [None]
            f["nav_cov"] = None if any(r is None for r in rows) else tuple(rows)
            if f["nav_sigma"] is not None:
                self._track(run, "nav", t, f["nav"].position, (f["nav_sigma"],))
        elif source == "guidance/history":
            if self.track_period is not None:
                for row in _rows(payload, "samples", 5):
                    self._track(run, "history", row[0], row[1:4], row[4:], every=0.0)
        elif source == "guidance/plan":
            phase = _text(payload, "phase", 20)
            f["phase"] = phase
            for k in ("distance_to_pad", "predicted_miss_sigma", "touchdown_time", "t_last_aircraft"):
                f[k] = _num(payload, k)
            if "t_comms_lost" in payload:
                f["t_comms_lost"] = _num(payload, "t_comms_lost")
            f["pad"] = (t, _vec(payload, "pad"))
            prec = payload.get("precision")
            if isinstance(prec, dict):
                f["precision"] = _text(prec, "state", 20)
                f["rel_sigma"] = _num(prec, "rel_sigma")
                for key, name in (("target_fixes", "fixes"), ("target_rejected", "rejected")):
                    n = prec.get(name)
                    f[key] = n if isinstance(n, int) and not isinstance(n, bool) and n >= 0 else None
        elif source == "guidance/estimate":
            f["estimate"] = _estimate(payload, t)
        elif source == "truth/target_sensor":
            ts = f.get("target_sensor") or TargetSensorCounts()
            tm = _num(payload, "t_measured")
            f["target_sensor"] = TargetSensorCounts(
                ts.frames + 1, ts.outliers + (payload.get("outlier") is True), tm,
                None if tm is None or t is None else t - tm, ts.accepted, ts.refused)
        elif source.startswith(("stats/", "counters/")):
            # counters/ during the run, stats/ (the final ones) at its end
            run.rejected[source.split("/", 1)[1]] = _rejected(payload)
            fixes = payload.get("relative_fixes")
            if isinstance(fixes, dict):
                ts = f.get("target_sensor") or TargetSensorCounts()
                n, refused = fixes.get("accepted"), fixes.get("refused")
                refused = {str(k): v for k, v in refused.items() if isinstance(v, int)} if isinstance(refused, dict) else {}
                f["target_sensor"] = TargetSensorCounts(ts.frames, ts.outliers, ts.t_measured, ts.age,
                                                        n if isinstance(n, int) and not isinstance(n, bool) else None,
                                                        refused)
            run.links[source.split("/", 1)[1]] = _links(payload)
        elif source == "events" or source.startswith("events/"):
            ev = (t, _text(payload, "source", 20) or "?", _text(payload, "name", 40) or "?",
                  _text(payload, "text") or "")
            run.events.append(ev)
            del run.events[:-self.events_kept]
            lines.append((name, ev))
            if ev[2] == "comms_loss" and f.get("t_comms_lost") is None:
                f["t_comms_lost"] = t
            elif ev[2] == "comms_restored":
                f["t_comms_lost"] = None
            elif ev[2] == "verdict":
                f["verdict"] = {"outcome": _text(payload, "outcome", 20), "t": t,
                                "miss_distance": _num(payload, "miss_distance"),
                                "relative_speed": _num(payload, "relative_speed")}
        return lines

    def _track(self, run: _Run, name: str, t, position, extra: tuple = (), every: float | None = None) -> None:
        if self.track_period is None or t is None or position is None:
            return
        rows = run.tracks.setdefault(name, [])
        every = self.track_period if every is None else every
        # in time order only: a point at or before the last one (a late or repeated sample) is dropped
        if rows and (t <= rows[-1][0] or t < rows[-1][0] + every):
            return
        rows.append((t, *position, *extra))
        if len(rows) > TRACK_POINTS:
            rows[:] = rows[::2]

    def view(self, wall: float) -> View:
        """The run heard from most recently, as of wall time ``wall``."""
        if not self._runs:
            return View()
        run = max(self._runs.values(), key=lambda r: r.last_wall)
        f = run.fields
        drone, nav = f.get("drone", Vehicle()), f.get("nav", Vehicle())
        nav_error = None
        if nav.position is not None and nav.t is not None:
            truth = drone.at(nav.t)
            if truth is not None:
                nav_error = _norm([a - b for a, b in zip(nav.position, truth)])
        pad_error = None
        t_pad, pad = f.get("pad", (None, None))
        aircraft = f.get("aircraft", Vehicle())
        if pad is not None and t_pad is not None:
            truth = aircraft.at(t_pad)
            if truth is not None:
                pad_error = math.hypot(pad[0] - truth[0], pad[1] - truth[1])
        # After the verdict the processes exit: silence is then the end of the run, not a fault.
        stale = () if f.get("verdict") else tuple(
            s for s in SOURCES if s in run.seen and wall - run.seen[s] > STALE_AFTER)
        return View(run=run.name, t=run.t, phase=f.get("phase"), aircraft=aircraft,
                    aircraft_psi=f.get("aircraft_psi"), drone=drone, battery=f.get("battery"),
                    failsafe=f.get("failsafe"), nav=nav, nav_sigma=f.get("nav_sigma"), nav_cov=f.get("nav_cov"), nav_error=nav_error,
                    t_last_aircraft=f.get("t_last_aircraft"), t_comms_lost=f.get("t_comms_lost"),
                    estimate=f.get("estimate"), distance_to_pad=f.get("distance_to_pad"),
                    predicted_miss_sigma=f.get("predicted_miss_sigma"), touchdown_time=f.get("touchdown_time"),
                    pad_error=pad_error, pad=pad, t_plan=t_pad, precision=f.get("precision"), rel_sigma=f.get("rel_sigma"),
                    target_fixes=f.get("target_fixes"), target_rejected=f.get("target_rejected"),
                    rejected=dict(run.rejected), verdict=f.get("verdict"),
                    events=tuple(run.events), stale=stale, restarts=run.restarts,
                    runs=tuple(sorted(self._runs)), target_sensor=f.get("target_sensor"),
                    tracks={k: tuple(v) for k, v in run.tracks.items()},
                    links={k: dict(v) for k, v in run.links.items()})


def _estimate(p: dict, t: float | None) -> Estimate | None:
    q = p.get("q")
    if not isinstance(q, dict):
        return None
    values = _vec({"q": [q.get(k) for k in circle.PARAMS]}, "q", 6)
    if values is None:
        return None
    sigma = None
    cov = p.get("cov")
    if isinstance(cov, list) and len(cov) == 6 and all(isinstance(r, list) and len(r) == 6 for r in cov):
        diag = _vec({"d": [cov[i][i] for i in range(6)]}, "d", 6)
        if diag is not None and min(diag) >= 0:
            sigma = tuple(math.sqrt(d) for d in diag)
    n, it = p.get("samples"), p.get("iterations")
    conv = p.get("converged")
    model = _text(p, "model", 20)
    params = circle.PARAMS if model in (None, "circle") else circle.PARAMS + ("wx", "wy")
    full = _vec({"q": [q.get(k) for k in params]}, "q", len(params))
    full_cov = None
    if full is not None and isinstance(cov, list) and len(cov) == len(params):
        rows = [_vec({"r": r}, "r", len(params)) for r in cov]
        full_cov = None if any(r is None for r in rows) else tuple(rows)
    return Estimate(t, values, sigma, _vec(p, "residual_rms", 4),
                    n if isinstance(n, int) else None, it if isinstance(it, int) else None,
                    conv if isinstance(conv, bool) else None, model or "circle", full or (), full_cov)


def _rows(p: dict, k: str, n: int) -> list[tuple]:
    """The well-formed rows of width ``n`` in list ``p[k]`` (the others dropped)."""
    v = p.get(k)
    if not isinstance(v, list):
        return []
    return [r for r in (_vec({"r": row}, "r", n) for row in v[:10000]) if r is not None]


def _links(p: dict) -> dict:
    """Per peer link: {sent, received, rejected (the sum over kinds)} (payload: links → counters)."""
    out: dict[str, dict] = {}
    links = p.get("links")
    if isinstance(links, dict):
        for peer, c in list(links.items())[:20]:
            if isinstance(c, dict):
                sent, recv = (c.get(k) if isinstance(c.get(k), int) and not isinstance(c.get(k), bool) else None
                              for k in ("sent", "received"))
                rej = _rejected({"links": {peer: c}})
                out[str(peer)[:40]] = {"sent": sent, "received": recv, "rejected": sum(rej.values())}
    return out


def _rejected(p: dict) -> dict:
    """Rejections by kind summed over a process's links (payload: links → {rejected: {kind: n}})."""
    out: dict[str, int] = {}
    links = p.get("links")
    if isinstance(links, dict):
        for link in links.values():
            rej = link.get("rejected") if isinstance(link, dict) else None
            if isinstance(rej, dict):
                for kind, n in rej.items():
                    if isinstance(n, int) and not isinstance(n, bool):
                        out[str(kind)[:40]] = out.get(str(kind)[:40], 0) + n
    return out
