"""The report's figures (matplotlib, Agg). Each function takes computed arrays and writes one PNG;
no maths here. PNG metadata is fixed so that a rerun writes the same bytes."""

from __future__ import annotations

from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt
import numpy as np

_META = {"Software": None}
_AXES = ("x", "y", "z")


def _save(fig, path: Path) -> str:
    fig.tight_layout()
    fig.savefig(path, dpi=110, metadata=_META)
    plt.close(fig)
    return path.name


def paths(path: Path, title: str, t: np.ndarray, tt: np.ndarray, true_xy: np.ndarray, measured_xy: np.ndarray,
          est_xy: np.ndarray, true_at_samples: np.ndarray, est_at_samples: np.ndarray) -> str:
    """Left: the x–y paths (true on the fine times ``tt``, measured and estimated). Right: distance
    from the true path at the sample times ``t``, for the measurements and for the estimated path."""
    fig, (a, b) = plt.subplots(1, 2, figsize=(12, 5.6), gridspec_kw={"width_ratios": [1.0, 1.1]})
    a.plot(true_xy[:, 1], true_xy[:, 0], "-", lw=2.0, label="true path (q)")
    a.plot(measured_xy[:, 1], measured_xy[:, 0], ".", ms=5, label="measurements")
    a.plot(est_xy[:, 1], est_xy[:, 0], "--", lw=1.5, label="estimated path (q̂)")
    a.set_xlabel("y (east), m")
    a.set_ylabel("x (north), m")
    a.set_aspect("equal", adjustable="datalim")
    a.grid(True, alpha=0.3)
    a.legend(loc="center")
    a.set_title("x–y over the history")
    b.plot(t, np.linalg.norm(measured_xy - true_at_samples, axis=1), ".", ms=5, color="C1",
           label="|measured − true| (horizontal)")
    b.plot(t, np.linalg.norm(est_at_samples - true_at_samples, axis=1), "-", color="C2",
           label="|estimated − true| (horizontal)")
    b.set_xlabel("t, s")
    b.set_ylabel("m")
    b.set_ylim(bottom=0)
    b.grid(True, alpha=0.3)
    b.legend(loc="upper right")
    b.set_title("distance from the true path")
    fig.suptitle(title)
    return _save(fig, path)


def tracking_errors(path: Path, title: str, t: np.ndarray, err: np.ndarray, zoom_from: float,
                    predicted: np.ndarray | None = None) -> str:
    """err (n, 6) = [r − r_l, v − ṙ_l]; ``predicted`` (n, 3): the prediction error r_l(q̂) − r_l(q)."""
    fig, axes = plt.subplots(2, 2, figsize=(11, 6.5), sharex="col")
    late = t >= zoom_from
    for col, mask in enumerate((slice(None), late)):
        for row, (lo, unit, name) in enumerate(((0, "m", "r − r_l"), (3, "m/s", "v − ṙ_l"))):
            ax = axes[row, col]
            for j in range(3):
                ax.plot(t[mask], err[mask, lo + j], lw=0.9, label=f"{name} ({_AXES[j]})")
            if predicted is not None and row == 0 and col == 1:
                for j in range(3):
                    ax.plot(t[mask], predicted[mask, j], "k--", lw=0.8,
                            label="r_l(q̂) − r_l(q)" if j == 0 else None)
            ax.set_ylabel(f"{name}, {unit}")
            ax.grid(True, alpha=0.3)
            if row == 1:
                ax.set_xlabel("t, s")
            if col == 1:
                ax.set_title(f"from t = {zoom_from:g} s" if row == 0 else "")
            ax.legend(fontsize=7, loc="best")
    axes[0, 0].set_title("whole run")
    fig.suptitle(title)
    return _save(fig, path)


def envelope(path: Path, title: str, horizon: np.ndarray, envs: dict, mc_rms: dict, observed: dict) -> str:
    """Left: 1σ/3σ envelopes over a long horizon (log-log) with the saturated RMS, the Monte Carlo RMS
    and the bound 2|ρ|. Right: the observed horizontal error of the P5c runs against 1σ/3σ."""
    fig, (a, b) = plt.subplots(1, 2, figsize=(12, 5.2))
    for (name, env), color in zip(envs.items(), ("C0", "C3")):
        a.loglog(horizon, env.along, "-", color=color, lw=1.2, label=f"{name}: 1σ along-track (linear)")
        a.loglog(horizon, 3 * env.along, ":", color=color, lw=1.0, label=f"{name}: 3σ along-track")
        a.loglog(horizon, env.cross, "-.", color=color, lw=0.8, label=f"{name}: 1σ cross-track")
        a.loglog(horizon, env.saturated, "--", color=color, lw=1.5, label=f"{name}: RMS, saturated model")
        a.loglog(horizon, mc_rms[name], "o", color=color, ms=3, label=f"{name}: RMS, Monte Carlo")
        a.axhline(env.bound, color="k", lw=1.0)
    a.text(horizon[-1], 1.15 * max(e.bound for e in envs.values()), "bound 2|ρ|", fontsize=8, ha="right")
    a.set_xlabel("t, s")
    a.set_ylabel("predicted-position error, m")
    a.grid(True, which="both", alpha=0.3)
    a.legend(fontsize=6.5, loc="lower right")
    a.set_title("prediction error over a long horizon")
    for (name, obs), color in zip(observed.items(), ("C0", "C3")):
        t, err, sigma = obs["t"], obs["error"], obs["sigma"]
        b.plot(t, err, "-", color=color, lw=0.8, label=f"{name}: observed |r − r_l| (horizontal)")
        b.plot(t, sigma, "--", color=color, lw=1.2, label=f"{name}: predicted 1σ")
        b.plot(t, 3 * sigma, ":", color=color, lw=1.2, label=f"{name}: predicted 3σ")
    b.set_xlabel("t, s")
    b.set_ylabel("horizontal error, m")
    b.set_ylim(bottom=0)
    b.grid(True, alpha=0.3)
    b.legend(fontsize=7, loc="upper left")
    b.set_title("P5c runs against the prediction")
    fig.suptitle(title)
    return _save(fig, path)
