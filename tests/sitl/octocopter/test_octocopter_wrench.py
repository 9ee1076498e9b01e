"""The momentum-based wrench observer: its transfer function, its noise, and the problem's experiment."""

import json
import math

import numpy as np
import pytest

from harness import cli
from roost import rng
from sitl.octocopter import demo
from sitl.octocopter.rigidbody import GRAVITY
from sitl.octocopter.wrench import WrenchObserver, gains

I3 = (1.0, 0.0, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0, 1.0)


@pytest.mark.parametrize("r", [1, 2, 3, 6])
def test_gains_give_the_coefficients_of_s_plus_c0_to_the_r(r):
    c0 = 7.0
    K = gains(r, c0)
    for j in range(r):
        assert math.prod(K[j:]) == pytest.approx(math.comb(r, j) * c0 ** (r - j), rel=1e-12)


def _step_response(r, c0, w_true, T=1.0, dt=1e-3, m=2.0):
    """A body at rest in the observer's model pushed by a constant external force w_true (world x)."""
    obs = WrenchObserver(m, (1.0, 1.0, 1.0), 0.0, r, c0, dt)
    hover = m * GRAVITY
    obs.reset((0, 0, 0), (0, 0, 0), I3, hover, (0, 0, 0))
    out, v = [], 0.0
    for _ in range(int(round(T / dt))):
        v += w_true / m * dt
        obs.update((v, 0.0, 0.0), (0.0, 0.0, 0.0), I3, hover, (0.0, 0.0, 0.0))
        out.append(obs.force[0])
    return np.array(out)


@pytest.mark.parametrize("r,c0", [(1, 10.0), (3, 10.0), (5, 30.0)])
def test_step_response_is_that_of_c0_over_s_plus_c0_to_the_r(r, c0):
    y = _step_response(r, c0, 0.5, T=2.0)
    t = np.arange(1, y.size + 1) * 1e-3
    x = c0 * t
    expect = 0.5 * (1 - np.exp(-x) * sum(x ** k / math.factorial(k) for k in range(r)))
    # Forward Euler at 1 kHz: the response is the continuous one to within about one sample of delay.
    assert np.abs(y - expect).max() < 0.5 * r * c0 * 1e-3 * 1.5
    assert y[-1] == pytest.approx(0.5, rel=1e-4)


def test_noise_of_the_first_order_estimate_matches_its_closed_form():
    # White velocity noise σ on a body at rest: the r = 1 estimate is K1 times a high-passed copy of
    # the momentum noise, whose stationary variance is 2 K1² (mσ)² / (1 + a), a = 1 − K1 Ts.
    m, c0, dt, sigma = 1.5, 10.0, 1e-3, 0.01
    obs = WrenchObserver(m, (1.0, 1.0, 1.0), 0.0, 1, c0, dt)
    obs.reset((0, 0, 0), (0, 0, 0), I3, m * GRAVITY, (0, 0, 0))
    noise = rng.stream(11, "test.wrench.noise").standard_normal(40_000) * sigma
    est = []
    for n in noise:
        obs.update((n, 0.0, 0.0), (0.0, 0.0, 0.0), I3, m * GRAVITY, (0.0, 0.0, 0.0))
        est.append(obs.force[0])
    est = np.array(est[1000:])
    a = 1 - c0 * dt
    expect = 2 * c0 ** 2 * (m * sigma) ** 2 / (1 + a)
    assert est.var() / expect == pytest.approx(1.0, abs=0.05)
    assert abs(est.mean()) < 4 * math.sqrt(expect / 2000)


def test_source_001_experiment_after_5_s():
    r = demo.experiment(order=1, c0=10.0, duration=5.0)
    fx, fy, fz = r["force"]
    assert fx == pytest.approx(0.5, rel=0.02) and fy == pytest.approx(0.5, rel=0.02)
    assert fz == pytest.approx(-(1.5 - 1.25) * GRAVITY, rel=0.02)
    assert np.allclose(r["torque"], [0.0, 0.0, 0.2], atol=0.01)
    assert r["mass"] == pytest.approx(1.25, abs=0.01)
    assert r["t"] == pytest.approx(5.0)


def test_higher_order_is_slower_at_the_same_c0():
    # Q4: at 1 s, r = 1 has converged and r = 5 (mean delay r/c0 = 0.5 s) has not.
    r1 = demo.experiment(order=1, c0=10.0, duration=1.0)
    r5 = demo.experiment(order=5, c0=10.0, duration=1.0)
    assert abs(r1["torque"][2] - 0.2) < 0.2 * abs(r5["torque"][2] - 0.2)


def test_wrench_demo_command_json(capsys):
    assert cli.main(["wrench-demo", "--order", "1", "--c0", "10", "--json"]) == 0
    out = json.loads(capsys.readouterr().out)
    assert set(out) == {"force", "torque", "mass", "t"}
    assert out["mass"] == pytest.approx(1.25, abs=0.01)
    assert np.allclose(out["force"], [0.5, 0.5, -2.4525], rtol=0.02)


def test_wrench_demo_rejects_bad_c0(capsys):
    assert cli.main(["wrench-demo", "--c0", "-1"]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "--c0" in err[0] and "-1" in err[0]
