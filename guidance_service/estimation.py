"""The aircraft's circle from its broadcast history (docs/problem.md, Problems 1b, 1c): initialisation,
maximum likelihood, covariance.

Measurements y_i = h(q, t_i) + ξ_i, ξ_i ~ N(0, diag(σx², σy², σz², σψ²)), h from :mod:`roost.circle`.
The maximum-likelihood estimate minimises χ²(q) = Σ_i Σ_c ((y_ic − h_c(q, t_i)) / σ_c)², the heading
residual wrapped to (−π, π] (a receiver sees ψ wrapped). Its covariance to first order is the
Cramér–Rao bound at the estimate, (Jᵀ R⁻¹ J)⁻¹.

1. Initial guess, no hand-picked numbers: the heading, unwrapped in time order, regressed on time
   gives ψ and ω = v/ρ; a Hyper algebraic circle fit of (x, y) gives the centre and radius R (Kåsa's
   fit is biased towards small circles on short arcs; Hyper has no essential bias); the turn sense is
   sign(ω); ρ = sign(ω) R, v = |ω| R.
2. Gauss–Newton with a Levenberg–Marquardt fallback on the whitened residuals of all four channels.
   The fit is done for the state at a reference time t_ref inside the history (its mean time): for a
   late history the t = 0 parameters are an extrapolation, strongly correlated (the scaled normal
   matrix of the t = 400…530 s test history is 200× worse conditioned at t = 0). The circle model is
   a flow, so q(0) = [h(q_ref, −t_ref), v, ρ] exactly, and the covariance is carried over by that
   map's Jacobian.
3. Convergence is measured in standard deviations of the estimate: the step's Mahalanobis length
   √(Δᵀ A Δ) (A = Jᵀ R⁻¹ J) and the distance still to go predicted from it (the solver of
   :mod:`guidance_service.least_squares`, which every loiter fit shares), not a vector comparison.

A zero σ means "far more precise than the other channels": it is replaced by ``SIGMA_FLOOR`` × the
smallest positive σ (by 1 when all are zero: with perfect data any equal weights give the same
answer). The covariance is then that of the floored σ.
"""

from __future__ import annotations

import math
import threading

import numpy as np

from guidance_service import least_squares
from guidance_service.fit_result import LoiterFit
from guidance_service.least_squares import MAX_ITER, EstimationError  # EstimationError: what callers catch
from roost import circle

SIGMA_FLOOR = 1e-3       # a zero σ becomes this fraction of the smallest positive σ
MIN_TURN_SE = 5.0        # the heading must turn at least this many standard errors over the history
MIN_TURN_RAD = 1e-6      # ... and at least this much (for exact data, whose standard error is ~0)


# --------------------------------------------------------------------------------------------------
# Input checks
# --------------------------------------------------------------------------------------------------


def check_history(t, Y) -> tuple[np.ndarray, np.ndarray]:
    """The sample times (N,) and measurements (N, 4) [x, y, z, ψ] checked, in time order;
    EstimationError naming the first thing wrong."""
    t = np.asarray(t, dtype=float)
    Y = np.asarray(Y, dtype=float)
    if t.ndim != 1:
        raise EstimationError(f"sample times must be a 1-D array, got shape {t.shape}")
    if Y.ndim != 2 or Y.shape[1] != 4:
        raise EstimationError(f"measurements must have shape (N, 4) [x, y, z, psi], got {Y.shape}")
    if Y.shape[0] != t.size:
        raise EstimationError(f"{t.size} sample times but {Y.shape[0]} measurement rows")
    if t.size < 4:
        raise EstimationError(f"need at least 4 samples, got {t.size}")
    if not np.isfinite(t).all():
        raise EstimationError(f"sample time {int(np.flatnonzero(~np.isfinite(t))[0])} is not finite")
    if not np.isfinite(Y).all():
        i, c = np.argwhere(~np.isfinite(Y))[0]
        raise EstimationError(f"measurement {i} ({circle.CHANNELS[c]}) is not finite")
    if (t[1:] < t[:-1]).any():
        order = np.argsort(t, kind="stable")
        t, Y = t[order], Y[order]
    span = float(t[-1] - t[0])
    if not span > 1e-9 * max(1.0, abs(float(t[0])), abs(float(t[-1]))):
        raise EstimationError(f"the sample times span zero time (all at t = {t[0]:g} s)")
    return t, Y


def effective_sigma(sigma) -> np.ndarray:
    """Per-channel σ with zeros floored (see the module docstring); rejects negative or non-finite σ."""
    s = np.asarray(sigma, dtype=float)
    if s.shape != (4,):
        raise EstimationError(f"noise std must have 4 entries (x, y, z, psi), got shape {s.shape}")
    v = s.tolist()
    for i in range(4):
        if not (math.isfinite(v[i]) and v[i] >= 0):
            raise EstimationError(f"noise std of {circle.CHANNELS[i]} must be finite and >= 0, got {s[i]}")
    if 0.0 in v:
        pos = [a for a in v if a > 0]
        floor = SIGMA_FLOOR * min(pos) if pos else 1.0
        return np.array([a if a > 0 else floor for a in v])
    return s


# --------------------------------------------------------------------------------------------------
# Initial guess
# --------------------------------------------------------------------------------------------------


def hyper_circle(x, y) -> tuple[np.ndarray, float]:
    """Algebraic circle fit of points (x, y) with the Hyper constraint (Al-Sharadqa & Chernov 2009):
    centre (2,) and radius.

    The circle A z + B x + C y + D = 0 (z = x² + y²) minimises aᵀ M a, M the moment matrix of
    [z, x, y, 1], subject to aᵀ N a = 1 with N = 2 N_Taubin − N_Pratt, which removes the essential
    bias of the algebraic fits. With the data centred and scaled so that mean z = 1, eliminating D
    (D = (2η − 1) A from the last row of M a = η N a) leaves the symmetric 3×3 pencil K(η) (A, B, C) = 0;
    the solution is the smallest non-negative root of det K(η), which Newton's method reaches
    monotonically from η = 0.
    """
    x, y = np.asarray(x, dtype=float), np.asarray(y, dtype=float)
    n = x.size
    mx, my = float(x.sum()) / n, float(y.sum()) / n
    P = np.empty((3, n))
    _circle_rows(np.stack([x, y]), mx, my, P)
    (sxx, sxy, sxz), (_, syy, syz), (_, _, szz) = (P @ P.copy().T).tolist()
    centre, radius = _hyper_from_moments(n, mx, my, sxx, sxy, sxz, syy, syz, szz)
    return np.array(centre), radius


def _circle_rows(xy: np.ndarray, mx: float, my: float, P: np.ndarray) -> None:
    """P[:3] = centred x, centred y, z = x² + y² of the centred points, from xy (2, N)."""
    np.subtract(xy, np.array([[mx], [my]]), out=P[:2])
    np.multiply(P[0], P[0], out=P[2])
    P[2] += P[1] * P[1]


def _hyper_from_moments(n, mx, my, sxx, sxy, sxz, syy, syz, szz) -> tuple[np.ndarray, float]:
    """:func:`hyper_circle` from the means and the second moments (sums) of centred x, y and z."""
    s2 = (sxx + syy) / n
    if not s2 > 0:
        raise EstimationError("all positions are the same point: no circle can be fitted")
    n = n * s2
    # Moments of the centred data scaled by s = √s2 (so that mean z = 1).
    mxx, myy, mxy = sxx / n, syy / n, sxy / n
    mxz, myz, mzz = sxz / (n * s2 ** 0.5), syz / (n * s2 ** 0.5), szz / (n * s2)
    var_z = mzz - 1.0
    eta = 0.0
    for _ in range(100):
        k11 = var_z - 4.0 * eta - 4.0 * eta * eta
        k22, k33 = mxx - eta, myy - eta
        a = k22 * k33 - mxy * mxy
        p = k11 * a - mxz * mxz * k33 + 2.0 * mxz * myz * mxy - myz * myz * k22
        dp = (-4.0 - 8.0 * eta) * a - k11 * (k22 + k33) + mxz * mxz + myz * myz
        if dp == 0.0:
            break
        step = p / dp
        eta -= step
        if abs(step) <= 1e-15 * (1.0 + eta):
            break
    k22, k33 = mxx - eta, myy - eta
    a = k22 * k33 - mxy * mxy
    if not (eta >= -1e-12 and math.isfinite(eta) and abs(a) > 1e-15):
        raise EstimationError("the positions admit no circle fit (they lie on a straight line or a point)")
    b = -(mxz * k33 - myz * mxy) / a          # with A = 1
    c = -(myz * k22 - mxz * mxy) / a
    r2 = 0.25 * (b * b + c * c) + 1.0 - 2.0 * eta
    if not (r2 > 0 and r2 < 1e16):
        raise EstimationError("the positions lie on a straight line: the turn radius is not identifiable")
    s = math.sqrt(s2)
    return (mx - 0.5 * b * s, my - 0.5 * c * s), math.sqrt(r2) * s


def _unwrap(psi: np.ndarray, out: np.ndarray) -> np.ndarray:
    """Headings made continuous, into ``out``: each step from one sample to the next taken to
    (−π, π] by whole turns (np.unwrap's rule, in fewer passes)."""
    turns = np.subtract(psi[1:], psi[:-1])
    turns *= 1.0 / (2 * math.pi)
    np.rint(turns, out=turns)                          # to nearest, ties to even: np.round's rule
    out[...] = psi
    if turns.any():
        np.cumsum(turns, out=turns)
        turns *= 2 * math.pi
        out[1:] -= turns
    return out


def check_turn(omega: float, se_omega: float, span: float) -> None:
    """EstimationError unless the heading turns by enough standard errors over the history (the turn
    rate ω ± se_omega over ``span`` s) for the turn radius to be identifiable."""
    turn, se_turn = abs(omega) * span, se_omega * span
    if not (turn > MIN_TURN_SE * se_turn and turn > MIN_TURN_RAD):
        raise EstimationError(
            f"straight-line history: the heading turns {turn:.3g} rad over {span:.3g} s, less than "
            f"{MIN_TURN_SE:g} standard errors ({MIN_TURN_SE * se_turn:.3g} rad); the turn radius is not identifiable")


def guess_at(tau, Y, sigma_psi) -> tuple[np.ndarray, np.ndarray]:
    """Initial guess of the state at τ = 0 (the reference time), and the unwrapped headings.

    Heading: unwrapped ψ regressed on τ gives ψ(0) and ω; the straight-line check uses the smaller of
    σψ and the regression's own scatter for its standard error (this early check only keeps
    Gauss–Newton off straight lines; the fit's covariance has the last word). Position: the Hyper
    circle fit. The moments of both come from one product."""
    n = tau.size
    P = np.empty((5, n))       # centred x, y; z = x² + y²; centred τ; unwrapped ψ
    sx, sy, sz, _ = Y.sum(axis=0).tolist()
    mx, my = sx / n, sy / n
    _circle_rows(Y.T[:2], mx, my, P)
    tm = float(tau.sum()) / n
    np.subtract(tau, tm, out=P[3])
    psi_u = _unwrap(Y[:, 3], P[4])
    G = (P @ P.copy().T).tolist()
    (sxx, sxy, sxz), (syy, syz), szz = G[0][:3], G[1][1:3], G[2][2]
    stt, stp = G[3][3], G[3][4]
    pm = float(psi_u.sum()) / n
    omega = stp / stt
    psi_ref = pm - omega * tm
    e = np.multiply(tau, omega)
    np.subtract(psi_u, e, out=e)
    e -= psi_ref
    scatter = math.sqrt(float(e @ e) / (n - 2))
    check_turn(omega, min(sigma_psi, scatter) / math.sqrt(stt), float(tau[-1] - tau[0]))
    (cx, cy), R = _hyper_from_moments(n, mx, my, sxx, sxy, sxz, syy, syz, szz)
    rho = math.copysign(R, omega)
    q = np.array([cx + rho * math.sin(psi_ref), cy - rho * math.cos(psi_ref), sz / n, psi_ref,
                  abs(omega) * R, rho])
    return q, psi_u.copy()


def _shift(q_ref: np.ndarray, dt: float) -> np.ndarray:
    """The circle's state dt seconds after the state q_ref (exact: the model is a flow)."""
    out = q_ref.copy()
    out[:4] = circle.measure_at(q_ref, dt)
    return out


def _shift_jacobian(q_ref: np.ndarray, dt: float) -> np.ndarray:
    """∂ _shift(q_ref, dt) / ∂ q_ref."""
    M = np.eye(6)
    M[:4] = circle.jacobian_at(q_ref, dt)
    return M


def reference_time(t: np.ndarray) -> float:
    """The reference time of the fits' parametrisation: the history's mean time."""
    return float(t.sum() / t.size)


def initial_guess(t, Y, sigma_psi: float = 0.0) -> np.ndarray:
    """Initial guess of q (the state at t = 0), ψ0 wrapped. ``sigma_psi`` only sets how much turn the
    straight-line check demands."""
    t, Y = check_history(t, Y)
    t_ref = reference_time(t)
    q = _shift(guess_at(t - t_ref, Y, float(sigma_psi))[0], -t_ref)
    q[3] = circle.wrap_angle(q[3])
    return q


# --------------------------------------------------------------------------------------------------
# Maximum likelihood
# --------------------------------------------------------------------------------------------------


class _Problem:
    """Whitened residuals and Jacobian of one history in the reference-time parametrisation.

    One buffer [J | r] (7, 4, N), whitened (each channel's rows × 1/σ), filled in place by
    :class:`roost.circle.Evaluator` (h and ∂h/∂q in one pass; row 6 then turned into the residual):
    a single product gives JᵀR⁻¹J, JᵀR⁻¹r and the cost.

    The headings are put on one branch, that of the model (ψ_i + 2πk_i nearest h_ψ(q, t_i)), so the
    iterations need no wrapping; :func:`fit` re-anchors them if the estimate ends off that branch.
    """

    def __init__(self, tau, Y, sigma):
        self.tau = tau
        self.sigma = sigma
        self.k = 1.0 / sigma
        self.ev = _evaluator(tau, self.k)
        self.buf = self.ev.buf
        self.flat = self.buf.reshape(7, -1)
        self.Yk = np.empty((4, tau.size))            # whitened measurements, channel-major
        np.multiply(Y.T, self.k[:, None], out=self.Yk)
        self.at = None                               # the q whose residual is in buf[6]

    def set_headings(self, psi) -> None:
        np.multiply(psi, self.k[3], out=self.Yk[3])
        self.at = None

    def residual(self, q) -> np.ndarray:
        """Whitened residuals (4, N) at q (a view, overwritten by the next evaluation)."""
        r = self.buf[6]
        if self.at is not q:
            self.ev.measure(q)
            np.subtract(self.Yk, r, out=r)
            self.at = q
        return r

    def anchor(self, q) -> bool:
        """Move the headings more than π from q's onto its branch; True if any moved."""
        r = self.residual(q)[3]
        off = np.abs(r) > math.pi * self.k[3]
        if off.any():
            d = r[off] * self.sigma[3]
            psi = self.Yk[3] * self.sigma[3]
            psi[off] -= d - circle.wrap_angle(d)
            self.set_headings(psi)
            return True
        return False

    def chi2_by_channel(self, q) -> np.ndarray:
        """Σ_i r_ic² per channel (4,), of the whitened residuals at q."""
        r = self.residual(q)
        return (r * r).sum(axis=1)

    @staticmethod
    def feasible(q_new, q) -> bool:
        v_new, rho_new = q_new[4:].tolist()
        return v_new > 0 and rho_new * float(q[5]) > 0

    def evaluate(self, q) -> tuple[np.ndarray, np.ndarray, float]:
        self.ev(q)
        r = self.buf[6]
        np.subtract(self.Yk, r, out=r)
        self.at = q
        a = self.flat
        G = a @ a.copy().T        # (a copy: numpy sends a @ a.T to syrk, three times slower at this size)
        return G[:6, :6], G[:6, 6], float(G[6, 6])


_LOCAL = threading.local()


def _evaluator(tau, k) -> circle.Evaluator:
    """This thread's evaluator for the last history size, re-targeted (its arrays outlive a fit, as
    nothing a fit returns refers to them; one per thread, so concurrent fits do not share it)."""
    ev = getattr(_LOCAL, "ev", None)
    if ev is None or ev.t.size != tau.size:
        ev = _LOCAL.ev = circle.Evaluator(tau, k)
    else:
        ev.reset(tau, k)
    return ev


def fit(t, Y, sigma, q0=None, *, t_ref: float | None = None, max_iter: int = MAX_ITER,
        strict: bool = True) -> LoiterFit:
    """Maximum-likelihood circle from samples ``t`` (N,) and measurements ``Y`` (N, 4) = [x, y, z, ψ]
    (ψ may be wrapped), with per-channel noise std ``sigma`` (4,): a :class:`LoiterFit` of the model
    ``circle``, with ``dof`` = 4N − 6.

    ``q0``: initial guess at t = 0 (default: :func:`initial_guess`). ``t_ref``: the reference time of
    the internal parametrisation (default: the history's mean time). ``strict``: raise
    :class:`EstimationError` on non-convergence (else return ``converged=False``).
    """
    t, Y = check_history(t, Y)
    sigma = effective_sigma(sigma)
    t_ref = reference_time(t) if t_ref is None else float(t_ref)
    tau = t - t_ref
    prob = _Problem(tau, Y, sigma)
    if q0 is None:
        q, psi_u = guess_at(tau, Y, float(sigma[3]))
        prob.set_headings(psi_u)
    else:
        q0 = np.asarray(q0, dtype=float)
        if q0.shape != (6,) or not np.isfinite(q0).all() or q0[4] <= 0 or q0[5] == 0:
            raise EstimationError(f"initial guess must be 6 finite numbers with v > 0, rho != 0, got {q0}")
        q = _shift(q0, t_ref)
        prob.anchor(q)
    sol = least_squares.solve(prob, q, max_iter)
    if not sol.converged and strict:
        raise EstimationError(f"the fit did not converge in {sol.iterations} iterations")
    return result_at_zero("circle", sol, prob, tau, t_ref, sigma, _shift, _shift_jacobian)


def result_at_zero(model: str, sol: least_squares.Solution, problem, tau, t_ref: float, sigma,
                   shift, shift_jacobian) -> LoiterFit:
    """The fit of any loiter model (q[4], q[5] = v, ρ) at t = 0 from the solver's ``sol`` at the
    reference time ``t_ref`` (the samples at ``tau`` = t − t_ref, noise std ``sigma`` per channel):
    the turn checked against its standard error (:func:`check_turn`), q and the covariance mapped by
    the flow's ``shift`` and ``shift_jacobian`` (ψ0 wrapped), the residual statistics from
    ``problem.chi2_by_channel``."""
    cov_ref = least_squares.covariance(sol.information)
    q = sol.q
    v, rho = float(q[4]), float(q[5])
    omega, span = v / rho, float(tau[-1] - tau[0])
    (c_vv, c_vr), (_, c_rr) = cov_ref[4:6, 4:6].tolist()   # var ω = g C gᵀ, g = (1, −ω) / ρ
    se_omega = math.sqrt(max((c_vv - 2 * omega * c_vr + omega * omega * c_rr) / (rho * rho), 0.0))
    check_turn(omega, se_omega, span)

    M = shift_jacobian(q, -t_ref)
    q_out = shift(q, -t_ref)
    q_out[3] = circle.wrap_angle(q_out[3])
    cov = M @ cov_ref @ M.T
    chi2_c = problem.chi2_by_channel(q)
    n = chi2_c.size * tau.size
    return LoiterFit(model, q_out, 0.5 * (cov + cov.T), sol.iterations, sol.converged,
                     np.sqrt(chi2_c / tau.size) * sigma, float(chi2_c.sum()), n - q.size, n)


def information(q, t, sigma) -> np.ndarray:
    """Fisher information Jᵀ R⁻¹ J about q of samples at times ``t`` (σ floored as in :func:`fit`)."""
    w = 1.0 / effective_sigma(sigma)
    J = (circle.jacobian(np.asarray(q, dtype=float), t) * w[None, :, None]).reshape(-1, 6)
    return J.T @ J


def crlb(q, t, sigma) -> np.ndarray:
    """Cramér–Rao bound (Jᵀ R⁻¹ J)⁻¹ on unbiased estimates of q (at t = 0) from samples at ``t``.
    Inverted in the reference-time parametrisation, as in :func:`fit`, and mapped back."""
    t = np.asarray(t, dtype=float)
    t_ref = reference_time(t)
    q_ref = _shift(np.asarray(q, dtype=float), t_ref)
    M = _shift_jacobian(q_ref, -t_ref)
    return M @ least_squares.covariance(information(q_ref, t - t_ref, sigma)) @ M.T
