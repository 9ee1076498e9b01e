"""The orbit: a ground-fixed circle flown at constant airspeed in a steady wind.

This is what a loiter autopilot does (ArduPlane LOITER, PX4 orbit): it holds a circle on the ground
at its commanded airspeed, so in a wind w = (w_x, w_y) the ground speed changes with the course χ:

    V_g(χ) = w_∥ + √(v² − w_⊥²),   w_∥ = w_x cos χ + w_y sin χ,   w_⊥ = −w_x sin χ + w_y cos χ,

(the air velocity V_g e_χ − w has length v), and the course turns at χ̇ = V_g(χ) / ρ. The yaw, what
the aircraft broadcasts as its heading, points along the air velocity: ψ = χ − asin(w_⊥ / v) (the
crab into the wind). q = (x0, y0, z0, χ0, v, ρ, w_x, w_y): position and course at t = 0, airspeed,
signed radius (ρ > 0 turns right), wind; the centre is (x0 − ρ sin χ0, y0 + ρ cos χ0) and

    x = x0 + ρ (sin χ − sin χ0),   y = y0 + ρ (cos χ0 − cos χ),   z = z0.

χ(t) is exact: the time to reach a course is t(χ) = ρ (I(χ) − I(χ0)) with I an antiderivative of
1/V_g. 1/V_g is smooth and 2π-periodic, so its Fourier series converges geometrically and I is
summed in closed form from it; χ(t) is the root of t(χ) = t (monotone, Newton). The parameter
derivatives follow by the implicit function theorem, those of I from the Fourier series of the
derivatives of 1/V_g (linear in them). With w = 0 everything reduces to :mod:`roost.circle`.
Needs v > |w| (the aircraft must make headway against the wind at every course).
"""

from __future__ import annotations

import math

import numpy as np

PARAMS = ("x0", "y0", "z0", "psi0", "v", "rho", "wx", "wy")
FOURIER_MIN = 32       # nodes of the Fourier series of 1/V_g, doubled until its tail is negligible
FOURIER_MAX = 4096
FOURIER_TOL = 1e-15    # relative size of the last quarter of the coefficients
NEWTON_TOL = 1e-13     # rad
NEWTON_MAX = 40


class OrbitError(ValueError):
    """A parameter vector the orbit is not defined for (airspeed not above the wind speed)."""


def _ground_speed(chi, v, wx, wy):
    """V_g, w_∥, w_⊥, √(v² − w_⊥²) at the courses chi."""
    c, s = np.cos(chi), np.sin(chi)
    par = wx * c + wy * s
    perp = -wx * s + wy * c
    root = np.sqrt(v * v - perp * perp)
    return par + root, par, perp, root


class _Series:
    """Fourier series of 1/V_g and of its derivatives by (v, w_x, w_y), for one (v, w): the
    antiderivatives I(χ) and ∂I/∂(v, w_x, w_y) in closed form."""

    def __init__(self, v: float, wx: float, wy: float):
        if not v > math.hypot(wx, wy):
            raise OrbitError(f"airspeed {v:g} m/s must exceed the wind speed {math.hypot(wx, wy):g} m/s")
        m = FOURIER_MIN
        while True:
            s = 2 * math.pi * np.arange(m) / m
            vg, _, perp, root = _ground_speed(s, v, wx, wy)
            f = 1.0 / vg
            f2 = -f * f
            c, sn = np.cos(s), np.sin(s)
            # ∂V_g/∂v = v / root, ∂V_g/∂w_x = cos s + w_⊥ sin s / root, ∂V_g/∂w_y = sin s − w_⊥ cos s / root
            rows = np.stack([f, f2 * (v / root), f2 * (c + perp * sn / root), f2 * (sn - perp * c / root)])
            F = np.fft.rfft(rows, axis=1) / m
            tail = np.abs(F[:, 3 * (m // 8):]).max()
            if tail <= FOURIER_TOL * np.abs(F[:, 0]).max() or m >= FOURIER_MAX:
                break
            m *= 2
        K = m // 2 - 1                                        # drop the Nyquist term
        self.mean = F[:, 0].real                              # (4,): mean of 1/V_g and of its derivatives
        self.a = 2 * F[:, 1:K + 1].real                       # cos coefficients
        self.b = -2 * F[:, 1:K + 1].imag                      # sin coefficients
        self.k = np.arange(1, K + 1, dtype=float)
        self.v, self.wx, self.wy = v, wx, wy

    def antiderivative(self, chi: np.ndarray, rows=slice(0, 1)) -> np.ndarray:
        """I(χ) = ∫₀^χ (row of 1/V_g and its derivatives), shape (rows, N)."""
        chi = np.asarray(chi, float)
        kc = np.multiply.outer(chi, self.k)
        sk, ck = np.sin(kc), np.cos(kc)
        a, b = self.a[rows] / self.k, self.b[rows] / self.k
        return self.mean[rows, None] * chi + a @ sk.T - b @ (ck.T - 1.0)

    def course(self, chi0: float, rho: float, t: np.ndarray) -> np.ndarray:
        """χ(t) from χ(0) = chi0: the root of ρ (I(χ) − I(χ0)) = t."""
        t = np.asarray(t, float)
        i0 = float(self.antiderivative(np.array([chi0]))[0, 0])
        chi = chi0 + t / (rho * self.mean[0])
        for _ in range(NEWTON_MAX):
            g = rho * (self.antiderivative(chi)[0] - i0) - t
            vg = _ground_speed(chi, self.v, self.wx, self.wy)[0]
            step = g * vg / rho
            chi = chi - step
            if np.all(np.abs(step) <= NEWTON_TOL * np.maximum(1.0, np.abs(chi))):
                return chi
        raise OrbitError("the course did not converge")   # not reached for v > |w| (tests sweep |w|/v to 0.8)


def evaluate(q, t, jacobian: bool = True):
    """Channels [x, y, z, ψ, v_x, v_y, v_z, χ] at the times t, shape (N, 8), and their derivatives by
    q, shape (N, 8, 8) (None if not ``jacobian``)."""
    x0, y0, z0, chi0, v, rho, wx, wy = (float(a) for a in q)
    t = np.atleast_1d(np.asarray(t, float))
    ser = _Series(v, wx, wy)
    chi = ser.course(chi0, rho, t)
    vg, par, perp, root = _ground_speed(chi, v, wx, wy)
    s, c = np.sin(chi), np.cos(chi)
    s0, c0 = math.sin(chi0), math.cos(chi0)
    n = t.size
    H = np.empty((n, 8))
    H[:, 0] = x0 + rho * (s - s0)
    H[:, 1] = y0 + rho * (c0 - c)
    H[:, 2] = z0
    H[:, 3] = chi - np.arcsin(perp / v)
    H[:, 4] = vg * c
    H[:, 5] = vg * s
    H[:, 6] = 0.0
    H[:, 7] = chi
    if not jacobian:
        return H, None
    vg0 = float(_ground_speed(np.array([chi0]), v, wx, wy)[0][0])
    # ∂χ/∂q by the implicit function theorem on ρ (I(χ) − I(χ0)) = t:
    dI = ser.antiderivative(chi, slice(1, 4)) - ser.antiderivative(np.array([chi0]), slice(1, 4))
    dchi = np.zeros((n, 8))
    dchi[:, 3] = vg / vg0
    dchi[:, 4] = -vg * dI[0]
    dchi[:, 5] = -t * vg / (rho * rho)
    dchi[:, 6] = -vg * dI[1]
    dchi[:, 7] = -vg * dI[2]
    J = np.zeros((n, 8, 8))
    J[:, 0, 0] = J[:, 1, 1] = J[:, 2, 2] = 1.0
    J[:, 0] += (rho * c)[:, None] * dchi
    J[:, 1] += (rho * s)[:, None] * dchi
    J[:, 0, 3] -= rho * c0
    J[:, 1, 3] -= rho * s0
    J[:, 0, 5] += s - s0
    J[:, 1, 5] += c0 - c
    # ψ = χ − asin(w_⊥ / v): ∂ψ/∂χ = 1 + w_∥ / root; at fixed χ, ∂ψ/∂v = w_⊥ / (v root),
    # ∂ψ/∂w_x = sin χ / root, ∂ψ/∂w_y = −cos χ / root.
    J[:, 3] = (1.0 + par / root)[:, None] * dchi
    J[:, 3, 4] += perp / (v * root)
    J[:, 3, 6] += s / root
    J[:, 3, 7] -= c / root
    # v_xy = V_g (cos χ, sin χ): ∂V_g/∂χ = w_⊥ (1 + w_∥ / root); at fixed χ, ∂V_g/∂v = v / root,
    # ∂V_g/∂w_x = cos χ + w_⊥ sin χ / root, ∂V_g/∂w_y = sin χ − w_⊥ cos χ / root.
    dvg = (perp * (1.0 + par / root))[:, None] * dchi
    dvg[:, 4] += v / root
    dvg[:, 6] += c + perp * s / root
    dvg[:, 7] += s - perp * c / root
    J[:, 4] = c[:, None] * dvg - (vg * s)[:, None] * dchi
    J[:, 5] = s[:, None] * dvg + (vg * c)[:, None] * dchi
    J[:, 7] = dchi
    return H, J


def kinematics(q, t) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Position, ground velocity and acceleration, each (N, 3)."""
    _, _, _, _, v, rho, wx, wy = (float(a) for a in q)
    H, _ = evaluate(q, t, jacobian=False)
    chi = H[:, 7]
    vg, par, perp, root = _ground_speed(chi, v, wx, wy)
    rate = vg / rho
    dvg = perp * (1.0 + par / root) * rate           # dV_g/dt
    s, c = np.sin(chi), np.cos(chi)
    acc = np.stack([dvg * c - vg * s * rate, dvg * s + vg * c * rate, np.zeros_like(chi)], axis=1)
    return H[:, :3].copy(), np.column_stack([H[:, 4:6], np.zeros_like(chi)]), acc
