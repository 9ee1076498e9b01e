"""The JSBSim aircraft's path: flown once per run, then sampled as a table (an AircraftPath).

The aircraft's flight does not depend on the drone, so :func:`fly` runs JSBSim with our autopilot
over the whole scenario (hundreds of times faster than real time) and records every FDM step:
position and ground velocity, roll/pitch/yaw and their rates. :class:`TabulatedPath` interpolates
that record with cubic Hermite polynomials on each step, position from (position, velocity) and
attitude from (angles, angle rates), so the velocity it reports is the derivative of the position it
reports (and the acceleration the second derivative), exactly, at every t.

The pad is ``offset`` m along the body's up axis: p + R(φ, θ, ψ) (0, 0, offset)_body-up, R the
body-to-local rotation of the interpolated attitude; its velocity is v + d/dt(R r), which is ω × (R r)
in the right-handed north-east-down axes, differentiated through the interpolated angles. Banking 10° with a 4 m offset moves the pad 0.7 m
sideways and 6 cm down from where a level aircraft carries it.
"""

from __future__ import annotations

import math
from collections import OrderedDict

import numpy as np

from roost import circle, jit, orbit, rng
from sitl.jsbsim_aircraft import airframe
from roost.scenario import Scenario
from sitl.jsbsim_aircraft import autopilot as ap
from sitl.jsbsim_aircraft.fdm import Airframe, steady_bank

CACHE_SIZE = 4
TAIL = 1.0      # s flown past sim.duration, so that the last physics step still interpolates


def _hermite(values: np.ndarray, slopes: np.ndarray, h: float) -> np.ndarray:
    """Per-interval polynomial coefficients (N−1, 4, k) in s ∈ [0, 1]: f = c0 + c1 s + c2 s² + c3 s³."""
    p0, p1 = values[:-1], values[1:]
    m0, m1 = slopes[:-1] * h, slopes[1:] * h
    c = np.empty((len(p0), 4, values.shape[1]))
    c[:, 0] = p0
    c[:, 1] = m0
    c[:, 2] = 3 * (p1 - p0) - 2 * m0 - m1
    c[:, 3] = 2 * (p0 - p1) + m0 + m1
    return c


class TabulatedPath:
    """A flown path on a uniform time grid t0 + k h."""

    def __init__(self, t0: float, h: float, position, velocity, euler, euler_rate):
        self.t0, self.h = float(t0), float(h)
        self.n = len(position)
        euler = np.array(euler, float)
        euler[:, 2] = np.unwrap(euler[:, 2])
        self._pos = _hermite(np.asarray(position, float), np.asarray(velocity, float), self.h)
        self._att = _hermite(euler, np.asarray(euler_rate, float), self.h)
        self.t_end = self.t0 + (self.n - 1) * self.h

    def _locate(self, t: float) -> tuple[int, float]:
        u = (t - self.t0) / self.h
        i = min(max(int(math.floor(u)), 0), self.n - 2)
        return i, u - i

    def _basis(self, s: float) -> np.ndarray:
        h = self.h
        return np.array([[1.0, s, s * s, s * s * s],
                         [0.0, 1.0 / h, 2.0 * s / h, 3.0 * s * s / h],
                         [0.0, 0.0, 2.0 / (h * h), 6.0 * s / (h * h)]])

    def state_at(self, t: float):
        i, s = self._locate(float(t))
        pva = self._basis(s) @ self._pos[i]
        return pva[0], pva[1], pva[2]

    def _many(self, table: np.ndarray, t, rows: int):
        t = np.atleast_1d(np.asarray(t, float))
        u = (t - self.t0) / self.h
        i = np.clip(np.floor(u).astype(int), 0, self.n - 2)
        s = u - i
        h, one, zero = self.h, np.ones_like(s), np.zeros_like(s)
        basis = np.stack([np.stack([one, s, s * s, s ** 3], -1),
                          np.stack([zero, one / h, 2 * s / h, 3 * s * s / h], -1),
                          np.stack([zero, zero, 2 * one / h ** 2, 6 * s / h ** 2], -1)][:rows], 1)
        return np.einsum("nrk,nkj->nrj", basis, table[i])

    def kinematics(self, t):
        pva = self._many(self._pos, t, 3)
        return pva[:, 0], pva[:, 1], pva[:, 2]

    def attitude(self, t) -> np.ndarray:
        return self._many(self._att, t, 1)[:, 0]

    def attitude_rates(self, t) -> np.ndarray:
        return self._many(self._att, t, 2)[:, 1]

    def pad_at(self, t: float, offset: float):
        pv = self.pads_at(np.array([float(t)]), offset)[0]
        return pv[:3], pv[3:]

    def pads_at(self, ts: np.ndarray, offset: float) -> np.ndarray:
        """The pad's [position; velocity] at many times, shape (len(ts), 6): the judge's per-period call."""
        out = np.empty((len(ts), 6))
        _pads(self.t0, self.h, self.n, self._pos, self._att, np.asarray(ts, dtype=float), float(offset), out)
        return out


@jit.kernel
def _pads(t0, h, n, pos, att, ts, offset, out):
    """TabulatedPath's pad, row by row: the Hermite basis of the step (position and its derivative)
    applied to the position and attitude tables, then the body's up axis and its rate."""
    for r in range(ts.shape[0]):
        u = (ts[r] - t0) / h
        i = min(max(int(math.floor(u)), 0), n - 2)
        s = u - i
        b0, b1, b2, b3 = 1.0, s, s * s, s * s * s                       # position row of the basis
        d1, d2, d3 = 1.0 / h, 2.0 * s / h, 3.0 * s * s / h              # its derivative (d0 = 0)
        p = np.empty(3)
        v = np.empty(3)
        e = np.empty(3)
        de = np.empty(3)
        for j in range(3):
            p[j] = b0 * pos[i, 0, j] + b1 * pos[i, 1, j] + b2 * pos[i, 2, j] + b3 * pos[i, 3, j]
            v[j] = 0.0 * pos[i, 0, j] + d1 * pos[i, 1, j] + d2 * pos[i, 2, j] + d3 * pos[i, 3, j]
            e[j] = b0 * att[i, 0, j] + b1 * att[i, 1, j] + b2 * att[i, 2, j] + b3 * att[i, 3, j]
            de[j] = 0.0 * att[i, 0, j] + d1 * att[i, 1, j] + d2 * att[i, 2, j] + d3 * att[i, 3, j]
        phi, theta, psi = e[0], e[1], e[2]
        dphi, dtheta, dpsi = de[0], de[1], de[2]
        cf, sf, ct, st, cp, sp = (math.cos(phi), math.sin(phi), math.cos(theta), math.sin(theta),
                                  math.cos(psi), math.sin(psi))
        # The body's up axis in the mission frame (minus the body z axis, NED, with z flipped)...
        up0, up1, up2 = -(cf * st * cp + sf * sp), -(cf * st * sp - sf * cp), cf * ct
        # ...and its rate of change through the Euler angles: ω × up.
        du0 = (sf * st * cp - cf * sp) * dphi - cf * ct * cp * dtheta + (cf * st * sp - sf * cp) * dpsi
        du1 = (sf * st * sp + cf * cp) * dphi - cf * ct * sp * dtheta - (cf * st * cp + sf * sp) * dpsi
        du2 = -sf * ct * dphi - cf * st * dtheta
        out[r, 0], out[r, 1], out[r, 2] = p[0] + offset * up0, p[1] + offset * up1, p[2] + offset * up2
        out[r, 3], out[r, 4], out[r, 5] = v[0] + offset * du0, v[1] + offset * du1, v[2] + offset * du2


class Flight:
    """A flown path and what the autopilot saw and did (airspeed and its command, bank command, throttle,
    sideslip; the wind at the aircraft when recorded), per FDM step, for docs and tests."""

    def __init__(self, path: TabulatedPath, airspeed: np.ndarray, bank_command: np.ndarray, wind: np.ndarray,
                 trim: ap.Trim, loiter: ap.Loiter, airspeed_command: np.ndarray, schedule: ap.Schedule | None,
                 throttle: np.ndarray, sideslip: np.ndarray):
        self.path, self.airspeed, self.bank_command, self.wind = path, airspeed, bank_command, wind
        self.trim, self.loiter = trim, loiter
        self.airspeed_command, self.schedule = airspeed_command, schedule
        self.throttle, self.sideslip = throttle, sideslip


def fly(scn: Scenario, seed: int, duration: float | None = None, record_wind: bool = False,
        schedule_gains: ap.ScheduleGains | None = None) -> Flight:
    """Fly the scenario's JSBSim loiter from t = 0 to ``duration`` (default sim.duration + TAIL)."""
    a, spec = scn.aircraft, scn.aircraft.jsbsim
    wind = np.zeros(3) if scn.wind is None else np.asarray(scn.wind.mean, float)
    turb_seed = int(rng.stream(seed, "aircraft.turbulence").integers(2 ** 31))
    frame = Airframe(spec, scn.origin, wind, turb_seed)
    wn, we = wind[0], wind[1]
    v_air0 = a.speed
    if spec.hold == "schedule":
        # On schedule from the first step: at (x0, y0) on course ψ0 at ground speed V_g = speed, so the
        # air velocity is V_g t̂ − w.
        v_air0 = math.hypot(a.speed * math.cos(a.psi0) - wn, a.speed * math.sin(a.psi0) - we)
    loiter = ap.Loiter.from_circle(a.x0, a.y0, a.z0, a.psi0, a.radius, v_air0, math.radians(spec.max_bank))
    # The steady bank at the start: the circle's course rate at the start's ground speed and crab.
    perp = -wn * math.sin(a.psi0) + we * math.cos(a.psi0)
    crab = math.asin(perp / v_air0)
    vg = v_air0 * math.cos(crab) + wn * math.cos(a.psi0) + we * math.sin(a.psi0)
    trim = frame.start([a.x0, a.y0, a.z0], a.psi0, v_air0, steady_bank(v_air0, vg, a.radius, crab))
    schedule = None
    if spec.hold == "schedule":
        alt, terrain = scn.origin.alt + a.z0, scn.origin.alt
        vs = airframe.stall_speed(spec.aircraft, alt, terrain)
        vmax = airframe.max_level_speed(spec.aircraft, alt, terrain)
        schedule = ap.Schedule(theta0=math.atan2(a.y0 - loiter.cy, a.x0 - loiter.cx), ground_speed=a.speed,
                               stall_speed=vs, max_airspeed=vmax,
                               trims=airframe.level_trims(spec.aircraft, alt, terrain, 1.1 * vs, vmax))
    pilot = ap.Autopilot(loiter, trim, schedule=schedule, schedule_gains=schedule_gains or ap.ScheduleGains())
    duration = scn.sim.duration + TAIL if duration is None else duration
    steps = int(math.ceil(duration / frame.dt)) + 1
    rows = np.empty((steps, 12))
    bank = np.empty(steps)
    airspeed = np.empty(steps)
    airspeed_command = np.empty(steps)
    throttle = np.empty(steps)
    sideslip = np.empty(steps)
    winds = np.empty((steps, 3)) if record_wind else np.zeros((0, 3))
    dt = frame.dt
    for k in range(steps):
        state, rows[k] = frame.read()
        airspeed[k] = state.airspeed
        c = pilot(state, dt, k * dt)
        bank[k] = c.bank_command
        airspeed_command[k] = pilot.airspeed_command
        throttle[k], sideslip[k] = c.throttle, state.beta
        if record_wind:
            winds[k] = frame.total_wind()
        if k + 1 < steps:
            frame.command(c)
            frame.step()
    path = TabulatedPath(0.0, dt, rows[:, 0:3], rows[:, 3:6], rows[:, 6:9], rows[:, 9:12])
    return Flight(path, airspeed, bank, winds, trim, loiter, airspeed_command, schedule, throttle, sideslip)


def tracking_errors(scn: Scenario, f: Flight, t: np.ndarray):
    """Flight ``f``'s error from its hold's ideal path of the same keys started at t = 0 — the circle model
    for a schedule, the orbit model (constant airspeed in the mean wind) for the airspeed hold — at
    times ``t``: along the track λR wrap(θ_ideal − θ) (θ the bearing from the centre, > 0 behind), across
    it (radius, > 0 outside) and in altitude, m."""
    a, lo = scn.aircraft, f.loiter
    w = np.zeros(2) if scn.wind is None else np.asarray(scn.wind.mean[:2], float)
    if f.schedule is not None:
        ideal = circle.measure((a.x0, a.y0, a.z0, a.psi0, a.speed, a.radius), t)
    else:
        ideal = orbit.evaluate((a.x0, a.y0, a.z0, a.psi0, a.speed, a.radius, w[0], w[1]), t, jacobian=False)[0]
    p = f.path.kinematics(t)[0]
    theta = np.arctan2(p[:, 1] - lo.cy, p[:, 0] - lo.cx)
    theta_ideal = np.arctan2(ideal[:, 1] - lo.cy, ideal[:, 0] - lo.cx)
    along = lo.direction * lo.radius * circle.wrap_angle(theta_ideal - theta)
    cross = np.hypot(p[:, 0] - lo.cx, p[:, 1] - lo.cy) - lo.radius
    return along, cross, p[:, 2] - lo.altitude


_cache: OrderedDict = OrderedDict()


def _key(scn: Scenario, seed: int) -> tuple:
    a = scn.aircraft
    wind = () if scn.wind is None else tuple(np.asarray(scn.wind.mean, float).tolist())
    turbulent = a.jsbsim.turbulence != "none"
    return (a.x0, a.y0, a.z0, a.psi0, a.speed, a.radius, tuple(sorted(a.jsbsim.as_dict().items())), wind,
            (scn.origin.lat, scn.origin.lon, scn.origin.alt), scn.sim.duration, seed if turbulent else None)


def from_scenario(scn: Scenario, seed: int) -> TabulatedPath:
    """The run's path, flown on first use and kept (the aircraft simulator, the history and the judge
    of one run all ask for it; calm-air runs of any seed share one)."""
    key = _key(scn, seed)
    path = _cache.get(key)
    if path is None:
        path = fly(scn, seed).path
        _cache[key] = path
        while len(_cache) > CACHE_SIZE:
            _cache.popitem(last=False)
    else:
        _cache.move_to_end(key)
    return path
