"""One factor at a time around a scenario: a campaign per factor, run together, and their table.

An ablation asks what each setting of a scenario is worth on its own: every factor is varied over its
values while every other key keeps the scenario file's value. The scenario's own point (the
baseline) is flown once and stands in every factor's row for the value it already has, so a design
of F factors with V values each costs 1 + Σ(V − 1) points, not F·V.

Each case (the baseline, then one per factor with that factor's other values as a ``--set`` axis)
is an ordinary campaign directory under the ablation's (``roost campaign --resume DIR`` reads any
of them): ``baseline/``, and ``<last part of the key>/``. The runs of all cases go through one
engine map, seed-major (seed k of every case before seed k + 1 of any), so an ablation stopped
early has the same seeds at every point; ``ablation.json`` records the design and the revision it
was measured on, and a resume on another revision or design is refused.
"""

from __future__ import annotations

import json
from contextlib import ExitStack
from dataclasses import dataclass
from functools import partial
from pathlib import Path
from typing import Any

from harness import campaign, engine
from harness.progress import Progress
from roost import jsonlog, scenario
from roost.errors import InputError

DESIGN = "ablation.json"
BASELINE = "baseline"


@dataclass(frozen=True)
class Factor:
    key: str                       # dotted scenario key, as --set takes it
    values: tuple[Any, ...]        # in the order the table shows them
    unit: str = ""                 # printed after each value


@dataclass(frozen=True)
class Case:
    name: str                      # its directory under the ablation's
    plan: campaign.Plan


def value_of(scn: scenario.Scenario, key: str) -> Any:
    """The value the parsed scenario has at a dotted key (``drone.target_sensor.max_range``)."""
    node: Any = scn
    for part in key.split("."):
        if node is None or not hasattr(node, part):
            raise InputError(f"{key}: not a key of scenario {scn.name} (is its section there?)")
        node = getattr(node, part)
    return node


def design(source: str, raw: Any, runs: int, factors: list[Factor]) -> list[Case]:
    """The baseline and one case per factor with its values other than the scenario's own."""
    base = campaign.Plan.build(source, raw, runs, [])
    cases = [Case(BASELINE, base)]
    names = [f.key.rsplit(".", 1)[-1] for f in factors]
    if len(set(names)) != len(names) or BASELINE in names:
        raise InputError(f"factors {', '.join(f.key for f in factors)}: their last parts must differ "
                         f"and not be {BASELINE!r} (they name the case directories)")
    for f, name in zip(factors, names):
        own = value_of(base.points[0].scenario, f.key)
        other = [v for v in f.values if v != own]
        if other:
            text = f"{f.key}=" + ",".join(json.dumps(v) for v in other)
            cases.append(Case(name, campaign.Plan.build(source, raw, runs, [text])))
    return cases


def _record(doc: dict) -> dict:
    return {k: doc[k] for k in ("scenario", "runs", "revision", "cases")}


def prepare(cases: list[Case], out: Path, revision: str) -> None:
    """Create the ablation directory and its cases, or check that it holds this very design."""
    doc = {"scenario": cases[0].plan.source, "runs": cases[0].plan.runs, "revision": revision,
           "cases": {c.name: c.plan.options()["set"] for c in cases}}
    path = out / DESIGN
    if path.exists():
        old = json.loads(path.read_text())
        if _record(old) != doc:
            diff = [k for k in doc if old.get(k) != doc[k]]
            raise InputError(f"{out}: holds an ablation of another {' and '.join(diff)} "
                             f"({', '.join(f'{k} {old.get(k)!r}' for k in diff)}); give a new --out")
    else:
        out.mkdir(parents=True, exist_ok=True)
        path.write_text(json.dumps(doc, indent=2) + "\n")
    for c in cases:
        if not (out / c.name / campaign.OPTIONS).exists():
            campaign.create(c.plan, out / c.name)


def recorded(out: Path) -> dict:
    """The design an ablation directory records: scenario, runs, revision, cases."""
    try:
        doc = json.loads((out / DESIGN).read_text())
        return _record(doc)
    except (OSError, ValueError, KeyError, TypeError):
        raise InputError(f"{out}: holds no ablation (no readable {DESIGN})") from None


def _task(scenarios: tuple[tuple[scenario.Scenario, ...], ...], item: tuple[int, int, int]) -> tuple[int, dict]:
    case, point, seed = item
    return case, {"point": point, **campaign.run_seed(scenarios[case][point], seed)}


def pending(cases: list[Case], out: Path) -> list[tuple[int, int, int]]:
    """(case, point, seed) of every run not yet in its directory, seed-major: the k-th seed of every
    case's every point before the (k + 1)-th of any."""
    done = {c.name: campaign.completed(out / c.name, c.plan) for c in cases}
    todo = [(i, p, s) for i, c in enumerate(cases) for p, s in c.plan.items() if (p, s) not in done[c.name]]
    return sorted(todo, key=lambda it: (it[2] - cases[it[0]].plan.points[0].scenario.seed, it[0], it[1]))


def execute(cases: list[Case], out: Path, *, workers: int | None = 1, scheduler: str | None = None,
            show_progress: bool = True) -> dict[str, dict]:
    """Every (case, point, seed) not yet in its directory, seed-major; then each case's summary."""
    todo = pending(cases, out)
    total = sum(len(c.plan.items()) for c in cases)
    progress = Progress(total, done=total - len(todo), label="ablation") if show_progress else None
    task = partial(_task, tuple(tuple(p.scenario for p in c.plan.points) for c in cases))
    with ExitStack() as stack:
        logs = [stack.enter_context(jsonlog.Writer(out / c.name / campaign.RESULTS)) for c in cases]
        for _, (i, rec) in engine.imap_unordered(task, todo, scheduler=scheduler, workers=workers):
            logs[i].append(rec)
            if progress is not None:
                progress.update(landed=rec["outcome"] == "landed")
    if progress is not None:
        progress.close()
    # every run is in: campaign.execute runs none and writes the case's summary.json as a campaign's
    return {c.name: campaign.execute(c.plan, out / c.name, workers=1, show_progress=False) for c in cases}


# --------------------------------------------------------------------------------------------------
# The table
# --------------------------------------------------------------------------------------------------


def rows(cases: list[Case], summaries: dict[str, dict], factors: list[Factor]) -> list[tuple[Factor, Any, bool, dict]]:
    """(factor, value, is the scenario's own value, that point's statistics) in the factors' order."""
    base = cases[0].plan.points[0].scenario
    by_key: dict[tuple[str, str], dict] = {}
    for c in cases[1:]:
        key = c.plan.axes[0].key
        for p, stats in zip(c.plan.points, summaries[c.name]["points"]):
            by_key[key, json.dumps(p.values[key])] = stats
    out = []
    for f in factors:
        own = value_of(base, f.key)
        values = list(f.values) if own in f.values else [own, *f.values]
        for v in values:
            stats = summaries[BASELINE]["points"][0] if v == own else by_key[f.key, json.dumps(v)]
            out.append((f, v, v == own, stats))
    return out


def _value(f: Factor, v: Any, own: bool) -> str:
    """The value with its unit: "15 m", "30°", "1/s", and a scale's "×3"."""
    text = f"{v:g}" if isinstance(v, (int, float)) and not isinstance(v, bool) else str(v)
    if f.unit == "×":
        text = f"×{text}"
    else:
        text += f.unit if f.unit[:1] in ("°", "/") else f" {f.unit}".rstrip()
    return f"**{text}**" if own else text


def _cell(stats: dict) -> list[str]:
    n, k = stats["runs"], stats["outcomes"]["landed"]
    lo, hi = stats["landed_interval"]
    miss, pred, ratio = stats["miss_rms"], stats["predicted_sigma_rms"], stats["miss_ratio"]
    m = "—" if miss is None else (f"{miss:.2f} / {pred:.2f} m ({ratio:.2f})" if ratio is not None else f"{miss:.2f} m / —")
    reasons = ", ".join(f"{r or 'n/a'} {c}" for r, c in stats["miss_reasons"].items()) or "—"
    speed = "—" if stats["touchdown_speed_rms"] is None else f"{stats['touchdown_speed_rms']:.2f} m/s"
    prec = stats.get("precision")
    false = "—" if prec is None else f"{prec['searched']}; {prec['false_fused']} ({prec['off_pad_with_false_fused']})"
    return [f"{k}/{n} = {k / n:.2f} [{lo:.2f}, {hi:.2f}]" if n else "0/0", m, reasons, speed, false]


HEAD = ("factor", "value", "landed [Wilson 95 %]", "miss RMS / predicted (ratio)", "misses",
        "touchdown speed RMS", "searched; false fixes fused (off the pad with one)")


def table(cases: list[Case], summaries: dict[str, dict], factors: list[Factor], revision: str) -> str:
    """The ablation as a Markdown table, its caption first: scenario, seeds, runs, revision."""
    plan = cases[0].plan
    seed0 = plan.points[0].scenario.seed
    counts = sorted({s["runs"] for c in cases for s in summaries[c.name]["points"]})
    seeds = (f"seeds {seed0}–{seed0 + counts[0] - 1} at every point" if len(counts) == 1
             else f"{counts[0]}–{counts[-1]} seeds per point from seed {seed0}")
    caption = (f"`{plan.source}` ({plan.points[0].scenario.name}), one factor at a time around the scenario's "
               f"values (bold: the scenario's own, one campaign shared by every factor's row); {seeds} "
               f"(of {plan.runs} planned); revision {revision}.")
    lines = [caption, "", "| " + " | ".join(HEAD) + " |", "|" + "---|" * len(HEAD)]
    for f, v, own, stats in rows(cases, summaries, factors):
        lines.append("| " + " | ".join([f"`{f.key}`", _value(f, v, own), *_cell(stats)]) + " |")
    return "\n".join(lines) + "\n"


def partial_summaries(cases: list[Case], out: Path) -> dict[str, dict]:
    """Each case's summary from the seeds its directories hold at every point of every case so far
    (an ablation still running, or stopped): the first seeds in order, the same at every point."""
    done = [campaign.completed(out / c.name, c.plan) for c in cases]
    seed0 = cases[0].plan.points[0].scenario.seed
    n = 0
    while n < cases[0].plan.runs and all((p, seed0 + n) in d for c, d in zip(cases, done)
                                         for p in range(len(c.plan.points))):
        n += 1
    return {c.name: campaign.summarize(c.plan, [r for (_, s), r in d.items() if s < seed0 + n])
            for c, d in zip(cases, done)}
