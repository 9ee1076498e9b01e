"""The precision landing's geometry, its search sweep, and a landing flown on the camera."""

import dataclasses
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
    s = precision.SearchPath(path, 160.0, step=17.0, reach=100.0, ahead=9.0, behind=20.0)
    ts = np.arange(160.0, 400.0, 0.02)
    xi, rate, acc = np.array([s.along(t) for t in ts]).T
    assert np.max(np.abs(np.diff(xi))) <= 20.0 * 0.02 + 1e-9                # no jumps
    assert np.max(np.abs(np.diff(rate))) <= precision.SEARCH_ACCEL * 0.02 + 1e-9   # nor in the speed
    assert rate.max() == pytest.approx(9.0) and rate.min() == pytest.approx(-20.0)
    assert np.all(acc[rate > 1e-9] <= precision.SEARCH_ACCEL_AHEAD + 1e-12)  # speeding up ahead: gently
    assert xi.max() == pytest.approx(100.0, abs=1e-3) and xi.min() == pytest.approx(-100.0, abs=1e-3)
    turns = [float(s.along(seg[0])[0]) for seg in s._segments[:12] if seg[2] == 0.0]
    assert turns[:4] == pytest.approx([0.0, 17.0, -34.0, 51.0])              # at rest at each turning point
    # the reference's velocity and acceleration are its position's derivatives
    for t in (161.3, 171.3, 183.0, 200.0):
        h = 1e-4
        (p1, v1, _), (p0, v0, _), (_, v, a) = s.state_at(t + h), s.state_at(t - h), s.state_at(t)
        assert np.allclose((p1 - p0) / (2 * h), v, atol=1e-4)
        assert np.allclose((v1 - v0) / (2 * h), a, atol=1e-3)


def test_sweep_speeds_keep_the_feed_forward_within_its_share_of_the_authority():
    path = loiter.path("circle", [500.0, 0.0, 100.0, 1.5707963, 33.0, 500.0])
    push = 0.1 * np.array([6.0, 0.0, 0.0])
    ahead, behind = precision.sweep_speeds(path, 160.0, 8.0, 0.1, push)
    ts = 160.0 + np.arange(0.0, 61.0, 2.0)
    _, v, a = path.kinematics(ts)

    def peak(speed):
        k = 1.0 + speed / 33.0
        return float(np.max(np.linalg.norm(a * k * k + 0.1 * v * k - push, axis=1)))

    budget = precision.SEARCH_SHARE * 8.0
    assert peak(ahead) <= budget < peak(ahead + 0.01)                   # the fastest within the budget
    assert 5.0 < ahead < precision.SEARCH_SPEED and behind == precision.SEARCH_SPEED   # behind is cheap
    assert precision.sweep_speeds(path, 160.0, 30.0, 0.1, push) == (precision.SEARCH_SPEED,) * 2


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


def test_in_light_turbulence_the_nested_fiducial_and_the_stiff_loop_make_the_contacts_slow_enough(monkeypatch):
    """Closed loop, jsbsim_light_camera: seeds of 1-30 that touched down too fast with a single tag's
    0.5 m minimum range (blind below 0.75 m, the final metre on the softer loop) and landed with the
    nested fiducial's 0.15 m and the stiff loop to the pad. Measured: 1.06-1.13 m/s against
    0.43-0.72 m/s, every miss under 0.35 m. (Seed 23 was the fourth, until the acquisition was
    centred on the fit without the schedule's lag: its single tag now lands too.) Without the view
    hold, which came later (docs/precision_landing.md, "The view close in")."""
    import yaml

    from guidance_service import view_hold
    from harness import sweep
    monkeypatch.setattr(view_hold, "HOLD_BUDGET", 0.0)
    with open("scenarios/jsbsim_light_camera.yaml") as f:
        raw = yaml.safe_load(f)
    single = scenario.parse(sweep.put(raw, "drone.target_sensor.min_range", 0.5), "single_tag.yaml")
    nested = scenario.load("scenarios/jsbsim_light_camera.yaml")
    limit = nested.mission.max_touchdown_speed
    for seed in (13, 28, 30):
        before, now = closedloop.run(single, seed).verdict, closedloop.run(nested, seed).verdict
        assert before.outcome == "missed" and before.reason == "too fast", (seed, before)
        assert now.outcome == "landed" and now.relative_speed < 0.8 * limit and now.miss_distance < 0.35, (seed, now)


def _lost_precision(path, t0: float, sigma: float, s=(0.0, 0.0, 0.0)) -> precision.Precision:
    """A precision landing whose filter has lost the pad, with a relative σ of ``sigma`` per axis and
    the pad at ``s`` from the drone."""
    from guidance_service import target_filter as tf
    p = precision.Precision(TargetSensor(), 3.0, 4.0, 1.5)
    p.model = precision.turbulence_model(2.0, 0.05 ** 2)
    P0 = np.diag([sigma ** 2] * 3 + [0.1] * 3 + [0.01] * 6)
    p.filter = tf.RelativeTargetFilter(p.model, p.inputs, t0, np.r_[s, np.zeros(9)], P0)
    p.state = "lost"
    return p


def test_search_reach_is_six_sigma_of_the_given_covariance_along_the_track():
    path = loiter.path("circle", [500.0, 0.0, 100.0, 1.5707963, 33.0, 500.0])
    p = _lost_precision(path, 160.0, 0.1)
    _, v, _ = path.state_at(160.0)
    along = np.array([v[0], v[1]]) / math.hypot(v[0], v[1])
    cross = np.array([-along[1], along[0]])
    cov = 40.0 ** 2 * np.outer(along, along) + 3.0 ** 2 * np.outer(cross, cross)
    p.start_search(160.0, path, cov)
    assert p.search.reach == pytest.approx(240.0)   # 6 × 40 m, not the filter's 0.1 m
    assert p.search.step == pytest.approx(40.0)     # in steps of σ, wider than the footprint
    assert p.t_sweep == 160.0 and p.state == "searching"


def test_a_lost_pad_is_searched_for_where_it_was_last_seen():
    path = loiter.path("circle", [500.0, 0.0, 100.0, 1.5707963, 33.0, 500.0])
    p = _lost_precision(path, 170.0, 5.0)     # 3σ = 15 m: beyond the widest footprint
    seen = np.asarray(path.state_at(168.0)[0]) + [7.0, -3.0, 0.0]
    p.seen = (168.0, seen)
    p.tracked.set(170.0, seen + [40.0, 0.0, 4.0], np.zeros(3), np.zeros(3))   # the lost filter's drifted mean
    p.step(170.0, 10.0, path)
    assert p.state == "searching"
    assert np.allclose(p.search.path.state_at(168.0)[0], seen)
    assert math.isinf(p.search.reach)         # ever wider: the pad wanders off that point


def test_a_search_after_a_loss_climbs_in_place_before_it_sweeps():
    path = loiter.path("circle", [500.0, 0.0, 100.0, 1.5707963, 33.0, 500.0])
    s = precision.SearchPath(path, 170.0, step=17.0, reach=60.0, delay=4.0)
    assert s.along(170.0) == (0.0, 0.0, 0.0) and s.along(173.99) == (0.0, 0.0, 0.0)
    assert s.along(175.0)[0] == pytest.approx(0.5 * precision.SEARCH_ACCEL_AHEAD * 1.0 ** 2)


def test_a_lost_track_wider_than_its_gate_is_reacquired_through_the_confirmation():
    from roost.target import RelativeFix
    path = loiter.path("circle", [500.0, 0.0, 100.0, 1.5707963, 33.0, 500.0])
    p = _lost_precision(path, 170.0, 2.0)
    p.gate_radius = 0.3                       # a confirmed track's gate, narrower than the lost filter's 2 m σ
    cov = 0.03 ** 2 * np.eye(3)
    false = RelativeFix(170.04, np.array([1.5, -1.0, -6.0]), cov, "camera")
    p.on_fix(false)                           # inside the lost filter's gate, yet not fused on its own
    assert p.state == "lost" and p.filter.fused == 0 and len(p.candidates) == 1
    for k in range(3):                        # the pad, seen three times in a row: a track again
        p.on_fix(RelativeFix(170.08 + 0.04 * k, np.array([-0.5, 0.4, -6.0]), cov, "camera"))
    assert p.state == "tracking" and p.tracks == 1
    assert 170.04 not in p.fused_times


def test_a_tracked_pad_unseen_until_its_spread_outgrows_the_gate_is_confirmed_again():
    """Declared lost or not: once the filter's spread is wider than the gate of its last fused fix, a
    lone fix is no evidence, as in the camera's blind zone where the pad goes unseen for seconds."""
    from roost.target import RelativeFix
    path = loiter.path("circle", [500.0, 0.0, 100.0, 1.5707963, 33.0, 500.0])
    p = _lost_precision(path, 170.0, 0.6)
    p.state, p.gate_radius = "tracking", 0.3
    cov = 0.03 ** 2 * np.eye(3)
    p.on_fix(RelativeFix(170.04, np.array([0.9, -0.6, -0.6]), cov, "camera"))   # within 3σ: would pass the gate
    assert p.state == "tracking" and p.filter.fused == 0 and len(p.candidates) == 1
    for k in range(3):
        p.on_fix(RelativeFix(170.08 + 0.04 * k, np.array([-0.3, 0.2, -0.6]), cov, "camera"))
    assert p.tracks == 1 and 170.04 not in p.fused_times and len(p.fused_times) == 3


def test_a_tracked_pad_within_its_gate_fuses_a_lone_fix():
    from roost.target import RelativeFix
    path = loiter.path("circle", [500.0, 0.0, 100.0, 1.5707963, 33.0, 500.0])
    p = _lost_precision(path, 170.0, 0.05)
    p.state, p.gate_radius = "tracking", 0.3
    p.on_fix(RelativeFix(170.04, np.array([0.02, -0.03, 0.01]), 0.03 ** 2 * np.eye(3), "camera"))
    assert p.filter.fused == 1 and p.candidates == [] and p.fused_times == [170.04]


def test_false_fixes_in_the_blind_zone_do_not_put_the_drone_off_the_pad():
    """Moderate turbulence, outliers at 1/s, seed 12: the drone hung 3 s in the camera's blind zone, a
    false fix fused there into a filter 0.56 m wide set its σ to 0.06 m, a second one 1.6 s later
    moved the pad 1.2 m under it, and it touched down 4.0 m off the pad. Now neither is fused."""
    raw = scenario.load("scenarios/jsbsim_turbulent_camera.yaml")
    sensor = dataclasses.replace(raw.drone.target_sensor, outlier_rate=1.0)
    scn = dataclasses.replace(raw, drone=dataclasses.replace(raw.drone, target_sensor=sensor))
    r = closedloop.run(scn, 12)
    assert r.summary()["precision"]["false_fused"] == 0
    assert r.verdict.reason != "off the pad", r.verdict


def test_landing_chance_is_the_rayleigh_law_of_the_rms_miss():
    rng = np.random.default_rng(7)
    n = 200_000
    for rms in (1.5, 3.0, 20.0):
        miss = rng.normal(0.0, rms / math.sqrt(2.0), size=(n, 2))   # isotropic, RMS horizontal miss = rms
        hit = float(np.mean(np.hypot(miss[:, 0], miss[:, 1]) <= 3.0))
        p = precision.landing_chance(rms, 3.0)
        assert abs(hit - p) < 4.0 * math.sqrt(p * (1.0 - p) / n) + 1e-4
    assert precision.landing_chance(0.0, 3.0) == 1.0


def test_a_search_with_no_chance_left_for_the_history_only_landing_goes_on():
    path = loiter.path("circle", [500.0, 0.0, 100.0, 1.5707963, 33.0, 500.0])
    p = _lost_precision(path, 160.0, 0.1)
    p.start_search(160.0, path, 20.0 ** 2 * np.eye(2))
    first = p.search
    p.search_on(220.0, precision.landing_chance(30.0, 3.0))
    assert p.state == "searching" and p.t_sweep == 220.0 and p.search is first   # the same sweep, a new clock
    assert [e[1] for e in p.events][-1] == "search_started"


def test_a_pad_far_beyond_the_prediction_is_found_by_the_sweep_in_moderate_turbulence():
    # seed 21: the pad 36-65 m ahead of the prediction (σ along the track 13.8 m) for the whole search
    # (on main's old sweep it was never seen: 6 m/s in steps of the footprint to 3σ = 41 m, a timeout)
    scn = scenario.load("scenarios/jsbsim_turbulent_camera.yaml")
    r = closedloop.run(scn, 21)
    names = [e.name for e in r.core.events]
    assert "precision_fallback" not in names
    assert names.index("search_started") < names.index("target_acquired")   # found by the sweep
    # and the drone came down on the pad (how fast is the final metre's business)
    assert r.verdict.miss_distance is not None and r.verdict.miss_distance < scn.aircraft.pad_radius


def test_the_search_centred_without_the_schedules_lag_finds_a_pad_the_least_squares_prediction_missed():
    # seed 4: the sweep along the least-squares prediction never saw the pad (a timeout, still searching
    # at 240 s); along the fit without its lagging samples (guidance_service.schedule_lag) the search that
    # starts at 160 s confirms it at 191 s, consistent with the prior, and the drone lands on it
    scn = scenario.load("scenarios/jsbsim_turbulent_camera.yaml")
    r = closedloop.run(scn, 4)
    names = [e.name for e in r.core.events]
    assert r.core.acquisition_fit is not r.core.fit
    assert "precision_fallback" not in names
    assert names.index("search_started") < names.index("target_acquired")
    assert r.verdict.miss_distance is not None and r.verdict.miss_distance < scn.aircraft.pad_radius
