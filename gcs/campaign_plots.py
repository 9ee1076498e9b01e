"""Figures of a campaign directory (`roost plot CAMPAIGN_DIR`): read back results.jsonl and
summary.json, draw with matplotlib (Agg), write PNGs.

- ``miss.png``: per grid point, the distribution of the miss distance at contact beside the
  distribution of the guidance's own predicted σ for the same runs, with both RMS values and the pad
  radius: if the predicted σ explains the misses, the two RMS lines coincide;
- ``miss_vs_sigma.png``: miss against predicted σ seed by seed, landed and missed marked, with the
  lines miss = σ and miss = 2σ;
- ``touchdown.png``: the distribution of touchdown time after the battery-low event, per point;
- ``sweep.png`` (a sweep only): the landed fraction with its Wilson 95 % interval against the first
  swept key, one line per value of a second key.
"""

from __future__ import annotations

import json
from pathlib import Path

import matplotlib

matplotlib.use("Agg")

import matplotlib.pyplot as plt
import numpy as np

from roost import jsonlog
from roost.errors import InputError

RESULTS, SUMMARY, OPTIONS = "results.jsonl", "summary.json", "options.json"


def is_campaign(directory: str | Path) -> bool:
    d = Path(directory)
    return (d / OPTIONS).exists() and (d / RESULTS).exists()


def load(directory: Path) -> tuple[dict, list[dict]]:
    """The campaign's summary.json and its results (one record per seed); InputError if unfinished."""
    try:
        summary = json.loads((directory / SUMMARY).read_text())
    except FileNotFoundError:
        raise InputError(f"{directory}: no {SUMMARY} yet (an unfinished campaign: --resume it first)") from None
    except ValueError:
        raise InputError(f"{directory / SUMMARY}: not JSON") from None
    records, _ = jsonlog.read(directory / RESULTS)
    return summary, records


def _labels(summary: dict) -> list[str]:
    keys = summary["keys"]
    return [", ".join(f"{k}={p['set'][k]}" for k in keys) or summary["scenario"] for p in summary["points"]]


def _contact(records: list[dict], point: int) -> list[dict]:
    return sorted((r for r in records if r["point"] == point and r["miss_distance"] is not None),
                  key=lambda r: r["seed"])


def _save(fig, path: Path) -> Path:
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return path


def fig_miss(summary: dict, records: list[dict], pad_radius: float | None, path: Path) -> Path:
    points = summary["points"]
    n = len(points)
    cols = min(n, 3)
    rows = -(-n // cols)
    fig, axes = plt.subplots(rows, cols, figsize=(4.2 * cols, 3.3 * rows), squeeze=False, sharex=True)
    labels = _labels(summary)
    top = max([r["miss_distance"] for r in records if r["miss_distance"] is not None] +
              [r["predicted_miss_sigma"] or 0.0 for r in records] + [pad_radius or 0.0, 1e-3])
    bins = np.linspace(0.0, 1.05 * top, 25)
    for ax, p, label in zip(axes.flat, points, labels):
        contact = _contact(records, p["point"])
        miss = np.array([r["miss_distance"] for r in contact])
        pred = np.array([r["predicted_miss_sigma"] for r in contact if r["predicted_miss_sigma"] is not None])
        ax.hist(miss, bins=bins, color="tab:blue", alpha=0.6, label=f"miss ({miss.size} runs)")
        if pred.size:
            ax.hist(pred, bins=bins, histtype="step", color="tab:orange", lw=1.8, label="predicted σ")
        if p["miss_rms"] is not None:
            ax.axvline(p["miss_rms"], color="tab:blue", ls="--", label=f"miss RMS {p['miss_rms']:.2f} m")
        if p["predicted_sigma_rms"] is not None:
            ax.axvline(p["predicted_sigma_rms"], color="tab:orange", ls="--",
                       label=f"predicted σ RMS {p['predicted_sigma_rms']:.2f} m")
        if pad_radius:
            ax.axvline(pad_radius, color="k", lw=1, label=f"pad radius {pad_radius:g} m")
        ax.set_title(label, fontsize=9)
        ax.set_xlabel("horizontal distance at contact (m)")
        ax.set_ylabel("runs")
        ax.legend(fontsize=7)
    for ax in list(axes.flat)[n:]:
        ax.set_visible(False)
    fig.suptitle(f"{summary['scenario']}: miss at contact against the guidance's predicted σ", fontsize=10)
    return _save(fig, path)


def fig_miss_vs_sigma(summary: dict, records: list[dict], pad_radius: float | None, path: Path) -> Path:
    from matplotlib.lines import Line2D

    fig, ax = plt.subplots(figsize=(8.4, 4.8))
    labels = _labels(summary)
    top_s = top_m = 0.0
    handles = []
    for p, label, color in zip(summary["points"], labels, plt.rcParams["axes.prop_cycle"].by_key()["color"] * 9):
        contact = [r for r in _contact(records, p["point"]) if r["predicted_miss_sigma"] is not None]
        if not contact:
            continue
        s = np.array([r["predicted_miss_sigma"] for r in contact])
        m = np.array([r["miss_distance"] for r in contact])
        landed = np.array([r["outcome"] == "landed" for r in contact])
        top_s, top_m = max(top_s, s.max()), max(top_m, m.max())
        ax.scatter(s[landed], m[landed], s=14, color=color, alpha=0.7)
        ax.scatter(s[~landed], m[~landed], s=30, color=color, marker="x")
        handles.append(Line2D([], [], color=color, marker="s", ls="", label=label))
    x = np.array([0.0, 1.1 * max(top_s, 1e-3)])
    handles.append(ax.plot(x, x, "k-", lw=0.8, label="miss = σ")[0])
    handles.append(ax.plot(x, 2 * x, "k--", lw=0.8, label="miss = 2σ")[0])
    if pad_radius:
        handles.append(ax.axhline(pad_radius, color="grey", lw=0.8, ls=":", label=f"pad radius {pad_radius:g} m"))
    handles += [Line2D([], [], color="k", marker="o", ls="", ms=4, label="landed"),
                Line2D([], [], color="k", marker="x", ls="", label="missed")]
    ax.set_xlim(0, x[1])
    ax.set_ylim(0, 1.08 * max(top_m, top_s, 1e-3))
    ax.set_xlabel("predicted miss σ at touchdown (m)")
    ax.set_ylabel("miss distance at contact (m)")
    ax.set_title(f"{summary['scenario']}: miss against predicted σ, seed by seed", fontsize=10)
    ax.legend(handles=handles, fontsize=7, loc="upper left", bbox_to_anchor=(1.02, 1.0), borderaxespad=0)
    return _save(fig, path)


def fig_touchdown(summary: dict, records: list[dict], path: Path) -> Path:
    fig, ax = plt.subplots(figsize=(6.2, 4.0))
    after_all = [r["touchdown_time"] - r["t_battery_low"] for r in records
                 if r["touchdown_time"] is not None and r["t_battery_low"] is not None]
    if not after_all:
        after_all = [0.0]
    bins = np.linspace(min(after_all) - 0.5, max(after_all) + 0.5, 30)
    for p, label in zip(summary["points"], _labels(summary)):
        after = [r["touchdown_time"] - r["t_battery_low"] for r in _contact(records, p["point"])
                 if r["t_battery_low"] is not None]
        td = p["touchdown_after_tw"]
        med = f", median {td['median']:.1f} s" if td["median"] is not None else ""
        ax.hist(after, bins=bins, histtype="step", lw=1.6, label=f"{label}{med}")
    ax.set_xlabel("touchdown after the battery-low event (s)")
    ax.set_ylabel("runs")
    ax.set_title(f"{summary['scenario']}: touchdown times", fontsize=10)
    ax.legend(fontsize=7)
    return _save(fig, path)


def _numeric(values: list) -> bool:
    return all(isinstance(v, (int, float)) and not isinstance(v, bool) for v in values)


def sweep_series(summary: dict) -> list[dict]:
    """The landed fraction against the first swept key: one series per value of the other keys, each
    {label, x (values, or category indices), y, lo, hi, categories}, sorted along x."""
    keys = summary["keys"]
    x_key = keys[0]
    points = summary["points"]
    xs_all = [p["set"][x_key] for p in points]
    numeric = _numeric(xs_all)
    cats = list(dict.fromkeys(str(v) for v in xs_all))
    groups: dict = {}
    for p in points:
        groups.setdefault(tuple((k, _hashable(p["set"][k])) for k in keys[1:]), []).append(p)
    out = []
    for g, ps in groups.items():
        x = np.array([p["set"][x_key] if numeric else cats.index(str(p["set"][x_key])) for p in ps], float)
        order = np.argsort(x, kind="stable")
        out.append({"label": ", ".join(f"{k}={v}" for k, v in g) or f"{ps[0]['runs']} runs per point",
                    "x": x[order], "y": np.array([p["landed_fraction"] for p in ps])[order],
                    "lo": np.array([p["landed_interval"][0] for p in ps])[order],
                    "hi": np.array([p["landed_interval"][1] for p in ps])[order],
                    "categories": None if numeric else cats})
    return out


def fig_sweep(summary: dict, path: Path) -> Path:
    x_key = summary["keys"][0]
    series = sweep_series(summary)
    xs = np.concatenate([s["x"] for s in series])
    span = float(xs.max() - xs.min()) or 1.0
    fig, ax = plt.subplots(figsize=(6.2, 4.2))
    for j, s in enumerate(series):
        # Lines of a second key side by side, not on top of each other: a small offset along x.
        dodge = (j - (len(series) - 1) / 2) * 0.012 * span
        ax.errorbar(s["x"] + dodge, s["y"], yerr=[s["y"] - s["lo"], s["hi"] - s["y"]], marker="o", capsize=4,
                    label=s["label"])
    if series[0]["categories"] is not None:
        ax.set_xticks(range(len(series[0]["categories"])), series[0]["categories"])
    ax.set_ylim(min(0.0, ax.get_ylim()[0]), 1.02)
    ax.set_xlabel(x_key)
    ax.set_ylabel("landed fraction (Wilson 95 % interval)")
    ax.set_title(f"{summary['scenario']}: landed fraction against {x_key}", fontsize=10)
    ax.grid(alpha=0.3)
    ax.legend(fontsize=8)
    return _save(fig, path)


def _hashable(v):
    return tuple(v) if isinstance(v, list) else v


def pad_radius(directory: Path) -> float | None:
    """The pad radius of the campaign's scenario copy, or None if unreadable."""
    import yaml

    try:
        raw = yaml.safe_load((directory / "scenario.yaml").read_text())
        return float(raw["aircraft"]["pad_radius"])
    except (OSError, KeyError, TypeError, ValueError, yaml.YAMLError):
        return None


def plot_campaign(directory: str | Path, out: str | Path | None = None) -> list[Path]:
    directory = Path(directory)
    summary, records = load(directory)
    out = Path(out) if out else directory / "plots"
    out.mkdir(parents=True, exist_ok=True)
    pad = pad_radius(directory)
    paths = [fig_miss(summary, records, pad, out / "miss.png"),
             fig_miss_vs_sigma(summary, records, pad, out / "miss_vs_sigma.png"),
             fig_touchdown(summary, records, out / "touchdown.png")]
    if summary["keys"]:
        paths.append(fig_sweep(summary, out / "sweep.png"))
    return paths
