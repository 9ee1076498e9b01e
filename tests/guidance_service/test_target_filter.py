"""The relative target filter: NEES and NIS by seeded Monte Carlo on a simulated turbulent pad track,
the gate's false rejections against its χ² level, outliers rejected, the latency's lag bias removed,
out-of-sequence fixes equal to in-order ones, and the prior's Jacobian against finite differences."""

import math

import numpy as np
import pytest
from scipy.stats import binom, chi2

from guidance_service import target_filter as tf
from roost import loiter, rng
from roost.lti import discretise

OMEGA = 33.0 / 500.0                    # the scheduled loiter's turn rate, rad/s
MODEL = tf.Model(tau=0.3, sigma_b=np.array([1.5, 1.5, 1.3]), q_c=0.05 ** 2, q_beta=0.01 ** 2)
DT = 0.05                               # a 20 Hz camera
R = np.diag([0.12, 0.12, 0.08]) ** 2    # its σ at 10 m


def _truth_step(x, d, g):
    return d.phi @ x + np.linalg.cholesky(d.qd + 1e-15 * np.eye(tf.N)) @ g.standard_normal(tf.N)


BETA = [0.09] * 3                                                                 # β: 0.3 m/s²
WIDE = np.diag([25.0, 25.0, 4.0, 4.0, 4.0, 1.0, 1.0, 1.0, 0.25] + BETA)       # a prior from the history
CONFIRMED = np.diag([0.02, 0.02, 0.01, 1.0, 1.0, 0.5, 1.0, 1.0, 0.25] + BETA)  # a track just confirmed


def _monte_carlo(runs, steps, seed, *, latency_steps=0, outlier_prob=0.0, gate=tf.GATE, P0=WIDE):
    """The truth drawn from the filter's own model (a turbulent relative track: the Singer acceleration
    of σ_b 1.5 m/s², τ 0.3 s, and a slow random walk on a coordinated turn), fixes at 20 Hz. Returns NEES (runs, steps) at each fix time,
    NIS of the true fixes, and counts of rejected true fixes and of outliers (fused, drawn)."""
    A, B, Qc = MODEL.matrices(OMEGA)
    d = discretise(A, B, Qc, DT)
    L = np.linalg.cholesky(R)
    nees = np.empty((runs, steps))
    nis = []
    true_rejected = outliers = outliers_fused = 0
    for k in range(runs):
        g = rng.stream(seed + k, "test.target_filter")
        x = np.sqrt(np.diag(P0)) * g.standard_normal(tf.N)
        f = tf.RelativeTargetFilter(MODEL, tf.Inputs(), 0.0, np.zeros(tf.N), P0, gate=gate)
        f.inputs.set(0.0, np.zeros(3), OMEGA)
        queue = []
        for i in range(steps):
            x = _truth_step(x, d, g)
            t = (i + 1) * DT
            is_outlier = g.random() < outlier_prob
            if is_outlier:   # uniform in a 5 m disc about the pad
                a, r = 2 * math.pi * g.random(), 5.0 * math.sqrt(g.random())
                z = np.array([x[0] + r * math.cos(a), x[1] + r * math.sin(a), x[2]])
            else:
                z = x[:3] + L @ g.standard_normal(3)
            queue.append((t, z, is_outlier))
            if len(queue) > latency_steps:
                tm, zm, out = queue.pop(0)
                res = f.fuse(tm, zm, R)
                if out and i >= 40:      # once the prior's wide gate has closed
                    outliers += 1
                    outliers_fused += res.accepted
                elif not out:
                    nis.append(res.nis)
                    true_rejected += not res.accepted
            xe, P = f.at(t)
            e = x - xe
            nees[k, i] = e @ np.linalg.solve(P, e)
    return nees, np.array(nis), true_rejected, outliers, outliers_fused


def test_filter_is_consistent_on_a_turbulent_track_nees_and_nis():
    runs, steps = 60, 120
    nees, nis, *_ = _monte_carlo(runs, steps, seed=100)
    late = nees[:, 40:]                                 # after the prior's transient
    lo, hi = chi2.interval(0.99, tf.N * late.size)
    assert lo / late.size <= late.mean() <= hi / late.size, late.mean()
    m = nis[nis.size // 3:]
    lo, hi = chi2.interval(0.99, 3 * m.size)
    assert lo / m.size <= m.mean() <= hi / m.size, m.mean()


def test_gates_false_rejections_match_its_chi2_level():
    """At the levels the guidance uses. (At 0.95 the rate is about twice 5 %: a rejected true fix is the
    one with the largest innovation, so the filter loses exactly the information that would correct
    it, and one rejection makes the next likelier — the truncation's feedback, negligible at 0.99.)"""
    runs, steps = 40, 150
    for gate in (0.99, 0.999):
        _, nis, rejected, *_ = _monte_carlo(runs, steps, seed=200, gate=gate)
        n = nis.size
        lo, hi = binom.interval(0.999, n, 1 - gate)
        assert lo <= rejected <= hi, (gate, rejected, n)


def test_outliers_are_rejected_and_the_filter_stays_consistent():
    """On a confirmed track (acquisition is the guidance's confirmation, not this gate's: against a
    prior of metres an outlier passes the gate, and a filter pulled off by one then gates out the truth)."""
    nees, _, true_rejected, outliers, fused = _monte_carlo(40, 150, seed=300, outlier_prob=0.1, P0=CONFIRMED)
    assert outliers > 300
    # an outlier uniform in a 5 m disc falls inside the 0.999 gate (radius ≈ 4σ ≈ 0.5 m) about 1 % of the time
    assert fused / outliers < 0.03, (fused, outliers)
    late = nees[:, 40:]
    assert late.mean() < 1.3 * tf.N


def test_latency_is_compensated_by_fusing_at_the_measurement_time():
    """A pad closing at 6 m/s on a turn, fixes 150 ms late: fused at their own times the estimate at
    the control time has no lag; fused as if measured on arrival it lags by v × latency."""
    latency = 3   # fix periods: 150 ms
    runs, steps = 30, 100
    A, B, Qc = MODEL.matrices(OMEGA)
    d = discretise(A, B, Qc, DT)
    errors = {"measurement time": [], "arrival time": []}
    for k in range(runs):
        g = rng.stream(400 + k, "test.target_filter.latency")
        x = np.zeros(tf.N)
        x[3] = 6.0
        filters = {}
        for name in errors:
            filters[name] = tf.RelativeTargetFilter(MODEL, tf.Inputs(), 0.0, x, np.diag([1.0] * 3 + [1.0] * 3 + [0.5] * 3 + BETA))
            filters[name].inputs.set(0.0, np.zeros(3), OMEGA)
        queue = []
        for i in range(steps):
            x = _truth_step(x, d, g)
            t = (i + 1) * DT
            queue.append((t, x[:3] + np.linalg.cholesky(R) @ g.standard_normal(3)))
            if len(queue) > latency:
                tm, z = queue.pop(0)
                filters["measurement time"].fuse(tm, z, R, gated=False)
                filters["arrival time"].fuse(t, z, R, gated=False)
            if i > 40:
                for name, f in filters.items():
                    xe, _ = f.at(t)
                    v = x[3:5] / np.linalg.norm(x[3:5])
                    errors[name].append(float((x[:2] - xe[:2]) @ v))   # along the relative velocity
    on_time = np.array(errors["measurement time"])
    late = np.array(errors["arrival time"])
    speed = 6.0
    assert abs(on_time.mean()) < 0.03, on_time.mean()
    assert late.mean() > 0.5 * speed * latency * DT, late.mean()   # ≈ 0.9 m expected: a real lag


def test_out_of_sequence_fixes_give_the_in_order_estimate():
    g = rng.stream(7, "test.target_filter.oos")
    P0 = np.diag([4.0] * 3 + [1.0] * 3 + [0.5] * 3 + BETA)
    fixes = [((i + 1) * DT, g.standard_normal(3) * 0.3 + [0.1 * i, 0.0, 5.0]) for i in range(12)]
    a = tf.RelativeTargetFilter(MODEL, tf.Inputs(), 0.0, np.zeros(tf.N), P0)
    b = tf.RelativeTargetFilter(MODEL, tf.Inputs(), 0.0, np.zeros(tf.N), P0)
    for f in (a, b):
        f.inputs.set(0.0, [0.1, -0.2, 0.0], OMEGA)
        f.inputs.set(0.31, [0.3, 0.1, 0.0], OMEGA)
    for t, z in fixes:
        a.fuse(t, z, R, gated=False)
    order = [0, 1, 3, 2, 4, 7, 5, 6, 8, 11, 9, 10]
    for i in order:
        b.fuse(fixes[i][0], fixes[i][1], R, gated=False)
    xa, Pa = a.at(1.0)
    xb, Pb = b.at(1.0)
    assert np.allclose(xa, xb, rtol=0, atol=1e-10) and np.allclose(Pa, Pb, rtol=0, atol=1e-10)
    assert b.fused == a.fused == 12


def test_peek_gives_at_s_answer_and_leaves_the_next_ones_alone():
    """A recorder peeks at the filter at the world's t, a hair from the guidance's: the filter's
    later answers must be those of a filter nobody peeked at, to the bit."""
    P0 = np.diag([4.0] * 3 + [1.0] * 3 + [0.5] * 3 + BETA)
    a = tf.RelativeTargetFilter(MODEL, tf.Inputs(), 0.0, np.zeros(tf.N), P0)
    b = tf.RelativeTargetFilter(MODEL, tf.Inputs(), 0.0, np.zeros(tf.N), P0)
    for f in (a, b):
        f.inputs.set(0.0, [0.1, -0.2, 0.0], OMEGA)
        f.fuse(DT, np.array([0.2, 0.1, 5.0]), R, gated=False)
    for k in range(2, 200):   # past 2 × the horizon, where at() settles the delayed state
        t = k * DT
        xa, Pa = a.at(t)
        xp, Pp = b.peek(t * (1 + 1e-15))
        xb, Pb = b.at(t)
        assert xa.tobytes() == xb.tobytes() and Pa.tobytes() == Pb.tobytes()
        assert np.allclose(xp, xb, rtol=0, atol=1e-9) and np.allclose(Pp, Pb, rtol=0, atol=1e-9)


def test_a_fix_older_than_the_buffer_is_refused_and_counted():
    f = tf.RelativeTargetFilter(MODEL, tf.Inputs(), 10.0, np.zeros(tf.N), np.eye(tf.N))
    f.inputs.set(10.0, np.zeros(3), OMEGA)
    assert not f.fuse(9.0, np.zeros(3), R).accepted
    assert f.rejected == 1 and f.fused == 0


@pytest.mark.parametrize("name, q", [
    ("circle", [500.0, 0.0, 100.0, 1.5707963, 33.0, 500.0]),
    ("orbit", [500.0, 0.0, 100.0, 1.5707963, 24.0, -500.0, 6.0, 0.0]),
    ("schedule", [500.0, 0.0, 100.0, 1.5707963, 33.0, 500.0, 6.0, 0.0]),
])
def test_prior_jacobian_matches_finite_differences_in_q(name, q):
    model = loiter.get(name)
    q = np.array(q)
    t = 160.0
    J = tf.pad_jacobian(model, q, t)
    fd = np.empty_like(J)
    for j in range(q.size):
        h = 1e-6 * max(1.0, abs(q[j]))
        rows = []
        for s in (+1, -1):
            qq = q.copy()
            qq[j] += s * h
            pos, vel, _ = model.kinematics(qq, np.array([t]))
            rows.append(np.concatenate([pos[0], vel[0]]))
        fd[:, j] = (rows[0] - rows[1]) / (2 * h)
    assert np.allclose(J, fd, rtol=1e-5, atol=1e-5), np.abs(J - fd).max()


def test_turn_rate_of_a_circle_is_v_over_rho():
    path = loiter.path("circle", [500.0, 0.0, 100.0, 1.5707963, 33.0, -500.0])
    assert tf.turn_rate(path, 37.0) == pytest.approx(33.0 / -500.0, rel=1e-9)
