"""Weighted nonlinear least squares, as every loiter fit solves it: Gauss–Newton with a
Levenberg–Marquardt fallback, convergence measured in standard deviations of the estimate, and the
covariance (JᵀR⁻¹J)⁻¹ from the Fisher information at the estimate.

A problem is anything with

- ``evaluate(q) -> (A, g, cost)``: A = JᵀR⁻¹J, g = JᵀR⁻¹r and cost = rᵀR⁻¹r at q, for the
  residual r = y − h(q) and its model's Jacobian J = ∂h/∂q (so that A Δ = g is the Gauss–Newton step);
- ``feasible(q_new, q) -> bool``: whether the step from q to q_new stays in the model's domain;
- ``anchor(q) -> bool``: put measurements that live on a circle (a wrapped heading) onto the branch
  nearest the model at q; True if any moved (the fit then starts again from q, see :func:`solve`).

Why not ``scipy.optimize.least_squares``: from the same guess its MINPACK "lm" reaches the same
estimate (to its stopping rule's tolerance, a few 1e-6 σ; ``tests/guidance_service/test_estimation.py`` holds ours at
least as good) but takes longer per fit (``bench/bench_estimator.py`` measures both); it stops on a
relative change of the cost rather than on the distance still to go in standard deviations, and it
returns neither A nor a covariance.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from scipy.linalg import lapack

from roost.errors import InputError

STEP_TOL = 1e-5          # converged when the distance still to go is below this many standard deviations
MAX_ITER = 50
ROUNDOFF = 1e-13         # ... or when no parameter moves by more than this relative amount
FINAL_STEP = 0.05        # a last step this short (in σ) needs no Jacobian after it
ANCHOR_PASSES = 3        # fits restarted after re-anchoring the wrapped measurements, at most


class EstimationError(InputError):
    """A history from which the parameters cannot be estimated; the message says why, on one line."""


@dataclass(frozen=True)
class Solution:
    """Where the solver stopped: the parameters ``q``, the information A = JᵀR⁻¹J there (from the
    last Jacobian evaluated, see :func:`gauss_newton`), the iterations taken and whether the
    convergence test was met."""

    q: np.ndarray
    information: np.ndarray
    iterations: int
    converged: bool


def damped_step(A, g, lam: float) -> np.ndarray | None:
    """Solve (A + λ diag A) Δ = g by Cholesky (one LAPACK posv); None if not positive definite.

    Marquardt's diagonal damping is Jacobi scaling plus λ I; no explicit scaling is needed for the
    solve itself, as Cholesky's computed solution and its breakdown test are insensitive to diagonal
    scaling (van der Sluis; Demmel 1989)."""
    if lam:
        A = A + lam * np.diag(np.diag(A))
    _, x, info = lapack.dposv(A, g, lower=0)
    return x if info == 0 else None


_EYE6 = np.eye(6)


def covariance(A) -> np.ndarray:
    """A⁻¹ by Cholesky (unscaled, as in :func:`damped_step`): the covariance from the information A.
    EstimationError if A is not positive definite."""
    # posv against I rather than potri: OpenBLAS threads potri, which stalls on a busy machine.
    _, inv, info = lapack.dposv(A, _EYE6 if A.shape[0] == 6 else np.eye(A.shape[0]), lower=0)
    if info != 0 or not np.isfinite(inv).all():
        raise EstimationError("the information matrix is singular: the history does not determine the circle")
    return inv


def gauss_newton(problem, q: np.ndarray, max_iter: int = MAX_ITER) -> Solution:
    """Minimise the problem's cost from q.

    Undamped Gauss–Newton while the cost falls, Levenberg–Marquardt damping when it does not.
    Converged when the distance still to go, predicted from the step's Mahalanobis length
    m_k = √(Δᵀ A Δ) and the observed contraction m_k / m_(k−1), is below STEP_TOL standard
    deviations, or when the step is at the round-off level of the parameters (which matters only as
    σ → 0). A final step that small (m_k ≤ FINAL_STEP) is taken without evaluating the Jacobian after
    it: A is then from the previous iterate, within m_k standard deviations of the estimate, which
    changes the covariance by a relative O(m_k σ / |q|), far below anything measurable.
    """
    A, g, cost = problem.evaluate(q)
    lam, m_prev = 0.0, math.inf
    for it in range(1, max_iter + 1):
        step = damped_step(A, g, lam)
        if step is None:                               # not positive definite: damp harder
            lam = max(1e-3, 10 * lam)
            continue
        # Mahalanobis length √(Δᵀ A Δ); undamped, A Δ = g.
        m = math.sqrt(max(float(step @ g) if lam == 0.0 else float(step @ A @ step), 0.0))
        to_go = m * min(1.0, m / m_prev) if m_prev < math.inf else m
        if lam == 0.0 and m_prev < math.inf and m <= FINAL_STEP and to_go <= STEP_TOL:
            return Solution(q + step, A, it, True)
        # For σ near 0 the σ-scaled test can sit below double precision; stop at round-off as well.
        if not (np.abs(step) > ROUNDOFF * np.maximum(np.abs(q), 1.0)).any():
            return Solution(q + step, A, it, True)
        q_new = q + step
        if problem.feasible(q_new, q):
            A_new, g_new, cost_new = problem.evaluate(q_new)
        else:                                          # left the domain
            cost_new = math.inf
        if cost_new <= cost * (1 + 1e-12):
            q, A, g, cost = q_new, A_new, g_new, cost_new
            undamped = lam == 0.0
            lam = 0.0 if lam < 1e-6 else lam / 10
            m_prev = m
            if undamped and to_go <= STEP_TOL:
                return Solution(q, A, it, True)
        elif m <= STEP_TOL:                            # at the round-off floor: nothing left to gain
            return Solution(q, A, it, True)
        else:
            lam = max(1e-3, 10 * lam)
            if lam > 1e12:
                break
    return Solution(q, A, it, False)


def solve(problem, q: np.ndarray, max_iter: int = MAX_ITER) -> Solution:
    """:func:`gauss_newton` from q, started again from its estimate whenever the problem re-anchors
    its wrapped measurements there (at most ANCHOR_PASSES runs, max_iter iterations in all)."""
    iterations = 0
    for _ in range(ANCHOR_PASSES):
        sol = gauss_newton(problem, q, max_iter - iterations)
        iterations += sol.iterations
        q = sol.q
        if not (sol.converged and problem.anchor(q)):
            break
    return Solution(sol.q, sol.information, iterations, sol.converged)
