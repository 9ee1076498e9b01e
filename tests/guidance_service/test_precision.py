"""The precision landing's geometry, its search sweep, and a landing flown on the camera."""

import math

import numpy as np
import pytest

from guidance_service import precision
from harness import closedloop
from roost import loiter, scenario
from roost.scenario import TargetSensor


def test_standoff_height_puts_the_3_sigma_region_inside_the_usable_cone():
    g = precision.Geometry.from_spec(TargetSensor())
    assert g.half_angle == pytest.approx(precision.CONE_SHARE * math.radians(30.0))
    for sigma in (0.5, 1.5, 2.5):
        h = g.standoff_height(sigma)
        assert g.footprint(h) >= 3.0 * sigma - 1e-9
        assert h == pytest.approx(max(3.0 * sigma / math.tan(g.half_angle), precision.MIN_HEIGHT))
    # beyond what the cone can hold at its usable range: the widest footprint, no higher
    assert g.standoff_height(50.0) == pytest.approx(g.best_height)
    assert math.hypot(g.best_height, g.footprint(g.best_height)) == pytest.approx(g.max_range)


def test_search_sweeps_along_the_track_continuously_and_within_its_reach():
    path = loiter.path("circle", [500.0, 0.0, 100.0, 1.5707963, 33.0, 500.0])
    s = precision.SearchPath(path, 160.0, width=17.0, reach=60.0)
    ts = np.arange(160.0, 260.0, 0.02)
    theta = np.array([s.offset(t)[0] for t in ts])
    assert np.max(np.abs(np.diff(theta))) <= s.rate * 0.02 + 1e-12     # no jumps
    assert np.max(np.abs(theta)) * 33.0 == pytest.approx(60.0, abs=0.5)  # reaches ±reach along the track
    assert theta.max() > 0 and theta.min() < 0                           # ahead and behind
    # the reference's velocity is its position's derivative (the pad's at t + θ, times 1 + θ̇)
    t, h = 171.3, 1e-4
    p1, p0 = s.state_at(t + h)[0], s.state_at(t - h)[0]
    assert np.allclose((p1 - p0) / (2 * h), s.state_at(t)[1], atol=1e-3)


def test_scenario2_with_the_camera_lands_on_the_tracked_pad():
    scn = scenario.load("scenarios/scenario2_camera.yaml")
    r = closedloop.run(scn, 2)
    p = r.core.precision
    assert r.verdict.outcome == "landed"
    assert p.state == "tracking" and p.tracks == 1 and p.rejected <= 2
    assert r.verdict.miss_distance < 0.3          # the history-only prediction's σ there is 1.7 m
    names = [e.name for e in r.core.events]
    assert "target_acquired" in names and "precision_fallback" not in names
    assert r.summary()["precision"]["false_fused"] == 0
