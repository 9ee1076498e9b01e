"""The estimator's Monte Carlo against the Cramér–Rao bound (`roost montecarlo`, README).

Run k of scenario seed s draws its history with seed ``s * 1_000_003 + k`` (so `roost history --seed`
reproduces any single run), fits it, and records the error q̂ − q (ψ0 wrapped) and the fit's own
covariance. The statistics:

- bias, std: mean and sample standard deviation of the errors;
- crlb_std: √diag of the CRLB (Jᵀ R⁻¹ J)⁻¹ at the true q and the true sample times; with jittered
  sample times each run has its own bound, and the errors' variance is then the mean of those, so the
  mean bound is used;
- var_ratio = std² / crlb_std², bias_sigma = bias / crlb_std;
- NEES = errᵀ P̂⁻¹ err with each fit's own covariance P̂; its mean over N runs is, if P̂ is right,
  χ²(6N)/N distributed, whose central 95 % interval is ``nees_interval``.

Pure except for the optional ``clock`` used to time the fits.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Callable

import numpy as np
from scipy import stats

from guidance_service import estimation
from roost import circle
from roost.scenario import Scenario
from sitl import history

SEED_STRIDE = 1_000_003


@dataclass(frozen=True)
class ParamStats:
    bias: float
    std: float
    crlb_std: float
    var_ratio: float
    bias_sigma: float


@dataclass(frozen=True)
class Summary:
    runs: int
    params: dict[str, ParamStats]
    nees_mean: float
    nees_interval: tuple[float, float]
    failures: int = 0        # histories the estimator rejected (not in the statistics)

    def as_dict(self) -> dict:
        return {"runs": self.runs,
                "params": {k: {f: float(getattr(p, f)) for f in ParamStats.__dataclass_fields__}
                           for k, p in self.params.items()},
                "nees_mean": float(self.nees_mean), "nees_interval": [float(x) for x in self.nees_interval],
                "failures": self.failures}


def run_seed(seed: int, k: int) -> int:
    return int(seed) * SEED_STRIDE + k


def error(q_hat, q_true) -> np.ndarray:
    """q̂ − q with the ψ0 difference wrapped to (−π, π]."""
    e = np.asarray(q_hat, dtype=float) - np.asarray(q_true, dtype=float)
    e[..., 3] = circle.wrap_angle(e[..., 3])
    return e


def nees_interval(runs: int, level: float = 0.95, dim: int = 6) -> tuple[float, float]:
    """Central ``level`` interval of the mean of ``runs`` χ²_dim variables."""
    lo, hi = stats.chi2.ppf([(1 - level) / 2, (1 + level) / 2], dim * runs) / runs
    return float(lo), float(hi)


def summarize(errors: np.ndarray, covs: np.ndarray, bound: np.ndarray, failures: int = 0) -> Summary:
    """Statistics of ``errors`` (R, 6) with the fits' covariances ``covs`` (R, 6, 6) against the
    bound (6, 6)."""
    errors = np.asarray(errors, dtype=float)
    runs = errors.shape[0]
    if runs < 2:
        raise ValueError("need at least 2 runs for statistics")
    bias = errors.mean(axis=0)
    std = errors.std(axis=0, ddof=1)
    crlb_std = np.sqrt(np.diag(bound))
    nees = np.einsum("ri,ri->r", errors, np.linalg.solve(covs, errors[..., None])[..., 0])
    params = {name: ParamStats(bias=bias[j], std=std[j], crlb_std=crlb_std[j],
                               var_ratio=(std[j] / crlb_std[j]) ** 2, bias_sigma=bias[j] / crlb_std[j])
              for j, name in enumerate(circle.PARAMS)}
    return Summary(runs=runs, params=params, nees_mean=float(nees.mean()), nees_interval=nees_interval(runs),
                   failures=failures)


def run(scn: Scenario, runs: int, clock: Callable[[], float] | None = None) -> tuple[Summary, float]:
    """The estimator over ``runs`` fresh histories of ``scn``: (summary, seconds spent in the fits;
    NaN without a ``clock``)."""
    q_true = scn.aircraft.q
    sigma = scn.history.noise_std.vector
    errors, covs, bounds = [], [], []
    failures = 0
    spent = 0.0
    for k in range(runs):
        t, Y = history.measurements(scn, seed=run_seed(scn.seed, k))
        start = clock() if clock else 0.0
        try:
            f = estimation.fit(t, Y, sigma)
        except estimation.EstimationError:
            failures += 1
            continue
        finally:
            if clock:
                spent += clock() - start
        errors.append(error(f.q, q_true))
        covs.append(f.cov)
        # Only jittered histories have run-dependent sample times; otherwise one bound serves all.
        if scn.history.jitter > 0 or not bounds:
            bounds.append(estimation.crlb(q_true, t, sigma))
    if len(errors) < 2:
        raise estimation.EstimationError(f"{scn.source}: only {len(errors)} of {runs} histories could be fitted")
    return summarize(np.array(errors), np.array(covs), np.mean(bounds, axis=0), failures), \
        (spent if clock else float("nan"))
