"""The web page's view model without a browser: σ ellipses, the predicted path's covariance against
a Monte Carlo of the fit's own parameter distribution, tracks."""

import math

import numpy as np
import pytest

from gcs import web_state
from gcs.monitor_state import Estimate, MonitorState
from roost import bus, loiter


def test_ellipse_axes_and_angle_rebuild_the_covariance():
    rng = np.random.default_rng(3)
    for _ in range(50):
        A = rng.normal(size=(2, 2))
        C = A @ A.T
        a, b, th = web_state.ellipse(C)
        R = np.array([[math.cos(th), -math.sin(th)], [math.sin(th), math.cos(th)]])
        assert a >= b >= 0
        assert R @ np.diag([a * a, b * b]) @ R.T == pytest.approx(C, abs=1e-12)


def test_predicted_covariance_matches_a_monte_carlo_of_the_parameters():
    q = np.array([500.0, 0.0, 100.0, 1.5707963, 24.0, 500.0])
    P = np.diag([4.0, 4.0, 1.0, 1e-4, 1e-3, 2.0])
    est = Estimate(0.0, tuple(q), None, None, None, None, None, "circle", tuple(q), tuple(map(tuple, P)))
    ts = np.array([30.0, 60.0])
    R, C = web_state.predicted_at(est, ts)
    draws = np.random.default_rng(7).multivariate_normal(q, P, size=20000)
    m = loiter.get("circle")
    pos = np.array([m.evaluate(d, ts, jacobian=False)[0][:, :3] for d in draws])
    for i in range(len(ts)):
        emp = np.cov(pos[:, i].T)
        # linearised G P Gᵀ against the sample covariance: 20 000 draws, small P (nearly linear)
        assert np.sqrt(np.diag(C[i])) == pytest.approx(np.sqrt(np.diag(emp)), rel=0.05)
    rows = web_state.prediction(est, 30.0, 90.0)
    assert rows[-1][4] > rows[0][4] > 0          # the band widens along the extrapolation
    assert rows[0][1:4] == pytest.approx(R[0])


def test_tracks_keep_one_point_per_period_in_time_order():
    state = MonitorState(track_period=0.2)
    for k in range(100):
        t = 0.05 * k
        state.update("roost/r/truth/drone", bus.decode(bus.encode({"t": t, "position": [t, 0, 1], "velocity": [1, 0, 0]})), 1.0)
    state.update("roost/r/truth/drone", {"t": 1.0, "position": [9, 9, 9], "velocity": [0, 0, 0]}, 1.0)   # late
    rows = state.view(1.0).tracks["drone"]
    ts = [r[0] for r in rows]
    # samples every 0.05 s: a point at most one sample after the period is due
    assert ts == sorted(ts) and all(0.2 - 1e-9 <= b - a <= 0.25 + 1e-9 for a, b in zip(ts, ts[1:]))
    assert ts[0] == 0.0 and ts[-1] > 4.5 and [9, 9, 9] not in [list(r[1:]) for r in rows]
