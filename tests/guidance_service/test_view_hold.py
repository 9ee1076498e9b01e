"""The descent close in, kept inside the camera's view (guidance_service.view_hold): its geometry by
numbers, its hysteresis and its bound, and the lander flying the sink it asks."""

import math

import numpy as np
import pytest

from guidance_service import guidance, landing, view_hold
from guidance_service.core import GuidanceConfig, GuidanceCore
from guidance_service.view_hold import CLIMB, HOLD, SINK
from harness import closedloop
from roost import circle, loiter, scenario
from roost.pointmass import PointMass
from tests.support import SCENARIOS


def test_the_view_is_the_cone_about_the_axis_at_the_height():
    assert view_hold.view_radius(0.6, 60.0) == pytest.approx(0.6 / math.sqrt(3.0), rel=1e-12)   # 0.346 m
    assert view_hold.view_radius(0.6, 90.0) == pytest.approx(0.6, rel=1e-12)
    assert view_hold.view_radius(0.6, 120.0) == pytest.approx(0.6 * math.sqrt(3.0), rel=1e-12)
    assert view_hold.view_radius(-0.1, 60.0) == 0.0
    # |ŝ_h| + K σ against R(h): 0.2 m off with σ 0.03 m at 0.6 m is 0.26 / 0.346 of the way to the edge
    assert view_hold.view_share(0.2, 0.03, 0.6, 60.0) == pytest.approx(
        (0.2 + view_hold.K_SIGMA * 0.03) / (0.6 * math.tan(math.radians(30.0))), rel=1e-12)
    assert view_hold.view_share(0.0, 0.0, 0.0, 60.0) == math.inf


def test_the_rule_holds_climbs_and_sinks_again_with_hysteresis():
    """At 0.6 m with a 60° camera (R = 0.346 m) and σ = 0.02 m: the modes for a sequence of offsets,
    each share |ŝ| + 2σ over R worked out by hand."""
    rule = view_hold.ViewHold(60.0)
    R, sigma = 0.6 * math.tan(math.radians(30.0)), 0.02
    steps = [(0.05, SINK),    # 0.26 of R
             (0.20, SINK),    # 0.69: below HOLD_SHARE
             (0.21, HOLD),    # 0.72
             (0.15, HOLD),    # 0.55: above RESUME_SHARE, the hold stays
             (0.12, SINK),    # 0.46
             (0.30, CLIMB),   # 0.98
             (0.22, CLIMB),   # 0.75: a climb goes on until below HOLD_SHARE
             (0.18, HOLD),    # 0.64
             (0.10, SINK)]    # 0.40
    for k, (offset, mode) in enumerate(steps):
        share = (offset + view_hold.K_SIGMA * sigma) / R
        assert rule.step(k * 0.02, offset, sigma, 0.6) == mode, (offset, share)
    assert [view_hold.ViewHold(60.0, mode=m).sink for m in (SINK, HOLD, CLIMB)] == [None, 0.0, -view_hold.CLIMB_RATE]


def test_a_hold_ends_after_its_budget_for_the_landing():
    rule = view_hold.ViewHold(60.0)
    dt, modes = 0.02, []
    for k in range(300):   # the pad at the edge of the view for 6 s
        modes.append(rule.step(k * dt, 0.4, 0.02, 0.6))
    n_climb = modes.index(SINK)
    assert set(modes[:n_climb]) == {CLIMB} and set(modes[n_climb:]) == {SINK}
    assert n_climb * dt == pytest.approx(view_hold.HOLD_BUDGET, abs=dt)
    rule.pause()             # a loss, and a new descent on the pad found again: no new budget
    assert rule.step(10.0, 0.4, 0.02, 0.6) == SINK
    rule.reset()             # a new landing
    assert rule.step(20.0, 0.4, 0.02, 0.6) == CLIMB


@pytest.mark.parametrize("view_sink, rate", [(0.0, 0.0), (-view_hold.CLIMB_RATE, view_hold.CLIMB_RATE)])
def test_the_lander_holds_or_climbs_as_the_view_asks_and_then_sinks_again(view_sink, rate):
    """Noise-free point mass (the stiff loop) in the descent 2 m above scenario 1's pad: 3 s of the
    view's sink, then the descent's own. Once the loop has taken up each step of the reference's sink
    (within 2 s), the height above the pad changes at the hold's (or the climb's) rate, then at the
    descent rate."""
    s = scenario.load(SCENARIOS / "scenario1.yaml")
    model = PointMass(s.drone.drag, 0.0)
    cfg = landing.LandingConfig(pad_offset=s.aircraft.pad_offset, drag=s.drone.drag, accel_limit=s.drone.accel_limit)
    L = landing.Lander(cfg, guidance.lqr_gain(model, position_weight=16.0), s.drone.position)
    path, t, dt = loiter.path("circle", s.aircraft.q), 150.0, 0.02
    L.path, L.phase, L.t_descent, L.h_descent = path, landing.DESCENT, t, 2.0
    x, _ = L.hover_reference(path, t, 2.0, sink=cfg.descent_rate)
    x = np.asarray(x, float)

    def fly(seconds):
        nonlocal x, t
        t_end = t + seconds
        while t < t_end - 1e-9:
            x = model.step(x, L.command(t, x), dt)
            t += dt
        return x[2] - circle.state_at(s.aircraft.q, t)[0][2] - cfg.pad_offset

    L.view_sink = view_sink
    h0 = fly(2.0)
    assert fly(1.0) - h0 == pytest.approx(rate, abs=0.02)
    L.view_sink = None
    h1 = fly(2.0)
    assert h1 - fly(1.0) == pytest.approx(cfg.descent_rate, abs=0.02)


@pytest.mark.parametrize("name, applies", [
    ("jsbsim_light_camera", True), ("jsbsim_turbulent_camera", True),
    ("scenario1_camera", False), ("scenario2_camera", False), ("scenario3_camera", False),
    ("octocopter_windy_camera", False), ("jsbsim_turbulent_beacon", False)])
def test_the_hold_flies_only_where_it_was_flown(name, applies):
    """The nested fiducial's camera on the point mass: on. A single tag (the calm scenarios, the
    octocopter) or the beacon: off, so that their flights are the ones without it, bit for bit."""
    cfg = GuidanceConfig.from_scenario(scenario.load(f"scenarios/{name}.yaml"))
    assert cfg.view_hold is applies
    assert (GuidanceCore(cfg).view_hold is not None) is applies


def test_in_light_turbulence_the_hold_keeps_the_pad_in_view_and_lands_a_contact_that_was_too_fast(monkeypatch):
    """Seed 19 of light turbulence: without the hold (no budget) the pad left the view at 0.63 m and
    the contact was too fast (1.21 m/s); with it, the descent held and climbed while the pad neared the
    edge, and landed."""
    scn = scenario.load("scenarios/jsbsim_light_camera.yaml")
    held = closedloop.run(scn, 19)
    assert held.verdict.outcome == "landed" and held.core.view_hold.spent > 0.0
    monkeypatch.setattr(view_hold, "HOLD_BUDGET", 0.0)
    plain = closedloop.run(scn, 19)
    assert plain.verdict.reason == "too fast" and plain.core.view_hold.spent == 0.0


def test_below_its_floor_the_rule_lets_the_descent_go_on_and_spends_nothing():
    rule = view_hold.ViewHold(60.0, floor=0.45)
    assert rule.step(0.0, 0.2, 0.02, 0.44) == SINK       # share 0.95 of R(0.44) = 0.25 m, but below the floor
    assert rule.step(1.0, 0.2, 0.02, 0.44) == SINK and rule.spent == 0.0
    assert rule.step(1.02, 0.2, 0.02, 0.46) == CLIMB      # 0.90 of R(0.46) = 0.27 m, above it
