"""A critically damped second-order filter on the guidance's setpoints (acceleration and yaw).

The geometric controller's desired body rate and angular acceleration need the first and second
derivatives of the commanded thrust vector, i.e. the jerk and snap of the acceleration command.
The guidance service sends a piecewise-constant setpoint at 50 Hz, whose derivatives are impulses,
so the vehicle shapes it through ÿ = ω²(u − y) − 2ω ẏ and uses (y, ẏ, ÿ): exact derivatives of a
smooth signal that lags the command by 2/ω (50 ms at the default 40 rad/s; yaw: 2/yaw_bandwidth). Discretised exactly
(zero-order hold on u) once, by :func:`roost.lti.discretise`.
"""

from __future__ import annotations

import numpy as np
from numba.extending import register_jitable as jitable

from roost import lti
from sitl.octocopter.so3 import wrap_angle


class SetpointFilter:
    """Four channels: acceleration x, y, z (NED) at ``omega`` and yaw (unwrapped against the filter's
    state) at ``omega_yaw``: a yaw step shaped at 40 rad/s would ask for more yaw acceleration than
    eight c_Q ω² torques can give, so yaw is shaped at the yaw loop's own bandwidth. The state lives
    in arrays that the compiled onboard loop advances in place."""

    def __init__(self, omega: float, dt: float, omega_yaw: float | None = None):
        self.omega = float(omega)
        self.omega_yaw = float(omega if omega_yaw is None else omega_yaw)
        self.coef = np.array([self._discrete(w, dt) for w in (self.omega,) * 3 + (self.omega_yaw,)])
        self.y = np.zeros(4)
        self.dy = np.zeros(4)

    @staticmethod
    def _discrete(omega, dt):
        A = np.array([[0.0, 1.0], [-omega * omega, -2.0 * omega]])
        B = np.array([[0.0], [omega * omega]])
        d = lti.discretise(A, B, np.zeros((2, 2)), dt)
        return (*(float(x) for x in d.phi.ravel()), float(d.gamma[0, 0]), float(d.gamma[1, 0]),
                omega * omega, 2.0 * omega)

    def reset(self, accel, yaw):
        self.y[:] = (float(accel[0]), float(accel[1]), float(accel[2]), float(yaw))
        self.dy[:] = 0.0

    def step(self, accel, yaw):
        """Advance one period with the held command; returns (y, ẏ, ÿ) as 4-lists."""
        ddy = advance(self.coef, self.y, self.dy, float(accel[0]), float(accel[1]), float(accel[2]), float(yaw))
        return self.y.tolist(), self.dy.tolist(), [float(x) for x in ddy]


@jitable
def _channel(c, y, dy, i, u):
    a = c[i, 0] * y[i] + c[i, 1] * dy[i] + c[i, 4] * u
    b = c[i, 2] * y[i] + c[i, 3] * dy[i] + c[i, 5] * u
    y[i], dy[i] = a, b
    return c[i, 6] * (u - a) - c[i, 7] * b


@jitable
def advance(coef, y, dy, ax, ay, az, yaw):
    """One period of the four channels in place (y, ẏ arrays of 4); returns ÿ as a 4-tuple."""
    u3 = y[3] + wrap_angle(yaw - y[3])
    return (_channel(coef, y, dy, 0, ax), _channel(coef, y, dy, 1, ay), _channel(coef, y, dy, 2, az),
            _channel(coef, y, dy, 3, u3))
