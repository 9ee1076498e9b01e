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

from numba.extending import register_jitable as jitable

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
        return thrust(F, R)

    def torque(self, R, W, Rd, Wd, dWd):
        return torque(self.J, self.nu, self.Do, self.Ko, R, W, Rd, Wd, dWd)


@jitable
def thrust(F, R):
    return norm(F)


@jitable
def torque(J, nu, Do, Ko, R, W, Rd, Wd, dWd):
    eta = rpy.euler(R)
    deta = rpy.q_inv_mul(eta, W)
    ed, ded, dded = rpy.desired_rates(Rd, Wd, dWd)
    e = rpy.angle_error(ed, eta)
    de = (ded[0] - deta[0], ded[1] - deta[1], ded[2] - deta[2])
    dr = (ded[0] + nu[0] * e[0], ded[1] + nu[1] * e[1], ded[2] + nu[2] * e[2])
    ddr = (dded[0] + nu[0] * de[0], dded[1] + nu[1] * de[1], dded[2] + nu[2] * de[2])
    nv = (dr[0] - deta[0], dr[1] - deta[1], dr[2] - deta[2])
    a = rpy.q_mul(eta, ddr)
    b = rpy.qdot_mul(eta, deta, dr)
    c = cross(rpy.q_mul(eta, dr), (J[0] * W[0], J[1] * W[1], J[2] * W[2]))
    d = rpy.q_inv_t_mul(eta, (Do[0] * nv[0] + Ko[0] * e[0], Do[1] * nv[1] + Ko[1] * e[1], Do[2] * nv[2] + Ko[2] * e[2]))
    return (J[0] * (a[0] + b[0]) + c[0] + d[0], J[1] * (a[1] + b[1]) + c[1] + d[1], J[2] * (a[2] + b[2]) + c[2] + d[2])
