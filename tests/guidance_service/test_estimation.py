"""The aircraft estimator (P1b, P1c): exact recovery, the Cramér–Rao bound by seeded Monte Carlo, the
initial guess, and clear errors for histories that do not determine the circle."""

import math

import numpy as np
import pytest
from scipy import linalg, stats
from scipy.optimize import least_squares

from guidance_service import estimation
from harness import montecarlo
from roost import circle, scenario
from sitl import history
from tests.support import SCENARIOS

CASES = ["scenario1", "scenario2", "scenario3", "left_late_uneven", "short_arc"]


def _load(name):
    return scenario.load(SCENARIOS / f"{name}.yaml")


def _rel_err(q_hat, q):
    e = montecarlo.error(q_hat, q)
    return np.abs(e) / np.maximum(np.abs(q), 1.0)


# --------------------------------------------------------------------------------------------------
# Perfect data
# --------------------------------------------------------------------------------------------------


@pytest.mark.parametrize("name", ["scenario1", "left_late_uneven", "short_arc"])
@pytest.mark.parametrize("sigma", [None, np.zeros(4), np.array([1e-9, 0.0, 1e-9, 0.0])],
                         ids=["nominal", "zero", "mixed"])
def test_perfect_data_recovers_q_exactly(name, sigma):
    scn = _load(name)
    q = scn.aircraft.q
    t = history.sample_times(scn)
    Y = circle.measure(q, t)
    Y[:, 3] = circle.wrap_angle(Y[:, 3])
    sigma = scn.history.noise_std.vector if sigma is None else sigma
    # From the automatic guess, and from a guess 2 % off in every parameter (so Gauss–Newton works).
    for q0 in (None, q * np.array([1.02, 1, 0.98, 1.02, 0.98, 1.02]) + [3, -3, 0, 0, 0, 0]):
        f = estimation.fit(t, Y, sigma, q0=q0)
        assert f.converged
        assert _rel_err(f.q, q).max() <= 1e-8, (f.q, q)
    assert -math.pi < f.q[3] <= math.pi


def test_late_history_reports_the_state_at_t0_and_wrapped_psi0():
    scn = _load("left_late_uneven")
    q = scn.aircraft.q.copy()
    q[3] = 3.0 + 2 * math.pi          # the same circle, ψ0 given on another branch
    t = history.sample_times(scn)
    assert t[0] >= 400
    Y = circle.measure(q, t)
    Y[:, 3] = circle.wrap_angle(Y[:, 3])
    f = estimation.fit(t, Y, np.array([2.7, 2.7, 1.2, 0.02]))
    assert f.q[3] == pytest.approx(3.0, abs=1e-9)
    assert np.allclose(f.q[[0, 1, 2, 4, 5]], q[[0, 1, 2, 4, 5]], rtol=1e-10, atol=1e-8)


# --------------------------------------------------------------------------------------------------
# Invariances of the estimate
# --------------------------------------------------------------------------------------------------


def test_wrapping_order_and_reference_time_do_not_change_the_estimate():
    scn = _load("left_late_uneven")
    sigma = scn.history.noise_std.vector
    t, Y = history.measurements(scn)
    base = estimation.fit(t, Y, sigma)
    g = np.random.default_rng(5)
    Y2 = Y.copy()
    Y2[:, 3] += 2 * math.pi * g.integers(-3, 4, t.size)       # headings on arbitrary branches
    perm = g.permutation(t.size)                               # samples in any order
    for f in (estimation.fit(t, Y2, sigma), estimation.fit(t[perm], Y[perm], sigma),
              estimation.fit(t, Y, sigma, t_ref=0.0), estimation.fit(t, Y, sigma, t_ref=t[-1])):
        assert np.all(np.abs(montecarlo.error(f.q, base.q)) <= 1e-5 * base.std)
        d = np.sqrt(np.diag(base.cov))
        assert np.abs((f.cov - base.cov) / np.outer(d, d)).max() < 1e-4


def test_concurrent_fits_match_sequential_ones():
    # Each thread has its own evaluator buffers; histories of two sizes make them re-target and regrow.
    from concurrent.futures import ThreadPoolExecutor
    cases = []
    for name in ("scenario1", "scenario3"):
        scn = _load(name)
        cases += [(*history.measurements(scn, seed=k), scn.history.noise_std.vector) for k in range(6)]
    expected = [estimation.fit(t, Y, s) for t, Y, s in cases]
    with ThreadPoolExecutor(4) as pool:
        got = list(pool.map(lambda c: estimation.fit(*c), cases * 3))
    for f, e in zip(got, expected * 3):
        assert np.allclose(f.q, e.q, rtol=1e-12, atol=0) and np.allclose(f.cov, e.cov, rtol=1e-9, atol=0)
        assert f.chi2 == pytest.approx(e.chi2, rel=1e-12)


def test_covariance_is_the_crlb_at_the_estimate():
    scn = _load("scenario1")
    sigma = scn.history.noise_std.vector
    t, Y = history.measurements(scn)
    f = estimation.fit(t, Y, sigma)
    # The information about q at t = 0 computed directly, with no reference-time trick.
    J = circle.jacobian(f.q, t) / sigma[None, :, None]
    J = J.reshape(-1, 6)
    C = np.linalg.inv(J.T @ J)
    d = np.sqrt(np.diag(C))
    assert np.abs((f.cov - C) / np.outer(d, d)).max() < 1e-4
    assert f.chi2 == pytest.approx(np.sum((montecarlo.error(circle.measure(f.q, t), Y) / sigma) ** 2), rel=1e-9)
    assert f.dof == 4 * t.size - 6


def test_at_least_as_good_as_scipy_least_squares():
    scn = _load("scenario3")
    sigma = scn.history.noise_std.vector
    w = 1.0 / sigma
    for k in range(10):
        t, Y = history.measurements(scn, seed=100 + k)

        def fun(q, t=t, Y=Y):
            r = Y - circle.measure(q, t)
            r[:, 3] = circle.wrap_angle(r[:, 3])
            return (r * w).ravel()

        res = least_squares(fun, estimation.initial_guess(t, Y, sigma[3]),
                            jac=lambda q, t=t: (circle.jacobian(q, t) * -w[None, :, None]).reshape(-1, 6),
                            method="lm", xtol=1e-12, ftol=1e-12)
        f = estimation.fit(t, Y, sigma)
        assert f.chi2 <= 2 * res.cost * (1 + 1e-10)
        assert np.all(np.abs(montecarlo.error(f.q, res.x)) <= 1e-4 * f.std)


# --------------------------------------------------------------------------------------------------
# Monte Carlo against the Cramér–Rao bound
# --------------------------------------------------------------------------------------------------

RUNS = 400
# Five scenarios × six parameters are checked on fixed seeds, so each band is 99.9 % to keep the
# family's false-alarm rate near 3 %; a covariance 30 % off, or a bias of 0.2 σ, fails it.
_VAR_BAND = stats.chi2.ppf([0.0005, 0.9995], RUNS - 1) / (RUNS - 1)
_BIAS_Z = stats.norm.ppf(0.9995)


@pytest.fixture(scope="module")
def mc_results():
    return {name: montecarlo.run(_load(name), RUNS)[0] for name in CASES}


@pytest.mark.parametrize("name", CASES)
def test_errors_match_the_cramer_rao_bound(mc_results, name):
    s = mc_results[name]
    assert s.failures == 0 and s.runs == RUNS
    for p, st in s.params.items():
        assert _VAR_BAND[0] <= st.var_ratio <= _VAR_BAND[1], (p, st)
        assert abs(st.bias_sigma) <= _BIAS_Z / math.sqrt(RUNS), (p, st)


@pytest.mark.parametrize("name", CASES)
def test_nees_is_chi_square_6(mc_results, name):
    s = mc_results[name]
    lo, hi = stats.chi2.ppf([0.0005, 0.9995], 6 * RUNS) / RUNS
    assert lo <= s.nees_mean <= hi
    assert s.nees_interval == pytest.approx(tuple(stats.chi2.ppf([0.025, 0.975], 6 * RUNS) / RUNS))


def test_summary_statistics_on_known_gaussian_errors():
    g = np.random.default_rng(3)
    C = np.diag([4.0, 1.0, 0.25, 1e-4, 0.01, 9.0])
    err = g.multivariate_normal(np.zeros(6), C, 4000) + np.sqrt(np.diag(C)) * 0.5
    s = montecarlo.summarize(err, np.repeat(C[None], 4000, axis=0), C)
    for st in s.params.values():
        assert st.var_ratio == pytest.approx(1.0, abs=0.08)
        assert st.bias_sigma == pytest.approx(0.5, abs=0.05)
    assert s.nees_mean == pytest.approx(6 + 6 * 0.25, abs=0.2)   # the bias adds Σ (b/σ)² = 1.5


# --------------------------------------------------------------------------------------------------
# Initial guess
# --------------------------------------------------------------------------------------------------


def _eig_hyper(x, y):
    """The Hyper fit as the generalised eigenproblem M a = η N a, solved densely (test oracle). The
    fit is similarity invariant; centring and scaling only keep M well conditioned."""
    mx, my = x.mean(), y.mean()
    s = math.sqrt(np.mean((x - mx) ** 2 + (y - my) ** 2))
    x, y = (x - mx) / s, (y - my) / s
    z = x * x + y * y
    Z = np.column_stack([z, x, y, np.ones_like(x)])
    M = Z.T @ Z / x.size
    zm, xm, ym = z.mean(), x.mean(), y.mean()
    N = np.array([[8 * zm, 4 * xm, 4 * ym, 2], [4 * xm, 1, 0, 0], [4 * ym, 0, 1, 0], [2, 0, 0, 0]])
    w, V = linalg.eig(M, N)
    w = w.real
    k = np.argmin(np.where(w > -1e-12 * np.abs(w).max(), w, np.inf))
    A, B, C, D = V[:, k].real
    return (np.array([mx - s * B / (2 * A), my - s * C / (2 * A)]),
            s * math.sqrt(B * B + C * C - 4 * A * D) / (2 * abs(A)))


def test_hyper_fit_matches_its_eigenproblem_and_is_unbiased_where_kasa_is_not():
    g = np.random.default_rng(7)
    R, n, draws = 500.0, 50, 400
    bias_hyper, bias_kasa = [], []
    for k in range(draws):
        th = np.linspace(0, math.radians(20), n) + g.uniform(0, 2 * math.pi)
        x = 120 + R * np.cos(th) + 2.7 * g.standard_normal(n)
        y = -40 + R * np.sin(th) + 2.7 * g.standard_normal(n)
        c, r = estimation.hyper_circle(x, y)
        if k < 20:
            c_ref, r_ref = _eig_hyper(x, y)
            assert np.allclose(c, c_ref, rtol=1e-7) and r == pytest.approx(r_ref, rel=1e-7)
        bias_hyper.append(r - R)
        sol = np.linalg.lstsq(np.column_stack([x, y, np.ones(n)]), x * x + y * y, rcond=None)[0]
        bias_kasa.append(math.sqrt(sol[2] + sol[0] ** 2 / 4 + sol[1] ** 2 / 4) - R)
    # On a 20° arc Kåsa shrinks the circle by about half its radius; Hyper's mean is within a few
    # metres (its spread over the draws is ±80 m).
    assert np.mean(bias_kasa) < -150
    assert abs(np.mean(bias_hyper)) < 0.1 * abs(np.mean(bias_kasa))


@pytest.mark.parametrize("name", CASES)
def test_initial_guess_is_within_a_few_sigma(name):
    scn = _load(name)
    sigma = scn.history.noise_std.vector
    worst, iters = 0.0, []
    for k in range(30):
        t, Y = history.measurements(scn, seed=1000 + k)
        sd = np.sqrt(np.diag(estimation.crlb(scn.aircraft.q, t, sigma)))
        q0 = estimation.initial_guess(t, Y, sigma[3])
        worst = max(worst, np.max(np.abs(montecarlo.error(q0, scn.aircraft.q)) / sd))
        iters.append(estimation.fit(t, Y, sigma).iterations)
    assert worst < 25
    assert max(iters) <= 5


# --------------------------------------------------------------------------------------------------
# Degenerate input
# --------------------------------------------------------------------------------------------------

SIG = np.array([2.7, 2.7, 1.2, 0.02])


def _good(n=50):
    scn = _load("scenario1")
    t = np.linspace(0, 130, n)
    return t, circle.measure(scn.aircraft.q, t)


def _straight():
    t = np.linspace(0, 130, 50)
    g = np.random.default_rng(1)
    Y = np.column_stack([24 * t, 0 * t, 100 + 0 * t, 0 * t]) + g.standard_normal((50, 4)) * SIG
    return t, Y


def _nan():
    t, Y = _good()
    Y[7, 1] = np.nan
    return t, Y


DEGENERATE = [
    ("three samples", lambda: (_good(3)[0], _good(3)[1]), SIG, "need at least 4 samples, got 3"),
    ("shape", lambda: (_good()[0][:-1], _good()[1]), SIG, "49 sample times but 50 measurement rows"),
    ("columns", lambda: (_good()[0], _good()[1][:, :3]), SIG, "measurements must have shape (N, 4)"),
    ("zero span", lambda: (np.full(50, 12.0), _good()[1]), SIG, "span zero time"),
    ("nan", _nan, SIG, "measurement 7 (y) is not finite"),
    ("inf time", lambda: (np.r_[_good()[0][:-1], np.inf], _good()[1]), SIG, "sample time 49 is not finite"),
    ("straight", _straight, SIG, "straight-line history"),
    ("straight exact", lambda: (np.linspace(0, 130, 50),
                                np.column_stack([24 * np.linspace(0, 130, 50), np.zeros((50, 2)) + [0, 100],
                                                 np.zeros(50)])), np.zeros(4), "straight-line history"),
    ("negative sigma", _good, np.array([2.7, -1, 1.2, 0.02]), "noise std of y must be finite and >= 0"),
    ("nan sigma", _good, np.array([2.7, 2.7, np.nan, 0.02]), "noise std of z must be finite and >= 0"),
    ("sigma shape", _good, np.array([2.7, 2.7, 1.2]), "noise std must have 4 entries"),
]


@pytest.mark.parametrize("label,make,sigma,message", DEGENERATE, ids=[d[0] for d in DEGENERATE])
def test_degenerate_histories_raise_one_line_errors(label, make, sigma, message):
    t, Y = make()
    with pytest.raises(estimation.EstimationError) as exc:
        estimation.fit(t, Y, sigma)
    assert message in str(exc.value) and "\n" not in str(exc.value)


def test_non_convergence_is_an_error_or_flagged():
    t, Y = _good()
    Y = Y + np.random.default_rng(0).standard_normal(Y.shape) * SIG
    with pytest.raises(estimation.EstimationError, match="did not converge in 1 iterations"):
        estimation.fit(t, Y, SIG, max_iter=1)
    f = estimation.fit(t, Y, SIG, max_iter=1, strict=False)
    assert not f.converged and f.iterations == 1
