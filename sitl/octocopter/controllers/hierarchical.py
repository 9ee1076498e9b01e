"""Hierarchical (inner/outer loop) control with an RPY attitude loop by feedback linearisation.

The outer loop (shared, :mod:`.outer`) gives the thrust vector; its magnitude is the thrust and its
direction with the yaw gives η_d = (φ_d, θ_d, ψ_d) and, through Q(η_d)⁻¹, η̇_d and η̈_d. The inner loop
cancels the rotational dynamics written in η, J(Q η̈ + Q̇ η̇) + Ω × JΩ = τ, and imposes

    η̈ = η̈_d + K_d (η̇_d − η̇) + K_p (η_d − η),   K_p = ω², K_d = 2ζω per axis

so τ = J (Q v + Q̇ η̇) + Ω × JΩ with v the right-hand side. η̇ = Q(η)⁻¹ Ω and η̇_d, η̈_d all divide by
cos θ: near θ = ±90° the commanded torque grows without bound.
"""

from __future__ import annotations

from dataclasses import dataclass

from numba.extending import register_jitable as jitable

from sitl.octocopter.controllers import rpy
from sitl.octocopter.so3 import cross, norm


@dataclass(frozen=True)
class Hierarchical:
    J: tuple
    kp: tuple
    kd: tuple
    name: str = "hierarchical"

    @classmethod
    def build(cls, J, g):
        return cls(J=tuple(J), kp=tuple(w * w for w in g.att_w), kd=tuple(2 * g.att_z * w for w in g.att_w))

    def thrust(self, F, R):
        return thrust(F, R)

    def torque(self, R, W, Rd, Wd, dWd):
        return torque(self.J, self.kp, self.kd, R, W, Rd, Wd, dWd)


@jitable
def thrust(F, R):
    return norm(F)


@jitable
def torque(J, kp, kd, R, W, Rd, Wd, dWd):
    eta = rpy.euler(R)
    deta = rpy.q_inv_mul(eta, W)
    ed, ded, dded = rpy.desired_rates(Rd, Wd, dWd)
    e = rpy.angle_error(ed, eta)
    v = (dded[0] + kd[0] * (ded[0] - deta[0]) + kp[0] * e[0], dded[1] + kd[1] * (ded[1] - deta[1]) + kp[1] * e[1],
         dded[2] + kd[2] * (ded[2] - deta[2]) + kp[2] * e[2])
    qv = rpy.q_mul(eta, v)
    qd = rpy.qdot_mul(eta, deta, deta)
    gyro = cross(W, (J[0] * W[0], J[1] * W[1], J[2] * W[2]))
    return (J[0] * (qv[0] + qd[0]) + gyro[0], J[1] * (qv[1] + qd[1]) + gyro[1], J[2] * (qv[2] + qd[2]) + gyro[2])
