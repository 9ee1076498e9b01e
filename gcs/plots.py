"""`roost plot RUN_DIR [--out DIR]`: figures of a recorded run (matplotlib, Agg).

- paths.png     x–y: aircraft truth, received history, predicted path with its 3σ band (from
                G P_q Gᵀ), the drone; and a close-up of the rendezvous;
- errors.png    drone − pad, position and velocity, against the true pad (what the judge sees) and
                the predicted pad (what the guidance flies to); the filter's error against its σ;
- altitude.png  altitude through touchdown, height above the true pad and vertical closing speed;
- estimate.png  the estimate's convergence: q̂ refitted on the first k received samples, ±1σ/3σ.

The arithmetic (pad tracks: :func:`tracks`, the 3σ ellipses: :func:`band`, the refits:
:func:`convergence`) is apart from the ``fig_*`` functions, which only draw. PNG metadata is fixed so that a rerun writes the same bytes.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt
import numpy as np
from matplotlib.patches import Circle, Ellipse

from gcs.rundir import Run, load_run
from guidance_service import estimation
from guidance_service.error_analysis import prediction_covariance
from roost import circle, loiter
from roost.errors import InputError
from sitl import aircraft_path

_META = {"Software": None}
BAND_SIGMA = 3.0


# --- data ------------------------------------------------------------------------------------------


@dataclass(frozen=True)
class Tracks:
    """Per drone-telemetry time t: truth, the filter, the true and the predicted pad ([r; v] each)."""

    t: np.ndarray
    x: np.ndarray            # true drone state (N, 6)
    xhat: np.ndarray         # filter estimate at the same times (NaN where none)
    sigma: np.ndarray        # filter position σ
    pad: np.ndarray          # true pad
    pad_pred: np.ndarray     # pad of the estimate in force at t (NaN before the first one)
    events: dict             # name → first sim time


def _pad(q, t, offset: float, model: str = "circle") -> np.ndarray:
    pos, vel, _ = loiter.get(model).kinematics(q, t)
    return np.hstack([pos + [0.0, 0.0, offset], vel])


def estimates(run: Run) -> list[tuple[float, np.ndarray, np.ndarray, str]]:
    """(t, q̂, P_q, loiter model) of each estimate the guidance service published, in time order."""
    out = []
    for p in sorted(run.telemetry.get("guidance/estimate", []), key=lambda p: p.get("t") or 0.0):
        try:
            model = loiter.get(p.get("model", "circle"))
            q = np.array([float(p["q"][k]) for k in model.params])
            P = np.asarray(p["cov"], float).reshape(model.size, model.size)
        except (KeyError, TypeError, ValueError):
            continue
        out.append((float(p["t"]), q, P, model.name))
    return out


def tracks(run: Run) -> Tracks:
    drone = run.series("truth/drone", {"r": ("position", 3), "v": ("velocity", 3)})
    nav = run.series("guidance/nav", {"x": ("x", 6), "sigma": ("position_sigma", 1)})
    t = drone.t
    x = np.hstack([drone["r"], drone["v"]])
    xhat = np.full_like(x, np.nan)
    sigma = np.full(len(t), np.nan)
    idx = {round(float(tn), 6): i for i, tn in enumerate(nav.t)}
    for i, tn in enumerate(t):
        j = idx.get(round(float(tn), 6))
        if j is not None:
            xhat[i], sigma[i] = nav["x"][j], nav["sigma"][j]
    offset = run.scenario.aircraft.pad_offset
    pos, vel, _ = aircraft_path.from_scenario(run.scenario).kinematics(t)
    pad = np.hstack([pos + [0.0, 0.0, offset], vel])
    pad_pred = np.full_like(pad, np.nan)
    for t_e, q, _P, model in estimates(run):
        m = t >= t_e
        if m.any():
            pad_pred[m] = _pad(q, t[m], offset, model)
    events: dict = {}
    for e in run.events():
        events.setdefault(e.get("name"), e.get("t"))
    return Tracks(t, x, xhat, sigma, pad, pad_pred, events)


def band(q, P_q, t, k: float = BAND_SIGMA, model: str = "circle") -> list[tuple[np.ndarray, float, float, float]]:
    """Horizontal k-σ ellipses of the predicted aircraft position at times t, in plot axes (east, north):
    (centre, width, height, angle in degrees) for matplotlib's Ellipse."""
    pos = loiter.get(model).kinematics(q, t)[0]
    covs = prediction_covariance(q, P_q, t, model)
    out = []
    for p, C in zip(pos, covs):
        H = C[np.ix_([1, 0], [1, 0])]            # (east, north) block
        w, V = np.linalg.eigh(H)
        w = np.sqrt(np.maximum(w, 0.0))
        angle = float(np.degrees(np.arctan2(V[1, 1], V[0, 1])))
        out.append((np.array([p[1], p[0]]), 2 * k * w[1], 2 * k * w[0], angle))
    return out


def convergence(run: Run, min_samples: int = 6) -> dict:
    """q̂_k and σ_k refitted on the first k received samples, k = min_samples..N (fits that fail are
    left out: too short a history may not fix the turn rate)."""
    t, Y = run.history_t, run.history_y
    sigma = run.scenario.history.noise_std.vector
    ks, qs, ss = [], [], []
    for k in range(min_samples, len(t) + 1):
        try:
            f = estimation.fit(t[:k], Y[:k, :4], sigma[:4])
        except estimation.EstimationError:
            continue
        ks.append(k)
        qs.append(f.q)
        ss.append(f.std)
    return {"k": np.array(ks), "q": np.array(qs).reshape(-1, 6), "std": np.array(ss).reshape(-1, 6)}


# --- figures ---------------------------------------------------------------------------------------


def _save(fig, path: Path) -> Path:
    fig.tight_layout()
    fig.savefig(path, dpi=110, metadata=_META)
    plt.close(fig)
    return path


def _mark_events(ax, ev: dict) -> None:
    for name, style in (("comms_loss", ":"), ("battery_low", "--"), ("verdict", "-.")):
        if ev.get(name) is not None:
            ax.axvline(ev[name], color="0.4", ls=style, lw=0.9, label=name.replace("_", " "))


def fig_paths(run: Run, tr: Tracks, path: Path) -> Path:
    fig, (a, b) = plt.subplots(1, 2, figsize=(13, 6.2))
    ac = run.series("truth/aircraft", {"r": ("position", 3)})
    est = estimates(run)
    t_end = float(tr.t[-1])
    for ax in (a, b):
        ax.plot(ac["r"][:, 1], ac["r"][:, 0], "-", color="C0", lw=1.4, label="aircraft (truth)")
        if len(run.history_t):
            ax.plot(run.history_y[:, 1], run.history_y[:, 0], ".", color="C1", ms=4, label="received history")
        ax.plot(tr.x[:, 1], tr.x[:, 0], "-", color="C3", lw=1.4, label="drone (truth)")
    if est:
        _t, q, P, model = est[-1]
        t0 = float(run.history_t[-1]) if len(run.history_t) else _t
        tp = np.linspace(t0, t_end, 200)
        pp = loiter.get(model).kinematics(q, tp)[0]
        for ax in (a, b):
            ax.plot(pp[:, 1], pp[:, 0], "--", color="C2", lw=1.2, label="predicted path (q̂)")
        for c, w, h, ang in band(q, P, np.linspace(t0, t_end, 120), model=model):
            b.add_patch(Ellipse(c, w, h, angle=ang, color="C2", alpha=0.08, lw=0))
        b.plot([], [], color="C2", alpha=0.3, lw=6, label=f"predicted {BAND_SIGMA:.0f}σ band (G P_q Gᵀ)")
    td = np.array([tr.x[-1, 1], tr.x[-1, 0]])
    b.add_patch(Circle((tr.pad[-1, 1], tr.pad[-1, 0]), run.scenario.aircraft.pad_radius, fill=False,
                       color="k", lw=1.2, label="true pad at the end"))
    b.plot(*td, "x", color="C3", ms=9, mew=2, label="drone at the end")
    half = 40.0
    b.set_xlim(td[0] - half, td[0] + half)
    b.set_ylim(td[1] - half, td[1] + half)
    a.set_title(f"{run.scenario.name}: x–y paths")
    b.set_title("close-up of the rendezvous")
    for ax in (a, b):
        ax.set_xlabel("y (east), m")
        ax.set_ylabel("x (north), m")
        ax.set_aspect("equal", adjustable="box" if ax is b else "datalim")
        ax.grid(True, alpha=0.3)
    b.legend(loc="best", fontsize=8)
    return _save(fig, path)


def fig_errors(tr: Tracks, path: Path) -> Path:
    fig, axes = plt.subplots(3, 1, figsize=(10, 9.5), sharex=True)
    true_dr, pred_dr = tr.x[:, :3] - tr.pad[:, :3], tr.xhat[:, :3] - tr.pad_pred[:, :3]
    true_dv, pred_dv = tr.x[:, 3:] - tr.pad[:, 3:], tr.xhat[:, 3:] - tr.pad_pred[:, 3:]
    a, b, c = axes
    a.semilogy(tr.t, np.hypot(true_dr[:, 0], true_dr[:, 1]), color="C3", label="drone − true pad, horizontal")
    a.semilogy(tr.t, np.abs(true_dr[:, 2]), color="C3", ls="--", label="drone − true pad, vertical")
    a.semilogy(tr.t, np.hypot(pred_dr[:, 0], pred_dr[:, 1]), color="C2", label="estimate − predicted pad, horizontal")
    a.semilogy(tr.t, np.abs(pred_dr[:, 2]), color="C2", ls="--", label="estimate − predicted pad, vertical")
    a.set_ylabel("position error, m")
    b.semilogy(tr.t, np.linalg.norm(true_dv, axis=1), color="C3", label="|v − v_pad| (truth)")
    b.semilogy(tr.t, np.linalg.norm(pred_dv, axis=1), color="C2", label="|v̂ − v̂_pad| (guidance's view)")
    b.set_ylabel("velocity error, m/s")
    c.semilogy(tr.t, np.linalg.norm(tr.xhat[:, :3] - tr.x[:, :3], axis=1), color="C0", lw=0.8,
               label="|r̂ − r| (filter error)")
    c.semilogy(tr.t, tr.sigma, color="k", label="filter position σ (√trace P_r)")
    c.set_ylabel("m")
    c.set_xlabel("sim time, s")
    for ax in axes:
        _mark_events(ax, tr.events)
        ax.grid(True, which="both", alpha=0.3)
        ax.legend(loc="lower left", fontsize=8)
    a.set_title("drone relative to the pad")
    return _save(fig, path)


def fig_altitude(run: Run, tr: Tracks, path: Path) -> Path:
    t_start = tr.events.get("battery_low") or float(tr.t[0])
    m = tr.t >= t_start - 5.0
    fig, (a, b) = plt.subplots(2, 1, figsize=(10, 7.5), sharex=True)
    a.plot(tr.t[m], tr.x[m, 2], color="C3", label="drone (truth)")
    a.plot(tr.t[m], tr.xhat[m, 2], color="C0", ls=":", label="drone (estimate)")
    a.plot(tr.t[m], tr.pad[m, 2], color="k", label="true landing surface z_a + z_l")
    a.plot(tr.t[m], tr.pad_pred[m, 2], color="C2", ls="--", label="predicted landing surface")
    a.set_ylabel("z (up), m")
    h = tr.x[m, 2] - tr.pad[m, 2]
    b.plot(tr.t[m], h, color="C3", label="height above the true pad, m")
    b.plot(tr.t[m], tr.x[m, 5] - tr.pad[m, 5], color="C1", label="vertical relative speed, m/s")
    lim = run.scenario.mission.max_touchdown_speed
    b.axhline(-lim, color="C1", ls=":", lw=0.9, label=f"−max touchdown speed ({lim:g} m/s)")
    b.axhline(0.0, color="k", lw=0.6)
    b.set_xlabel("sim time, s")
    outcome = run.summary.get("outcome") or (tr.events.get("verdict") and "verdict") or "?"
    a.set_title(f"altitude through touchdown ({outcome})")
    for ax in (a, b):
        _mark_events(ax, tr.events)
        ax.grid(True, alpha=0.3)
        ax.legend(loc="best", fontsize=8)
    return _save(fig, path)


def fig_estimate(run: Run, conv: dict, path: Path) -> Path:
    q_true = run.scenario.aircraft.q
    fig, axes = plt.subplots(2, 3, figsize=(13, 7), sharex=True)
    units = ("m", "m", "m", "rad", "m/s", "m")
    est = estimates(run)
    for i, ax in enumerate(axes.flat):
        if len(conv["k"]):
            err = conv["q"][:, i] - q_true[i]
            if i == 3:
                err = circle.wrap_angle(err)
            s = conv["std"][:, i]
            ax.fill_between(conv["k"], -BAND_SIGMA * s, BAND_SIGMA * s, color="C0", alpha=0.12, lw=0, label="±3σ")
            ax.fill_between(conv["k"], -s, s, color="C0", alpha=0.25, lw=0, label="±1σ")
            ax.plot(conv["k"], err, ".-", color="C0", ms=3, lw=0.8, label="q̂_k − q")
        if est:
            _t, q, P, _model = est[-1]
            e = q[i] - q_true[i]
            e = circle.wrap_angle(e) if i == 3 else e
            ax.errorbar([len(run.history_t)], [e], yerr=[np.sqrt(P[i, i])], fmt="*", color="C3", ms=9,
                        label="in flight")
        ax.axhline(0.0, color="k", lw=0.6)
        ax.set_title(f"{circle.PARAMS[i]} error, {units[i]}")
        ax.grid(True, alpha=0.3)
        if len(conv["k"]) > 3:
            # the first few fits are too wide to share a scale with the rest
            tail = slice(len(conv["k"]) // 4, None)
            lim = 1.2 * max(BAND_SIGMA * float(conv["std"][tail, i].max()), float(np.abs(err[tail]).max()))
            ax.set_ylim(-lim, lim)
    for ax in axes[1]:
        ax.set_xlabel("samples used, k")
    axes[0, 0].legend(loc="best", fontsize=8)
    fig.suptitle("the estimate's convergence over the received history")
    return _save(fig, path)


def plot_run(run_dir: str | Path, out: str | Path | None = None) -> list[Path]:
    run = load_run(run_dir)
    out = Path(out) if out is not None else run.path / "plots"
    try:
        out.mkdir(parents=True, exist_ok=True)
    except OSError as exc:
        raise InputError(f"--out {out}: cannot create: {exc.strerror or exc}") from None
    tr = tracks(run)
    written = [fig_paths(run, tr, out / "paths.png"), fig_errors(tr, out / "errors.png"),
               fig_altitude(run, tr, out / "altitude.png")]
    if len(run.history_t):
        written.append(fig_estimate(run, convergence(run), out / "estimate.png"))
    return written


def cmd_plot(args) -> int:
    from gcs import campaign_plots

    plot = campaign_plots.plot_campaign if campaign_plots.is_campaign(args.run_dir) else plot_run
    for p in plot(args.run_dir, args.out):
        print(p)
    return 0
