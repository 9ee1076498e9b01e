"""The SE(3) geometric attitude law of Lee, Leok and McClamroch (2010), eq. (11)–(16):

    e_R = ½ (R_dᵀ R − Rᵀ R_d)^∨,   e_Ω = Ω − Rᵀ R_d Ω_d
    τ = −k_R e_R − k_Ω e_Ω + Ω × J Ω − J (Ω̂ Rᵀ R_d Ω_d − Rᵀ R_d Ω̇_d)
    f = −F · R e3

with the desired body rate and angular acceleration kept (they come from :func:`.outer.desired_attitude`).
Gains per body axis from a natural frequency ω and damping ζ: k_R = J ω², k_Ω = 2 ζ ω J, so the
linearised attitude error obeys ë + 2ζω ė + ω² e = 0 on each axis.
"""

from __future__ import annotations

from dataclasses import dataclass

from numba.extending import register_jitable as jitable

from sitl.octocopter.so3 import cross, dot, mul, tmatmul, vee_skew


@dataclass(frozen=True)
class Geometric:
    J: tuple
    kR: tuple
    kW: tuple
    name: str = "geometric"

    @classmethod
    def build(cls, J, g):
        return cls(J=tuple(J), kR=tuple(J[i] * g.att_w[i] ** 2 for i in range(3)),
                   kW=tuple(2 * g.att_z * g.att_w[i] * J[i] for i in range(3)))

    def thrust(self, F, R):
        return thrust(F, R)

    def torque(self, R, W, Rd, Wd, dWd):
        return torque(self.J, self.kR, self.kW, R, W, Rd, Wd, dWd)


@jitable
def thrust(F, R):
    return -dot(F, (R[2], R[5], R[8]))


@jitable
def torque(J, kR, kW, R, W, Rd, Wd, dWd):
    E = tmatmul(Rd, R)             # R_dᵀ R
    eR = vee_skew(E)               # ½(E − Eᵀ)^∨
    RtRd = (E[0], E[3], E[6], E[1], E[4], E[7], E[2], E[5], E[8])  # Rᵀ R_d = Eᵀ
    wd = mul(RtRd, Wd)
    dwd = mul(RtRd, dWd)
    eW = (W[0] - wd[0], W[1] - wd[1], W[2] - wd[2])
    JW = (J[0] * W[0], J[1] * W[1], J[2] * W[2])
    gyro = cross(W, JW)
    cw = cross(W, wd)
    return (-kR[0] * eR[0] - kW[0] * eW[0] + gyro[0] - J[0] * (cw[0] - dwd[0]),
            -kR[1] * eR[1] - kW[1] * eW[1] + gyro[1] - J[1] * (cw[1] - dwd[1]),
            -kR[2] * eR[2] - kW[2] * eW[2] + gyro[2] - J[2] * (cw[2] - dwd[2]))
