"""Problem 5: the drone tracking the landing point of a circle from t = 0 (P5a with the true
circle, P5c with the estimated one). Pure and deterministic from the seed.

A fixed-step simulation of the drone (roost.pointmass with its process noise, exact steps at the
physics rate), its sampled Kalman filter on GPS fixes at ``gps.rate_hz`` (guidance_service.kalman)
and the guidance law u = u0 + F(X̂ − X_l), |u| ≤ accel_limit (guidance_service.guidance), held over
each control period. The guidance tracks the landing point X_l of the circle ``q_used``; the errors
are measured against the true landing point. There is no landing logic here (that is the mission,
harness.closedloop): this is the problem set's "approach the landing point and stay on it".

The random streams are the drone world's (sitl.world): "drone.initial" (r(0) ~ N(r̂(0), P_r(0)), then
v(0)), "drone.process" and "drone.gps", so a seed means the same initial state and noise everywhere.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from guidance_service import guidance, kalman
from roost import circle, rng
from roost.errors import InputError
from roost.pointmass import PointMass
from roost.scenario import Scenario


@dataclass(frozen=True)
class Tracking:
    """Time series at the control instants, t[0] = 0."""

    t: np.ndarray          # (n,)
    x: np.ndarray          # (n, 6) true state [r; v]
    xhat: np.ndarray       # (n, 6) filter estimate
    P: np.ndarray          # (n, 6) diagonal of the filter covariance
    xl: np.ndarray         # (n, 6) true landing point [r_l; ṙ_l]
    xl_used: np.ndarray    # (n, 6) the landing point the guidance tracks (from q_used)
    u: np.ndarray          # (n, 3) command held from t[k] to t[k+1]

    @property
    def error(self) -> np.ndarray:
        """δX = X − X_l (true landing point): [r − r_l, v − ṙ_l]."""
        return self.x - self.xl

    @property
    def estimation_error(self) -> np.ndarray:
        """X̃ = X − X̂."""
        return self.x - self.xhat

    @property
    def prediction_error(self) -> np.ndarray:
        """X_l(q_used) − X_l(q): what the circle estimate alone contributes to the error."""
        return self.xl_used - self.xl


def landing_point(scn: Scenario, q, t) -> tuple[np.ndarray, np.ndarray]:
    """X_l = [r_l; ṙ_l] (n, 6) and r̈_l (n, 3) of circle ``q`` with the scenario's pad offset."""
    pos, vel, acc = circle.kinematics(np.asarray(q, float), t)
    pos = pos + np.array([0.0, 0.0, scn.aircraft.pad_offset])
    return np.concatenate([pos, vel], axis=1), acc


def simulate(scn: Scenario, q_used=None, *, duration: float = 300.0, F: np.ndarray | None = None,
             seed: int | None = None) -> Tracking:
    """Track the landing point of ``q_used`` (default: the true circle, P5a) for ``duration`` s.

    ``F``: guidance gain (default: guidance.lqr_gain). ``seed``: default the scenario's.
    """
    if not duration > 0:
        raise InputError(f"duration must be > 0, got {duration}")
    d, sim = scn.drone, scn.sim
    seed = scn.seed if seed is None else int(seed)
    q_true = scn.aircraft.q
    q_used = q_true if q_used is None else np.asarray(q_used, float)
    if q_used.shape != (6,) or not np.all(np.isfinite(q_used)) or q_used[5] == 0:
        raise InputError(f"q_used must be 6 finite numbers with rho != 0, got {q_used}")
    ratio = sim.control_rate_hz / d.gps.rate_hz
    if abs(ratio - round(ratio)) > 1e-9 or round(ratio) < 1:
        raise InputError(f"{scn.source}: drone.gps.rate_hz: must divide sim.control_rate_hz "
                         f"({sim.control_rate_hz}) for the fixed-step simulation, got {d.gps.rate_hz}")
    fix_every = int(round(ratio))
    substeps = sim.physics_rate_hz // sim.control_rate_hz
    h = 1.0 / sim.control_rate_hz
    n = int(round(duration / h)) + 1

    model = PointMass(d.drag, d.accel_noise_density)
    F = guidance.lqr_gain(model) if F is None else np.asarray(F, float)
    init = rng.stream(seed, "drone.initial")
    r0 = d.position + np.sqrt(d.initial_cov.position) * init.standard_normal(3)
    v0 = d.velocity + np.sqrt(d.initial_cov.velocity) * init.standard_normal(3)
    x = np.concatenate([r0, v0])
    process, gps = rng.stream(seed, "drone.process"), rng.stream(seed, "drone.gps")
    gps_chol = np.linalg.cholesky(d.gps.noise_cov)
    kf = kalman.KalmanFilter.from_initial(model, d.gps.noise_cov, d.position, d.velocity,
                                          d.initial_cov.position, d.initial_cov.velocity)

    t = np.arange(n) * h
    xl, _ = landing_point(scn, q_true, t)
    xl_used, acc_used = landing_point(scn, q_used, t)
    u0 = guidance.feedforward(xl_used[:, 3:], acc_used, d.drag)
    X, XH, PD, U = (np.empty((n, 6)), np.empty((n, 6)), np.empty((n, 6)), np.empty((n, 3)))
    for k in range(n):
        if k % fix_every == 0:
            noise = gps_chol @ gps.standard_normal(3)
            if not any(a <= t[k] < b for a, b in d.gps.dropouts):
                kf.update(x[:3] + noise)
        u = guidance.command(kf.x, xl_used[k], u0[k], F, d.accel_limit)
        X[k], XH[k], PD[k], U[k] = x, kf.x, np.diag(kf.P), u
        if k + 1 < n:
            for _ in range(substeps):
                x = model.step(x, u, h / substeps, process.standard_normal(6))
            kf.predict(u, h)
    return Tracking(t=t, x=X, xhat=XH, P=PD, xl=xl, xl_used=xl_used, u=U)
