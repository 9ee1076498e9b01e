"""The aircraft in wind: scenario keys, the loiter fits against their Cramér–Rao bounds, the model
choice, the broadcast velocity, and a landing on a loiter in wind."""

import dataclasses
import json
import math

import numpy as np
import pytest

from guidance_service import estimation, fit_result, loiter_fit
from harness import closedloop, montecarlo
from roost import scenario
from harness import historyio
from sitl import aircraft_path, history
from tests.support import SCENARIOS

WIND = scenario.Wind(mean=np.array([-4.242641, 4.242641, 0.0]), gust_std=np.zeros(3), gust_tau=1.0)


def _in_wind(model: str, base: str = "scenario1", wind=WIND):
    scn = scenario.load(SCENARIOS / f"{base}.yaml")
    return dataclasses.replace(scn, aircraft=dataclasses.replace(scn.aircraft, model=model), wind=wind)


def _raw(name="wind_orbit"):
    import yaml
    return yaml.safe_load((SCENARIOS / f"{name}.yaml").read_text())


@pytest.mark.parametrize("edit,message", [
    (lambda r: r["aircraft"].update(speed=5.0), "aircraft.speed: must be above the mean wind speed (6 m/s) for model orbit"),
    (lambda r: r["aircraft"].update(model="kite"), "aircraft.model: must be one of"),
    (lambda r: r["history"]["noise_std"].update(vx=0.3), "history.noise_std.vy: missing"),
    (lambda r: r.update(guidance={"estimator": "spline"}), "guidance.estimator: must be one of auto, circle, drift, orbit"),
    (lambda r: r.update(guidance={"wind_compensation": "maybe"}), "guidance.wind_compensation: must be one of"),
])
def test_scenario_errors_name_the_key(edit, message):
    raw = _raw()
    edit(raw)
    with pytest.raises(scenario.ScenarioError, match=message.replace("(", r"\(").replace(")", r"\)")):
        scenario.parse(raw, "w.yaml")


def test_calm_air_and_the_circle_model_fly_the_plain_circle():
    scn = scenario.load(SCENARIOS / "scenario1.yaml")
    assert scn.aircraft.model == "circle" and scn.guidance.estimator == "auto"
    path = aircraft_path.from_scenario(scn)
    assert isinstance(path, aircraft_path.CirclePath)
    # the orbit in calm air is the same flight
    calm_orbit = aircraft_path.from_scenario(dataclasses.replace(scn, aircraft=dataclasses.replace(scn.aircraft, model="orbit")))
    for t in (0.0, 33.3, 130.0, 171.05):
        assert np.allclose(calm_orbit.state_at(t)[0], path.state_at(t)[0], atol=1e-8)


@pytest.mark.parametrize("model", ["orbit", "drift"])
def test_fit_attains_the_crlb_and_nees_is_consistent(model):
    """Seeded Monte Carlo: 150 histories, each parameter's error variance within the sampling band of
    its bound (±30 %: the 95 % band of a variance ratio from 150 runs is about ±23 %), the mean NEES
    inside its 99 % interval."""
    scn = _in_wind(model)
    s, _ = montecarlo.run(scn, 150, model=model)
    ratios = [p.var_ratio for p in s.params.values()]
    assert all(0.7 < r < 1.3 for r in ratios), ratios
    lo, hi = montecarlo.nees_interval(150, level=0.99, dim=8)
    assert lo < s.nees_mean < hi
    assert all(abs(p.bias_sigma) < 0.35 for p in s.params.values())


@pytest.mark.parametrize("model", ["orbit", "drift"])
def test_auto_picks_the_aircrafts_model_in_wind_and_the_circle_in_calm_air(model):
    chosen = []
    for k in range(20):
        t, Y = history.measurements(_in_wind(model), seed=100 + k)
        chosen.append(loiter_fit.select(t, Y, np.array([2.7, 2.7, 1.2, 0.02])).chosen)
    assert chosen.count(model) == 20
    calm = scenario.load(SCENARIOS / "scenario1.yaml")
    picks = [loiter_fit.select(*history.measurements(calm, seed=200 + k), calm.history.noise_std.vector).chosen
             for k in range(40)]
    assert picks.count("circle") == 40     # a wind model only on very strong evidence


def test_circle_through_loiter_fit_is_the_circle_estimator():
    scn = scenario.load(SCENARIOS / "scenario2.yaml")
    t, Y = history.measurements(scn, seed=5)
    a = estimation.fit(t, Y, scn.history.noise_std.vector)
    b = loiter_fit.fit(t, Y, scn.history.noise_std.vector, "circle")
    np.testing.assert_array_equal(a.q, b.q)
    np.testing.assert_array_equal(a.cov, b.cov)


def test_broadcast_velocity_tightens_the_fit_and_stays_consistent(tmp_path):
    scn = _in_wind("orbit")
    sv = dataclasses.replace(scn.history.noise_std, vx=0.3, vy=0.3, vz=0.3)
    scn_v = dataclasses.replace(scn, history=dataclasses.replace(scn.history, noise_std=sv))
    t, Y = history.measurements(scn_v, seed=3)
    assert Y.shape == (50, 7)
    # the position and heading draws are those of the same history without velocity
    np.testing.assert_array_equal(Y[:, :4], history.measurements(scn, seed=3)[1])
    q = np.r_[scn.aircraft.q, WIND.mean[:2]]
    b4 = loiter_fit.crlb("orbit", q, t, scn.history.noise_std.vector)
    b7 = loiter_fit.crlb("orbit", q, t, sv.vector)
    d4, d7 = np.diag(b4), np.diag(b7)
    assert (d7[[0, 1, 3, 4, 5, 6, 7]] < 0.9 * d4[[0, 1, 3, 4, 5, 6, 7]]).all()   # z0 is not in the velocity
    s, _ = montecarlo.run(scn_v, 100, model="orbit")
    lo, hi = montecarlo.nees_interval(100, level=0.99, dim=8)
    assert lo < s.nees_mean < hi
    # a history file carries the velocity columns
    historyio.write(tmp_path / "h.csv", t, Y)
    t2, Y2 = historyio.read(tmp_path / "h.csv")
    assert Y2.shape == (50, 7) and np.allclose(Y2, Y, atol=1e-9)


def test_estimate_command_reports_every_candidate_and_predicts(tmp_path, capsys):
    from harness import cli
    scn = _in_wind("orbit")
    t, Y = history.measurements(scn, seed=9)
    historyio.write(tmp_path / "h.csv", t, Y)
    assert cli.main(["estimate", str(tmp_path / "h.csv"), "--noise-std", "2.7,2.7,1.2,0.02", "--at", "160,170",
                     "--json"]) == 0
    out = json.loads(capsys.readouterr().out)
    assert out["model"] == "orbit" and out["selection"]["chosen"] == "orbit"
    assert set(out["selection"]["candidates"]) == {"circle", "drift", "orbit"}
    truth = aircraft_path.from_scenario(scn)
    for p in out["predictions"]:
        err = np.asarray(p["position"]) - truth.state_at(p["t"])[0]
        sd = np.sqrt(np.diag(p["cov"]))
        assert (np.abs(err) < 5 * sd + 1e-6).all()
    assert cli.main(["estimate", str(tmp_path / "h.csv"), "--noise-std", "2.7,2.7,1.2,0.02,0.3,0.3,0.3"]) == 2
    assert "no vx,vy,vz columns" in capsys.readouterr().err


def test_the_drone_lands_on_an_orbit_in_wind_with_the_winds_feedforward():
    scn = scenario.load(SCENARIOS / "wind_orbit.yaml")
    r = closedloop.run(scn, 1)
    assert r.verdict.outcome == "landed", r.verdict
    assert r.core.fit.model == "orbit"
    assert np.allclose(r.core.disturbance[:2], scn.drone.drag * WIND.mean[:2], atol=0.02)
    assert r.core.predicted_sigma == pytest.approx(2.8, abs=0.3)
    assert math.isfinite(r.verdict.miss_distance) and r.verdict.miss_distance < scn.aircraft.pad_radius


def test_a_misfit_widens_the_prediction_only_beyond_the_chi2_tail():
    from scipy import stats
    for dof in (46, 192, 592):
        limit = stats.chi2.ppf(0.999, dof)
        assert fit_result.misfit_scale(0.995 * limit, dof) == 1.0
        assert fit_result.misfit_scale(1.005 * limit, dof) == pytest.approx(1.005 * limit / dof)
    # the circle fitted to an orbit in wind is such a misfit; the orbit fitted to it is not
    t, Y = history.measurements(_in_wind("orbit"), seed=4)
    sigma = np.array([2.7, 2.7, 1.2, 0.02])
    assert loiter_fit.fit(t, Y, sigma, "circle").misfit > 50
    assert loiter_fit.fit(t, Y, sigma, "orbit").misfit == 1.0
