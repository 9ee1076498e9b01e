"""The aircraft's pilot: a loiter autopilot for a fixed-wing flight-dynamics model. Pure maths, no I/O.

It holds a ground-fixed circle (centre c, radius R, direction λ = +1 clockwise seen from above,
−1 anticlockwise), an altitude and an airspeed, in whatever wind blows, from the state a real
autopilot has (position, ground velocity, airspeed, attitude, body rates). Seed frame: x north,
y east, z up; angles as roll φ, pitch θ, yaw ψ (from north towards east).

Lateral guidance, a vector field to the circle (the course the aircraft should fly at each point):

    χ_d = β_c + λ (π/2 + atan(e / L)),   β_c the bearing from the centre, e = |r − c| − R,

so that on the circle it flies the tangent and off it converges with length scale L. The course
rate commanded is the circle's own, λ V_g / R (the feed-forward: V_g changes round the loop in wind),
plus k_χ (χ_d − χ); the bank that turns the course at χ̇ in a coordinated turn in wind is

    tan φ_c = V_g χ̇ / (g cos(χ − ψ)),   (χ − ψ the crab angle), limited to ± max_bank.

Inner loops (normalised surface commands about the trim, JSBSim's signs: + aileron rolls right,
+ elevator pitches down, + rudder yaws left):
- bank: aileron = k_φ (φ_c − φ) + k_φi ∫(φ_c − φ) − k_p p;
- sideslip: rudder = −k_β β + k_r (r − r_c), r_c = g sin φ cos θ / V_a, the coordinated turn's yaw rate;
- altitude: θ_c = θ_trim + k_h (z_c − z) + k_hi ∫(z_c − z) − k_ż ż (limited), then
  elevator = −k_θ (θ_c − θ) + k_q q;
- airspeed: throttle = k_v (V_c − V_a) + k_vi ∫(V_c − V_a).
Integrators stop integrating while their command is saturated (no wind-up).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

G = 9.80665


def wrap(a: float) -> float:
    return (a + math.pi) % (2.0 * math.pi) - math.pi


@dataclass(frozen=True)
class Gains:
    # Tuned on the J3Cub at 24 m/s in moderate turbulence (docs/jsbsim.md): a stiff altitude loop, since
    # the pad's vertical motion is what a touchdown feels; the course closes at 1 / k_chi ≈ 3 s.
    L: float = 60.0          # m, the vector field's convergence length
    k_chi: float = 0.35      # 1/s
    k_phi: float = 1.2       # per rad
    k_phi_i: float = 0.3     # per rad s
    k_p: float = 0.25        # per rad/s
    k_beta: float = 2.0      # per rad
    k_r: float = 0.6         # per rad/s
    k_h: float = 0.08        # rad per m
    k_h_i: float = 0.001     # rad per m s
    k_hdot: float = 0.25     # rad per m/s
    pitch_span: float = math.radians(15.0)   # θ_c within θ_trim ± this
    k_theta: float = 6.0     # per rad
    k_q: float = 1.5         # per rad/s
    k_v: float = 0.2         # per m/s
    k_v_i: float = 0.05      # per m


@dataclass(frozen=True)
class Trim:
    """Surface and throttle positions of the trimmed start, and its pitch."""
    aileron: float
    elevator: float
    rudder: float
    throttle: float
    pitch: float


@dataclass(frozen=True)
class Loiter:
    cx: float
    cy: float
    radius: float            # > 0
    direction: int           # +1 clockwise seen from above (ψ increasing), −1 anticlockwise
    altitude: float          # z, m
    airspeed: float          # m/s
    max_bank: float          # rad

    @classmethod
    def from_circle(cls, x0: float, y0: float, z0: float, chi0: float, rho: float, airspeed: float,
                    max_bank: float) -> "Loiter":
        """The loiter through (x0, y0) on course χ0, signed radius ρ (as in roost.circle)."""
        return cls(cx=x0 - rho * math.sin(chi0), cy=y0 + rho * math.cos(chi0), radius=abs(rho),
                   direction=1 if rho > 0 else -1, altitude=z0, airspeed=airspeed, max_bank=max_bank)


@dataclass
class State:
    x: float
    y: float
    z: float
    vx: float                # ground velocity, m/s
    vy: float
    vz: float
    airspeed: float
    roll: float
    pitch: float
    yaw: float
    p: float                 # body rates, rad/s
    q: float
    r: float
    beta: float              # sideslip, rad


@dataclass(frozen=True)
class Controls:
    aileron: float
    elevator: float
    rudder: float
    throttle: float
    bank_command: float      # rad, for the record


def _clip(v: float, lo: float, hi: float) -> float:
    return lo if v < lo else hi if v > hi else v


class Autopilot:
    def __init__(self, loiter: Loiter, trim: Trim, gains: Gains = Gains()):
        self.loiter, self.trim, self.k = loiter, trim, gains
        self._i_phi = 0.0
        self._i_h = 0.0
        self._i_v = 0.0

    def bank_command(self, s: State) -> float:
        lo, k = self.loiter, self.k
        dx, dy = s.x - lo.cx, s.y - lo.cy
        e = math.hypot(dx, dy) - lo.radius
        chi_d = math.atan2(dy, dx) + lo.direction * (0.5 * math.pi + math.atan(e / k.L))
        vg = math.hypot(s.vx, s.vy)
        chi = math.atan2(s.vy, s.vx)
        rate = lo.direction * vg / lo.radius + k.k_chi * wrap(chi_d - chi)
        crab = math.cos(wrap(chi - s.yaw))
        phi = math.atan(vg * rate / (G * max(crab, 0.5)))
        return _clip(phi, -lo.max_bank, lo.max_bank)

    def __call__(self, s: State, dt: float) -> Controls:
        lo, k, tr = self.loiter, self.k, self.trim
        phi_c = self.bank_command(s)

        e_phi = phi_c - s.roll
        ail = tr.aileron + k.k_phi * e_phi + k.k_phi_i * self._i_phi - k.k_p * s.p
        if -1.0 < ail < 1.0:
            self._i_phi += e_phi * dt
        ail = _clip(ail, -1.0, 1.0)

        r_c = G * math.sin(s.roll) * math.cos(s.pitch) / max(s.airspeed, 1.0)
        rud = _clip(tr.rudder - k.k_beta * s.beta + k.k_r * (s.r - r_c), -1.0, 1.0)

        e_h = lo.altitude - s.z
        theta_c = tr.pitch + k.k_h * e_h + k.k_h_i * self._i_h - k.k_hdot * s.vz
        lo_t, hi_t = tr.pitch - k.pitch_span, tr.pitch + k.pitch_span
        if lo_t < theta_c < hi_t:
            self._i_h += e_h * dt
        theta_c = _clip(theta_c, lo_t, hi_t)
        ele = _clip(tr.elevator - k.k_theta * (theta_c - s.pitch) + k.k_q * s.q, -1.0, 1.0)

        e_v = lo.airspeed - s.airspeed
        thr = tr.throttle + k.k_v * e_v + k.k_v_i * self._i_v
        if 0.0 < thr < 1.0:
            self._i_v += e_v * dt
        thr = _clip(thr, 0.0, 1.0)
        return Controls(ail, ele, rud, thr, phi_c)
