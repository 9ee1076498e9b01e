"""Landing logic as a pure object: phases, the rendezvous plan, the descent.

Phases: ``hold`` (regulate at the start point until the battery-low event), ``rendezvous`` (a planned
transfer to a point ``approach_height`` above the predicted pad, arriving with the pad's velocity and
already sinking at ``descent_rate``), ``descent`` (follow the pad down at ``descent_rate`` until the
drone SITL reports contact; with the filter's velocity covariance, in the final metre no faster than
a contact within ``max_touchdown_speed`` allows, ``Lander._final_sink``), and ``done``.

The rendezvous is planned in the pad-relative error δ = X − X_h(t), X_h the hover point moving with
the predicted pad. Because u0(t) = r̈_h + C_d ṙ_h cancels the pad's motion, δ̇ = Aδ + B w with
w = u − u0. The plan holds w constant on K segments and, among all such transfers of δ to its target
in time T, takes the one with the smallest peak |u0 + w| (a Chebyshev problem, solved by Lawson's
re-weighted least norm; its first iterate is the minimum-energy transfer). T is the shortest horizon
(searched) whose peak stays below ``plan_margin`` × accel_limit, leaving the rest to the feedback.
The result is close to bang-bang, about a third shorter than the minimum-energy transfer under the
same bound. Every matrix is kron(2×2 per axis, I₃), so exponentials are closed forms. The command at
every tick is the law of guidance.py, u = sat(u_ref + F (X̂ − X_ref)), computed on Python floats
(``Lander.setpoint``, ``Plan.reference``): at the control rate numpy's per-call overhead on 3- and
6-vectors cost more than the arithmetic.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from functools import cached_property

import numba
import numpy as np

from guidance_service import contact, guidance

HOLD, RENDEZVOUS, DESCENT, DONE = "hold", "rendezvous", "descent", "done"


@dataclass(frozen=True)
class LandingConfig:
    pad_offset: float          # z_l, m
    drag: float                # C_d, 1/s
    accel_limit: float         # m/s²
    approach_height: float = 1.5   # m above the pad where the descent starts
    descent_rate: float = 0.6      # m/s, relative to the pad (must stay below max_touchdown_speed)
    plan_margin: float = 0.92      # fraction of accel_limit the plan may use
    min_horizon: float = 4.0       # s
    max_horizon: float = 240.0     # s
    max_touchdown_speed: float = float("inf")   # m/s: the judge's limit on the relative speed at contact
    gate_height: float = 1.0       # m above the pad: the final metre, where the contact rule acts
    # P(too fast) the final metre allows a contact (Lander._final_sink). Measured on the scheduled JSBSim
    # loiter in steady wind and the drone's gusts, seeds 1-40 (32/40 landed without the rule): 0.01 lands
    # 38/40; 0.005 lands 34/40 (hovering longer, 3 drift off the pad); 0.01 with the gate only (no
    # lowered sink) 36/40, 0.05 so 33/40; 0.01 in the final half metre only 36/40.
    contact_risk: float = 0.01
    # With a relative sensor (guidance_service.precision): the rendezvous ends at a stand-off height and
    # the descent starts from wherever the drone is when the pad is tracked, so it is not capped at
    # twice the approach height, and above the approach height its reference sinks at
    # descent_rate + sink_gain × (height − approach_height) (an exponential approach: a continuous
    # velocity, 9 s from 20 m with 0.25 1/s). None: the history-only descent.
    descent_start_cap: float | None = None
    sink_gain: float | None = None
    climb_rate: float | None = None   # m/s of the hold's climb; None: twice the descent rate


# --- per-axis closed forms for a = [[0, 1], [0, −c]], b = [0, 1] -----------------------------------


def _phi_gamma(c: float, s: float) -> tuple[float, float, float, float]:
    """(φ01, φ11, γ0, γ1) of e^{as} = [[1, φ01], [0, φ11]] and of ∫₀^s e^{aσ} b dσ = (γ0, γ1), the
    response to a unit step of w held for s."""
    if c == 0:
        return s, 1.0, s * s / 2, s
    g = -math.expm1(-c * s) / c
    return g, math.exp(-c * s), (s - g) / c, g


def _floats(a) -> list:
    return a.tolist() if type(a) is np.ndarray else [float(c) for c in a]


def _axes(x6: np.ndarray) -> np.ndarray:
    """[r; v] (6,) → per-axis (3, 2) rows (position, velocity)."""
    return np.stack([x6[:3], x6[3:]], axis=1)


@dataclass(frozen=True)
class Plan:
    """A transfer of the pad-relative error δ over ``horizon`` s: w held constant on each of K
    segments (ZOH), so the reference state is exact at every τ."""

    t0: float
    horizon: float
    w: np.ndarray          # (K, 3) w on each segment
    nodes: np.ndarray      # (K + 1, 3, 2) δ at the segment boundaries, per axis (position, velocity)
    drag: float

    @property
    def t_end(self) -> float:
        return self.t0 + self.horizon

    @property
    def delta0(self) -> np.ndarray:
        return self.nodes[0]

    @property
    def target(self) -> np.ndarray:
        return self.nodes[-1]

    def _segment(self, tau) -> tuple[np.ndarray, np.ndarray]:
        K = len(self.w)
        h = self.horizon / K
        tau = np.clip(np.atleast_1d(np.asarray(tau, float)), 0.0, self.horizon)
        k = np.minimum((tau / h).astype(int), K - 1)
        return k, tau - k * h

    def control(self, tau) -> np.ndarray:
        """w(τ), shape (len(τ), 3)."""
        k, _ = self._segment(tau)
        return self.w[k]

    @cached_property
    def _rows(self) -> tuple[list, list]:
        return self.nodes.tolist(), self.w.tolist()

    def reference(self, tau: float) -> tuple[list, list]:
        """(δ_ref(τ) as [r; v], w(τ)) on floats, for one τ: the per-tick path of ``state`` and ``control``."""
        nodes, w = self._rows
        K = len(w)
        h = self.horizon / K
        tau = min(max(tau, 0.0), self.horizon)
        k = min(int(tau / h), K - 1)
        p, e, g0, g1 = _phi_gamma(self.drag, tau - k * h)
        (r0, v0), (r1, v1), (r2, v2) = nodes[k]
        a0, a1, a2 = w[k]
        return [r0 + v0 * p + a0 * g0, r1 + v1 * p + a1 * g0, r2 + v2 * p + a2 * g0,
                v0 * e + a0 * g1, v1 * e + a1 * g1, v2 * e + a2 * g1], w[k]

    def state(self, tau: float) -> np.ndarray:
        """δ_ref(τ) as [r; v] (6,)."""
        return np.array(self.reference(tau)[0])


def plan_transfer(t0: float, delta0: np.ndarray, target: np.ndarray, horizon: float, drag: float,
                  u0: np.ndarray | None = None, segments: int = 80, iterations: int = 60) -> Plan:
    """The transfer of δ from ``delta0`` to ``target`` in ``horizon`` s with the smallest peak
    |u0 + w| (u0: the feed-forward at each segment's midpoint, (K, 3); None for zero).

    Minimising the peak is a Chebyshev problem; Lawson's iteration solves it as a sequence of
    weighted least-norm problems (each closed-form: two end conditions per axis), re-weighting each
    segment by its own |u|. The first iterate is the minimum-energy transfer.
    """
    d0, dT = _axes(np.asarray(delta0, float)), _axes(np.asarray(target, float))
    minimax = u0 is not None
    u0 = np.zeros((segments, 3)) if u0 is None else np.ascontiguousarray(u0, dtype=float)
    p, e, g0, g1 = _phi_gamma(drag, horizon / segments)
    w, nodes = _lawson(np.array([[1.0, p], [0.0, e]]), np.array([g0, g1]), d0, dT, u0,
                       iterations if minimax else 1)
    return Plan(t0=float(t0), horizon=float(horizon), w=w, nodes=nodes, drag=float(drag))


def warm_up() -> None:
    """Compile (or load) the planner's kernel before the landing needs it: as kalman.warm_up."""
    plan_transfer(0.0, np.ones(6), np.zeros(6), 10.0, 0.1, np.zeros((80, 3)))


@numba.njit(cache=True)
def _lawson(phi, gam, d0, dT, u0, iterations):
    """plan_transfer's iteration, compiled (the horizon search runs it some thirty times): per axis
    (2, 2) Φ and (2,) Γ of one segment, δ0 and δ_T as (3, 2), u0 (K, 3). Returns w (K, 3) and the
    nodes (K + 1, 3, 2)."""
    K = u0.shape[0]
    # M[k] = Φ^{K−1−k} Γ: how w on segment k moves the final state (the same for every axis).
    M = np.empty((K, 2))
    m0, m1 = gam[0], gam[1]
    p00, p01, p10, p11 = 1.0, 0.0, 0.0, 1.0   # Φ^K, built alongside
    for k in range(K - 1, -1, -1):
        M[k, 0], M[k, 1] = m0, m1
        m0, m1 = phi[0, 0] * m0 + phi[0, 1] * m1, phi[1, 0] * m0 + phi[1, 1] * m1
        p00, p01, p10, p11 = (phi[0, 0] * p00 + phi[0, 1] * p10, phi[0, 0] * p01 + phi[0, 1] * p11,
                              phi[1, 0] * p00 + phi[1, 1] * p10, phi[1, 0] * p01 + phi[1, 1] * p11)
    # With z = u0 + w (the total command): Mᵀ z = (δ_T − Φ^K δ0) + Mᵀ u0 =: E, per axis.
    E = np.empty((2, 3))
    for a in range(3):
        for r in range(2):
            mu = 0.0
            for k in range(K):
                mu += M[k, r] * u0[k, a]
            pr0, pr1 = (p00, p01) if r == 0 else (p10, p11)
            E[r, a] = (dT[a, r] - (d0[a, 0] * pr0 + d0[a, 1] * pr1)) + mu
    rho = np.empty(K)
    for k in range(K):
        rho[k] = 1.0 / K
    z = np.zeros((K, 3))
    Minv = np.empty((K, 2))
    for _ in range(iterations):
        # argmin Σ ρ_k |z_k|² s.t. Mᵀ z = E: z = R⁻¹M (Mᵀ R⁻¹ M)⁻¹ E, the 2 × 2 Gram matrix inverted in closed form
        g00 = g01 = g11 = 0.0
        for k in range(K):
            Minv[k, 0], Minv[k, 1] = M[k, 0] / rho[k], M[k, 1] / rho[k]
            g00 += M[k, 0] * Minv[k, 0]
            g01 += M[k, 0] * Minv[k, 1]
            g11 += M[k, 1] * Minv[k, 1]
        det = g00 * g11 - g01 * g01
        for a in range(3):
            l0 = (g11 * E[0, a] - g01 * E[1, a]) / det
            l1 = (g00 * E[1, a] - g01 * E[0, a]) / det
            for k in range(K):
                z[k, a] = Minv[k, 0] * l0 + Minv[k, 1] * l1
        total = 0.0
        for k in range(K):   # re-weight each segment by its own |z|
            rho[k] *= max(math.sqrt(z[k, 0] * z[k, 0] + z[k, 1] * z[k, 1] + z[k, 2] * z[k, 2]), 1e-12)
            total += rho[k]
        for k in range(K):
            rho[k] /= total
    w = np.empty((K, 3))
    nodes = np.empty((K + 1, 3, 2))
    for a in range(3):
        nodes[0, a, 0], nodes[0, a, 1] = d0[a, 0], d0[a, 1]
    for k in range(K):
        for a in range(3):
            w[k, a] = z[k, a] - u0[k, a]
            r, v = nodes[k, a, 0], nodes[k, a, 1]
            nodes[k + 1, a, 0] = (phi[0, 0] * r + phi[0, 1] * v) + w[k, a] * gam[0]
            nodes[k + 1, a, 1] = (phi[1, 0] * r + phi[1, 1] * v) + w[k, a] * gam[1]
    return w, nodes


def peak_command(plan: Plan, path, samples: int = 161) -> float:
    """max |u0 + w| over the plan's horizon: the acceleration the plan needs, before feedback."""
    taus = np.linspace(0.0, plan.horizon, samples)
    _, vel, acc = path.kinematics(plan.t0 + taus)
    u0 = guidance.feedforward(vel, acc, plan.drag)
    return float(np.max(np.linalg.norm(u0 + plan.control(taus), axis=1)))


def feedforward_samples(path, t0: float, horizon: float, drag: float, segments: int = 80):
    taus = (np.arange(segments) + 0.5) * horizon / segments
    _, vel, acc = path.kinematics(t0 + taus)
    return guidance.feedforward(vel, acc, drag)


class Lander:
    """The phase machine. Pure: it is told the time, the filter's state and the aircraft's predicted
    path (any object with ``state_at(t)`` and ``kinematics(t)``: the loiter estimate)."""

    def __init__(self, cfg: LandingConfig, F: np.ndarray, hold_point: np.ndarray):
        self.cfg = cfg
        self.F = np.asarray(F, float)
        self._F_rows = self.F.tolist()
        self.hold_point = np.asarray(hold_point, float)
        self.phase = HOLD
        self.plan: Plan | None = None
        self.path = None
        self.t_descent: float | None = None
        self.h_descent = cfg.approach_height
        self.waiting = False      # set by the core when navigation is too uncertain to go down,
        self.wait_height = cfg.approach_height   # with the height above the pad to climb back to,
        self.clearance = 0.0      # and how much higher than planned the rendezvous must arrive (m)
        self.velocity_cov: np.ndarray | None = None   # the filter's P_vv, set by the core: the gate's input
        self.gated = False        # the contact gate holds the sink this tick
        self._sink = cfg.descent_rate   # the reference's sink: lower only in the final metre's budget
        self._held = False
        # the sink the camera's view asks close in (guidance_service.view_hold: 0 holds, < 0 climbs), set
        # by the core; None: the descent's own
        self.view_sink: float | None = None
        self._viewing = False
        self.plan_height = cfg.approach_height   # the height above the pad the rendezvous ends at

    # --- the hover point riding on the predicted pad -------------------------------------------

    def hover_reference(self, path, t: float, height: float, sink: float = 0.0) -> tuple[np.ndarray, np.ndarray]:
        """(X_h(t), u0(t)) of the point ``height`` above the predicted pad, sinking at ``sink``."""
        x, u0 = self._hover(path, t, height, sink)
        return np.array(x), np.array(u0)

    def _hover(self, path, t: float, height: float, sink: float = 0.0) -> tuple[list, list]:
        """``hover_reference`` on floats; u0 = r̈ + C_d ṙ (guidance.feedforward)."""
        (p0, p1, p2), (v0, v1, v2), (a0, a1, a2) = map(_floats, path.state_at(t))
        v2 = v2 + -sink
        c = self.cfg.drag
        return [p0, p1, p2 + (self.cfg.pad_offset + height), v0, v1, v2], [a0 + c * v0, a1 + c * v1, a2 + c * v2]

    # --- planning --------------------------------------------------------------------------------

    def start_landing(self, t: float, xhat: np.ndarray, path, height: float | None = None,
                      sink: float | None = None) -> Plan:
        """Plan the fastest feasible rendezvous from the current estimate to the hover point
        ``height`` above the pad (the approach height), arriving sinking at ``sink`` (the descent rate)."""
        cfg = self.cfg
        self.path = path
        self.plan_height = cfg.approach_height if height is None else float(height)
        xh, _ = self.hover_reference(path, t, self.plan_height)
        delta0 = np.asarray(xhat, float) - xh
        target = np.array([0, 0, 0, 0, 0, -(cfg.descent_rate if sink is None else sink)], float)
        limit = cfg.plan_margin * cfg.accel_limit

        def make(T: float) -> Plan:
            return plan_transfer(t, delta0, target, T, cfg.drag, feedforward_samples(path, t, T, cfg.drag))

        def peak(T: float) -> float:
            return peak_command(make(T), path)

        T, feasible = cfg.min_horizon, False
        while T <= cfg.max_horizon:
            if peak(T) <= limit:
                feasible = True
                break
            T *= 1.1
        if feasible and T > cfg.min_horizon:
            lo, hi = T / 1.1, T
            for _ in range(10):
                mid = 0.5 * (lo + hi)
                lo, hi = (lo, mid) if peak(mid) <= limit else (mid, hi)
            T = hi
        self.plan = make(T)
        self.phase = RENDEZVOUS
        return self.plan

    @property
    def planned_touchdown(self) -> float | None:
        if self.plan is None:
            return None
        return self.plan.t_end + self.cfg.approach_height / self.cfg.descent_rate

    # --- the command at a control tick -----------------------------------------------------------

    def command(self, t: float, xhat: np.ndarray) -> np.ndarray:
        """u at time t for the estimate X̂ = [r̂; v̂] (``setpoint`` as an array)."""
        return np.array(self.setpoint(t, np.asarray(xhat, float).tolist()))

    def setpoint(self, t: float, xhat: list) -> tuple[float, float, float]:
        """u at time t for X̂ given as 6 floats, on floats: the per-tick path."""
        cfg = self.cfg
        if self.phase == HOLD or self.path is None:
            return guidance.law(xhat, self.hold_point.tolist() + [0.0, 0.0, 0.0], (0.0, 0.0, 0.0), self._F_rows,
                                cfg.accel_limit)
        if self.phase == DONE:
            return 0.0, 0.0, 0.0
        if self.phase == RENDEZVOUS and t >= self.plan.t_end:
            # Descend from where the drone is, not from where the plan wanted it: a lag left by the
            # transfer would otherwise be caught up vertically, i.e. by sinking faster than planned.
            xh, _ = self._hover(self.path, t, 0.0)
            self.phase, self.t_descent = DESCENT, t
            cap = 2.0 * cfg.approach_height if cfg.descent_start_cap is None else cfg.descent_start_cap
            self.h_descent = min(max(xhat[2] - xh[2], 0.0), cap)
        if self.phase == RENDEZVOUS:
            xh, u0 = self._hover(self.path, t, self.plan_height)
            delta, w = self.plan.reference(t - self.plan.t0)
            x_ref = [a + b for a, b in zip(xh, delta)]
            x_ref[2] += self.clearance
            u_ref = [a + b for a, b in zip(u0, w)]
        else:
            if cfg.sink_gain is None:
                height = self.h_descent - self._sink * (t - self.t_descent)
                sink = self._sink
            else:
                height, sink = self._profile(t - self.t_descent)
            if self.waiting or self._held:
                if not self._held:   # hold from the height reached: climb back from there
                    self._held, self.h_descent, self.t_descent = True, height, t
                top = max(self.h_descent, self.wait_height)
                climb = 2 * cfg.descent_rate if cfg.climb_rate is None else cfg.climb_rate
                height = min(self.h_descent + climb * (t - self.t_descent), top)
                sink = -climb if height < top else 0.0
                if height >= top or cfg.climb_rate is not None:
                    # re-anchor, so a growing wait_height is climbed from here; with a relative sensor at
                    # every tick, so that a wait_height that drops (the pad seen again) holds the height
                    # reached instead of pulling the reference down to it
                    self.h_descent, self.t_descent = height, t
                if not self.waiting:   # navigation is good again: sink from where the hold left us
                    self._held, self.h_descent, self.t_descent, sink = False, height, t, cfg.descent_rate
                    self._sink = sink
            elif self.view_sink is not None:   # the pad near the edge of the view: re-centre under it first
                sink, self._viewing = self.view_sink, True
                self.h_descent, self.t_descent, self._sink = height, t, sink
            elif self.velocity_cov is not None and height <= cfg.gate_height:
                sink = self._final_sink(t, xhat)
                self.h_descent, self.t_descent, self._sink, self._viewing = height, t, sink, False
            elif self._viewing:   # the view's hold is over: sink again from the height it left
                self.h_descent, self.t_descent, self._sink, self._viewing = height, t, cfg.descent_rate, False
                sink = cfg.descent_rate
            x_ref, u_ref = self._hover(self.path, t, height, sink=sink)
        return guidance.law(xhat, x_ref, u_ref, self._F_rows, cfg.accel_limit)

    def commit(self, t: float) -> None:
        """Sink at descent_rate from the reference's height now (the camera's blind zone: slowing there
        only lets the relative σ grow), if a lower sink was in force."""
        if self.phase != DESCENT or self.waiting or self._held or self._sink >= self.cfg.descent_rate:
            return
        height, _ = self._profile(t - self.t_descent) if self.cfg.sink_gain is not None else \
            (self.h_descent - self._sink * (t - self.t_descent), self._sink)
        self.h_descent, self.t_descent, self._sink = height, t, self.cfg.descent_rate

    def set_gain(self, F) -> None:
        """The feedback gain of the law from now on (the precision descent tracks the pad tighter)."""
        self.F = np.asarray(F, float)
        self._F_rows = self.F.tolist()

    def descend_now(self, t: float, xhat) -> None:
        """Leave the rendezvous for the descent from the height the drone has (the pad is tracked)."""
        if self.phase not in (RENDEZVOUS, DESCENT):
            return
        xh, _ = self._hover(self.path, t, 0.0)
        if self.phase == RENDEZVOUS:
            self.phase, self.t_descent, self._held = DESCENT, t, True
            self.h_descent = max(xhat[2] - xh[2], 0.0)

    def _profile(self, tau: float) -> tuple[float, float]:
        """(height, sink) of the reference ``tau`` s after the descent's anchor, with ``sink_gain``:
        ḣ = −(d + k (h − h_a)) above the approach height h_a, −d below (d the current sink)."""
        cfg = self.cfg
        h0, d, k, ha = self.h_descent, self._sink, cfg.sink_gain, cfg.approach_height
        if h0 <= ha or d <= 0.0:
            return h0 - d * tau, d
        g0 = h0 - ha + d / k
        g = g0 * math.exp(-k * tau) - d / k
        if g >= 0.0:
            return ha + g, d + k * g
        return ha - d * (tau - math.log(g0 * k / d) / k), d

    def _final_sink(self, t: float, xhat: np.ndarray) -> float:
        """The sink of the final metre, from the risk that the contact is too fast
        (guidance_service.contact: the estimated relative velocity ĉ and the filter's P_vv).

        The gate: while a contact at ĉ as it is would be too fast with probability above
        ``contact_risk``, do not sink (the reference rides the predicted pad at the height reached,
        so the feedback takes out the tracking error the filter sees). Otherwise sink at the fastest
        rate up to ``descent_rate`` whose contact, at ĉ's horizontal part, keeps that probability
        within the same bound (in jsbsim_windy's drone gusts P_vv alone allows 0.40 m/s, less with a
        horizontal error). Off without ``velocity_cov``: the core sets it only when its filter
        carries the disturbance state, whose P_vv the NEES tests show honest in gusts."""
        cfg = self.cfg
        _, pad_vel, _ = self.path.state_at(t)
        c = np.asarray(xhat[3:6], float) - pad_vel
        S, L = self.velocity_cov, cfg.max_touchdown_speed
        self.gated = contact.too_fast_risk(c, S, L) > cfg.contact_risk
        if self.gated:
            return 0.0

        def risk(s: float) -> float:
            return contact.too_fast_risk([c[0], c[1], -s], S, L)

        if risk(cfg.descent_rate) <= cfg.contact_risk:
            return cfg.descent_rate
        if risk(0.0) > cfg.contact_risk:
            self.gated = True
            return 0.0
        lo, hi = 0.0, cfg.descent_rate      # risk grows with the sink: bisect for the budget's edge
        for _ in range(12):
            mid = 0.5 * (lo + hi)
            lo, hi = (mid, hi) if risk(mid) <= cfg.contact_risk else (lo, mid)
        return lo

    def finish(self) -> None:
        self.phase = DONE
