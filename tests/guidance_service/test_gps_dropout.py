"""GPS dropout (scenario drone.gps.dropouts): the filter predicts through it and its covariance grows;
the landing does not go down on a prediction it cannot trust (guidance_service.core's σ rule)."""

from __future__ import annotations

import math
from dataclasses import replace

import numpy as np
import pytest

from guidance_service import core as core_module
from harness import closedloop
from roost import scenario
from tests.support import SCENARIOS


def _with_dropout(window):
    scn = scenario.load(SCENARIOS / "scenario3.yaml")
    return replace(scn, drone=replace(scn.drone, gps=replace(scn.drone.gps, dropouts=(window,))))


def test_filter_predicts_through_a_dropout_its_sigma_grows_and_the_descent_waits():
    """Scenario 3, seed 6, no fix on [145, 185) s: the rendezvous runs into the dropout; expect σ to
    grow monotonically through it, the descent to be held (nav_wait) above the pad while σ is over
    sigma_max, no contact before fixes return, then LANDED."""
    window = (145.0, 185.0)
    r = closedloop.run(_with_dropout(window), 6, record=True)
    tr = r.trace.arrays()
    t, sigma = tr["t"], tr["pos_sigma"]
    inside = (t >= window[0]) & (t < window[1])
    assert np.all(np.diff(sigma[inside]) > 0)                       # pure prediction: P only grows
    assert sigma[inside][-1] > 5 * sigma[np.searchsorted(t, window[0]) - 1]
    after = t >= window[1] + 2.0
    assert sigma[after][0] < 0.5 * r.core.cfg.sigma_max             # fixes back: the filter converges again
    events = {e.name: e.t for e in r.core.events}
    assert window[0] < events["nav_wait"] < window[1] <= events["nav_resume"]
    waiting = (t >= events["nav_wait"]) & (t < events["nav_resume"])
    height = tr["x"][:, 2] - tr["pad"][:, 2]                        # true height above the true pad
    assert height[waiting].min() > 1.0
    assert r.verdict.outcome == "landed" and r.verdict.t > window[1]


@pytest.mark.parametrize("seed, window", [(6, (145.0, 185.0)), (8, (150.0, 175.0))])
def test_without_the_rule_these_dropouts_cost_the_landing(seed, window, monkeypatch):
    """The same seeds flown blind on the prediction (rule off) touch down too fast; with it they land."""
    scn = _with_dropout(window)
    with_rule = closedloop.run(scn, seed)
    original = core_module.GuidanceConfig.from_scenario
    monkeypatch.setattr(core_module.GuidanceConfig, "from_scenario", classmethod(
        lambda cls, s: replace(original(s), sigma_max=math.inf, wait_margin=0.0)))
    blind = closedloop.run(scn, seed)
    assert with_rule.verdict.outcome == "landed", with_rule.verdict
    assert blind.verdict.outcome == "missed" and blind.verdict.t < window[1], blind.verdict


def test_a_nominal_run_never_waits():
    r = closedloop.run(scenario.load(SCENARIOS / "scenario3.yaml"))
    assert "nav_wait" not in {e.name for e in r.core.events} and r.verdict.outcome == "landed"
