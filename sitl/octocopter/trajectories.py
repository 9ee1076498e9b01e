"""Reference trajectories for Q2 (comparison) and Q5 (climb while yawing), all world NED.

A position reference is a function t → ((p, v, a, j, s), (ψ, ψ̇, ψ̈)); an acceleration reference is
t → (a, ȧ, ä, (ψ, ψ̇, ψ̈)). Derivatives are analytic, up to snap, which the geometric controller's
desired body rate and angular acceleration need.
"""

from __future__ import annotations

import math

from sitl.octocopter.rigidbody import GRAVITY


def smoothstep7(t: float, T: float):
    """s(t/T) = 35τ⁴ − 84τ⁵ + 70τ⁶ − 20τ⁷ and its four time derivatives: rest to rest, with zero
    velocity, acceleration and jerk at both ends."""
    if t <= 0.0:
        return (0.0, 0.0, 0.0, 0.0, 0.0)
    if t >= T:
        return (1.0, 0.0, 0.0, 0.0, 0.0)
    x = t / T
    x2, x3 = x * x, x * x * x
    return (x3 * x * (35 - 84 * x + 70 * x2 - 20 * x3),
            x3 * (140 - 420 * x + 420 * x2 - 140 * x3) / T,
            x2 * (420 - 1680 * x + 2100 * x2 - 840 * x3) / T ** 2,
            x * (840 - 5040 * x + 8400 * x2 - 4200 * x3) / T ** 3,
            (840 - 10080 * x + 25200 * x2 - 16800 * x3) / T ** 4)


def climb_and_yaw(climb: float = 4.0, yaw: float = math.pi / 2, T: float = 20.0):
    """Q5: climb ``climb`` m (NED z decreases) while turning ``yaw`` rad, rest to rest in T s, then hold."""
    def ref(t):
        s = smoothstep7(t, T)
        return tuple((0.0, 0.0, -climb * d) for d in s), (yaw * s[0], yaw * s[1], yaw * s[2])
    return ref


def circle(radius: float = 2.0, omega: float = 1.2, yaw_rate: float = 0.0):
    """Horizontal circle through the origin at constant speed (centripetal acceleration r ω²)."""
    def ref(t):
        c, s = math.cos(omega * t), math.sin(omega * t)
        r, w = radius, omega
        p = (r * (c - 1.0), r * s, 0.0)
        v = (-r * w * s, r * w * c, 0.0)
        a = (-r * w * w * c, -r * w * w * s, 0.0)
        j = (r * w ** 3 * s, -r * w ** 3 * c, 0.0)
        sn = (r * w ** 4 * c, r * w ** 4 * s, 0.0)
        return (p, v, a, j, sn), (yaw_rate * t, yaw_rate, 0.0)
    return ref


def tilt_manoeuvre(tilt_max: float, azimuth: float = math.radians(190.0), rise: float = 1.0,
                   hold: float = 0.5, start: float = 0.5, specific_thrust: float = GRAVITY):
    """An acceleration setpoint that tilts the thrust by up to ``tilt_max`` (rad) towards ``azimuth``
    at constant specific thrust, heading held at 0, then levels again.

    With the thrust tilted close to the heading axis the body pitch approaches ±90°, where the RPY
    kinematics Q(η) is singular; the 10° offset of the default azimuth keeps a roll component so the
    singular terms sin φ tan θ, sin φ / cos θ are excited.
    """
    ca, sa = math.cos(azimuth), math.sin(azimuth)
    c = specific_thrust

    def ref(t):
        up = smoothstep7(t - start, rise)
        down = smoothstep7(t - start - rise - hold, rise)
        x, dx, ddx = (tilt_max * (up[k] - down[k]) for k in range(3))
        st, ct = math.sin(x), math.cos(x)
        b = (st * ca, st * sa, ct)           # b3 (thrust along −b3)
        db = (ct * ca, ct * sa, -st)         # ∂b/∂x
        a = (-c * b[0], -c * b[1], GRAVITY - c * b[2])
        da = tuple(-c * db[i] * dx for i in range(3))
        dda = tuple(-c * (-b[i] * dx * dx + db[i] * ddx) for i in range(3))
        return a, da, dda, (0.0, 0.0, 0.0)
    return ref


def pitch_sweep(pitch_max: float, roll: float = math.radians(10.0), rise: float = 1.0, hold: float = 0.5,
                start: float = 0.5):
    """An attitude reference (R_d, Ω_d, Ω̇_d): pitch from 0 to ``pitch_max`` and back, roll to ``roll``
    and back on the same profile, heading 0. Pitch near ±90° is where the RPY laws' Q(η) is singular; past it their Euler
    angles jump (θ folds back, φ and ψ flip by π) while R_d stays smooth."""
    from sitl.octocopter.controllers import rpy

    def ref(t):
        up = smoothstep7(t - start, rise)
        down = smoothstep7(t - start - rise - hold, rise)
        b, db, ddb = (up[k] - down[k] for k in range(3))
        eta, deta, ddeta = (roll * b, pitch_max * b, 0.0), (roll * db, pitch_max * db, 0.0), (roll * ddb, pitch_max * ddb, 0.0)
        Wd = rpy.q_mul(eta, deta)
        a, b = rpy.q_mul(eta, ddeta), rpy.qdot_mul(eta, deta, deta)
        return rpy.rotation(eta), Wd, (a[0] + b[0], a[1] + b[1], a[2] + b[2])
    return ref
