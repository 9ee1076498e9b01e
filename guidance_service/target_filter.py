"""The pad relative to the drone: a Kalman filter on a camera's (or a beacon's) delayed fixes.

State, mission-frame axes (x north, y east, z up):

    X = [s; c; b; β] (12),  s = pad − drone (m),  c = ṡ (m/s),  b and β: the relative acceleration
                             the model does not know (m/s²), its fast part b and its slow part β

Why relative and not the pad in the mission frame: the sensor measures s, the judge judges s, and the
guidance flies on s. Expressed relative to the drone, the drone's own GPS error (σ ≈ 0.3 m per axis,
correlated over seconds) never enters the update: a mission-frame pad would need the fix moved by the
drone's estimated position, whose error is neither white nor in R, and a filter that averaged it as if
it were would be overconfident by the ratio of its correlation time to the fix period. The drone's
navigation error enters here only where it belongs: through its velocity in the turn term below
(ω |ṽ| ≈ 0.066 s⁻¹ × 0.3 m/s = 0.02 m/s²), and through the prior (its P_r, P_v added to the
prediction's, the two being independent).

Model (continuous, linear for a known turn rate ω):

    ṡ = c
    ċ = Ω c + b + β + u + w_c,   u = Ω v̂_d − â_d   (a known input, held over each control tick)
    ḃ = −b/τ + w_b,              E[w_b w_bᵀ] = diag(2σ_b²/τ) δ,  E[w_c w_cᵀ] = q_c I δ
    β̇ = w_β,                     E[w_β w_βᵀ] = q_β I δ

with Ω = ω [[0, −1, 0], [1, 0, 0], [0, 0, 0]]. The pad flies a coordinated turn at the loiter's turn
rate ω (its acceleration is Ω v_pad, v_pad = c + v_d); â_d is the drone's own acceleration as its
filter models it (the command's still-air equivalent minus the drag on v̂_d, plus d̂). Why the turn and
not the fitted loiter's predicted acceleration a(t) as the input: in turbulence the aircraft is tens
of metres from where the history puts it, and a(t) points at the predicted aircraft, 0.2 rad off for
100 m of a 500 m circle (0.4 m/s² of bias at 33 m/s); the turn at the pad's own velocity has no phase
in it. What the turn does not explain — the turbulence's push on the aircraft, the pad's motion as the
airframe rolls under it (4 m × the roll acceleration), the drone's unmodelled gusts — is b, a Singer
acceleration (first-order Gauss–Markov, correlation τ, stationary σ_b per axis), and β, a random walk
for what changes slowly: the error of the wind the drone feeds forward (the fitted wind's σ times its
drag), the aircraft's slow wander off the loiter. Without β a constant push is held by nothing that
lasts longer than τ, and the drone flies a metre off the pad it sees (measured on the JSBSim loiter:
0.5–1 m, a third of the camera's view at 2 m).

Discretisation: exact (roost.lti: Φ = e^{AT}, ZOH Γ, Van Loan Q_d) for every interval between the
times where the input changes or a fix was measured; the transitions are cached on (T, ω), ω
quantised to 1e-4 rad/s (3 mm/s² at 33 m/s) so that an orbit's slowly varying ω reuses them.

Latency: a fix carries its measurement time t_m. The filter's (x, P) is kept at the time of the latest
fix fused (the delayed state) together with the input segments since; the estimate at the control
tick is that state predicted to now through those inputs (``at``), which for fixes arriving in time
order is exactly the filter that fused each fix at its own time. A fix older than the latest fused
one (out of sequence) is fused by re-running from the buffered state before it: every fix of the last
``horizon`` s is re-fused in time order.

Gating: a fix whose normalised innovation squared ν ᵀ S⁻¹ ν exceeds the χ²₃ quantile at ``gate``
(0.999 by default) is rejected and counted; a consistent filter rejects 1 − ``gate`` of its true fixes.
"""

from __future__ import annotations

import bisect
import math
from dataclasses import dataclass

import numpy as np
from scipy.special import chdtri   # chi2.isf(p, k) is chdtri(k, p); scipy.stats would slow the service's start

from roost.lti import discretise

GATE = 0.999            # the χ²₃ level above which a fix is an outlier
OMEGA_STEP = 1e-4       # rad/s: the turn rate's quantum in the transition cache
N = 12


def gate_threshold(level: float = GATE, dof: int = 3) -> float:
    """The χ²_dof quantile at ``level``: the NIS above which a fix is rejected."""
    return float(chdtri(dof, 1.0 - level))


def turn_matrix(omega: float) -> np.ndarray:
    """Ω: the acceleration Ω v of a coordinated turn at rate ω (> 0 turns right, clockwise from above)."""
    return np.array([[0.0, -omega, 0.0], [omega, 0.0, 0.0], [0.0, 0.0, 0.0]])


@dataclass(frozen=True)
class Model:
    """The filter's tuning: the Singer part (τ, σ_b per axis) and the white part q_c (m²/s³)."""

    tau: float                  # s
    sigma_b: np.ndarray         # (3,) m/s²
    q_c: float                  # (m/s²)²/Hz on ċ: the drone's own acceleration noise density squared
    q_beta: float = 0.01 ** 2   # (m/s²)²/s: β's random walk (0.1 m/s² in 100 s)

    def matrices(self, omega: float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """(A, B, Q_c) of the continuous model for turn rate ω."""
        A = np.zeros((N, N))
        A[0:3, 3:6] = np.eye(3)
        A[3:6, 3:6] = turn_matrix(omega)
        A[3:6, 6:9] = np.eye(3)
        A[3:6, 9:12] = np.eye(3)
        A[6:9, 6:9] = -np.eye(3) / self.tau
        B = np.zeros((N, 3))
        B[3:6, :] = np.eye(3)
        Qc = np.zeros((N, N))
        Qc[3:6, 3:6] = self.q_c * np.eye(3)
        Qc[6:9, 6:9] = np.diag(2.0 * np.asarray(self.sigma_b, float) ** 2 / self.tau)
        Qc[9:12, 9:12] = self.q_beta * np.eye(3)
        return A, B, Qc


class Inputs:
    """The known input u, held from each time it is set until the next (zero-order hold), with the turn
    rate in force: what every filter that shares it propagates through."""

    def __init__(self):
        self.t: list[float] = []
        self.u: list[np.ndarray] = []
        self.omega: list[float] = []

    def set(self, t: float, u, omega: float) -> None:
        if self.t and t <= self.t[-1]:     # a second value at the same tick replaces the first
            while self.t and t <= self.t[-1]:
                self.t.pop(), self.u.pop(), self.omega.pop()
        self.t.append(float(t))
        self.u.append(np.asarray(u, float))
        self.omega.append(round(float(omega) / OMEGA_STEP) * OMEGA_STEP)

    def segments(self, t0: float, t1: float):
        """(start, end, u, ω) for the pieces of [t0, t1]; before the first input, u = 0 and ω the first's."""
        if t1 <= t0:
            return
        k = bisect.bisect_right(self.t, t0) - 1
        a = t0
        while a < t1:
            nxt = self.t[k + 1] if k + 1 < len(self.t) else math.inf
            b = min(nxt, t1)
            if k >= 0:
                yield a, b, self.u[k], self.omega[k]
            else:
                yield a, b, np.zeros(3), self.omega[0] if self.omega else 0.0
            a, k = b, k + 1

    def prune(self, t: float) -> None:
        """Forget the inputs that end before t (the one in force at t stays)."""
        k = bisect.bisect_right(self.t, t) - 1
        if k > 0:
            del self.t[:k], self.u[:k], self.omega[:k]


@dataclass(frozen=True)
class Fused:
    """What one fix did: its NIS against the prediction at its own time, and whether it was fused."""

    t: float
    nis: float
    accepted: bool


class RelativeTargetFilter:
    """The filter of the module docstring. ``fuse`` a fix at its measurement time, read the estimate at
    any later time with ``at``."""

    def __init__(self, model: Model, inputs: Inputs, t0: float, x0, P0, *, gate: float = GATE,
                 horizon: float = 1.0):
        self.model = model
        self.inputs = inputs
        self.t = float(t0)
        self.x = np.asarray(x0, float).copy()
        self.P = np.asarray(P0, float).copy()
        self.threshold = gate_threshold(gate)
        self.horizon = horizon
        self._cache: dict = {}
        # for out-of-sequence fixes: the state before each fix of the last ``horizon`` s, and the fix
        self._before: list[tuple[float, np.ndarray, np.ndarray]] = []
        self._fixes: list[tuple[float, np.ndarray, np.ndarray, bool]] = []
        self.fused = 0
        self.rejected = 0
        self.last: Fused | None = None
        self._memo = None

    # --- propagation --------------------------------------------------------------------------

    def _transition(self, dt: float, omega: float):
        key = (round(dt, 9), omega)
        d = self._cache.get(key)
        if d is None:
            A, B, Qc = self.model.matrices(omega)
            d = discretise(A, B, Qc, key[0])
            if len(self._cache) > 256:
                self._cache.clear()
            self._cache[key] = d
        return d

    def _propagate(self, x: np.ndarray, P: np.ndarray, t0: float, t1: float) -> tuple[np.ndarray, np.ndarray]:
        for a, b, u, omega in self.inputs.segments(t0, t1):
            d = self._transition(b - a, omega)
            x = d.phi @ x + d.gamma @ u
            P = d.phi @ P @ d.phi.T + d.qd
        return x, 0.5 * (P + P.T)

    def at(self, t: float) -> tuple[np.ndarray, np.ndarray]:
        """(x, P) predicted to t ≥ the latest fix's time (the state itself for earlier t)."""
        if t <= self.t:
            return self.x, self.P
        if t - self.t > 2.0 * self.horizon:
            self._settle(t - self.horizon)
        x0, P0 = self._predicted(t)
        self._memo = ((self.t, id(self.x)), t, x0, P0)
        return x0, P0

    def peek(self, t: float) -> tuple[np.ndarray, np.ndarray]:
        """(x, P) at t as :meth:`at` would give them, without settling the delayed state or moving
        the memo: for a recorder, which must not change the flight it records (its t is the world's
        k × dt, the guidance's the wire's, and going on from the one rather than the other changes
        the last bits)."""
        if t <= self.t:
            return self.x, self.P
        return self._predicted(t)

    def _predicted(self, t: float) -> tuple[np.ndarray, np.ndarray]:
        # Each tick asks for a later t from the same delayed state: go on from the last answer (the
        # inputs before it do not change), so a tick costs one interval, not all since the last fix.
        if self._memo is not None and self._memo[0] == (self.t, id(self.x)) and self._memo[1] <= t:
            _, t0, x0, P0 = self._memo
        else:
            t0, x0, P0 = self.t, self.x, self.P
        return (x0, P0) if t == t0 else self._propagate(x0, P0, t0, t)

    def _settle(self, t: float) -> None:
        """Move the delayed state to t without a fix: nothing measured before t can be fused any more
        (a fix that old is refused as stale), and the prediction stops re-running from long ago."""
        self.x, self.P = self._propagate(self.x, self.P, self.t, t)
        self.t = t
        self._before.clear()
        self._fixes.clear()

    def spread(self, t: float, horizon: float) -> np.ndarray:
        """P predicted ``horizon`` s beyond t without a fix (the turn rate in force at t held): what the
        filter expects to know of the relative state after a blind interval starting now."""
        P = self.at(t)[1]
        k = bisect.bisect_right(self.inputs.t, t) - 1
        omega = self.inputs.omega[max(k, 0)] if self.inputs.omega else 0.0
        d = self._transition(horizon, omega)
        Q = d.phi @ P @ d.phi.T + d.qd
        return 0.5 * (Q + Q.T)

    def sigma(self, t: float) -> float:
        """√(P_xx + P_yy) of s at t: the horizontal relative σ the descent is judged on."""
        P = self.at(t)[1]
        return math.sqrt(max(P[0, 0] + P[1, 1], 0.0))

    # --- fusion -------------------------------------------------------------------------------

    def innovation(self, t: float, z, R) -> tuple[np.ndarray, np.ndarray]:
        """(ν, S) of a fix at t against the prediction at t (t ≥ the latest fix's time)."""
        x, P = self.at(t)
        return np.asarray(z, float) - x[:3], P[:3, :3] + np.asarray(R, float)

    def nis(self, t: float, z, R) -> float:
        nu, S = self.innovation(t, z, R)
        return float(nu @ np.linalg.solve(S, nu))

    def fuse(self, t: float, z, R, *, gated: bool = True) -> Fused:
        """Fuse the fix z (pad − drone, m) of covariance R measured at t; rejected if its NIS is beyond
        the gate (unless ``gated`` is False)."""
        z, R = np.asarray(z, float), np.asarray(R, float)
        if t < self.t:
            return self._out_of_sequence(t, z, R, gated)
        before = (self.t, self.x, self.P)
        result = self._update(t, z, R, gated)
        self._before.append(before)
        self._fixes.append((t, z, R, result.accepted))
        self._prune()
        return result

    def _update(self, t: float, z: np.ndarray, R: np.ndarray, gated: bool) -> Fused:
        x, P = self.at(t)
        nu = z - x[:3]
        S = P[:3, :3] + R
        Sinv_nu = np.linalg.solve(S, nu)
        nis = float(nu @ Sinv_nu)
        accepted = not gated or nis <= self.threshold
        if accepted:
            K = np.linalg.solve(S, P[:3, :]).T          # P Hᵀ S⁻¹, S symmetric
            x = x + K @ nu
            # Joseph form: stays symmetric positive definite however the gain was rounded
            IKH = np.eye(N)
            IKH[:, :3] -= K
            P = IKH @ P @ IKH.T + K @ R @ K.T
            self.fused += 1
        else:
            self.rejected += 1
        self.t, self.x, self.P = t, x, 0.5 * (P + P.T)
        self.last = Fused(t, nis, accepted)
        return self.last

    def _out_of_sequence(self, t: float, z: np.ndarray, R: np.ndarray, gated: bool) -> Fused:
        k = bisect.bisect_right([f[0] for f in self._fixes], t)
        if k == 0 and (not self._before or self._before[0][0] > t):
            self.rejected += 1          # older than anything buffered: too stale to place
            self.last = Fused(t, math.nan, False)
            return self.last
        t0, x0, P0 = self._before[k]
        later = self._fixes[k:]
        del self._before[k:], self._fixes[k:]
        self.t, self.x, self.P = t0, x0, P0
        for *_, accepted in later:            # re-counted as they are fused again
            self.fused -= accepted
            self.rejected -= not accepted
        result = self.fuse(t, z, R, gated=gated)
        for tf, zf, Rf, _ in later:
            self.fuse(tf, zf, Rf, gated=gated)
        self.last = result
        return result

    def _prune(self) -> None:
        cut = self.t - self.horizon
        k = bisect.bisect_left([f[0] for f in self._fixes], cut)
        if k > 0:
            del self._before[:k], self._fixes[:k]

    @property
    def earliest(self) -> float:
        """The earliest time whose inputs this filter may still need (its oldest buffered state)."""
        return self._before[0][0] if self._before else self.t


# --------------------------------------------------------------------------------------------------
# The prior: the history's prediction of the pad, and the drone's own estimate
# --------------------------------------------------------------------------------------------------


def pad_jacobian(model, q, t: float, h: float = 1e-3) -> np.ndarray:
    """∂(pad position, pad velocity)/∂q (6 × n) of a loiter model (roost.loiter) at t: the position's
    G(t) and its time derivative, by central differences in t (G is smooth in t; the test checks the
    result against differences in q)."""
    G = model.position_jacobian(q, np.array([t - h, t, t + h]))
    return np.vstack([G[1], (G[2] - G[0]) / (2.0 * h)])


def prior(fit, t: float, pad_offset: float, drone_x, drone_P, sigma_b, sigma_beta,
          centre=None) -> tuple[np.ndarray, np.ndarray]:
    """(x0, P0) at t from the history's fit (q, its covariance widened by the misfit's Birge ratio:
    guidance_service.loiter_fit) and the drone's filter ([r; v] and its 6 × 6 covariance); the mean
    from ``centre`` instead when given (a path with ``state_at``: guidance_service.schedule_lag).

    s = pad − r, c = v_pad − v: the means differ, the covariances add (the history and the drone's
    GPS are independent); b starts from its stationary law N(0, diag σ_b²), β from N(0, diag σ_β²)."""
    from roost import loiter   # the loiter models: a sibling layer's, imported where needed
    pos, vel, _ = (fit if centre is None else centre).state_at(t)
    pad = np.asarray(pos, float) + np.array([0.0, 0.0, pad_offset])
    J = pad_jacobian(loiter.get(fit.model), fit.q, t)
    P_pad = J @ (np.asarray(fit.cov, float) * fit.misfit) @ J.T
    dx = np.asarray(drone_x, float)[:6]
    x0 = np.concatenate([pad - dx[:3], np.asarray(vel, float) - dx[3:6], np.zeros(6)])
    P0 = np.zeros((N, N))
    P0[:6, :6] = P_pad + np.asarray(drone_P, float)[:6, :6]
    P0[6:9, 6:9] = np.diag(np.asarray(sigma_b, float) ** 2)
    P0[9:, 9:] = np.diag(np.asarray(sigma_beta, float) ** 2)
    return x0, 0.5 * (P0 + P0.T)


def turn_rate(path, t: float) -> float:
    """ω of a predicted path at t: (v × a)_z / |v_h|², the rate its ground velocity turns."""
    _, v, a = path.state_at(t)
    vh2 = float(v[0] * v[0] + v[1] * v[1])
    return float(v[0] * a[1] - v[1] * a[0]) / vh2 if vh2 > 1e-6 else 0.0
