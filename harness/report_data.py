"""The numbers of `roost report` (docs/problem.md, Problems 2–5), as data: :func:`compute` runs the
analysis and returns frozen dataclasses, one per problem; :mod:`harness.report` writes them as
Markdown and figures. No prose here, so every figure the report states can be tested as a number.

The maths is called, never re-derived: guidance_service.estimation (fit), harness.montecarlo (the
estimator's Monte Carlo), guidance_service.kalman / guidance / error_analysis, harness.tracking (the
Problem 5 runs). Deterministic: every draw is seeded (the scenarios' seeds and named streams).
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from pathlib import Path

import numpy as np
from scipy.linalg import solve_discrete_are

from guidance_service import error_analysis as ea
from guidance_service import estimation, guidance, kalman
from guidance_service.fit_result import LoiterFit
from harness import montecarlo, tracking
from roost import circle, scenario
from roost.pointmass import PointMass
from sitl import history

SCENARIOS = ("scenario1", "scenario2", "scenario3")
_SCENARIO_DIR = Path(__file__).resolve().parent.parent / "scenarios"
P5_DURATION = 300.0          # s, as in the worked answer's simulation
P5_SETTLED = 50.0            # s: statistics of the steady error are taken after this
HORIZON = np.geomspace(1.0, 1e6, 61)
P3_TIMES = np.array([0.0, 1.0, 10.0, 100.0, 300.0])   # s: the zero-noise Riccati solution's table
P5B_STEP = 0.005             # s: the continuous filter's Monte Carlo step


def _load(name: str) -> scenario.Scenario:
    return scenario.load(_SCENARIO_DIR / f"{name}.yaml")


# --------------------------------------------------------------------------------------------------
# Problem 2
# --------------------------------------------------------------------------------------------------


@dataclass(frozen=True)
class Estimate:
    """One scenario's history, the fit from it, the CRLB at the truth and the estimator's Monte Carlo."""

    scn: scenario.Scenario
    t: np.ndarray
    Y: np.ndarray
    fit: LoiterFit
    crlb: np.ndarray
    mc: montecarlo.Summary

    @property
    def error(self) -> np.ndarray:
        """q̃ = q − q̂ (the problem's sign), ψ wrapped."""
        return -montecarlo.error(self.fit.q, self.scn.aircraft.q)


@dataclass(frozen=True)
class Comparison:
    """P2c: the scenarios' CRLB standard deviations and what they are set against."""

    std: dict                    # name -> CRLB σ per parameter (6,)
    r21: np.ndarray              # σ of scenario 2 ÷ σ of scenario 1, per parameter
    r31: np.ndarray              # σ of scenario 3 ÷ σ of scenario 1
    n1: int                      # samples of scenario 1 and of scenario 3
    n3: int
    horiz: dict                  # name -> 1σ horizontal error of the estimated initial position, m
    gap: dict                    # name -> largest horizontal distance of the estimated path from the true one, m
    psi_pos: dict                # name -> |ρ| σψ: a heading sample's worth in along-track metres
    noise_ratio_xy: float        # scenario 2's noise ÷ scenario 1's: horizontal, vertical, heading
    noise_ratio_z: float
    noise_ratio_psi: float
    var_ratio: np.ndarray        # (scenario, parameter): Monte Carlo variance ÷ CRLB
    bias_sigma: np.ndarray       # (scenario, parameter): |Monte Carlo bias| in CRLB σ


def estimates(runs: int) -> dict[str, Estimate]:
    out = {}
    for name in SCENARIOS:
        scn = _load(name)
        sigma = scn.history.noise_std.vector
        t, Y = history.measurements(scn)
        fit = estimation.fit(t, Y, sigma)
        summary, _ = montecarlo.run(scn, runs)
        out[name] = Estimate(scn=scn, t=t, Y=Y, fit=fit, crlb=estimation.crlb(scn.aircraft.q, t, sigma), mc=summary)
    return out


def comparison(est: dict[str, Estimate]) -> Comparison:
    std = {n: np.sqrt(np.diag(e.crlb)) for n, e in est.items()}
    s1, s2 = est["scenario1"].scn, est["scenario2"].scn
    return Comparison(
        std=std, r21=std["scenario2"] / std["scenario1"], r31=std["scenario3"] / std["scenario1"],
        n1=est["scenario1"].scn.history.samples, n3=est["scenario3"].scn.history.samples,
        horiz={n: math.sqrt(e.crlb[0, 0] + e.crlb[1, 1]) for n, e in est.items()},
        gap={n: float(np.linalg.norm(circle.position(e.fit.q, e.t)[:, :2] - circle.position(e.scn.aircraft.q, e.t)[:, :2],
                                     axis=1).max()) for n, e in est.items()},
        psi_pos={n: abs(e.scn.aircraft.radius) * e.scn.history.noise_std.psi for n, e in est.items()},
        noise_ratio_xy=s2.history.noise_std.x / s1.history.noise_std.x,
        noise_ratio_z=s2.history.noise_std.z / s1.history.noise_std.z,
        noise_ratio_psi=s2.history.noise_std.psi / s1.history.noise_std.psi,
        var_ratio=np.array([[e.mc.params[p].var_ratio for p in circle.PARAMS] for e in est.values()]),
        bias_sigma=np.array([[abs(e.mc.params[p].bias_sigma) for p in circle.PARAMS] for e in est.values()]))


# --------------------------------------------------------------------------------------------------
# Problems 3 and 4
# --------------------------------------------------------------------------------------------------


@dataclass(frozen=True)
class Loop:
    """Scenario 1's drone: the model, the continuous filter's design and the two gains."""

    scn: scenario.Scenario
    model: PointMass
    R_c: np.ndarray
    P_inf: np.ndarray
    K_inf: np.ndarray
    F: np.ndarray
    F_slow: np.ndarray


def loop(scn: scenario.Scenario) -> Loop:
    d = scn.drone
    model = PointMass(d.drag, d.accel_noise_density)
    R_c = kalman.continuous_measurement_density(d.gps.noise_cov, d.gps.rate_hz)
    P_inf, K_inf = kalman.steady_state(model, R_c)
    return Loop(scn=scn, model=model, R_c=R_c, P_inf=P_inf, K_inf=K_inf, F=guidance.lqr_gain(model),
                F_slow=guidance.pole_gain(model))


@dataclass(frozen=True)
class Filter:
    """Problem 3: the continuous design against the sampled filter, and the gain without process noise."""

    period: float                # s between GPS fixes
    poles: np.ndarray            # eigenvalues of A − K∞C
    P_cont: np.ndarray           # diagonal of P∞ (continuous), before a fix and after a fix (sampled)
    P_prior: np.ndarray
    P_post: np.ndarray
    times: np.ndarray            # s
    P_quiet: np.ndarray          # (len(times), 6, 6): P(t) with Q = 0, and with the scenario's noise
    P_noisy: np.ndarray
    gain_quiet: np.ndarray       # ‖K(t)‖₂ with Q = 0, and with the scenario's noise
    gain_noisy: np.ndarray


def filter_(lp: Loop) -> Filter:
    d, m = lp.scn.drone, lp.model
    T = 1.0 / d.gps.rate_hz
    dd = m.discrete(T)
    P_prior = solve_discrete_are(dd.phi.T, m.C.T, dd.qd, d.gps.noise_cov)
    P_post = P_prior - P_prior[:, :3] @ np.linalg.solve(P_prior[:3, :3] + d.gps.noise_cov, P_prior[:3, :])
    quiet = PointMass(d.drag, 0.0)
    P0 = np.diag(np.concatenate([d.initial_cov.position, d.initial_cov.velocity]))
    Pq = kalman.riccati(quiet, lp.R_c, P0, P3_TIMES)
    Pn = kalman.riccati(m, lp.R_c, P0, P3_TIMES)
    Rinv = np.linalg.inv(lp.R_c)
    return Filter(period=T, poles=np.linalg.eigvals(m.A - lp.K_inf @ m.C), P_cont=np.diag(lp.P_inf),
                  P_prior=np.diag(P_prior), P_post=np.diag(P_post), times=P3_TIMES, P_quiet=Pq, P_noisy=Pn,
                  gain_quiet=np.array([np.linalg.norm(Pq[k] @ m.C.T @ Rinv, 2) for k in range(len(P3_TIMES))]),
                  gain_noisy=np.array([np.linalg.norm(Pn[k] @ m.C.T @ Rinv, 2) for k in range(len(P3_TIMES))]))


@dataclass(frozen=True)
class Law:
    """Problem 4: the guidance gain and the combined error system of guidance and estimation."""

    kp: float                    # per-axis gains of the LQR law: u = u0 − kp δr − kv δv
    kv: float
    poles: np.ndarray            # eigenvalues of A + BF
    slow_time_constant: float    # s: the slowest of the comparison gain's poles
    system: ea.ErrorSystem
    coupling: float              # largest entry of 𝒜 coupling different axes
    A_x: np.ndarray              # the x axis's blocks of 𝒜 (δx, δvx, x̃, ṽx) and 𝒢 (w_vx, ε_x)
    G_x: np.ndarray


def law(lp: Loop) -> Law:
    m = lp.model
    es = ea.error_system(m, lp.F, lp.K_inf, lp.R_c)
    # F and K∞ act axis by axis (isotropic weights, diagonal R_ε), so one axis shows all the numbers.
    ix = [0, 3, 6, 9]
    axis = np.arange(12) % 3
    return Law(kp=-lp.F[0, 0], kv=-lp.F[0, 3], poles=np.linalg.eigvals(m.A + m.B @ lp.F),
               slow_time_constant=1 / min(abs(p) for p in guidance.SLOW_POLES), system=es,
               coupling=float(np.abs(es.A[axis[:, None] != axis[None, :]]).max()),
               A_x=es.A[np.ix_(ix, ix)], G_x=es.G[np.ix_(ix, [3, 6])])


# --------------------------------------------------------------------------------------------------
# Problem 5
# --------------------------------------------------------------------------------------------------


@dataclass(frozen=True)
class TrueCircle:
    """P5a: the loop tracking the true circle's landing point."""

    run: tracking.Tracking
    start_distance: float        # m from the landing point at t = 0
    saturated: float             # s with the command at its limit
    overshoot: float             # m beyond the landing point along the initial line of sight
    settled_at: float            # s: from then on within the pad radius
    rms: np.ndarray              # (6,): RMS of r − r_l, v − ṙ_l after P5_SETTLED
    P_sampled: np.ndarray        # steady-state covariance of the sampled loop


@dataclass(frozen=True)
class SteadyState:
    """P5b: the guidance error's steady-state covariance, by Lyapunov equation and by Monte Carlo."""

    P: np.ndarray                # continuous error system (guidance and estimation blocks)
    mc: ea.MonteCarloCovariance  # continuous filter, P5B_STEP steps
    mc_sampled: ea.MonteCarloCovariance
    ratio: np.ndarray            # (6,): Monte Carlo ÷ Lyapunov, continuous and sampled
    ratio_sampled: np.ndarray
    P_slow: np.ndarray           # guidance covariance with the comparison gain
    estimation_gap: float        # largest |estimation block − Riccati P∞|
    worst: float                 # largest |ratio − 1| of either
    sampling_error: float        # % : the Monte Carlo's own relative sampling error of a variance
    sampled_vs_continuous: float  # % : largest relative difference of the sampled loop's variances


@dataclass(frozen=True)
class Estimated:
    """P5c and P5d: the loop flying on each scenario's estimate, and the prediction's error envelope."""

    runs: dict                   # name -> tracking.Tracking on q̂
    observed: dict               # name -> {"t", "error" (horizontal), "sigma" (predicted, with the loop's)}
    envelopes: dict              # name -> error_analysis.Envelope over HORIZON
    mc_rms: dict                 # name -> Monte Carlo RMS horizontal prediction error over HORIZON
    loop_sigma: float            # m: the sampled loop's steady horizontal σ
    rows: list                   # (name, t, observed error, prediction error, predicted 1σ)
    t_pad: dict                  # name -> s when the predicted 1σ reaches the pad radius
    t_rho: dict                  # name -> s when it reaches |ρ̂|
    sigma_tw: dict               # name -> predicted 1σ at the scenario's t_w + 35 s
    inside: dict                 # name -> fraction of the time within the predicted 3σ
    worst: dict                  # name -> largest observed error in predicted σ
    t_land: float                # s: scenario 1's t_w + 35 s
    at_land: dict                # name -> predicted 1σ at t_land


def true_circle(lp: Loop) -> TrueCircle:
    scn, m, d = lp.scn, lp.model, lp.scn.drone
    tr = tracking.simulate(scn, duration=P5_DURATION)
    dist = np.linalg.norm(tr.error[:, :3], axis=1)
    late = tr.t >= P5_SETTLED
    e0 = tr.error[0, :3] / dist[0]
    return TrueCircle(
        run=tr, start_distance=float(dist[0]),
        saturated=float(np.sum(np.linalg.norm(tr.u, axis=1) >= d.accel_limit - 1e-9)) / scn.sim.control_rate_hz,
        overshoot=float(max(0.0, -(tr.error[:, :3] @ e0).min())),
        settled_at=_settling(tr.t, dist, scn.aircraft.pad_radius),
        rms=np.sqrt((tr.error[late] ** 2).mean(axis=0)),
        P_sampled=ea.sampled_covariance(m, lp.F, d.gps.noise_cov, d.gps.rate_hz, scn.sim.control_rate_hz))


def steady_state(lp: Loop, Ps: np.ndarray, runs: int) -> SteadyState:
    scn, m, d = lp.scn, lp.model, lp.scn.drone
    P = ea.error_system(m, lp.F, lp.K_inf, lp.R_c).covariance()
    h = P5B_STEP
    mc = ea.monte_carlo_covariance(m, lp.F, lp.K_inf * h, lp.R_c / h, h, 1, scn.aircraft.q, scn.aircraft.pad_offset,
                                   paths=runs, duration=36.0, burn_in=20.0, sample_every=2.0, seed=scn.seed)
    Ld = ea.discrete_gain(m, d.gps.noise_cov, 1.0 / d.gps.rate_hz)
    mcs = ea.monte_carlo_covariance(m, lp.F, Ld, d.gps.noise_cov, 1.0 / scn.sim.control_rate_hz,
                                    int(round(scn.sim.control_rate_hz / d.gps.rate_hz)), scn.aircraft.q,
                                    scn.aircraft.pad_offset, paths=runs, duration=50.0, burn_in=20.0,
                                    sample_every=2.0, seed=scn.seed + 1)
    r_c = np.diag(mc.P)[:6] / np.diag(P)[:6]
    r_s = np.diag(mcs.P)[:6] / np.diag(Ps)[:6]
    return SteadyState(
        P=P, mc=mc, mc_sampled=mcs, ratio=r_c, ratio_sampled=r_s,
        P_slow=ea.guidance_covariance(m, lp.F_slow, lp.R_c),
        estimation_gap=float(np.abs(P[6:, 6:] - lp.P_inf).max()),
        worst=max(np.abs(r_c - 1).max(), np.abs(r_s - 1).max()),
        sampling_error=100 * math.sqrt(2 / mc.samples),
        sampled_vs_continuous=100 * np.abs(np.diag(Ps)[:6] / np.diag(P)[:6] - 1).max())


def estimated(est: dict[str, Estimate], Ps: np.ndarray, runs: int) -> Estimated:
    observed, envs, mc_rms, trs = {}, {}, {}, {}
    loop_h = float(np.sqrt(Ps[0, 0] + Ps[1, 1]))
    rows = []
    for name in ("scenario1", "scenario2"):
        e = est[name]
        trc = trs[name] = tracking.simulate(e.scn, e.fit.q, duration=P5_DURATION)
        keep = trc.t >= P5_SETTLED
        sig = ea.predicted_miss_sigma(e.fit.q, e.fit.cov, trc.t[keep])
        observed[name] = {"t": trc.t[keep], "error": np.linalg.norm(trc.error[keep, :2], axis=1),
                          "sigma": np.sqrt(sig ** 2 + loop_h ** 2)}
        envs[name] = ea.prediction_envelope(e.fit.q, e.fit.cov, HORIZON)
        E = ea.monte_carlo_prediction(e.fit.q, e.fit.cov, HORIZON, runs=runs, seed=e.scn.seed)
        mc_rms[name] = np.sqrt((E[:, :, :2] ** 2).sum(axis=2).mean(axis=0))
        for tk in (e.scn.history.t_comms_loss, e.scn.mission.t_battery_low + 35.0, P5_DURATION):
            k = int(np.argmin(np.abs(trc.t - tk)))
            rows.append((name, tk, np.linalg.norm(trc.error[k, :2]), np.linalg.norm(trc.prediction_error[k, :2]),
                         ea.predicted_miss_sigma(e.fit.q, e.fit.cov, float(trc.t[k]))))
    t_land = est["scenario1"].scn.mission.t_battery_low + 35.0
    return Estimated(
        runs=trs, observed=observed, envelopes=envs, mc_rms=mc_rms, loop_sigma=loop_h, rows=rows,
        t_pad={n: crossing(est[n].fit.q, est[n].fit.cov, est[n].scn.aircraft.pad_radius) for n in envs},
        t_rho={n: crossing(est[n].fit.q, est[n].fit.cov, abs(est[n].fit.q[5])) for n in envs},
        sigma_tw={n: ea.predicted_miss_sigma(est[n].fit.q, est[n].fit.cov, est[n].scn.mission.t_battery_low + 35.0)
                  for n in envs},
        inside={n: float(np.mean(o["error"] <= 3 * o["sigma"])) for n, o in observed.items()},
        worst={n: float((o["error"] / o["sigma"]).max()) for n, o in observed.items()},
        t_land=t_land, at_land={n: ea.predicted_miss_sigma(est[n].fit.q, est[n].fit.cov, t_land) for n in envs})


def _settling(t: np.ndarray, dist: np.ndarray, level: float) -> float:
    above = np.nonzero(dist > level)[0]
    return float(t[above[-1] + 1]) if above.size and above[-1] + 1 < t.size else float(t[0] if not above.size else t[-1])


def crossing(q, P_q, level: float) -> float:
    """First time at which predicted_miss_sigma reaches ``level`` (log-spaced search, then bisection)."""
    t = np.geomspace(1.0, 1e8, 400)
    s = ea.predicted_miss_sigma(q, P_q, t)
    above = np.nonzero(s >= level)[0]
    if not above.size:
        return math.inf
    if above[0] == 0:
        return 0.0
    lo, hi = t[above[0] - 1], t[above[0]]
    for _ in range(60):
        mid = 0.5 * (lo + hi)
        lo, hi = (mid, hi) if ea.predicted_miss_sigma(q, P_q, mid) < level else (lo, mid)
    return hi


# --------------------------------------------------------------------------------------------------
# Everything
# --------------------------------------------------------------------------------------------------


@dataclass(frozen=True)
class Report:
    """Every number of the report, with ``runs`` Monte Carlo runs (histories, paths, draws) each."""

    runs: int
    estimates: dict              # name -> Estimate
    comparison: Comparison
    loop: Loop
    filter: Filter
    law: Law
    true_circle: TrueCircle
    steady_state: SteadyState
    estimated: Estimated


def compute(runs: int) -> Report:
    est = estimates(runs)
    lp = loop(est["scenario1"].scn)
    p5a = true_circle(lp)
    return Report(runs=runs, estimates=est, comparison=comparison(est), loop=lp, filter=filter_(lp), law=law(lp),
                  true_circle=p5a, steady_state=steady_state(lp, p5a.P_sampled, runs),
                  estimated=estimated(est, p5a.P_sampled, runs))
