"""A critically damped second-order filter on the guidance's setpoints (acceleration and yaw).

The geometric controller's desired body rate and angular acceleration need the first and second
derivatives of the commanded thrust vector, i.e. the jerk and snap of the acceleration command.
The guidance service sends a piecewise-constant setpoint at 50 Hz, whose derivatives are impulses,
so the vehicle shapes it through ÿ = ω²(u − y) − 2ω ẏ and uses (y, ẏ, ÿ): exact derivatives of a
smooth signal that lags the command by 2/ω (50 ms at the default 40 rad/s; yaw: 2/yaw_bandwidth). Discretised exactly
(zero-order hold on u) once, by :func:`roost.lti.discretise`.
"""

from __future__ import annotations

import math

import numpy as np

from roost import lti


class SetpointFilter:
    """Four channels: acceleration x, y, z (NED) at ``omega`` and yaw (unwrapped against the filter's
    state) at ``omega_yaw``: a yaw step shaped at 40 rad/s would ask for more yaw acceleration than
    eight c_Q ω² torques can give, so yaw is shaped at the yaw loop's own bandwidth."""

    def __init__(self, omega: float, dt: float, omega_yaw: float | None = None):
        self.omega = float(omega)
        self.omega_yaw = float(omega if omega_yaw is None else omega_yaw)
        self._coef = [self._discrete(w, dt) for w in (self.omega,) * 3 + (self.omega_yaw,)]
        self.y = [0.0] * 4
        self.dy = [0.0] * 4

    @staticmethod
    def _discrete(omega, dt):
        A = np.array([[0.0, 1.0], [-omega * omega, -2.0 * omega]])
        B = np.array([[0.0], [omega * omega]])
        d = lti.discretise(A, B, np.zeros((2, 2)), dt)
        return (*(float(x) for x in d.phi.ravel()), float(d.gamma[0, 0]), float(d.gamma[1, 0]),
                omega * omega, 2.0 * omega)

    def reset(self, accel, yaw):
        self.y = [float(accel[0]), float(accel[1]), float(accel[2]), float(yaw)]
        self.dy = [0.0] * 4

    def step(self, accel, yaw):
        """Advance one period with the held command; returns (y, ẏ, ÿ) as 4-lists."""
        u = (accel[0], accel[1], accel[2], self.y[3] + math.remainder(yaw - self.y[3], 2 * math.pi))
        ny, ndy, ddy = [0.0] * 4, [0.0] * 4, [0.0] * 4
        for i, (p00, p01, p10, p11, g0, g1, w2, w2z) in enumerate(self._coef):
            y, dy = self.y[i], self.dy[i]
            a = p00 * y + p01 * dy + g0 * u[i]
            b = p10 * y + p11 * dy + g1 * u[i]
            ny[i], ndy[i], ddy[i] = a, b, w2 * (u[i] - a) - w2z * b
        self.y, self.dy = ny, ndy
        return ny, ndy, ddy
