"""The aircraft's pilot: a loiter autopilot for a fixed-wing flight-dynamics model. Pure maths, no I/O.

It holds a ground-fixed circle (centre c, radius R, direction λ = +1 clockwise seen from above,
−1 anticlockwise), an altitude and an airspeed, in whatever wind blows, from the state a real
autopilot has (position, ground velocity, airspeed, attitude, body rates). Mission frame: x north,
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

With a :class:`Schedule` (``aircraft.jsbsim.hold: schedule``) the airspeed command is not constant: the
aircraft flies a position-against-time reference on its circle, the bearing from the centre
θ_ref(t) = θ0 + λ V_g t / R (where the circle model of the same keys puts it), at ground speed V_g:

- along-track error e_s = λ R wrap(θ_ref(t) − θ) (> 0: behind the schedule);
- ground-speed command V_gc = V_g + k_s e_s + k_si ∫e_s, within V_g ± dv_max (a PI position loop:
  the integral takes out what the inner loops leave, e.g. the airspeed loop's lag round the loop);
- airspeed command V_c = |V_gc t̂ − ŵ| along the current course t̂, ŵ the wind as a real autopilot
  knows it: ground velocity minus air velocity (airspeed along the heading, its horizontal part),
  low-passed with time constant τ_w; V_c kept between the stall floor floor_margin V_s √n (n = 1/cos φ,
  the load factor of the bank flown) and the fastest the airframe holds level;
- the throttle, elevator and pitch loops above, with feed-forwards so that their PI terms only
  correct: the airframe's level trims against airspeed (throttle, elevator, pitch, as changes from the
  start's) at V_c, and the steady schedule's airspeed rate dV_c/dt = −V_g χ̇ (t̂ × w) / V_a times
  k_thr_acc, since the airspeed must change by ±|w| every loop;
- a sideslip integral in the rudder loop, so that the yaw is the air velocity's direction (the crab the
  guidance's schedule model reads the wind from).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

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
class ScheduleGains:
    """The schedule's loops (docs/jsbsim.md, "A scheduled loiter")."""
    # Tuned on the J3Cub at 33 m/s in 6 m/s wind (docs/jsbsim.md): the airframe's excess thrust, not
    # these gains, is what limits the tracking in turbulence.
    k_s: float = 0.3           # 1/s: along-track error → ground speed
    k_s_i: float = 0.002       # 1/s²
    dv_max: float = 6.0        # m/s, ground-speed command within V_g ± this
    tau_wind: float = 0.5      # s, low-pass of the wind estimate: short, so the gusts are fed forward too
    floor_margin: float = 1.2  # airspeed ≥ this × the stall speed in the bank flown
    k_thr_acc: float = 0.4     # throttle per m/s² of the schedule's airspeed rate, on top of the level trims
    k_v_scale: float = 2.0     # × the airspeed loop's proportional gain (Gains.k_v, tuned for a constant airspeed)
    # Sideslip integral (rudder per rad s): without it the turn holds ≈ 0.7° of sideslip, which puts the
    # yaw the aircraft broadcasts that far off its air velocity's direction, the crab the schedule model
    # of the estimator (roost.loiter) reads the wind from.
    k_beta_i: float = 0.5
    trim_feedforward: float = 1.0  # × the level trims' changes fed forward (0: none, to see what they do)


@dataclass(frozen=True)
class Schedule:
    """Where on the circle the aircraft should be at t: bearing θ0 + λ V_g t / R from the centre."""
    theta0: float             # rad, bearing from the centre at t = 0
    ground_speed: float       # V_g, m/s
    stall_speed: float        # level, m/s (the floor)
    max_airspeed: float       # level at full throttle, m/s (the ceiling)
    # The airframe's level trims against airspeed (V, throttle, elevator, pitch: arrays), whose changes
    # from the start's airspeed are fed forward as the airspeed varies round the loop.
    trims: tuple = ()

    def bearing(self, t: float, loiter: "Loiter") -> float:
        return self.theta0 + loiter.direction * self.ground_speed * t / loiter.radius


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
    def __init__(self, loiter: Loiter, trim: Trim, gains: Gains = Gains(), schedule: Schedule | None = None,
                 schedule_gains: ScheduleGains = ScheduleGains()):
        self.loiter, self.trim, self.k = loiter, trim, gains
        self.schedule, self.ks = schedule, schedule_gains
        self._i_phi = 0.0
        self._i_h = 0.0
        self._i_v = 0.0
        self._i_s = 0.0
        self._i_beta = 0.0
        self._trim0: tuple | None = None
        self._wind: tuple[float, float] | None = None
        self.airspeed_rate = 0.0
        self.airspeed_command = loiter.airspeed

    def _wind_estimate(self, s: State, dt: float) -> tuple[float, float]:
        air_h = math.sqrt(max(s.airspeed * s.airspeed - s.vz * s.vz, 0.0))
        wx, wy = s.vx - air_h * math.cos(s.yaw), s.vy - air_h * math.sin(s.yaw)
        if self._wind is None:
            self._wind = (wx, wy)
        else:
            a = min(dt / self.ks.tau_wind, 1.0)
            self._wind = (self._wind[0] + a * (wx - self._wind[0]), self._wind[1] + a * (wy - self._wind[1]))
        return self._wind

    def _trim_change(self, v: float) -> tuple[float, float, float]:
        tab = self.schedule.trims
        if not tab:
            return 0.0, 0.0, 0.0
        if self._trim0 is None:
            self._trim0 = tuple(float(np.interp(self.loiter.airspeed, tab[0], c)) for c in tab[1:])
        return tuple(self.ks.trim_feedforward * (float(np.interp(v, tab[0], c)) - c0)
                     for c, c0 in zip(tab[1:], self._trim0))

    def scheduled_airspeed(self, s: State, t: float, dt: float) -> float:
        lo, sc, k = self.loiter, self.schedule, self.ks
        theta = math.atan2(s.y - lo.cy, s.x - lo.cx)
        e_s = lo.direction * lo.radius * wrap(sc.bearing(t, lo) - theta)
        vgc = sc.ground_speed + k.k_s * e_s + k.k_s_i * self._i_s
        if abs(vgc - sc.ground_speed) < k.dv_max:
            self._i_s += e_s * dt
        vgc = _clip(vgc, sc.ground_speed - k.dv_max, sc.ground_speed + k.dv_max)
        wx, wy = self._wind_estimate(s, dt)
        chi = math.atan2(s.vy, s.vx)
        v_c = math.hypot(vgc * math.cos(chi) - wx, vgc * math.sin(chi) - wy)
        # The rate at which the steady schedule changes the airspeed as the course turns at V_g / R:
        # d|V_g t̂ − w|/dt = −V_g χ̇ (t̂ × w) / V_a, the acceleration the throttle must lead with.
        rate = lo.direction * sc.ground_speed / lo.radius
        self.airspeed_rate = -sc.ground_speed * rate * (-wx * math.sin(chi) + wy * math.cos(chi)) / max(v_c, 1.0)
        floor = k.floor_margin * sc.stall_speed / math.sqrt(max(math.cos(s.roll), 0.2))
        return _clip(v_c, floor, sc.max_airspeed)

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

    def __call__(self, s: State, dt: float, t: float = 0.0) -> Controls:
        lo, k, tr = self.loiter, self.k, self.trim
        phi_c = self.bank_command(s)

        e_phi = phi_c - s.roll
        ail = tr.aileron + k.k_phi * e_phi + k.k_phi_i * self._i_phi - k.k_p * s.p
        if -1.0 < ail < 1.0:
            self._i_phi += e_phi * dt
        ail = _clip(ail, -1.0, 1.0)

        r_c = G * math.sin(s.roll) * math.cos(s.pitch) / max(s.airspeed, 1.0)
        rud = tr.rudder - k.k_beta * s.beta + k.k_r * (s.r - r_c)
        if self.schedule is not None:
            rud -= self.ks.k_beta_i * self._i_beta
            if -1.0 < rud < 1.0:
                self._i_beta += s.beta * dt
        rud = _clip(rud, -1.0, 1.0)

        d_thr = d_ele = d_theta = 0.0
        if self.schedule is not None:
            self.airspeed_command = self.scheduled_airspeed(s, t, dt)
            d_thr, d_ele, d_theta = self._trim_change(self.airspeed_command)
        e_h = lo.altitude - s.z
        theta_c = tr.pitch + d_theta + k.k_h * e_h + k.k_h_i * self._i_h - k.k_hdot * s.vz
        lo_t, hi_t = tr.pitch + d_theta - k.pitch_span, tr.pitch + d_theta + k.pitch_span
        if lo_t < theta_c < hi_t:
            self._i_h += e_h * dt
        theta_c = _clip(theta_c, lo_t, hi_t)
        ele = _clip(tr.elevator + d_ele - k.k_theta * (theta_c - s.pitch) + k.k_q * s.q, -1.0, 1.0)

        e_v = lo.airspeed - s.airspeed
        if self.schedule is None:
            thr = tr.throttle + k.k_v * e_v + k.k_v_i * self._i_v
        else:
            e_v = self.airspeed_command - s.airspeed
            thr = (tr.throttle + d_thr + self.ks.k_thr_acc * self.airspeed_rate + self.ks.k_v_scale * k.k_v * e_v
                   + k.k_v_i * self._i_v)
        if 0.0 < thr < 1.0:
            self._i_v += e_v * dt
        thr = _clip(thr, 0.0, 1.0)
        return Controls(ail, ele, rud, thr, phi_c)
