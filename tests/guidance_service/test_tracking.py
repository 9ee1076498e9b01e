"""P5 fixed-step tracking simulation: deterministic, converges onto the landing point, its steady error
has the sampled-loop Lyapunov covariance, and with a wrong circle it follows the wrong landing point."""

import dataclasses

import numpy as np
import pytest

from guidance_service import error_analysis as ea
from guidance_service import guidance
from harness import tracking
from roost.errors import InputError
from roost.pointmass import PointMass


def test_same_seed_same_run_other_seed_other_run(scenario1):
    a = tracking.simulate(scenario1, duration=20.0)
    b = tracking.simulate(scenario1, duration=20.0)
    c = tracking.simulate(scenario1, duration=20.0, seed=99)
    np.testing.assert_array_equal(a.x, b.x)
    np.testing.assert_array_equal(a.u, b.u)
    assert np.abs(a.x - c.x).max() > 1e-3
    assert a.t[0] == 0.0 and a.t.size == 20 * scenario1.sim.control_rate_hz + 1
    # The truth starts near r̂(0) = (13, 12, 112), drawn from P_r(0) (σ ≤ 0.95 m).
    assert np.abs(a.x[0, :3] - scenario1.drone.position).max() < 4.0


def test_p5a_converges_and_its_steady_error_has_the_lyapunov_covariance(scenario1):
    d = scenario1.drone
    model = PointMass(d.drag, d.accel_noise_density)
    P = ea.sampled_covariance(model, guidance.lqr_gain(model), d.gps.noise_cov, d.gps.rate_hz,
                              scenario1.sim.control_rate_hz)
    late = []
    for seed in range(4):
        tr = tracking.simulate(scenario1, duration=300.0, seed=seed)
        assert np.linalg.norm(tr.u, axis=1).max() <= d.accel_limit + 1e-9
        assert np.linalg.norm(tr.error[0, :3]) > 400       # it starts ~490 m from the landing point
        late.append(tr.error[tr.t >= 50.0])
        np.testing.assert_array_equal(tr.prediction_error, 0.0)
    var = np.concatenate(late).var(axis=0)
    # 4 runs × 250 s with ~3 s correlation time: the variance estimate is good to about ±12 %.
    np.testing.assert_allclose(var, np.diag(P)[:6], rtol=0.3)


def test_p5c_with_a_wrong_circle_tracks_the_wrong_landing_point(scenario1):
    q_hat = scenario1.aircraft.q + np.array([2.0, -1.0, 0.5, 0.002, 0.05, -1.0])
    tr = tracking.simulate(scenario1, q_hat, duration=200.0)
    late = tr.t >= 50.0
    drift = tr.prediction_error[late, :3]
    assert np.linalg.norm(drift[-1]) > 5.0
    # The guidance error is the prediction error plus the zero-mean loop noise (σ ≈ 0.28 m per axis).
    residual = tr.error[late, :3] - drift
    assert np.abs(residual.mean(axis=0)).max() < 0.15
    assert residual.std(axis=0).max() < 0.5


def test_gps_rate_must_divide_the_control_rate(scenario1):
    bad = dataclasses.replace(scenario1, drone=dataclasses.replace(
        scenario1.drone, gps=dataclasses.replace(scenario1.drone.gps, rate_hz=7.0)))
    with pytest.raises(InputError, match="rate_hz"):
        tracking.simulate(bad, duration=1.0)
    with pytest.raises(InputError, match="q_used"):
        tracking.simulate(scenario1, np.zeros(6), duration=1.0)
