"""The web page's data: a monitor :class:`~gcs.monitor_state.View` as one JSON-ready snapshot, the
predicted path with its σ ellipses, a recorded run as frames for a time slider, a campaign as rows.

Pure and I/O-free but for :func:`replay` and :func:`campaign` (which read files); the server
(gcs.web) only serialises what these return. Mission frame throughout: x north, y east, z up, metres,
sim seconds.

The predicted path is the fitted loiter model's position r(t) = h(q̂, t) and its covariance
G(t) P Gᵀ(t), G = ∂r/∂q (roost.loiter), P the fit's published covariance, from the last broadcast
heard to past the planned touchdown. Its horizontal part is drawn as 1σ ellipses (semi-axes and the
angle of the major axis from north towards east), so the band visibly widens with the time since
comms loss: the extrapolation error grows with the distance along the loiter from the history.
"""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np

from gcs.monitor_state import Estimate, MonitorState, View
from roost import loiter
from roost.errors import InputError

PREDICTION_STEP = 2.0      # sim s between ellipses of the predicted path
PREDICTION_AHEAD = 30.0    # sim s drawn past the planned touchdown (or past now without a plan)
PREDICTION_POINTS = 120    # at most
TRACK_PERIOD = 0.2         # sim s between points of a live track
REPLAY_STEP = 0.5          # sim s between frames of a replay
TRACK_DECIMALS = 2         # tracks are drawn, not read: centimetres are enough


def ellipse(cov2) -> tuple[float, float, float]:
    """1σ semi-axes (major, minor) and the major axis' angle from x (north) towards y (east), rad."""
    c = np.asarray(cov2, float)
    w, v = np.linalg.eigh(0.5 * (c + c.T))
    w = np.clip(w, 0.0, None)
    return math.sqrt(w[1]), math.sqrt(w[0]), math.atan2(v[1, 1], v[0, 1])


def predicted_at(est: Estimate, ts) -> tuple[np.ndarray, np.ndarray] | None:
    """The fitted model's positions (N, 3) at times ``ts`` and their covariances G P Gᵀ (N, 3, 3);
    None when the estimate lacks its model's full parameters or covariance."""
    if not est.params or est.cov is None:
        return None
    try:
        model = loiter.get(est.model or "circle")
    except ValueError:
        return None
    q, P = np.asarray(est.params, float), np.asarray(est.cov, float)
    if q.size != model.size or P.shape != (model.size, model.size) or not model.feasible(q):
        return None
    H, J = model.evaluate(q, np.atleast_1d(np.asarray(ts, float)))
    G = J[:, :3]
    return H[:, :3], np.einsum("nij,jk,nlk->nil", G, P, G)


def prediction(est: Estimate, t_from: float, t_to: float) -> list[list[float]]:
    """Rows [t, x, y, z, a, b, θ, σ_z] along the fitted model from ``t_from`` to ``t_to``; [] when the
    estimate lacks its model's full parameters or covariance."""
    if not t_to > t_from:
        return []
    n = min(PREDICTION_POINTS, int((t_to - t_from) / PREDICTION_STEP) + 2)
    ts = np.linspace(t_from, t_to, n)
    pc = predicted_at(est, ts)
    if pc is None:
        return []
    R, C = pc
    out = []
    for i, t in enumerate(ts):
        a, b, th = ellipse(C[i, :2, :2])
        out.append([float(t), *map(float, R[i]), a, b, th, math.sqrt(max(C[i, 2, 2], 0.0))])
    return out


def _predicted(est: Estimate | None, t: float | None) -> dict | None:
    pc = None if est is None or t is None else predicted_at(est, [t])
    return None if pc is None else {"t": t, "position": pc[0][0].tolist(), "cov": pc[1][0].tolist()}


def _vehicle(v) -> dict | None:
    if v.position is None:
        return None
    return {"t": v.t, "position": list(v.position), "velocity": None if v.velocity is None else list(v.velocity),
            "speed": v.speed}


def rounded(rows) -> list[list[float]]:
    """Track rows with TRACK_DECIMALS decimals (what the page draws)."""
    return [[round(x, TRACK_DECIMALS) for x in r] for r in rows]


def now(view: View, cache: dict | None = None) -> dict:
    """Everything but the tracks: the values shown as numbers (exact, as published) and the
    predicted path. ``cache`` (any dict kept by the caller) saves recomputing an unchanged prediction."""
    e = view.estimate
    pred: list = []
    if e is not None:
        t_from = view.t_last_aircraft if view.t_last_aircraft is not None else (e.t or 0.0)
        end = view.touchdown_time if view.touchdown_time is not None else (view.t or t_from)
        t_to = max(end, view.t or t_from) + PREDICTION_AHEAD
        key = (e, round(t_from, 3), round(t_to / 10.0))   # recomputed when the plan moves by ~10 s
        if cache is not None and cache.get("key") == key:
            pred = cache["rows"]
        else:
            pred = prediction(e, t_from, t_to)
            if cache is not None:
                cache.update(key=key, rows=pred)
    return {
        "run": view.run, "t": view.t, "phase": view.phase, "t_plan": view.t_plan, "comms": view.comms,
        "t_comms_lost": view.t_comms_lost, "t_last_aircraft": view.t_last_aircraft,
        "aircraft": _vehicle(view.aircraft), "aircraft_psi": view.aircraft_psi,
        "drone": _vehicle(view.drone), "battery": view.battery, "failsafe": view.failsafe,
        "nav": _vehicle(view.nav), "nav_sigma": view.nav_sigma, "nav_error": view.nav_error,
        "nav_cov": None if view.nav_cov is None else [list(r) for r in view.nav_cov],
        # the fit's prediction of the aircraft now, and of the pad at touchdown, with covariances
        "aircraft_predicted": _predicted(e, view.t), "pad_predicted": _predicted(e, view.touchdown_time),
        "estimate": None if e is None else {
            "t": e.t, "model": e.model, "q": list(e.params or e.q), "sigma": None if e.sigma is None else list(e.sigma),
            "samples": e.samples, "converged": e.converged},
        "pad": None if view.pad is None else list(view.pad),
        "distance_to_pad": view.distance_to_pad, "predicted_miss_sigma": view.predicted_miss_sigma,
        "touchdown_time": view.touchdown_time, "pad_error": view.pad_error,
        "target_sensor": None if view.target_sensor is None else {
            k: getattr(view.target_sensor, k) for k in ("frames", "outliers", "t_measured", "age", "accepted")},
        "prediction": pred, "links": view.links, "rejected": view.rejected, "verdict": view.verdict,
        "events": [list(ev) for ev in view.events], "stale": list(view.stale), "restarts": view.restarts,
    }


def live_state() -> MonitorState:
    """The monitor's state, keeping every event and the tracks (what a live page is fed with)."""
    return MonitorState(events_kept=10_000, track_period=TRACK_PERIOD)


def replay(run_dir: str | Path) -> dict:
    """A recorded run as {run_dir, telemetry, frames: [now, every REPLAY_STEP of sim time], tracks}:
    the samples of telemetry.mcap (telemetry.jsonl in a run directory older than the MCAP; which one
    is ``telemetry``) folded in recorded order by the same state as live, a frame each time the clock
    passes a step. A run recorded before guidance/history existed takes the broadcasts from
    guidance.tlog."""
    from gcs import rundir

    run_dir = Path(run_dir)
    scn, summary = rundir.header(run_dir)
    source, records = rundir.telemetry_records(run_dir)
    if not any(key.endswith("/truth/drone") for key, _, _ in records):
        raise InputError(f"{run_dir / source}: no truth/drone samples: nothing to replay")
    state = MonitorState(events_kept=10_000, track_period=REPLAY_STEP / 5)
    frames: list[dict] = []
    cache: dict = {}
    next_t = 0.0
    wall = 0.0
    for key, payload, wall in records:
        state.update(key, payload, wall)
        t = payload.get("t")
        if key.endswith("/clock") and isinstance(t, (int, float)) and t >= next_t:
            frames.append(now(state.view(wall), cache))
            next_t = t + REPLAY_STEP
    final = state.view(wall)
    frames.append(now(final, cache))
    tracks = {k: rounded(v) for k, v in final.tracks.items()}
    if "history" not in tracks:
        ht, hy = rundir.received_history(run_dir, scn)
        if len(ht):
            tracks["history"] = rounded([[t, *y[:4]] for t, y in zip(ht.tolist(), hy.tolist())])
    return {"run_dir": str(run_dir), "telemetry": source, "scenario": scn.name, "frames": frames, "tracks": tracks,
            "summary": {k: summary.get(k) for k in ("outcome", "reason", "miss_distance", "touchdown_time",
                                                   "predicted_miss_sigma", "realtime_factor")}}


def campaign(directory: str | Path) -> dict:
    """A campaign directory as {scenario, keys, pad_radius, points: [{label, set, runs, landed,
    landed_fraction, landed_interval, miss_rms, predicted_sigma_rms}], runs: [[point, seed, miss,
    predicted σ, landed]]} (contact runs only in ``runs``)."""
    from gcs import campaign_plots

    directory = Path(directory)
    summary, records = campaign_plots.load(directory)
    keys = summary.get("keys", [])
    points = []
    for p in summary["points"]:
        label = ", ".join(f"{k}={p['set'][k]}" for k in keys) or summary["scenario"]
        points.append({"point": p["point"], "label": label, "set": p["set"], "runs": p.get("runs"),
                       **{k: p.get(k) for k in ("landed_fraction", "landed_interval", "miss_rms",
                                                "predicted_sigma_rms")}})
    runs = [[r["point"], r["seed"], r["miss_distance"], r.get("predicted_miss_sigma"), r["outcome"] == "landed"]
            for r in records if r.get("miss_distance") is not None]
    return {"campaign_dir": str(directory), "scenario": summary["scenario"], "keys": keys,
            "pad_radius": campaign_plots.pad_radius(directory), "points": points, "runs": runs}
