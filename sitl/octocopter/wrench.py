"""Momentum-based external-wrench observer of order r (octocopter Q4, docs/problem.md), discrete at the loop rate.

Generalised momentum: linear q_l = m v (world NED), angular q_a = J Ω (body). Their model rates are
q̇_l = m g e3 − f R e3 − m C_d v + f_e and q̇_a = τ − Ω × JΩ + τ_e, with the nominal m and J (the
observer never knows the true mass). The estimate ŵ = (f̂_e, τ̂_e) follows the true wrench through

    G(s) = c0^r / (s + c0)^r   per channel (unit DC gain, k0 = c0)

realised as a chain of r integrators (as the problem states it):

    γ1(k+1) = γ1(k) + K1 (q(k+1) − q(k) − Ts (ŵ(k) + known(k)))
    γi(k+1) = γi(k) + Ki Ts (γ_{i−1}(k) − ŵ(k)),  i = 2..r,   ŵ = γr

The chain has characteristic polynomial s^r + c_{r−1} s^{r−1} + … + c0 with ∏_{i=j+1}^{r} Ki = c_j,
so with c_j = C(r, j) c0^{r−j} (the coefficients of (s + c0)^r):

    Ki = c_{i−1} / c_i = c0 · i / (r − i + 1),   K_r = r c0

Forward Euler replaces each 1/s of the chain by Ts/(z − 1), so in σ = (z − 1)/Ts the characteristic
polynomial is still (σ + c0)^r: all r poles sit at z = 1 − c0·Ts, stable for every r while
c0·Ts < 2 (and without ringing while c0·Ts < 1). Only the delay grows with r (mean r/c0).
The torque estimate is in the body frame; :meth:`world_torque` rotates it into NED.
"""

from __future__ import annotations

import numpy as np
from numba.extending import register_jitable as jitable

from sitl.octocopter.rigidbody import GRAVITY


def gains(order: int, c0: float) -> list[float]:
    return [c0 * i / (order - i + 1) for i in range(1, order + 1)]


class WrenchObserver:
    """The observer's state (γ, order × 6; the last momentum q; the last known rate) lives in arrays
    that the compiled onboard loop updates in place through :func:`update`; ``model`` holds
    (m, Jx, Jy, Jz, C_d, Ts)."""

    def __init__(self, mass, inertia, drag, order, c0, dt):
        self.m, self.J, self.cd = float(mass), tuple(float(x) for x in inertia), float(drag)
        self.K = np.array(gains(order, c0))
        self.dt = float(dt)
        self.order = int(order)
        self.model = np.array([self.m, *self.J, self.cd, self.dt])
        self.gamma = np.zeros((self.order, 6))
        self.q = np.zeros(6)
        self.known = np.zeros(6)
        self.reset((0.0, 0.0, 0.0), (0.0, 0.0, 0.0), (1.0, 0, 0, 0, 1.0, 0, 0, 0, 1.0), 0.0, (0.0, 0.0, 0.0))

    def reset(self, v, W, R, f, tau):
        """Start from ŵ = 0 with q(0) the momentum now (the problem starts the observer before take-off)."""
        start(self.model, self.gamma, self.q, self.known, v, W, R, f, tau)

    def update(self, v, W, R, f, tau):
        """One sample: v (NED), Ω (body), R now, and the rotor thrust f and torque τ now."""
        update(self.model, self.K, self.gamma, self.q, self.known, v, W, R, f, tau)

    @property
    def force(self):
        """f̂_e, world NED (N)."""
        return tuple(float(x) for x in self.gamma[-1, :3])

    @property
    def torque_body(self):
        return tuple(float(x) for x in self.gamma[-1, 3:])

    def world_torque(self, R):
        t = self.gamma[-1, 3:]
        return (R[0] * t[0] + R[1] * t[1] + R[2] * t[2], R[3] * t[0] + R[4] * t[1] + R[5] * t[2],
                R[6] * t[0] + R[7] * t[1] + R[8] * t[2])


@jitable
def _momentum(model, v, W):
    m = model[0]
    return (m * v[0], m * v[1], m * v[2], model[1] * W[0], model[2] * W[1], model[3] * W[2])


@jitable
def _known(model, v, W, R, f, tau, out):
    """Model rate of the momentum without the external wrench."""
    m, Jx, Jy, Jz, cd = model[0], model[1], model[2], model[3], model[4]
    out[0] = -f * R[2] - m * cd * v[0]
    out[1] = -f * R[5] - m * cd * v[1]
    out[2] = m * GRAVITY - f * R[8] - m * cd * v[2]
    out[3] = tau[0] - (Jz - Jy) * W[1] * W[2]
    out[4] = tau[1] - (Jx - Jz) * W[2] * W[0]
    out[5] = tau[2] - (Jy - Jx) * W[0] * W[1]


@jitable
def start(model, gamma, q, known, v, W, R, f, tau):
    gamma[:, :] = 0.0
    qn = _momentum(model, v, W)
    for i in range(6):
        q[i] = qn[i]
    _known(model, v, W, R, f, tau, known)


@jitable
def update(model, K, gamma, q, known, v, W, R, f, tau):
    """One sample in place. Forward Euler: the interval's known rate is the previous sample's."""
    dt, r = model[5], gamma.shape[0]
    w = gamma[r - 1].copy()
    qn = _momentum(model, v, W)
    for i in range(6):
        new1 = gamma[0, i] + K[0] * (qn[i] - q[i] - dt * (w[i] + known[i]))
        for k in range(r - 1, 0, -1):  # descending, so γ_{k−1} is still the old value
            gamma[k, i] = gamma[k, i] + K[k] * dt * (gamma[k - 1, i] - w[i])
        gamma[0, i] = new1
        q[i] = qn[i]
    _known(model, v, W, R, f, tau, known)
