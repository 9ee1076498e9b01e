"""A critically damped second-order filter on the guidance's setpoints (acceleration and yaw).

The geometric controller's desired body rate and angular acceleration need the first and second
derivatives of the commanded thrust vector, i.e. the jerk and snap of the acceleration command.
The guidance service sends a piecewise-constant setpoint at 50 Hz, whose derivatives are impulses,
so the vehicle shapes it through ÿ = ω²(u − y) − 2ω ẏ and uses (y, ẏ, ÿ): exact derivatives of a
smooth signal that lags the command by 2/ω (50 ms at the default 40 rad/s). Discretised exactly
(zero-order hold on u) once, by :func:`roost.lti.discretise`.
"""

from __future__ import annotations

import math

import numpy as np

from roost import lti


class SetpointFilter:
    """Four channels: acceleration x, y, z (NED) and yaw (unwrapped against the filter's state)."""

    def __init__(self, omega: float, dt: float):
        A = np.array([[0.0, 1.0], [-omega * omega, -2.0 * omega]])
        B = np.array([[0.0], [omega * omega]])
        d = lti.discretise(A, B, np.zeros((2, 2)), dt)
        self._phi = tuple(float(x) for x in d.phi.ravel())
        self._gam = (float(d.gamma[0, 0]), float(d.gamma[1, 0]))
        self.omega = float(omega)
        self.y = [0.0] * 4
        self.dy = [0.0] * 4

    def reset(self, accel, yaw):
        self.y = [float(accel[0]), float(accel[1]), float(accel[2]), float(yaw)]
        self.dy = [0.0] * 4

    def step(self, accel, yaw):
        """Advance one period with the held command; returns (y, ẏ, ÿ) as 4-lists."""
        u = [accel[0], accel[1], accel[2], self.y[3] + math.remainder(yaw - self.y[3], 2 * math.pi)]
        p00, p01, p10, p11 = self._phi
        g0, g1 = self._gam
        w2, w2z = self.omega * self.omega, 2.0 * self.omega
        y, dy = self.y, self.dy
        ny = [p00 * y[i] + p01 * dy[i] + g0 * u[i] for i in range(4)]
        ndy = [p10 * y[i] + p11 * dy[i] + g1 * u[i] for i in range(4)]
        self.y, self.dy = ny, ndy
        return ny, ndy, [w2 * (u[i] - ny[i]) - w2z * ndy[i] for i in range(4)]
