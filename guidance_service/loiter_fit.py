"""Any loiter model from the broadcast history, and the choice among them.

:func:`fit` is the maximum-likelihood estimate of one model of :mod:`roost.loiter` — ``circle``
(six parameters), ``drift`` or ``orbit`` (eight: the circle's, the airspeed instead of the ground
speed, and the wind's horizontal components) — with its covariance (JᵀR⁻¹J)⁻¹ at the estimate (the
Cramér–Rao bound there, :func:`crlb` at the truth). The measured channels are the broadcast's
[x, y, z, ψ] and, when the history carries the aircraft's noisy ground velocity (σ given for it),
[v_x, v_y, v_z] too. The circle on positions and headings alone is exactly
:func:`guidance_service.estimation.fit` (the problem set's estimator, its numbers unchanged).

As there, the fit is done for the state at a reference time inside the history (its mean time) and
mapped exactly to t = 0 (every model is a flow: :meth:`roost.loiter.LoiterModel.shift`), by the same
solver (:mod:`guidance_service.least_squares`) and into the same result type
(:class:`guidance_service.fit_result.LoiterFit`).

Initialisation, from the circle's (heading regression + Hyper circle fit), no hand-picked numbers:

- drift: with the yaw φ(τ) from the heading regression, x = c_x + ρ sin φ + w_x τ and
  y = c_y − ρ cos φ + w_y τ are linear in (c_x, c_y, ρ, w_x, w_y): one least-squares solve;
- orbit: the ground track is the circle the Hyper fit finds, and to first order in w/v the time to
  reach the course χ is τ = τ0 + (ρ/v) χ − (ρ/v²)(w_x sin χ − w_y cos χ): a linear regression of the
  sample times on the courses read off the circle gives v and w.

Each wind model is also started from the circle with no wind, and the better converged fit kept.

:func:`select` fits every model and keeps the one with the smallest Bayesian information criterion,
BIC = χ² + k ln n (k parameters, n scalar measurements), but takes a richer model over the simplest
(the circle) only on very strong evidence: a BIC lower by more than ``EVIDENCE`` = 10 (Kass &
Raftery 1995, "Bayes factors", their scale for 2 ln B). The models are nested (no wind: the circle),
so in calm air a wind model lowers χ² by about a χ²₂ variable; with n = 200 it must lower it by
2 ln n + 10 = 20.6, which happens with probability e^{−10.3} ≈ 3·10⁻⁵, while a wind of 3 m/s lowers
it by thousands. Plain BIC (a margin of 0) picks a wind model in about 1 % of calm histories, and each
such pick doubles the prediction's σ for nothing; AIC's penalty would do it in 13.5 %.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

from guidance_service import estimation, least_squares
from guidance_service.estimation import EstimationError
from guidance_service.fit_result import LoiterFit
from roost import circle, loiter

CRITERION = "BIC"
EVIDENCE = 10.0     # a richer model needs a BIC this much lower: "very strong" evidence (Kass & Raftery 1995)


@dataclass(frozen=True)
class Selection:
    """Every candidate's fit (or why it failed) and the chosen one."""

    fits: dict                               # name -> LoiterFit
    failed: dict = field(default_factory=dict)   # name -> reason
    chosen: str = "circle"

    @property
    def best(self) -> LoiterFit:
        return self.fits[self.chosen]

    def as_dict(self) -> dict:
        return {"criterion": CRITERION, "chosen": self.chosen,
                "candidates": {name: {"chi2": f.chi2, "dof": f.dof, "bic": f.bic, "converged": f.converged}
                               for name, f in self.fits.items()},
                "failed": dict(self.failed)}


def _channels(Y: np.ndarray, sigma) -> tuple[tuple[int, ...], np.ndarray]:
    sigma = np.asarray(sigma, float)
    if sigma.shape == (4,):
        return loiter.MEASURED, sigma
    if sigma.shape == (7,):
        if Y.shape[1] < 7:
            raise EstimationError(f"velocity noise given but the history has no velocity columns "
                                  f"(shape {Y.shape})")
        return loiter.MEASURED_WITH_VELOCITY, sigma
    raise EstimationError(f"noise std must have 4 (x, y, z, psi) or 7 (… vx, vy, vz) entries, got {sigma.size}")


def _sorted(t, Y) -> tuple[np.ndarray, np.ndarray]:
    """The history checked as the circle's estimator checks it, in time order; Y may carry velocity."""
    t, Y = np.asarray(t, float), np.asarray(Y, float)
    if Y.ndim != 2 or Y.shape[1] not in (4, 7):
        raise EstimationError(f"measurements must have shape (N, 4) [x, y, z, psi] or (N, 7) [... vx, vy, vz], "
                              f"got {Y.shape}")
    if Y.shape[1] == 7 and t.shape == (Y.shape[0],):
        if not np.isfinite(Y[:, 4:]).all():
            raise EstimationError(f"measurement {int(np.argwhere(~np.isfinite(Y[:, 4:]))[0, 0])} (velocity) is not finite")
        order = np.argsort(t, kind="stable")
        t, Y = t[order], Y[order]
    t4, Y4 = estimation.check_history(t, Y[:, :4])
    return t4, (np.column_stack([Y4, Y[:, 4:]]) if Y.shape[1] == 7 else Y4)


def effective_sigma(sigma) -> np.ndarray:
    """Per-channel σ (4 or 7 entries) with zeros floored as in the circle's estimator
    (:func:`guidance_service.estimation.effective_sigma`), per group (positions and heading; velocity)."""
    sigma = np.asarray(sigma, float)
    out = estimation.effective_sigma(sigma[:4])
    if sigma.size == 7:
        if not (np.isfinite(sigma[4:]).all() and (sigma[4:] >= 0).all()):
            raise EstimationError(f"noise std of the velocity must be finite and >= 0, got {sigma[4:]}")
        pos = [a for a in sigma[4:] if a > 0]
        floor = estimation.SIGMA_FLOOR * min(pos) if pos else 1.0
        out = np.r_[out, [a if a > 0 else floor for a in sigma[4:]]]
    return out


class _Problem:
    """Whitened residuals and Jacobian of one history for one model, at the reference time."""

    def __init__(self, model: loiter.LoiterModel, tau, Y, sigma, channels):
        self.model, self.tau, self.ch = model, tau, list(channels)
        self.k = 1.0 / sigma
        self.sigma = sigma
        self.Y = np.array(Y[:, self.ch], float)

    def set_headings(self, psi) -> None:
        self.Y[:, 3] = psi

    def residual(self, q) -> np.ndarray:
        H, _ = self.model.evaluate(q, self.tau, jacobian=False)
        return (self.Y - H[:, self.ch]) * self.k

    def anchor(self, q) -> bool:
        r = self.residual(q)[:, 3]
        off = np.abs(r) > math.pi * self.k[3]
        if off.any():
            d = r[off] * self.sigma[3]
            self.Y[off, 3] -= d - circle.wrap_angle(d)
            return True
        return False

    def chi2_by_channel(self, q) -> np.ndarray:
        r = self.residual(q)
        return (r * r).sum(axis=0)

    def feasible(self, q_new, q) -> bool:
        return self.model.feasible(q_new) and float(q_new[5]) * float(q[5]) > 0

    def evaluate(self, q):
        H, J = self.model.evaluate(q, self.tau)
        r = ((self.Y - H[:, self.ch]) * self.k).ravel()
        Jw = (J[:, self.ch, :] * self.k[None, :, None]).reshape(-1, self.model.size)
        return Jw.T @ Jw, Jw.T @ r, float(r @ r)


def _drift_start(tau, Y, q6) -> np.ndarray | None:
    """Linear least squares for the drift given the heading regression's yaw (module docstring)."""
    _, _, _, psi, v, rho = q6
    phi = psi + (v / rho) * tau
    n = tau.size
    A = np.zeros((2 * n, 5))
    A[:n, 0], A[:n, 2], A[:n, 3] = 1.0, np.sin(phi), tau
    A[n:, 1], A[n:, 2], A[n:, 4] = 1.0, -np.cos(phi), tau
    sol, *_ = np.linalg.lstsq(A, np.r_[Y[:, 0], Y[:, 1]], rcond=None)
    cx, cy, rho_d, wx, wy = sol
    v_d = (v / rho) * rho_d
    if not (v_d > 0 and np.isfinite(sol).all()):
        return None
    return np.array([cx + rho_d * math.sin(psi), cy - rho_d * math.cos(psi), q6[2], psi, v_d, rho_d, wx, wy])


def _orbit_start(tau, Y, q6) -> np.ndarray | None:
    """Regression of the sample times on the courses read off the circle (module docstring)."""
    x0, y0, z0, psi, v, rho = q6
    cx, cy = x0 - rho * math.sin(psi), y0 + rho * math.cos(psi)
    chi = np.unwrap(np.arctan2((Y[:, 0] - cx) / rho, -(Y[:, 1] - cy) / rho))
    A = np.column_stack([np.ones_like(chi), chi, np.sin(chi), np.cos(chi)])
    (c0, b1, b2, b3), *_ = np.linalg.lstsq(A, tau, rcond=None)
    va = rho / b1
    if not (va > 0 and math.isfinite(va)):
        return None
    wx, wy = -b2 * va * va / rho, b3 * va * va / rho
    w = math.hypot(wx, wy)
    if w >= 0.8 * va:
        wx, wy = wx * 0.8 * va / w, wy * 0.8 * va / w
    c = float(chi[np.argmin(np.abs(tau))])
    for _ in range(20):                                  # the course at τ = 0
        c -= (c0 + b1 * c + b2 * math.sin(c) + b3 * math.cos(c)) / (b1 + b2 * math.cos(c) - b3 * math.sin(c))
    return np.array([cx + rho * math.sin(c), cy - rho * math.cos(c), z0, c, va, rho, wx, wy])


def fit(t, Y, sigma, model: str = "circle", *, max_iter: int = least_squares.MAX_ITER,
        strict: bool = True) -> LoiterFit:
    """Maximum-likelihood estimate of ``model`` from the samples ``t`` (N,) and ``Y`` (N, 4 or 7) with
    per-channel noise std ``sigma`` (4: positions and heading; 7: and the velocity)."""
    t, Y = _sorted(t, Y)
    channels, sigma = _channels(Y, sigma)
    if model == "circle" and channels == loiter.MEASURED:
        return estimation.fit(t, Y[:, :4], sigma, max_iter=max_iter, strict=strict)
    m = loiter.get(model)
    Y4 = Y[:, :4]
    sigma = effective_sigma(sigma)
    t_ref = estimation.reference_time(t)
    tau = t - t_ref
    q6, psi_u = estimation.guess_at(tau, Y4, float(sigma[3]))
    Yu = Y.copy()
    Yu[:, 3] = psi_u
    starts = [q6] if model == "circle" else [np.r_[q6, 0.0, 0.0]]
    if model == "drift":
        starts.insert(0, _drift_start(tau, Yu, q6))
    elif model == "orbit":
        starts.insert(0, _orbit_start(tau, Yu, q6))
    best = None
    for q in starts:
        if q is None or not m.feasible(q):
            continue
        prob = _Problem(m, tau, Yu, sigma, channels)
        try:
            sol = least_squares.solve(prob, q, max_iter)
            cost = float((prob.residual(sol.q) ** 2).sum())
        except (ValueError, FloatingPointError, np.linalg.LinAlgError):
            continue
        if best is None or (sol.converged, -cost) > (best[0].converged, -best[1]):
            best = (sol, cost, prob)
    if best is None:
        raise EstimationError(f"the {model} model could not be fitted from any start")
    sol, _, prob = best
    if not sol.converged and strict:
        raise EstimationError(f"the {model} fit did not converge in {sol.iterations} iterations")
    return estimation.result_at_zero(model, sol, prob, tau, t_ref, sigma, m.shift, m.shift_jacobian)


def select(t, Y, sigma, models=loiter.NAMES) -> Selection:
    """Fit every model; choose by the smallest BIC. EstimationError if none can be fitted."""
    fits, failed = {}, {}
    for name in models:
        try:
            fits[name] = fit(t, Y, sigma, name)
        except EstimationError as exc:
            failed[name] = str(exc)
    if not fits:
        reasons = set(failed.values())
        raise EstimationError(reasons.pop() if len(reasons) == 1 else
                              "no loiter model fits: " + "; ".join(f"{k}: {v}" for k, v in failed.items()))
    chosen = min(fits, key=lambda k: fits[k].bic)
    simplest = min(fits, key=lambda k: len(fits[k].q))
    if fits[chosen].bic > fits[simplest].bic - EVIDENCE:
        chosen = simplest
    return Selection(fits, failed, chosen)


def estimate(t, Y, sigma, model: str = "auto") -> tuple[LoiterFit, Selection | None]:
    """The fit the guidance flies on: ``model`` fixed, or the BIC choice with ``auto``."""
    if model == "auto":
        sel = select(t, Y, sigma)
        return sel.best, sel
    return fit(t, Y, sigma, model), None


def information(model: str, q, t, sigma) -> np.ndarray:
    """Fisher information JᵀR⁻¹J about q (at t = 0) of samples at ``t`` (σ of 4 or 7 channels)."""
    m = loiter.get(model)
    sigma = effective_sigma(sigma)
    ch = list(loiter.MEASURED if sigma.size == 4 else loiter.MEASURED_WITH_VELOCITY)
    J = (m.evaluate(np.asarray(q, float), t)[1][:, ch, :] / sigma[None, :, None]).reshape(-1, m.size)
    return J.T @ J


def crlb(model: str, q, t, sigma) -> np.ndarray:
    """Cramér–Rao bound on unbiased estimates of q (at t = 0), inverted at the reference time."""
    m = loiter.get(model)
    t = np.asarray(t, float)
    t_ref = estimation.reference_time(t)
    q_ref = m.shift(np.asarray(q, float), t_ref)
    M = m.shift_jacobian(q_ref, -t_ref)
    return M @ least_squares.covariance(information(model, q_ref, t - t_ref, sigma)) @ M.T
