"""The result of every loiter fit: the estimate at t = 0 and its covariance, the fit's statistics,
and the prediction the guidance flies on."""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from roost import loiter

MISFIT_Z = 3.09     # χ² beyond its 99.9 % point (this many σ of the normal): the model does not explain the data


def misfit_scale(chi2: float, dof: int) -> float:
    """χ²/dof if χ² is beyond its 99.9 % quantile (Wilson–Hilferty), else 1.

    A fit whose residuals its model does not explain (a real aircraft shaken by turbulence, an
    aircraft none of the models describes) has a covariance that is too small. Scaling it by χ²/dof
    (the Birge ratio squared) is the first-order remedy for white excess residuals; the guidance's
    predicted σ models the excess as the wander it is instead (guidance_service.unmodelled), and uses
    this test as its gate. A correct model exceeds the threshold in 0.1 % of histories, so calm-air and
    kinematic-loiter predictions keep their σ."""
    k = 2.0 / (9.0 * dof)
    limit = dof * (1.0 - k + MISFIT_Z * math.sqrt(k)) ** 3
    return chi2 / dof if chi2 > limit else 1.0


@dataclass(frozen=True)
class LoiterFit:
    """The estimate of one loiter model (:mod:`roost.loiter`): q at t = 0 (ψ0 wrapped to (−π, π]),
    its covariance, and the fit's statistics: ``residual_rms`` per measured channel (x, y, z in m,
    ψ in rad, v in m/s), unweighted; ``chi2`` the weighted cost at the estimate, with ``dof`` = n − len(q)
    degrees of freedom for ``n`` scalar measurements."""

    model: str
    q: np.ndarray
    cov: np.ndarray
    iterations: int
    converged: bool
    residual_rms: np.ndarray
    chi2: float
    dof: int
    n: int

    @property
    def std(self) -> np.ndarray:
        return np.sqrt(np.diag(self.cov))

    @property
    def params(self) -> tuple[str, ...]:
        return loiter.get(self.model).params

    @property
    def misfit(self) -> float:
        """The covariance's inflation for an unexplained misfit (:func:`misfit_scale`), ≥ 1."""
        return misfit_scale(self.chi2, self.dof)

    @property
    def bic(self) -> float:
        return self.chi2 + len(self.q) * math.log(self.n)

    def as_dict(self) -> dict:
        """The JSON shape of `roost estimate --json` and of the guidance's published estimate."""
        return {"model": self.model, "q": dict(zip(self.params, map(float, self.q))), "cov": self.cov.tolist(),
                "iterations": int(self.iterations), "converged": bool(self.converged)}

    # --- the prediction the guidance flies on ---------------------------------------------------

    @property
    def path(self) -> loiter.Path:
        """The predicted path (state_at / kinematics), made once."""
        p = self.__dict__.get("_path")
        if p is None:
            p = loiter.path(self.model, self.q)
            object.__setattr__(self, "_path", p)
        return p

    def state_at(self, t: float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Predicted position, velocity and acceleration of the aircraft at t, each (3,)."""
        return self.path.state_at(t)

    def kinematics(self, t) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        return self.path.kinematics(t)

    def position_cov(self, t) -> np.ndarray:
        """G(t) P Gᵀ, (N, 3, 3): the covariance of the predicted position at the times t."""
        G = loiter.get(self.model).position_jacobian(self.q, t)
        return G @ self.cov @ G.transpose(0, 2, 1)

    @property
    def wind(self) -> np.ndarray:
        return loiter.get(self.model).wind(self.q)
