"""Lossy, duplicating, reordering links: the mission still lands, and the history keeps each sample once.

In-process (harness.faultloop: the processes' protocol on a virtual wall clock through the relay's
FaultQueue) for a few seeds, and one real `roost up --link-faults` run through the UDP relays. The
20-seed figure is printed by studies/link_faults.py."""

from __future__ import annotations

import pytest

from harness import closedloop, faultloop
from roost import scenario
from harness.relay import FaultSpec
from tests.support import SCENARIOS
from tests.sitl_support import SITL_SCENARIOS, RoostUp

DONE_WHEN = FaultSpec.parse("loss=0.2,dup=0.05,reorder=0.1,delay=0.01,jitter=0.005")


def test_without_faults_the_protocol_flies_exactly_the_closed_loop():
    scn = scenario.load(SITL_SCENARIOS / "sitl_short.yaml")
    ref = closedloop.run(scn)
    r = faultloop.run(scn, FaultSpec())
    assert r.verdict.outcome == ref.verdict.outcome
    assert r.verdict.t == ref.verdict.t and r.verdict.miss_distance == ref.verdict.miss_distance
    assert r.ticks_without_setpoint == 0 and r.wall_waited == 0.0


def _check_landed_with_history_once(r, scn):
    assert r.verdict.outcome == "landed", (r.seed, r.verdict)
    delivered = r.samples_delivered
    # copies arrived and were dropped; every distinct sample that arrived is in the history once
    assert len(r.core.samples) == len({round(t * 1000) for t in delivered}) <= scn.history.samples
    assert r.links["aircraft"]["lost"] > 0 and r.links["drone_to_guidance"]["duplicated"] > 0


@pytest.mark.parametrize("seed", [3, 4])
def test_scenario3_lands_through_20_percent_loss_duplication_and_reordering(seed):
    scn = scenario.load(SCENARIOS / "scenario3.yaml")
    r = faultloop.run(scn, DONE_WHEN, seed)
    _check_landed_with_history_once(r, scn)
    assert r.links["guidance_to_drone"]["lost"] > 0.15 * r.links["guidance_to_drone"]["in"]
    # a lost answer costs marker retries, not the command timeout: no tick went unanswered
    assert r.ticks_without_setpoint == 0


@pytest.mark.timeout(150)
def test_roost_up_through_real_faulty_relays_lands(tmp_path):
    """Start the short scenario with seeded relays losing 20 %, duplicating and reordering on the
    aircraft and drone links; expect LANDED, the relays' counters showing the faults, the signed link
    refusing the duplicated frames as replays, and the journal holding each sample once."""
    import json

    spec = "loss=0.2,dup=0.05,reorder=0.1"
    with RoostUp(tmp_path, SITL_SCENARIOS / "sitl_short.yaml", "--link-faults", spec) as up:
        rc, out, err = up.wait(timeout=140)
        s = up.summary
    assert rc == 0 and s["outcome"] == "landed", (out, err)
    lf = s["link_faults"]
    assert lf["spec"].startswith(spec)
    for link in ("aircraft", "guidance"):
        fwd = lf[link]["forward"]
        assert fwd["lost"] > 0.1 * fwd["in"] and fwd["duplicated"] > 0 and fwd["reordered"] > 0
    assert s["links"]["drone"]["guidance"]["rejected"].get("replayed", 0) > 0
    times = [json.loads(line)["ms"] for line in (up.run_dir / "guidance.journal.jsonl").read_text().splitlines()
             if '"k":"sample"' in line]
    n = scenario.load(SITL_SCENARIOS / "sitl_short.yaml").history.samples
    assert len(times) == len(set(times)) and 0.6 * n <= len(times) < n


@pytest.mark.parametrize("spec, needle", [("loss=2", "loss: must be a probability in [0, 1], got 2"),
                                          ("lag=1", "'lag=1': expected NAME=VALUE")])
def test_a_bad_link_faults_spec_is_one_line_and_exit_2(spec, needle, tmp_path):
    import subprocess

    from tests.support import roost_cmd
    p = subprocess.run(roost_cmd() + ["up", str(SITL_SCENARIOS / "sitl_short.yaml"), "--link-faults", spec,
                                      "--run-dir", str(tmp_path / "r")], capture_output=True, text=True, timeout=60)
    assert p.returncode == 2 and needle in p.stderr and p.stderr.count("\n") == 1, p.stderr
