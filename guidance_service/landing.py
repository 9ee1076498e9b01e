"""Landing logic as a pure object: phases, the rendezvous plan, the descent.

Phases: ``hold`` (regulate at the start point until the battery-low event), ``rendezvous`` (a planned
transfer to a point ``approach_height`` above the predicted pad, arriving with the pad's velocity and
already sinking at ``descent_rate``), ``descent`` (follow the pad down at ``descent_rate`` until the
drone SITL reports contact), and ``done``.

The rendezvous is planned in the pad-relative error δ = X − X_h(t), X_h the hover point moving with
the predicted pad. Because u0(t) = r̈_h + C_d ṙ_h cancels the pad's motion, δ̇ = Aδ + B w with
w = u − u0, and the plan is the minimum-energy transfer of δ to its target in time T,

    w(τ) = Bᵀ e^{Aᵀ(T−τ)} W(T)⁻¹ (δ_T − e^{AT} δ0),  W(T) = ∫₀ᵀ e^{As} B Bᵀ e^{Aᵀs} ds,

with T the shortest horizon (searched) for which |u0 + w| stays below ``plan_margin`` × accel_limit,
leaving the rest to the feedback. Every matrix is kron(2×2 per axis, I₃), so the exponentials and
Gramians are closed forms. The command at every tick is the law of guidance.py,
u = sat(u_ref + F (X̂ − X_ref)).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from roost import circle
from guidance_service import guidance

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


# --- per-axis closed forms for a = [[0, 1], [0, −c]], b = [0, 1] -----------------------------------


def _phi2(c: float, tau: np.ndarray) -> np.ndarray:
    """e^{aτ}, shape (len(τ), 2, 2)."""
    tau = np.atleast_1d(tau)
    e = np.exp(-c * tau)
    g = tau if c == 0 else -np.expm1(-c * tau) / c
    out = np.zeros((tau.size, 2, 2))
    out[:, 0, 0] = 1.0
    out[:, 0, 1] = g
    out[:, 1, 1] = e
    return out


def _gram2(c: float, tau: float) -> np.ndarray:
    """W(τ) = ∫₀^τ e^{as} b bᵀ e^{aᵀs} ds (2×2)."""
    if c * tau < 1e-6:
        w11, w12, w22 = tau ** 3 / 3, tau ** 2 / 2, tau
    else:
        e1 = -math.expm1(-c * tau)        # 1 − e^{−cτ}
        e2 = -math.expm1(-2 * c * tau)    # 1 − e^{−2cτ}
        w22 = e2 / (2 * c)
        w12 = (e1 / c - e2 / (2 * c)) / c
        w11 = (tau - 2 * e1 / c + e2 / (2 * c)) / c ** 2
    return np.array([[w11, w12], [w12, w22]])


def _axes(x6: np.ndarray) -> np.ndarray:
    """[r; v] (6,) → per-axis (3, 2) rows (position, velocity)."""
    return np.stack([x6[:3], x6[3:]], axis=1)


@dataclass(frozen=True)
class Plan:
    t0: float
    horizon: float
    delta0: np.ndarray     # (3, 2) per-axis initial error
    target: np.ndarray     # (3, 2) per-axis final error
    coef: np.ndarray       # (3, 2) W(T)⁻¹ (δ_T − e^{AT} δ0), per axis
    drag: float

    @property
    def t_end(self) -> float:
        return self.t0 + self.horizon

    def control(self, tau) -> np.ndarray:
        """w(τ), shape (len(τ), 3)."""
        tau = np.atleast_1d(tau)
        phiT = _phi2(self.drag, self.horizon - tau)           # e^{a(T−τ)}
        # bᵀ e^{aᵀ(T−τ)} = second column of e^{a(T−τ)}, transposed: [φ01, φ11].
        row = np.stack([phiT[:, 0, 1], phiT[:, 1, 1]], axis=1)  # (n, 2)
        return row @ self.coef.T                                # (n, 3)

    def state(self, tau: float) -> np.ndarray:
        """δ_ref(τ) as [r; v] (6,)."""
        tau = float(np.clip(tau, 0.0, self.horizon))
        phi = _phi2(self.drag, tau)[0]
        W = _gram2(self.drag, tau)
        phiT = _phi2(self.drag, self.horizon - tau)[0]
        per_axis = self.delta0 @ phi.T + self.coef @ (W @ phiT.T).T
        return np.concatenate([per_axis[:, 0], per_axis[:, 1]])


def plan_transfer(t0: float, delta0: np.ndarray, target: np.ndarray, horizon: float, drag: float) -> Plan:
    d0, dT = _axes(np.asarray(delta0, float)), _axes(np.asarray(target, float))
    phi = _phi2(drag, horizon)[0]
    Winv = np.linalg.inv(_gram2(drag, horizon))
    coef = (dT - d0 @ phi.T) @ Winv.T
    return Plan(t0=float(t0), horizon=float(horizon), delta0=d0, target=dT, coef=coef, drag=float(drag))


def peak_command(plan: Plan, q: np.ndarray, samples: int = 81) -> float:
    """max |u0 + w| over the plan's horizon: the acceleration the plan needs, before feedback."""
    taus = np.linspace(0.0, plan.horizon, samples)
    _, vel, acc = circle.kinematics(q, plan.t0 + taus)
    u0 = guidance.feedforward(vel, acc, plan.drag)
    return float(np.max(np.linalg.norm(u0 + plan.control(taus), axis=1)))


class Lander:
    """The phase machine. Pure: it is told the time, the filter's state and the circle estimate."""

    def __init__(self, cfg: LandingConfig, F: np.ndarray, hold_point: np.ndarray):
        self.cfg = cfg
        self.F = np.asarray(F, float)
        self.hold_point = np.asarray(hold_point, float)
        self.phase = HOLD
        self.plan: Plan | None = None
        self.q: np.ndarray | None = None
        self.t_descent: float | None = None
        self.h_descent = cfg.approach_height

    # --- the hover point riding on the predicted pad -------------------------------------------

    def hover_reference(self, q, t: float, height: float, sink: float = 0.0) -> tuple[np.ndarray, np.ndarray]:
        """(X_h(t), u0(t)) of the point ``height`` above the pad of circle q, sinking at ``sink``."""
        pos, vel, acc = circle.state_at(q, t)
        pos = pos + np.array([0.0, 0.0, self.cfg.pad_offset + height])
        vel = vel + np.array([0.0, 0.0, -sink])
        return np.concatenate([pos, vel]), guidance.feedforward(vel, acc, self.cfg.drag)

    # --- planning --------------------------------------------------------------------------------

    def start_landing(self, t: float, xhat: np.ndarray, q: np.ndarray) -> Plan:
        """Plan the fastest feasible rendezvous from the current estimate to the hover point."""
        cfg = self.cfg
        self.q = np.asarray(q, float)
        xh, _ = self.hover_reference(self.q, t, cfg.approach_height)
        delta0 = np.asarray(xhat, float) - xh
        target = np.array([0, 0, 0, 0, 0, -cfg.descent_rate], float)
        limit = cfg.plan_margin * cfg.accel_limit

        def peak(T: float) -> float:
            return peak_command(plan_transfer(t, delta0, target, T, cfg.drag), self.q)

        T, feasible = cfg.min_horizon, False
        while T <= cfg.max_horizon:
            if peak(T) <= limit:
                feasible = True
                break
            T *= 1.1
        if feasible and T > cfg.min_horizon:
            lo, hi = T / 1.1, T
            for _ in range(12):
                mid = 0.5 * (lo + hi)
                lo, hi = (lo, mid) if peak(mid) <= limit else (mid, hi)
            T = hi
        self.plan = plan_transfer(t, delta0, target, T, cfg.drag)
        self.phase = RENDEZVOUS
        return self.plan

    @property
    def planned_touchdown(self) -> float | None:
        if self.plan is None:
            return None
        return self.plan.t_end + self.cfg.approach_height / self.cfg.descent_rate

    # --- the command at a control tick -----------------------------------------------------------

    def command(self, t: float, xhat: np.ndarray) -> np.ndarray:
        cfg = self.cfg
        if self.phase == HOLD or self.q is None:
            x_ref = np.concatenate([self.hold_point, np.zeros(3)])
            return guidance.command(xhat, x_ref, np.zeros(3), self.F, cfg.accel_limit)
        if self.phase == DONE:
            return np.zeros(3)
        if self.phase == RENDEZVOUS and t >= self.plan.t_end:
            # Descend from where the drone is, not from where the plan wanted it: a lag left by the
            # transfer would otherwise be caught up vertically, i.e. by sinking faster than planned.
            xh, _ = self.hover_reference(self.q, t, 0.0)
            self.phase, self.t_descent = DESCENT, t
            self.h_descent = float(np.clip(xhat[2] - xh[2], 0.0, 2.0 * cfg.approach_height))
        if self.phase == RENDEZVOUS:
            tau = t - self.plan.t0
            xh, u0 = self.hover_reference(self.q, t, cfg.approach_height)
            x_ref = xh + self.plan.state(tau)
            u_ref = u0 + self.plan.control(tau)[0]
        else:
            height = self.h_descent - cfg.descent_rate * (t - self.t_descent)
            x_ref, u_ref = self.hover_reference(self.q, t, height, sink=cfg.descent_rate)
        return guidance.command(xhat, x_ref, u_ref, self.F, cfg.accel_limit)

    def finish(self) -> None:
        self.phase = DONE
