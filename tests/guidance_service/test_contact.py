"""The final metre's contact rule: the too-fast risk against Monte Carlo, and the Lander's gate and sink
from it (guidance_service.contact, landing.Lander._final_sink)."""

import numpy as np
import pytest

from guidance_service import contact, guidance, landing
from roost.pointmass import PointMass

S_GUSTS = np.diag([0.25, 0.25, 0.20]) ** 2    # the filter's P_vv at touchdown in jsbsim_windy's drone gusts


@pytest.mark.parametrize("c_hat, cov", [
    ([0.0, 0.0, -0.5], S_GUSTS),
    ([0.3, 0.0, -0.5], S_GUSTS),
    ([0.4, -0.2, -0.3], S_GUSTS),
    ([0.0, 0.0, -0.8], S_GUSTS),
    ([0.2, 0.1, -0.6], np.array([[0.09, 0.02, 0.0], [0.02, 0.05, 0.01], [0.0, 0.01, 0.04]])),
])
def test_risk_is_the_monte_carlo_probability(c_hat, cov):
    e = np.random.default_rng(7).multivariate_normal(np.zeros(3), cov, 400_000)
    mc = np.mean(np.linalg.norm(np.asarray(c_hat) + e, axis=1) > 1.0)
    p = contact.too_fast_risk(c_hat, cov, 1.0)
    assert abs(p - mc) <= 0.12 * mc + 0.003, (p, mc)


def test_risk_grows_with_the_sink_and_vanishes_without_uncertainty():
    risks = [contact.too_fast_risk([0.2, 0.0, -s], S_GUSTS, 1.0) for s in np.linspace(0.0, 1.0, 41)]
    assert np.all(np.diff(risks) > 0)   # what the bisection of the sink relies on
    assert contact.too_fast_risk([0.0, 0.0, -0.9], np.zeros((3, 3)), 1.0) == 0.0
    assert contact.too_fast_risk([0.0, 0.0, -1.1], np.zeros((3, 3)), 1.0) == 1.0


class StillPad:
    """A pad at rest at the origin: the reference is then the drone's own height and sink."""

    def state_at(self, t):
        return np.zeros(3), np.zeros(3), np.zeros(3)

    def kinematics(self, t):
        n = np.size(t)
        return np.zeros((n, 3)), np.zeros((n, 3)), np.zeros((n, 3))


def _descending(height: float, cov) -> landing.Lander:
    cfg = landing.LandingConfig(pad_offset=0.0, drag=0.1, accel_limit=8.0, descent_rate=0.5,
                                max_touchdown_speed=1.0)
    lander = landing.Lander(cfg, guidance.lqr_gain(PointMass(0.1, 0.0)), np.zeros(3))
    lander.path, lander.phase, lander.t_descent, lander.h_descent = StillPad(), landing.DESCENT, 0.0, height
    lander.velocity_cov = cov
    return lander


def _xhat(height, velocity):
    return np.r_[0.0, 0.0, height, velocity]


def test_without_the_covariance_the_descent_is_the_plain_one():
    lander = _descending(0.8, None)
    u = lander.command(0.2, _xhat(0.7, [0.4, 0.0, -0.9]))
    x_ref = np.r_[0.0, 0.0, 0.8 - 0.5 * 0.2, 0.0, 0.0, -0.5]
    np.testing.assert_array_equal(u, guidance.command(_xhat(0.7, [0.4, 0.0, -0.9]), x_ref, np.r_[0.0, 0.0, -0.05],
                                                      lander.F, 8.0))
    assert not lander.gated


def test_above_the_final_metre_the_rule_does_not_act():
    lander = _descending(1.4, S_GUSTS)
    lander.command(0.2, _xhat(1.3, [0.4, 0.0, -0.9]))
    assert not lander.gated and lander._sink == 0.5


def test_a_fast_contact_holds_the_sink_and_brakes():
    lander = _descending(0.8, S_GUSTS)
    u = lander.command(0.0, _xhat(0.8, [0.0, 0.0, -0.6]))   # risk 0.06 > 0.01
    assert lander.gated and lander._sink == 0.0 and u[2] > 0.0


@pytest.mark.parametrize("horizontal, sink", [(0.0, 0.399), (0.2, 0.319), (0.3, 0.171)])
def test_the_sink_is_the_budgets_edge(horizontal, sink):
    """With the estimated relative velocity inside the bound, the sink is the fastest whose contact
    has P(too fast) = contact_risk: 0.40 m/s on the filter's P_vv in these gusts with no horizontal
    error, less with one."""
    lander = _descending(0.8, S_GUSTS)
    lander.command(0.0, _xhat(0.8, [horizontal, 0.0, -0.1]))
    assert not lander.gated
    assert lander._sink == pytest.approx(sink, abs=0.002)
    assert contact.too_fast_risk([horizontal, 0.0, -lander._sink], S_GUSTS, 1.0) <= 0.01


def test_when_even_hovering_is_too_risky_it_holds():
    lander = _descending(0.8, S_GUSTS * 9.0)   # σ 0.75 m/s: no sink keeps P(too fast) under 0.01
    lander.command(0.0, _xhat(0.8, [0.0, 0.0, 0.0]))
    assert lander.gated and lander._sink == 0.0


def test_in_strong_gusts_the_final_metre_rule_slows_the_contacts(monkeypatch):
    """Closed loop (the whole landing, in-process) on the short test scenario in jsbsim_windy's drone
    gusts with the disturbance state, seeds 1-8, with the rule and without it (contact_risk 1: the
    gate never holds, the sink is the descent rate). These seeds measure a touchdown speed RMS of 0.49
    against 0.89 m/s, the fastest 0.65 against 1.17 m/s (one too fast without the rule)."""
    import dataclasses

    import yaml

    from guidance_service.core import GuidanceConfig
    from harness import closedloop
    from roost import scenario
    from harness import sweep
    from tests.support import SCENARIOS

    raw = yaml.safe_load((SCENARIOS.parent / "tests" / "scenarios" / "sitl_short.yaml").read_text())
    raw["wind"] = {"mean": [0.0, 0.0, 0.0], "gust_std": [2.1, 2.1, 1.5], "gust_tau": 10.0}
    scn = scenario.parse(sweep.put(raw, "guidance.disturbance", {"tau": [10.0] * 3, "accel_std": [0.21, 0.21, 0.15]}),
                         "s.yaml")

    def speeds() -> np.ndarray:
        return np.array([closedloop.run(scn, seed).verdict.relative_speed for seed in range(1, 9)])

    on = speeds()
    plain = GuidanceConfig.from_scenario.__func__
    monkeypatch.setattr(GuidanceConfig, "from_scenario", classmethod(lambda cls, s: dataclasses.replace(
        plain(cls, s), landing=dataclasses.replace(plain(cls, s).landing, contact_risk=1.0))))
    off = speeds()
    rms_on, rms_off = (float(np.sqrt(np.mean(a ** 2))) for a in (on, off))
    assert rms_on < 0.7 * rms_off, (on, off)
    assert on.max() < scn.mission.max_touchdown_speed < off.max(), (on, off)
