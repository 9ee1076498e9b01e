"""The one controller interface the vehicle calls, and the gains every attitude law shares.

:class:`Controller` turns a state (p, v in world NED, R body→world, Ω body) and either an acceleration
setpoint with yaw (:meth:`Controller.accel`, what the guidance service sends) or a position reference
(:meth:`Controller.track`, for Q5 and the comparisons) into (f, τ): total thrust (N) and body torque
(N·m). The thrust vector and desired attitude come from :mod:`.outer`; the attitude law is pluggable:
anything with ``thrust(F, R) -> float`` and ``torque(R, W, Rd, Wd, dWd) -> 3-tuple``.

The controller believes its own ``mass`` and ``inertia``, which may differ from the vehicle's (source
001's experiment: nominal 1.5 kg, true 1.25 kg).
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Protocol

from sitl.octocopter.controllers import outer


class AttitudeLaw(Protocol):
    name: str

    def thrust(self, F, R) -> float: ...

    def torque(self, R, W, Rd, Wd, dWd) -> tuple: ...


@dataclass(frozen=True)
class Gains:
    kp: tuple  # position, 1/s² (per unit mass)
    kv: tuple  # velocity, 1/s
    att_w: tuple  # attitude natural frequency per body axis, rad/s
    att_z: float  # attitude damping ratio


def gains(params) -> Gains:
    wp, zp = params.position_bandwidth, params.position_damping
    wa, wy = params.attitude_bandwidth, params.yaw_bandwidth
    return Gains(kp=(wp * wp,) * 3, kv=(2 * zp * wp,) * 3, att_w=(wa, wa, wy), att_z=params.attitude_damping)


@dataclass(frozen=True)
class Controller:
    law: AttitudeLaw
    mass: float
    drag: float
    gains: Gains

    def accel(self, R, W, a, da, dda, psi, dpsi, ddpsi, fhat=(0.0, 0.0, 0.0)):
        """(f, τ, R_d, Ω_d) for an acceleration setpoint (NED) with its first two derivatives, and yaw."""
        F, dF, ddF = outer.thrust_accel(self.mass, a, da, dda, fhat)
        return self._finish(F, dF, ddF, R, W, psi, dpsi, ddpsi)

    def track(self, p, v, R, W, ref, psi, dpsi, ddpsi):
        """(f, τ, R_d, Ω_d) for a position reference ref = (p_d, v_d, a_d, j_d, s_d) (NED)."""
        g = self.gains
        F, dF, ddF = outer.thrust_position(self.mass, self.drag, g.kp, g.kv, p, v, R, W, ref)
        return self._finish(F, dF, ddF, R, W, psi, dpsi, ddpsi)

    def attitude(self, R, W, Rd, Wd, dWd, thrust):
        """(f, τ, R_d, Ω_d) for a direct attitude reference at a given thrust (attitude-only tests)."""
        return thrust, self.law.torque(R, W, Rd, Wd, dWd), Rd, Wd

    def _finish(self, F, dF, ddF, R, W, psi, dpsi, ddpsi):
        Rd, Wd, dWd = outer.desired_attitude(F, dF, ddF, psi, dpsi, ddpsi)
        return self.law.thrust(F, R), self.law.torque(R, W, Rd, Wd, dWd), Rd, Wd


def make(params, mass=None, inertia=None, drag=0.0, law=None) -> Controller:
    """The controller named by ``params.controller`` with the gains of ``params``."""
    from sitl.octocopter.controllers import geometric, hierarchical, passivity

    J = tuple(inertia if inertia is not None else params.inertia)
    name = law or params.controller
    g = gains(params)
    laws = {"geometric": geometric.Geometric, "hierarchical": hierarchical.Hierarchical,
            "passivity": passivity.Passivity}
    return Controller(law=laws[name].build(J, g), mass=float(mass if mass is not None else params.mass),
                      drag=float(drag), gains=g)
