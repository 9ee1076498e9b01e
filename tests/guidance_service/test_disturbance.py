"""The drone filter's Gauss–Markov disturbance state (guidance.disturbance): its discretisation against
the continuous model and the simulator's own gust step, its consistency by seeded Monte Carlo on the
true gust model (sitl.wind), the scenario key, bit-for-bit the plain flight without it, and what it does
to the drone's navigation and tracking in gusts, in closed loop."""

import math

import numpy as np
import pytest
import yaml
from scipy.linalg import expm
from scipy.stats import chi2

from guidance_service import journal, kalman
from guidance_service.core import GuidanceConfig, GuidanceCore
from harness import closedloop
from roost import rng, scenario
from harness import sweep
from roost.pointmass import DisturbedPointMass, PointMass
from sitl import wind
from tests.support import SCENARIOS

R_EPS = np.diag([1.0, 1.0, 0.8])
RATE = 10.0
DRAG, Q = 0.1, 0.05
GUST_STD, GUST_TAU = np.array([2.1, 2.1, 1.5]), 10.0       # jsbsim_windy's drone gusts
MODEL = DisturbedPointMass(DRAG, Q, (GUST_TAU,) * 3, tuple(DRAG * GUST_STD))
SHORT = SCENARIOS.parent / "tests" / "scenarios" / "sitl_short.yaml"
TUNING = {"tau": [GUST_TAU] * 3, "accel_std": (DRAG * GUST_STD).tolist()}


@pytest.mark.parametrize("dt", [0.02, 0.1, 2.0])
def test_discretisation_is_the_continuous_model_and_the_simulators_gust_step(dt):
    model = DisturbedPointMass(DRAG, Q, (8.0, 8.0, 4.0), (0.21, 0.21, 0.15))   # 1/τ ≠ C_d: the closed form below
    A, B, Qc = model.A, model.B, model.Qc
    d = model.discrete(dt)
    np.testing.assert_allclose(d.phi, expm(A * dt), rtol=1e-12, atol=1e-15)
    # Φ, Γ and Q_d solve their differential equations in T (central differences), from 0 at T = 0.
    h = 1e-4 * dt
    lo, hi = model.discrete(dt - h), model.discrete(dt + h)
    np.testing.assert_allclose((hi.phi - lo.phi) / (2 * h), A @ d.phi, rtol=1e-6, atol=1e-9)
    np.testing.assert_allclose((hi.gamma - lo.gamma) / (2 * h), A @ d.gamma + B, rtol=1e-6, atol=1e-9)
    np.testing.assert_allclose((hi.qd - lo.qd) / (2 * h), A @ d.qd + d.qd @ A.T + Qc, rtol=1e-5, atol=1e-9)
    # d alone is the simulator's exact gust step: φ = e^{−T/τ}, variance σ²(1 − φ²), per axis.
    tau, std = np.array(model.tau), np.array(model.accel_std)
    phi = np.exp(-dt / tau)
    np.testing.assert_allclose(np.diag(d.phi[6:, 6:]), phi, rtol=1e-13)
    n = np.array([0.3, -1.2, 0.7])
    np.testing.assert_allclose(d.phi[6:, 6:] @ n, [wind.gust_step(np.array([v]), dt, np.array([s]), t, np.zeros(1))[0]
                                                   for v, s, t in zip(n, std, tau)], rtol=1e-13)
    np.testing.assert_allclose(np.diag(d.qd[6:, 6:]), std ** 2 * (1 - phi ** 2), rtol=1e-9)
    # the velocity's response to d: ∫₀ᵀ e^{−c(T−s)} e^{−s/τ} ds
    b = 1.0 / tau
    np.testing.assert_allclose(np.diag(d.phi[3:6, 6:]), (np.exp(-b * dt) - np.exp(-DRAG * dt)) / (DRAG - b),
                               rtol=1e-11)
    # [r; v] move as in the 6-state model; without disturbance noise its Q_d is theirs
    plain = PointMass(DRAG, Q).discrete(dt)
    np.testing.assert_allclose(d.phi[:6, :6], plain.phi, rtol=1e-13, atol=1e-16)
    np.testing.assert_allclose(d.gamma[:6], plain.gamma, rtol=1e-12, atol=1e-16)
    quiet = DisturbedPointMass(DRAG, Q, model.tau, (0.0, 0.0, 0.0)).discrete(dt)
    np.testing.assert_allclose(quiet.qd[:6, :6], plain.qd, rtol=1e-8, atol=1e-16)


def _gust_monte_carlo(filter_model, runs, seconds, seed, physics_hz=50):
    """Truth: the point mass with its white noise and the simulator's Gauss–Markov gust, felt through
    the drag (sitl.wind), at the physics rate; GPS at 10 Hz. NEES of [r; v] (and of d when the filter
    has it: the true d is C_d × gust), and NIS, per run and fix."""
    h, sub = 1.0 / physics_hz, int(physics_hz / RATE)
    truth = PointMass(DRAG, Q)
    L = np.linalg.cholesky(R_EPS)
    steps = int(seconds * RATE)
    nees, nis = np.empty((runs, steps)), np.empty((runs, steps))
    for k in range(runs):
        g_init, g_w, g_eps, g_wind = (rng.stream(seed + k, n) for n in ("init", "process", "gps", "wind"))
        kf = kalman.KalmanFilter.from_initial(filter_model, R_EPS, [13, 12, 112], [0, 0, 0], [0.9, 0.8, 0.5],
                                              [0.2, 0.2, 0.2])
        x = kf.x[:6] + np.sqrt(np.diag(kf.P)[:6]) * g_init.standard_normal(6)
        gust = GUST_STD * g_wind.standard_normal(3)
        for i in range(steps):
            u = np.array([math.sin(0.3 * i / RATE), math.cos(0.2 * i / RATE), 0.5])   # a known manoeuvre
            for _ in range(sub):
                x = truth.step(x, u + wind.drag_acceleration(DRAG, gust), h, g_w.standard_normal(6))
                gust = wind.gust_step(gust, h, GUST_STD, GUST_TAU, g_wind.standard_normal(3))
            kf.predict(u, 1.0 / RATE)
            nis[k, i] = kf.update(x[:3] + L @ g_eps.standard_normal(3))
            e = np.r_[x, DRAG * gust][:kf.x.size] - kf.x
            nees[k, i] = e @ np.linalg.solve(kf.P, e)
    return nees, nis


def test_the_disturbance_filter_is_consistent_on_the_true_gust_model():
    runs = 80
    nees, nis = _gust_monte_carlo(MODEL, runs, 40.0, seed=3000)
    lo, hi = chi2.ppf([0.025, 0.975], 9 * runs) / runs
    mean_nees = nees.mean(axis=0)
    inside = np.mean((mean_nees > lo) & (mean_nees < hi))
    assert inside > 0.90, f"only {inside:.2%} of times inside [{lo:.2f}, {hi:.2f}]"
    # the grand mean (correlated in time over the gusts' τ, so not 9 ± its white-noise std): within 5 %
    assert abs(nees.mean() - 9.0) < 0.45, nees.mean()
    lo3, hi3 = chi2.ppf([0.025, 0.975], 3 * runs) / runs
    assert np.mean((nis.mean(axis=0) > lo3) & (nis.mean(axis=0) < hi3)) > 0.90
    assert abs(nis.mean() - 3.0) < 0.06, nis.mean()


def test_the_six_state_filter_is_overconfident_in_the_same_gusts():
    """The same truth, the 6-state filter: its [r; v] NEES far above its bound (the test has power)."""
    runs = 20
    nees, _ = _gust_monte_carlo(PointMass(DRAG, Q), runs, 40.0, seed=3000)
    _, hi = chi2.ppf([0.025, 0.975], 6 * runs) / runs
    assert nees[:, -200:].mean() > 5 * hi


def _raw(**guidance):
    raw = yaml.safe_load((SCENARIOS / "jsbsim_windy_scheduled.yaml").read_text())
    raw["guidance"] = dict(raw.get("guidance", {}), **guidance)
    return raw


@pytest.mark.parametrize("disturbance,message", [
    ({"tau": [10, 10, 10]}, "guidance.disturbance.accel_std: missing"),
    ({"accel_std": [0.2, 0.2, 0.1]}, "guidance.disturbance.tau: missing"),
    ({"tau": 10, "accel_std": [0.2, 0.2, 0.1]}, "guidance.disturbance.tau: must be a list of 3 numbers"),
    ({"tau": [10, 0, 10], "accel_std": [0.2, 0.2, 0.1]}, r"guidance.disturbance.tau\[1\]: must be in \(0, 1000\] s"),
    ({"tau": [10, 10, 10], "accel_std": [0.2, -0.2, 0.1]}, r"guidance.disturbance.accel_std\[1\]: must be in \[0, 10\]"),
    ({"tau": [10, 10, 10], "accel_std": [0.2, 0.2, 0.1], "gain": 2}, "guidance.disturbance.gain: unknown key"),
    ("on", "guidance.disturbance: must be a mapping"),
])
def test_scenario_errors_name_the_key(disturbance, message):
    with pytest.raises(scenario.ScenarioError, match=message):
        scenario.parse(_raw(disturbance=disturbance), "w.yaml")


def test_the_key_round_trips_and_reaches_the_filter():
    scn = scenario.parse(_raw(disturbance=TUNING), "w.yaml")
    assert scenario.parse(yaml.safe_load(yaml.safe_dump(scenario.to_dict(scn))), "again").guidance == scn.guidance
    core = GuidanceCore(GuidanceConfig.from_scenario(scn))
    assert core.kf.x.size == 9 and np.allclose(np.diag(core.kf.P)[6:], (DRAG * GUST_STD) ** 2)
    assert set(core.nav_message(0.0)) >= {"disturbance", "disturbance_cov"} and len(core.nav_message(0.0)["x"]) == 6


def test_all_zero_accel_std_is_the_plain_flight_bit_for_bit():
    raw = yaml.safe_load(SHORT.read_text())
    raw["wind"] = {"mean": [0.0, 0.0, 0.0], "gust_std": [2.1, 2.1, 1.5], "gust_tau": 10.0}
    plain = scenario.parse(raw, "s.yaml")
    off = scenario.parse(sweep.put(raw, "guidance.disturbance", {"tau": [10, 10, 10], "accel_std": [0, 0, 0]}), "s.yaml")
    a, b = closedloop.run(plain, 3), closedloop.run(off, 3)
    assert a.verdict == b.verdict
    np.testing.assert_array_equal(a.core.kf.x, b.core.kf.x)
    np.testing.assert_array_equal(a.core.kf.P, b.core.kf.P)


def test_restore_keeps_the_disturbance_relative_to_the_fitted_wind():
    scn = scenario.parse(_raw(disturbance=TUNING), "w.yaml")
    core = GuidanceCore(GuidanceConfig.from_scenario(scn))
    core.kf.x[6:] = [0.05, -0.02, 0.01]
    core.disturbance = np.array([0.6, -0.1, 0.0])
    rec = journal.state_record(core, 10.0)
    fresh = GuidanceCore(GuidanceConfig.from_scenario(scn))
    assert journal.restore(fresh, {"samples": {}, "state": rec})
    np.testing.assert_array_equal(fresh.kf.x[6:], core.kf.x[6:])
    np.testing.assert_array_equal(fresh.disturbance, core.disturbance)
    assert fresh.kf.P.shape == (9, 9)


def test_in_gusts_the_disturbance_state_halves_the_drones_own_errors():
    """Closed loop (the whole landing, in-process) on the short scenario in jsbsim_windy's drone gusts,
    five seeds each way: the filter's velocity error over the flight and the drone's horizontal distance
    from the pad it tracks (the predicted one, so the aircraft's prediction is not in it) in the
    descent. These seeds measure 0.88 → 0.44 m/s and 2.10 → 0.87 m RMS."""
    raw = yaml.safe_load(SHORT.read_text())
    raw["wind"] = {"mean": [0.0, 0.0, 0.0], "gust_std": GUST_STD.tolist(), "gust_tau": GUST_TAU}
    result = {}
    for name, tree in (("off", raw), ("on", sweep.put(raw, "guidance.disturbance", TUNING))):
        scn = scenario.parse(tree, "s.yaml")
        nav, track = [], []
        for seed in range(1, 6):
            a = closedloop.run(scn, seed, record=True).trace.arrays()
            nav.append(np.sum((a["x"][:, 3:] - a["xhat"][:, 3:]) ** 2, axis=1))
            m = a["phase"] == "descent"
            track.append(np.sum((a["x"][m, :2] - a["pad_pred"][m, :2]) ** 2, axis=1))
        result[name] = [math.sqrt(np.mean(np.concatenate(v))) for v in (nav, track)]
    (nav_off, track_off), (nav_on, track_on) = result["off"], result["on"]
    assert nav_on < 0.6 * nav_off and track_on < 0.6 * track_off, result
    assert nav_on < 0.6 and track_on < 1.2, result
