"""One factor at a time: the design shares the scenario's own point, the runs are the campaign's runs,
seed-major and resumable, and the table is the campaign statistics of each point (no JSBSim flight)."""

from __future__ import annotations

import json
import subprocess
import sys

import numpy as np
import pytest

from harness import ablation, campaign, proportion
from roost import scenario
from roost.errors import InputError
from tests.sitl_support import SITL_SCENARIOS
from tests.support import ROOT, SCENARIOS

CAMERA = SCENARIOS / "jsbsim_turbulent_camera.yaml"
SHORT = SITL_SCENARIOS / "sitl_short_camera.yaml"     # point mass, about 55 s of sim per run
S = "drone.target_sensor."
FACTORS = [ablation.Factor(S + "max_range", (15, 30, 60), "m"), ablation.Factor(S + "fov", (30, 60), "°"),
           ablation.Factor(S + "noise_scale", (1, 3), "×"), ablation.Factor(S + "outlier_rate", (0, 1), "/s")]


def _cases(source=CAMERA, runs=3, factors=FACTORS):
    return ablation.design(str(source), scenario.read_raw(source), runs, factors)


def test_the_scenarios_own_value_is_flown_once_and_every_other_key_kept():
    cases = _cases()
    assert [c.name for c in cases] == ["baseline", "max_range", "fov", "noise_scale", "outlier_rate"]
    base = cases[0].plan.points[0].scenario
    flown = {(c.plan.axes[0].key, p.values[c.plan.axes[0].key]) for c in cases[1:] for p in c.plan.points}
    assert flown == {(S + "max_range", 15), (S + "max_range", 60), (S + "fov", 30), (S + "noise_scale", 3),
                     (S + "outlier_rate", 1)}
    for c in cases[1:]:
        key = c.plan.axes[0].key
        for p in c.plan.points:
            assert ablation.value_of(p.scenario, key) == p.values[key] != ablation.value_of(base, key)
            others = {f.key for f in FACTORS} - {key}
            assert all(ablation.value_of(p.scenario, k) == ablation.value_of(base, k) for k in others)
            assert p.scenario.aircraft == base.aircraft and p.scenario.seed == base.seed


def test_a_key_the_scenario_lacks_or_a_bad_value_is_one_line():
    with pytest.raises(InputError, match="not a key of scenario scenario2"):
        _cases(SCENARIOS / "scenario2.yaml", factors=[ablation.Factor(S + "fov", (30, 60))])
    with pytest.raises(scenario.ScenarioError, match=r"fov=200: drone.target_sensor.fov: must be in \(0, 180\)"):
        _cases(factors=[ablation.Factor(S + "fov", (60, 200))])


def _records(plan: campaign.Plan, rng) -> list[dict]:
    """Records of the shape run_seed returns, outcomes and numbers drawn at random."""
    out = []
    for point, seed in plan.items():
        outcome = str(rng.choice(["landed", "missed", "timeout"], p=[0.6, 0.3, 0.1]))
        contact = outcome != "timeout"
        reason = {"landed": None, "missed": str(rng.choice(["too fast", "off the pad"])),
                  "timeout": "no verdict by sim.duration"}[outcome]
        out.append({"point": point, "seed": seed, "outcome": outcome, "reason": reason,
                    "miss_distance": float(rng.rayleigh(0.5)) if contact else None,
                    "predicted_miss_sigma": float(rng.uniform(0.3, 0.8)) if contact else None,
                    "touchdown_time": 170.0 + float(rng.uniform(0, 50)) if contact else None,
                    "touchdown_relative_speed": float(rng.uniform(0.2, 1.5)) if contact else None,
                    "precision": {"state": "tracking", "searched": bool(rng.random() < 0.5), "prior_rejected": False,
                                  "false_fused": int(rng.integers(0, 3))}})
    return out


def _table_rows(text: str) -> list[list[str]]:
    return [[c.strip() for c in line.strip("|").split("|")] for line in text.splitlines()
            if line.startswith("| `")]


def test_the_table_is_each_points_campaign_statistics_in_the_factors_order():
    cases = _cases(runs=7)
    rng = np.random.default_rng(5)
    summaries = {c.name: campaign.summarize(c.plan, _records(c.plan, rng)) for c in cases}
    text = ablation.table(cases, summaries, FACTORS, "abc123")
    caption = text.splitlines()[0]
    assert "seeds 1–7 at every point (of 7 planned)" in caption and "revision abc123" in caption
    rows = _table_rows(text)
    assert [(r[0], r[1]) for r in rows] == [
        (f"`{S}max_range`", "15 m"), (f"`{S}max_range`", "**30 m**"), (f"`{S}max_range`", "60 m"),
        (f"`{S}fov`", "30°"), (f"`{S}fov`", "**60°**"), (f"`{S}noise_scale`", "**×1**"),
        (f"`{S}noise_scale`", "×3"), (f"`{S}outlier_rate`", "**0/s**"), (f"`{S}outlier_rate`", "1/s")]
    # the scenario's own point: one campaign, the same cells in every factor's row
    own = [r[2:] for r in rows if r[1].startswith("**")]
    assert all(cells == own[0] for cells in own)
    for (_, _, is_own, stats), row in zip(ablation.rows(cases, summaries, FACTORS), rows):
        assert row[1].startswith("**") == is_own
        k, n = stats["outcomes"]["landed"], stats["runs"]
        lo, hi = proportion.wilson(k, n)
        assert row[2] == f"{k}/{n} = {k / n:.2f} [{lo:.2f}, {hi:.2f}]"
        assert row[3] == f"{stats['miss_rms']:.2f} / {stats['predicted_sigma_rms']:.2f} m ({stats['miss_ratio']:.2f})"
        assert row[4] == (", ".join(f"{r} {c}" for r, c in stats["miss_reasons"].items()) or "—")
        prec = stats["precision"]
        assert row[6] == f"{prec['searched']}; {prec['false_fused']} ({prec['off_pad_with_false_fused']})"


def test_runs_are_the_campaigns_seed_major_and_a_resume_adds_nothing(tmp_path):
    cases = _cases(SHORT, runs=2, factors=[ablation.Factor(S + "latency", (0, 0.05), "s")])
    ablation.prepare(cases, tmp_path, "rev-a")
    order = ablation.pending(cases, tmp_path)
    assert order == [(0, 0, 1), (1, 0, 1), (0, 0, 2), (1, 0, 2)]     # every point's first seed first
    first = cases[1].plan
    # a partial ablation: the first seed of every point only
    with open(tmp_path / cases[1].name / campaign.RESULTS, "w") as f:
        f.write(json.dumps({"point": 0, **campaign.run_seed(first.points[0].scenario, 1)}) + "\n")
    assert ablation.pending(cases, tmp_path) == [it for it in order if it != (1, 0, 1)]
    # a seed counts in a partial table only once it is in at every point
    assert {p["runs"] for s in ablation.partial_summaries(cases, tmp_path).values() for p in s["points"]} == {0}
    summaries = ablation.execute(cases, tmp_path, show_progress=False)
    for c in cases:
        plan = campaign.load_plan(tmp_path / c.name)            # an ordinary campaign directory
        assert sorted(campaign.completed(tmp_path / c.name, plan)) == sorted(plan.items())
    # the latency 0 point's record is the campaign's own run of that scenario and seed
    plan = campaign.load_plan(tmp_path / cases[1].name)
    assert ablation.value_of(plan.points[0].scenario, S + "latency") == 0
    rec = campaign.completed(tmp_path / cases[1].name, plan)[0, 2]
    again = campaign.run_seed(plan.points[0].scenario, 2)
    assert {k: v for k, v in rec.items() if k not in campaign.TIMING_FIELDS and k != "point"} == \
           {k: v for k, v in again.items() if k not in campaign.TIMING_FIELDS}
    assert ablation.pending(cases, tmp_path) == []
    assert ablation.partial_summaries(cases, tmp_path) == {
        n: {k: v for k, v in s.items() if k != "timing"} for n, s in summaries.items()}
    assert ablation.recorded(tmp_path)["revision"] == "rev-a"
    with pytest.raises(InputError, match="holds an ablation of another revision") as exc:
        ablation.prepare(cases, tmp_path, "rev-b")
    assert "\n" not in str(exc.value)


def test_the_study_refuses_bad_input_in_one_line(tmp_path):
    study = [sys.executable, str(ROOT / "studies" / "precision_ablation.py")]
    for args, message in ((["--runs", "0"], "--runs: must be >= 1, got 0"),
                          (["--table", "--out", str(tmp_path / "none")], "holds no ablation")):
        res = subprocess.run(study + args, capture_output=True, text=True, timeout=120, cwd=ROOT)
        assert res.returncode == 2 and message in res.stderr and res.stderr.count("\n") == 1
