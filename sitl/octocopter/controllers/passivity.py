"""Passivity-based attitude law in RPY coordinates (no cancellation of the rotational dynamics).

With M(η) = QᵀJQ and the skew-compatible C(η, η̇) = Qᵀ(−S(JΩ) Q + J Q̇) (so Ṁ − 2C is skew), take
e = η_d − η, the reference rate η̇_r = η̇_d + ν e and ν_η = η̇_r − η̇, and command

    Qᵀ τ = M η̈_r + C η̇_r + D_o ν_η + K_o e

i.e. τ = J(Q η̈_r + Q̇ η̇_r) + (Q η̇_r) × JΩ + Q⁻ᵀ (D_o ν_η + K_o e). The closed loop
M ν̇_η + (C + D_o) ν_η + K_o e = 0 is passive from ν_η, and stable without exact inversion. Gains,
per axis, chosen so the linearisation matches the other laws' ë + 2ζω ė + ω² e = 0:
ν = ζω, D_o = J ζω, K_o = J ω² (1 − ζ²).
"""

from __future__ import annotations

from dataclasses import dataclass

from sitl.octocopter.controllers import rpy
from sitl.octocopter.so3 import cross, norm


@dataclass(frozen=True)
class Passivity:
    J: tuple
    nu: tuple
    Do: tuple
    Ko: tuple
    name: str = "passivity"

    @classmethod
    def build(cls, J, g):
        z = g.att_z
        return cls(J=tuple(J), nu=tuple(z * w for w in g.att_w), Do=tuple(J[i] * z * g.att_w[i] for i in range(3)),
                   Ko=tuple(J[i] * g.att_w[i] ** 2 * (1 - z * z) for i in range(3)))

    def thrust(self, F, R):
        return norm(F)

    def torque(self, R, W, Rd, Wd, dWd):
        J, nu = self.J, self.nu
        eta = rpy.euler(R)
        deta = rpy.q_inv_mul(eta, W)
        ed, ded, dded = rpy.desired_rates(Rd, Wd, dWd)
        e = rpy.angle_error(ed, eta)
        de = tuple(ded[i] - deta[i] for i in range(3))
        dr = tuple(ded[i] + nu[i] * e[i] for i in range(3))
        ddr = tuple(dded[i] + nu[i] * de[i] for i in range(3))
        nv = tuple(dr[i] - deta[i] for i in range(3))
        a = rpy.q_mul(eta, ddr)
        b = rpy.qdot_mul(eta, deta, dr)
        c = cross(rpy.q_mul(eta, dr), (J[0] * W[0], J[1] * W[1], J[2] * W[2]))
        d = rpy.q_inv_t_mul(eta, tuple(self.Do[i] * nv[i] + self.Ko[i] * e[i] for i in range(3)))
        return tuple(J[i] * (a[i] + b[i]) + c[i] + d[i] for i in range(3))
