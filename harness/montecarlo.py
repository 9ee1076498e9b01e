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
  χ²(kN)/N distributed (k parameters), whose central 95 % interval is ``nees_interval``.

The model fitted is the aircraft's own (``aircraft.model``: circle, drift or orbit, the truth then
q with the mean wind) unless another is asked for; ``select`` also runs the automatic model choice
(guidance_service.loiter_fit.select) on every history and counts what it chose.

Pure except for the optional ``clock`` used to time the fits.
"""

from __future__ import annotations

from dataclasses import dataclass
from functools import partial
from typing import Callable

import numpy as np
from scipy import stats

from guidance_service import estimation, loiter_fit
from roost import circle, loiter
from harness import engine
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
    model: str = "circle"
    chosen: dict | None = None   # model name -> how often the automatic choice picked it

    def as_dict(self) -> dict:
        out = {"runs": self.runs, "model": self.model,
                "params": {k: {f: float(getattr(p, f)) for f in ParamStats.__dataclass_fields__}
                           for k, p in self.params.items()},
                "nees_mean": float(self.nees_mean), "nees_interval": [float(x) for x in self.nees_interval],
                "failures": self.failures}
        if self.chosen is not None:
            out["chosen"] = dict(self.chosen)
        return out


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


def summarize(errors: np.ndarray, covs: np.ndarray, bound: np.ndarray, failures: int = 0,
              model: str = "circle") -> Summary:
    """Statistics of ``errors`` (R, k) with the fits' covariances ``covs`` (R, k, k) against the
    bound (k, k) of the loiter ``model``."""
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
              for j, name in enumerate(loiter.get(model).params)}
    return Summary(runs=runs, params=params, nees_mean=float(nees.mean()),
                   nees_interval=nees_interval(runs, dim=errors.shape[1]), failures=failures, model=model)


@dataclass(frozen=True)
class RunResult:
    """What one run of the Monte Carlo keeps."""

    k: int
    error: np.ndarray | None          # q̂ − q; None if the estimator rejected the history
    cov: np.ndarray | None            # the fit's own covariance
    bound: np.ndarray | None          # the CRLB at this run's sample times (jittered histories only)
    seconds: float                    # spent in the fit (0.0 without a clock)
    chosen: str | None = None         # the automatic model choice, when asked for


def true_parameters(scn: Scenario, model: str) -> np.ndarray:
    """The true q of ``model`` for the scenario's aircraft (the loiters fly in the mean wind)."""
    a = scn.aircraft
    if a.model not in loiter.NAMES:
        raise estimation.EstimationError(f"{scn.source}: aircraft.model {a.model} has no loiter parameters "
                                         f"to compare the estimates with")
    wind = np.zeros(2) if scn.wind is None or a.model == "circle" else scn.wind.mean[:2]
    if model == "circle":
        if wind.any():
            raise estimation.EstimationError(f"{scn.source}: the circle model has no true parameters for an "
                                             f"aircraft in wind (fit {a.model})")
        return a.q
    return np.r_[a.q, wind]


def default_model(scn: Scenario) -> str:
    return scn.aircraft.model if scn.aircraft.model in loiter.NAMES else "circle"


def run_one(scn: Scenario, k: int, clock: Callable[[], float] | None = None, model: str | None = None,
            select: bool = False) -> RunResult:
    """Run k: draw its history, fit it. A pure function of (scenario, k), bar ``seconds``."""
    model = model or default_model(scn)
    sigma = scn.history.noise_std.vector
    q_true = true_parameters(scn, model)
    t, Y = history.measurements(scn, seed=run_seed(scn.seed, k))
    start = clock() if clock else 0.0
    try:
        f = estimation.fit(t, Y, sigma) if model == "circle" and Y.shape[1] == 4 else \
            loiter_fit.fit(t, Y, sigma, model)
    except estimation.EstimationError:
        return RunResult(k, None, None, None, clock() - start if clock else 0.0)
    spent = clock() - start if clock else 0.0
    chosen = None
    if select:
        try:
            chosen = loiter_fit.select(t, Y, sigma).chosen
        except estimation.EstimationError:
            chosen = "failed"
    # Only jittered histories have run-dependent sample times; otherwise one bound serves all.
    bound = _bound(model, q_true, t, sigma) if scn.history.jitter > 0 else None
    return RunResult(k, error(f.q, q_true), f.cov, bound, spent, chosen)


def _bound(model: str, q, t, sigma) -> np.ndarray:
    if model == "circle" and np.size(sigma) == 4:
        return estimation.crlb(q, t, sigma)
    return loiter_fit.crlb(model, q, t, sigma)


def run(scn: Scenario, runs: int, clock: Callable[[], float] | None = None, *,
        scheduler: str | None = None, workers: int | None = 1, model: str | None = None,
        select: bool = False) -> tuple[Summary, float]:
    """The estimator over ``runs`` fresh histories of ``scn``: (summary, seconds spent in the fits;
    NaN without a ``clock``). ``scheduler``/``workers``: where the runs go (harness.engine); the
    summary is the same wherever they ran."""
    model = model or default_model(scn)
    q_true = true_parameters(scn, model)
    task = partial(run_one, scn, clock=clock, model=model, select=select)
    batch = max(1, min(250, runs // 16))            # fits take milliseconds: many per task
    results = sorted((r for _, r in engine.imap_unordered(task, range(runs), scheduler=scheduler,
                                                          workers=workers, batch=batch)),
                     key=lambda r: r.k)
    fitted = [r for r in results if r.error is not None]
    if len(fitted) < 2:
        raise estimation.EstimationError(f"{scn.source}: only {len(fitted)} of {runs} histories could be fitted")
    if scn.history.jitter > 0:
        bound = np.mean([r.bound for r in fitted], axis=0)
    else:
        t, _ = history.measurements(scn, seed=run_seed(scn.seed, fitted[0].k))
        bound = _bound(model, q_true, t, scn.history.noise_std.vector)
    summary = summarize(np.array([r.error for r in fitted]), np.array([r.cov for r in fitted]), bound,
                        len(results) - len(fitted), model)
    if select:
        counts: dict[str, int] = {}
        for r in results:
            if r.chosen is not None:
                counts[r.chosen] = counts.get(r.chosen, 0) + 1
        from dataclasses import replace
        summary = replace(summary, chosen=counts)
    return summary, (sum(r.seconds for r in results) if clock else float("nan"))
