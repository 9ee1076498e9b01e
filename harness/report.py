"""`roost report`: the report of the landing problem set (docs/problem.md, Problems 2–5) with every number computed here.

Writes ``report.md`` and its PNG figures into ``--out`` (default docs/report). The numbers come as
data from :func:`harness.report_data.compute`; this module only words them (Markdown) and draws
them (:mod:`harness.report_figures`). Deterministic: every draw is seeded, so a rerun writes the same
Markdown.
"""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np

from harness import report_data
from harness.report_data import HORIZON, P5_DURATION, P5_SETTLED, Estimate
from roost import circle
from roost.errors import InputError

_UNITS = {"x0": "m", "y0": "m", "z0": "m", "psi0": "rad", "v": "m/s", "rho": "m"}
_SYMBOL = {"x0": "x₀", "y0": "y₀", "z0": "z₀", "psi0": "ψ₀", "v": "v", "rho": "ρ"}


def _agreement(diff: float) -> str:
    """'to 3e-9', or 'to rounding' below 1e-14: the last bits of a residual change with the BLAS, and
    the committed report must not."""
    return "to rounding (below 1e-14)" if diff < 1e-14 else f"to {g(diff, 2)}"


def g(x: float, digits: int = 4) -> str:
    """A number for the report: ``digits`` significant figures, no "-0"."""
    if x == 0 or not math.isfinite(x):
        return "0" if x == 0 else str(x)
    s = f"{x:.{digits}g}"
    return "0" if float(s) == 0 else s


def matrix(M: np.ndarray, digits: int = 4) -> str:
    """Rows of a matrix; entries below 1e-12 of the largest are round-off and shown as 0."""
    M = np.atleast_2d(np.asarray(M, float))
    M = np.where(np.abs(M) < 1e-12 * np.abs(M).max(), 0.0, M)
    rows = [[g(float(v), digits) for v in row] for row in M]
    width = max(len(c) for r in rows for c in r)
    return "\n".join("    [" + "  ".join(c.rjust(width) for c in r) + "]" for r in rows)


def vector(v, digits: int = 4) -> str:
    return "(" + ", ".join(g(float(x), digits) for x in v) + ")"


# --------------------------------------------------------------------------------------------------
# Problem 2
# --------------------------------------------------------------------------------------------------


def _p2(r: report_data.Report, out: Path) -> list[str]:
    est, runs, c = r.estimates, r.runs, r.comparison
    L = ["## Problem 2 — the three scenarios", "",
         "The problem set's data files are lost, so the histories are simulated (`sitl/history.py`) from the true "
         "circle chosen in `scenarios/*.yaml` with each scenario's seed; the noise is as in the problem. "
         "The estimate is the maximum-likelihood fit of `guidance_service/estimation.py` (Gauss–Newton from "
         "an algebraic initial guess, no hand-picked start). Errors are q̃ = q − q̂ as in the problem.", "",
         "Analytic: to first order the ML estimator is unbiased (E[q̃] = 0) with covariance the Cramér–Rao "
         "bound (Jᵀ R⁻¹ J)⁻¹ at the true q and sample times. Monte Carlo: the same estimator over "
         f"{runs} fresh histories of each scenario (`roost montecarlo SCENARIO --runs {runs}`).", ""]
    for name, e in est.items():
        scn = e.scn
        h = scn.history
        L += [f"### P2a — {name}: σ = ({g(h.noise_std.x)}, {g(h.noise_std.y)}, {g(h.noise_std.z)}, "
              f"{g(h.noise_std.psi)}), N = {h.samples} on [{g(h.t_start)}, {g(h.t_comms_loss)}] s", "",
              f"q̂ from the scenario's own history (seed {scn.seed}): {e.fit.iterations} iterations, "
              f"converged = {e.fit.converged}, χ² = {g(e.fit.chi2)} for {e.fit.dof} degrees of freedom.", "",
              "| parameter | true q | q̂ | q̃ = q − q̂ | analytic E[q̃] | analytic σ²(q̃) (CRLB) | MC mean q̃ | MC σ²(q̃) | MC σ² ÷ CRLB |",
              "|---|---|---|---|---|---|---|---|---|"]
        qt, qh, err = scn.aircraft.q, e.fit.q, e.error
        for j, p in enumerate(circle.PARAMS):
            s = e.mc.params[p]
            L.append(f"| {_SYMBOL[p]} ({_UNITS[p]}) | {g(qt[j], 8)} | {g(qh[j], 8)} | {g(err[j])} | 0 | "
                     f"{g(e.crlb[j, j])} | {g(-s.bias)} | {g(s.std ** 2)} | {g(s.var_ratio, 3)} |")
        lo, hi = e.mc.nees_interval
        L += ["", f"Monte Carlo NEES of the fit's own covariance: mean {g(e.mc.nees_mean)} "
              f"(95 % interval for a consistent covariance: [{g(lo)}, {g(hi)}]); "
              f"{e.mc.failures} of {runs} histories rejected.", ""]

    L += ["### P2b — true, measured and estimated paths", ""]
    for name, e in est.items():
        tt = np.linspace(e.t[0], e.t[-1], 400)
        fig = _figure_paths(out, name, e, tt)
        L += [f"![{name}: paths]({fig})", ""]

    L += ["### P2c — comparison", ""]
    std, r21, r31, n1, n3 = c.std, c.r21, c.r31, c.n1, c.n3
    L += ["CRLB standard deviations (m, m, m, rad, m/s, m) and their ratios to scenario 1:", "",
          "| parameter | scenario 1 σ | scenario 2 σ | scenario 3 σ | 2 ÷ 1 | 3 ÷ 1 |", "|---|---|---|---|---|---|"]
    for j, p in enumerate(circle.PARAMS):
        L.append(f"| {_SYMBOL[p]} | {g(std['scenario1'][j])} | {g(std['scenario2'][j])} | {g(std['scenario3'][j])} "
                 f"| {g(r21[j], 3)} | {g(r31[j], 3)} |")
    horiz, gap, psi_pos, var_ratio, bias_sigma = c.horiz, c.gap, c.psi_pos, c.var_ratio, c.bias_sigma
    s1, s2 = est["scenario1"].scn, est["scenario2"].scn
    L += ["",
          f"- More samples on the same span (scenario 3, N = {n3}, against N = {n1}): every σ shrinks by "
          f"{g(r31.min(), 3)}–{g(r31.max(), 3)}, i.e. by about √({n1}/{n3}) = {g(math.sqrt(n1 / n3), 3)}: "
          "with independent samples the information grows linearly in N, so the standard deviation falls like "
          "1/√N.",
          f"- Noisier measurements (scenario 2): σ grows by {g(r21.min(), 3)}–{g(r21.max(), 3)}. The position "
          f"noise rises {g(c.noise_ratio_xy, 3)}× horizontally and "
          f"{g(c.noise_ratio_z, 3)}× vertically, the heading noise "
          f"{g(c.noise_ratio_psi, 3)}×. z₀ follows the vertical noise "
          f"({g(r21[2], 3)}×); x₀, y₀, ψ₀, v and ρ grow like the horizontal position noise, not like the heading "
          f"noise, because on this circle a heading sample is worth little: its σ times |ρ| is "
          f"{g(psi_pos['scenario1'], 3)} m (scenario 1) and {g(psi_pos['scenario2'], 3)} m (scenario 2) of "
          "along-track position, against a position σ of "
          f"{g(s1.history.noise_std.x, 3)} and {g(s2.history.noise_std.x, 3)} m.",
          f"- Monte Carlo against the analysis: the variance ratios MC ÷ CRLB lie in "
          f"{g(var_ratio.min(), 3)}–{g(var_ratio.max(), 3)} and the biases are at most "
          f"{g(bias_sigma.max(), 2)} CRLB σ (over {runs} runs a ratio's sampling error is ±{g(200 * math.sqrt(2 / runs), 2)} % "
          f"at 2σ and a bias's ±{g(2 / math.sqrt(runs), 2)} σ): with these N and noise levels the ML estimate is "
          "efficient, and its analytic covariance is the one to use downstream (P5d).",
          f"- P2b: over the history the estimated path is at most {g(gap['scenario1'], 3)} m, "
          f"{g(gap['scenario2'], 3)} m and {g(gap['scenario3'], 3)} m (scenarios 1, 2, 3) from the true one, "
          f"against a measurement scatter of {g(s1.history.noise_std.x, 2)}–{g(s2.history.noise_std.x, 2)} m per "
          f"point; the 1σ error of the estimated initial position is {g(horiz['scenario1'], 3)} m, "
          f"{g(horiz['scenario2'], 3)} m and {g(horiz['scenario3'], 3)} m.", ""]
    return L


def _figure_paths(out: Path, name: str, e: Estimate, tt: np.ndarray) -> str:
    from harness import report_figures
    q, qh = e.scn.aircraft.q, e.fit.q
    return report_figures.paths(out / f"p2b_{name}.png", f"P2b — {name}", e.t, tt, circle.position(q, tt)[:, :2],
                                e.Y[:, :2], circle.position(qh, tt)[:, :2], circle.position(q, e.t)[:, :2],
                                circle.position(qh, e.t)[:, :2])


# --------------------------------------------------------------------------------------------------
# Problems 3 and 4
# --------------------------------------------------------------------------------------------------


def _p3(lp: report_data.Loop, f: report_data.Filter) -> list[str]:
    d, T = lp.scn.drone, f.period
    L = ["## Problem 3 — the Kalman filter", "",
         "State X = [r; v], Ẋ = AX + Bu + w, Y = CX + ε with A = [[0, I], [0, −C_d I]], B = [0; I], "
         "C = [I, 0], C_d = " + g(d.drag) + " 1/s. The process noise w (gusts, model error) enters the velocity "
         f"with spectral density q² I, q = {g(d.accel_noise_density)} m/s²/√Hz (`drone.accel_noise_density`). "
         f"GPS fixes arrive at {g(d.gps.rate_hz)} Hz with covariance R_ε = diag{vector(np.diag(d.gps.noise_cov))} m²; "
         f"the continuous design uses their equivalent density R_c = R_ε T, T = {g(T)} s.", "",
         "Continuous filter: dX̂/dt = AX̂ + Bu + K(Y − CX̂), K = PCᵀR_c⁻¹, "
         "Ṗ = AP + PAᵀ + Q_c − PCᵀR_c⁻¹CP, P(0) = diag(P_r(0), P_v(0)). "
         "Its steady state (`scipy.linalg.solve_continuous_are`):", "",
         "P∞ =", "", matrix(lp.P_inf), "", "K∞ =", "", matrix(lp.K_inf), "",
         "Filter poles (eigenvalues of A − K∞C): " + _poles(f.poles) + ".", ""]

    # What flies: the sampled-data filter, exact discretisation, and how close its steady state is.
    pc, pp, pq = f.P_cont, f.P_prior, f.P_post
    L += ["Implementation (`guidance_service/kalman.py`): the filter runs sampled, predicting with the exact "
          "Φ = e^{AT}, Γ = ∫e^{As}ds B and the Van Loan Q_d = ∫e^{As}Q_c e^{Aᵀs}ds (`roost/lti.py`), not the "
          "worked answer's Φ = I + AT without noise, and updating at each fix in Joseph form. Its steady state (discrete "
          "Riccati equation) against the continuous design:", "",
          "| | P∞ continuous | P⁻ before a fix | P⁺ after a fix | (P⁻ + P⁺)/2 ÷ P∞ |", "|---|---|---|---|---|"]
    for j, lab in enumerate(("σ²(x)", "σ²(y)", "σ²(z)", "σ²(vx)", "σ²(vy)", "σ²(vz)")):
        L.append(f"| {lab} | {g(pc[j])} | {g(pp[j])} | {g(pq[j])} | {g(0.5 * (pp[j] + pq[j]) / pc[j], 5)} |")
    L += ["", f"The continuous P∞ lies between the sampled filter's covariance before and after a fix "
          f"({g(100 * (pp[0] / pc[0] - 1), 2)} % above, {g(100 * (1 - pq[0] / pc[0]), 2)} % below in position), "
          "so the continuous design is a good summary of the sampled filter at 10 Hz.", ""]

    # Zero process noise: the gain decays.
    ts, Pq, Pn = f.times, f.P_quiet, f.P_noisy
    L += ["Zero process noise (the worked answer's assumption, Q = 0): the Riccati equation has no stabilising steady "
          "state (`steady_state` raises `NoSteadyState`). P(t) decays to 0 — the filter ends up trusting its "
          "model and ignoring the GPS — and so does the gain. For a double integrator the closed forms are "
          "P_rr → 4R_c/t, P_vv → 12R_c/t³, K_r → 4/t, K_v → 6/t² (tested in `tests/guidance_service/test_kalman.py`); with the "
          "drag the velocity is pinned faster and P_rr → R_c/t. With the scenario's noise P(t) instead settles "
          "at P∞:", "",
          "| t, s | σ²(x), Q = 0 | σ²(x)·t/R_c, Q = 0 | σ²(vx), Q = 0 | ‖K(t)‖, Q = 0 | σ²(x), q = "
          f"{g(d.accel_noise_density)} | ‖K(t)‖, q = {g(d.accel_noise_density)} |", "|---|---|---|---|---|---|---|"]
    for k, tk in enumerate(ts):
        kq, kn = f.gain_quiet[k], f.gain_noisy[k]
        ratio = g(Pq[k][0, 0] * tk / lp.R_c[0, 0], 3) if tk > 0 else "—"
        # The ODE solver's absolute tolerance is 1e-12: smaller variances are not resolved.
        pvv = g(Pq[k][3, 3]) if Pq[k][3, 3] > 1e-10 else "< 1e-10"
        L.append(f"| {g(tk)} | {g(Pq[k][0, 0])} | {ratio} | {pvv} | {g(kq)} | {g(Pn[k][0, 0])} | {g(kn)} |")
    L.append("")
    return L


def _complex(z: complex, digits: int = 4) -> str:
    if abs(z.imag) < 1e-9:
        return g(z.real, digits)
    return f"{g(z.real, digits)} ± {g(abs(z.imag), digits)}j"


def _poles(eigenvalues) -> str:
    return ", ".join(sorted({_complex(z) for z in eigenvalues}))


def _p4(lp: report_data.Loop, law: report_data.Law) -> list[str]:
    kp, kv, coupling = law.kp, law.kv, law.coupling
    L = ["## Problem 4 — the guidance law", "",
         "(a) Feed-forward plus state feedback, u = u0(t) + F(X − X_l(t)), X_l = [r_l; ṙ_l], "
         "r_l = (x_a, y_a, z_a + z_l). The feed-forward u0 = r̈_l + C_d ṙ_l makes the landing point's own "
         "motion a solution of the drone's dynamics (Ẋ_l = AX_l + Bu0), so the guidance error δX = X − X_l "
         "obeys δẊ = (A + BF)δX and F only has to make A + BF Hurwitz (tested: a noise-free drone started on "
         "X_l stays on it to < 1e-6 m over 300 s). |u| is limited to "
         f"{g(lp.scn.drone.accel_limit)} m/s² by scaling (direction kept).", "",
         "F is the LQR gain for Q = I, R = I (`guidance_service/guidance.py`): per axis "
         f"u = u0 − {g(kp)}·δr − {g(kv)}·δv, closed-loop poles {_poles(law.poles)}. "
         "For comparison the worked answer's poles (−0.1, −0.3, −0.12, −0.18, −0.45, −0.2) give "
         f"F = ", "", matrix(lp.F_slow), "",
         f"(slow: its slowest pole is a {g(law.slow_time_constant, 3)} s time constant).", "",
         "(b) With the estimate X̂ in the law, u = u0 + F(X̂ − X_l) = u0 + F(δX − X̃), X̃ = X − X̂, and the "
         "continuous filter of Problem 3, the guidance and estimation errors obey", "",
         "    d/dt [δX; X̃] = [[A + BF, −BF], [0, A − KC]] [δX; X̃] + [[I, 0], [I, −K]] [w; ε]", "",
         "(`guidance_service/error_analysis.py`; the worked answer writes A + GC with G = −K). The system is "
         "block-triangular, so its poles are those of the guidance loop and of the filter (separation): "
         f"{_poles(law.system.poles)}.", ""]
    decoupled = "so each axis is its own 4-state system" if coupling < 1e-12 else "so the axes are coupled"
    L += [f"The scenario's numbers, x axis (largest entry of 𝒜 coupling different axes: {g(coupling, 2)}, "
          f"{decoupled}), state (δx, δvx, x̃, ṽx), noise (w_vx, ε_x):", "",
          "𝒜_x =", "", matrix(law.A_x), "",
          "𝒢_x =", "", matrix(law.G_x), ""]
    return L


# --------------------------------------------------------------------------------------------------
# Problem 5
# --------------------------------------------------------------------------------------------------


def _p5(r: report_data.Report, out: Path) -> list[str]:
    from harness import report_figures
    lp, est, runs = r.loop, r.estimates, r.runs
    scn, d = lp.scn, lp.scn.drone
    L = ["## Problem 5 — closed loop", "",
         f"Fixed-step simulation (`harness/tracking.py`): truth stepped exactly at {scn.sim.physics_rate_hz} Hz with "
         f"its process noise, the sampled filter on GPS at {g(d.gps.rate_hz)} Hz, the law at "
         f"{scn.sim.control_rate_hz} Hz, from t = 0 with r̂(0) = {vector(d.position)} m, v̂(0) = 0, true r(0), "
         "v(0) drawn from N(r̂(0), P_r(0)), N(v̂(0), P_v(0)); seed = the scenario's.", ""]

    # P5a
    a = r.true_circle
    tr, t_in, rms, saturated, overshoot, Ps = a.run, a.settled_at, a.rms, a.saturated, a.overshoot, a.P_sampled
    fig = report_figures.tracking_errors(out / "p5a_scenario1.png", "P5a — scenario 1, true circle",
                                         tr.t, tr.error, zoom_from=P5_SETTLED)
    L += ["### P5a — true circle", "", f"![P5a]({fig})", "",
          f"The drone starts {g(a.start_distance, 3)} m from the landing point; the command is at the limit "
          f"{g(d.accel_limit)} m/s² for {g(saturated, 3)} s of the approach, the drone overshoots by "
          f"{g(overshoot, 3)} m along the initial line of sight, and it stays within the pad radius "
          f"({g(scn.aircraft.pad_radius)} m) from t = {g(t_in, 3)} s on. After {g(P5_SETTLED)} s the RMS errors are "
          f"r − r_l: {vector(rms[:3], 3)} m and v − ṙ_l: {vector(rms[3:], 3)} m/s, against the steady-state "
          f"σ of the sampled loop (below) {vector(np.sqrt(np.diag(Ps)[:3]), 3)} m and "
          f"{vector(np.sqrt(np.diag(Ps)[3:6]), 3)} m/s (a single {g(P5_DURATION - P5_SETTLED)} s run with a "
          "correlation time of a few seconds: agreement within a few tens of per cent is all it can show; "
          "P5b checks it properly).", ""]

    # P5b
    b = r.steady_state
    P, mc, mcs, r_c, r_s, P_slow = b.P, b.mc, b.mc_sampled, b.ratio, b.ratio_sampled, b.P_slow
    labels = ("δx", "δy", "δz", "δvx", "δvy", "δvz")
    L += ["### P5b — steady-state covariance of the guidance error", "",
          "With the steady-state gain K∞ the error system of P4b is Hurwitz and its covariance is the unique "
          "solution of 𝒜P + P𝒜ᵀ + 𝒢 diag(Q_c, R_c) 𝒢ᵀ = 0 (`scipy.linalg.solve_continuous_lyapunov`). Its "
          "guidance block, m² and m²/s²:", "", "P_δX =", "", matrix(P[:6, :6]), "",
          "The worked answer's answer P_δX = 0 follows from assuming Q = 0 *and* a steady-state gain, which contradict "
          "each other: with Q = 0 the gain decays to 0 (Problem 3), A − KC → A has eigenvalues at 0, and the "
          "Lyapunov equation is singular (infinitely many solutions, 0 among them), so it says nothing. With "
          "any process noise the gain exists and P_δX is the non-zero matrix above; its estimation block X̃ "
          f"equals the Riccati P∞ of Problem 3 {_agreement(b.estimation_gap)}.", "",
          "Checks by Monte Carlo of the loop itself (truth, filter and law tracking scenario 1's landing point, "
          f"{runs} paths, pooled every 2 s after 20 s; `error_analysis.monte_carlo_covariance`):", "",
          "| | Lyapunov (continuous, K∞) | MC, continuous filter (5 ms steps) | ratio | discrete Lyapunov, sampled loop (10 Hz fixes, 50 Hz law) | MC, sampled loop | ratio |",
          "|---|---|---|---|---|---|---|"]
    for j in range(6):
        L.append(f"| σ²({labels[j]}) | {g(P[j, j])} | {g(mc.P[j, j])} | {g(r_c[j], 3)} | {g(Ps[j, j])} | "
                 f"{g(mcs.P[j, j])} | {g(r_s[j], 3)} |")
    worst = b.worst
    L += ["", f"Largest relative difference on the diagonal: {g(100 * worst, 2)} % "
          f"({'within' if worst <= 0.10 else 'NOT within'} the 10 % asked for; the Monte Carlo's own "
          f"sampling error is about {g(b.sampling_error, 2)} %). Largest |u| in the Monte Carlo: "
          f"{g(max(mc.max_accel, mcs.max_accel), 3)} m/s² < {g(d.accel_limit)}: the saturation never acts, so "
          "the linear analysis applies. The sampled loop that flies differs from the continuous analysis by "
          f"{g(b.sampled_vs_continuous, 2)} % at most.", "",
          f"With the worked answer's slow poles instead of LQR the same analysis gives σ²(δx, δy, δz) = "
          f"{vector(np.diag(P_slow)[:3], 3)} m²: a slow loop lets the noise drive the drone "
          f"{g(math.sqrt(P_slow[0, 0] / P[0, 0]), 3)}× further from the pad.", ""]

    # P5c
    L += ["### P5c — estimated circle", "",
          "The guidance now tracks the landing point of q̂ (Problem 2a, each scenario's own history); the error "
          "is measured against the true landing point. Dashed: r_l(q̂) − r_l(q), the part the estimate alone "
          "contributes.", ""]
    c = r.estimated
    observed, envs, mc_rms, loop_h, rows = c.observed, c.envelopes, c.mc_rms, c.loop_sigma, c.rows
    for name, trc in c.runs.items():
        fig = report_figures.tracking_errors(out / f"p5c_{name}.png", f"P5c — {name}, estimated circle",
                                             trc.t, trc.error, zoom_from=P5_SETTLED, predicted=trc.prediction_error[:, :3])
        L += [f"![P5c {name}]({fig})", ""]
    L += ["| scenario | t, s | observed horizontal |r − r_l|, m | |r_l(q̂) − r_l(q)|, m | predicted 1σ (P5d), m |",
          "|---|---|---|---|---|"]
    L += [f"| {n} | {g(tk)} | {g(o, 3)} | {g(p, 3)} | {g(s, 3)} |" for n, tk, o, p, s in rows]
    L.append("")

    # P5d
    fig = report_figures.envelope(out / "p5d_envelope.png", "P5d — landing-point prediction error from q̂",
                                  HORIZON, envs, mc_rms, observed)
    L += ["### P5d — is the error bounded?", "",
          "After comms loss the landing point is a prediction from q̂, and its error r_l(q) − r_l(q̂) ≈ G(t)q̃, "
          "G = ∂r/∂q (`roost.circle.position_jacobian`), has covariance G(t) P_q G(t)ᵀ with P_q the fit's "
          "covariance. Resolved along and across the predicted track:", "", f"![P5d]({fig})", "",
          "| scenario | σ_ω, rad/s | along-track growth |ρ|σ_ω, m/s | 1σ at t_w + 35 s, m | t when 1σ reaches the pad radius, s | t when 1σ reaches |ρ|, s | bound 2|ρ|, m | RMS as t → ∞, m |",
          "|---|---|---|---|---|---|---|---|---|"]
    for name, env in envs.items():
        e = est[name]
        rate, t_pad, t_rho, s_tw = env.rate, c.t_pad[name], c.t_rho[name], c.sigma_tw[name]
        L.append(f"| {name} | {g(rate / abs(e.fit.q[5]), 3)} | {g(rate, 3)} | {g(s_tw, 3)} | {g(t_pad, 3)} | "
                 f"{g(t_rho, 3)} | {g(env.bound, 4)} | {g(math.sqrt(2) * abs(e.fit.q[5]), 4)} |")
    s1, s2 = envs["scenario1"], envs["scenario2"]
    inside, worst, t_land, at_land, t_pads = c.inside, c.worst, c.t_land, c.at_land, c.t_pad
    L += ["",
          "Bounded, but the useful answer is not the bound. The worked answer's ≈ 1000 m is the geometric bound 2|ρ|: "
          "two points on (nearly) the same circle are never further apart than its diameter, so the error "
          "cannot grow forever. What matters for landing is how fast it grows: the along-track part of "
          "G P_q Gᵀ grows about linearly at |ρ|σ_ω because an error in ω = v/ρ makes the predicted aircraft "
          "drift out of phase, while the cross-track part stays bounded (centre and radius errors). The "
          "linearised σ grows without limit; the true error, as the Monte Carlo of q ~ N(q̂, P_q) pushed "
          "through the circle shows, saturates: for a phase error N(0, s²) its RMS is |ρ|√(2(1 − e^{−s²/2})) "
          "→ √2|ρ|, and its maximum is 2|ρ| (Monte Carlo RMS at t = "
          f"{g(HORIZON[-1])} s: {g(mc_rms['scenario1'][-1], 4)} m in scenario 1, against √2|ρ̂| = "
          f"{g(math.sqrt(2) * abs(est['scenario1'].fit.q[5]), 4)} m; the linearised 1σ there is "
          f"{g(s1.along[-1], 3)} m).", "",
          f"Scenario 2's history is noisier, so its along-track error grows {g(s2.rate / s1.rate, 3)}× as fast "
          f"as scenario 1's ({g(s2.rate, 3)} against {g(s1.rate, 3)} m/s); its 1σ reaches the pad radius at "
          f"t = {g(t_pads['scenario2'], 3)} s against {g(t_pads['scenario1'], 3)} s. At t_w + 35 s = {g(t_land)} s "
          f"the predicted 1σ is {g(at_land['scenario1'], 3)} m (scenario 1) and {g(at_land['scenario2'], 3)} m "
          f"(scenario 2), {g(s1.bound / at_land['scenario1'], 3)}× and {g(s2.bound / at_land['scenario2'], 3)}× "
          "below the bound: for a landing soon after t_w the bound is irrelevant and G P_q Gᵀ is the answer.", "",
          f"In the P5c runs (from t = {g(P5_SETTLED)} s, after the approach) the observed horizontal error is "
          f"within the predicted 3σ for {g(100 * inside['scenario1'], 3)} % (scenario 1) and "
          f"{g(100 * inside['scenario2'], 3)} % (scenario 2) of the time, and at most "
          f"{g(worst['scenario1'], 3)}σ and {g(worst['scenario2'], 3)}σ; this σ adds the loop's own "
          f"steady-state horizontal σ, {g(loop_h, 3)} m (P5b), to the prediction's. One run is one draw of q̃, "
          "so its error is a sample of the envelope, not the envelope itself.", ""]
    return L


# --------------------------------------------------------------------------------------------------
# The command
# --------------------------------------------------------------------------------------------------


def build(out: Path, runs: int) -> str:
    """Compute everything, write the figures into ``out`` and return the Markdown."""
    out.mkdir(parents=True, exist_ok=True)
    return render(report_data.compute(runs), out)


def render(r: report_data.Report, out: Path) -> str:
    """The Markdown of the computed report ``r``, its figures written into ``out``."""
    runs = r.runs
    L = ["# Roost — the landing problem set, answered", "",
         f"Generated by `roost report --runs {runs}`; every number below is computed by `harness/report.py` from "
         "the code that flies (nothing typed in by hand). Frames and parameters as in docs/problem.md: "
         "q = (x₀, y₀, z₀, ψ₀, v, ρ), x north, y east, z up.", ""]
    L += _p2(r, out)
    L += _p3(r.loop, r.filter)
    L += _p4(r.loop, r.law)
    L += _p5(r, out)
    return "\n".join(L)


def cmd_report(args) -> int:
    out = Path(args.out)
    if out.exists() and not out.is_dir():
        raise InputError(f"--out: {out} exists and is not a directory")
    if int(args.runs) < 2:
        raise InputError(f"--runs: must be >= 2 for Monte Carlo statistics, got {args.runs}")
    text = build(out, int(args.runs))
    (out / "report.md").write_text(text, encoding="utf-8")
    print(f"wrote {out / 'report.md'}")
    return 0
