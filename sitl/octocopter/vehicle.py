"""The octocopter as the drone SITL steps it: a 1 kHz onboard loop behind a seed-frame API.

Each inner period: setpoint filter → controller (believing the nominal mass/inertia) → saturation-
aware allocation → first-order motors → rigid body (RK4 on SO(3), rotor speeds exact within the
step, ground effect per rotor over the landing surface) → wrench observer. Internally everything is
world NED / body FRD (see :mod:`sitl.octocopter`); this class is the one place that converts from and
to the seed frame (x north, y east, z up), via :func:`roost.frames.seed_to_ned`.

    v = Octocopter(params, drag=0.1)
    v.reset(position=[13, 12, 112], velocity=[0, 0, 0])
    v.step(accel_cmd_seed=np.array([1.0, 0, 0]), yaw_cmd=0.0, dt_outer=0.02, surface_height=104.0)
    v.position, v.velocity, v.attitude, v.estimated_wrench
"""

from __future__ import annotations

import math

import numpy as np

from roost.frames import ned_to_seed, seed_to_ned
from sitl.octocopter import aero, allocation, rigidbody, rotors
from sitl.octocopter.controllers import base
from sitl.octocopter.controllers.setpoint import SetpointFilter
from sitl.octocopter.so3 import quat_from_yaw, quat_to_rot, tmul
from sitl.octocopter.wrench import WrenchObserver

_ZERO = (0.0, 0.0, 0.0)


class Octocopter:
    """True vehicle ``params``; ``nominal_mass``/``nominal_inertia`` are what its software believes.

    ``feedforward``: subtract the observer's force estimate from the thrust vector in acceleration
    mode, so wind and mass error stop biasing the achieved acceleration. ``rng`` and
    ``sensor_noise`` = (velocity σ m/s, gyro σ rad/s) corrupt what the observer measures;
    ``gyro_noise`` (σ, rad/s, white per sample) corrupts the body rate the controller sees.
    """

    def __init__(self, params, drag: float = 0.0, rng: np.random.Generator | None = None, *,
                 nominal_mass: float | None = None, nominal_inertia=None, controller: str | None = None,
                 feedforward: bool = False, sensor_noise=(0.0, 0.0), gyro_noise: float = 0.0):
        self.params = params
        self.drag = float(drag)
        self.dt = 1.0 / params.rate_hz
        table = allocation.rotor_table(params.frame, params.arm_length)
        alloc = allocation.Allocator.build(table, params.thrust_coefficient, params.torque_coefficient,
                                           params.omega_min, params.omega_max)
        self._cols, self._lo, self._hi = alloc.columns(), alloc.lo, alloc.hi
        A = alloc.A
        self._ct = float(params.thrust_coefficient)
        self._arm_x = tuple(float(x) for x in A[1] / self._ct)  # τx per newton of rotor i
        self._arm_y = tuple(float(x) for x in A[2] / self._ct)
        self._yaw = tuple(float(x) for x in A[3])
        self._hubs = tuple(tuple(float(c) for c in h) for h in allocation.positions(table))
        self._decay = rotors.decay(self.dt, params.motor_time_constant)
        nm = params.mass if nominal_mass is None else float(nominal_mass)
        nJ = tuple(params.inertia if nominal_inertia is None else nominal_inertia)
        self.controller = base.make(params, mass=nm, inertia=nJ, drag=self.drag, law=controller)
        self.observer = WrenchObserver(nm, nJ, self.drag, params.estimator_order, params.estimator_c0, self.dt)
        self.filter = SetpointFilter(params.setpoint_filter, self.dt, params.yaw_bandwidth)
        self.feedforward = bool(feedforward)
        self._rng = rng
        self._noise = (float(sensor_noise[0]), float(sensor_noise[1]))
        self._gyro = float(gyro_noise)
        if (any(self._noise) or self._gyro) and rng is None:
            raise ValueError("sensor_noise and gyro_noise need an rng")
        self.reset([0.0, 0.0, 0.0], [0.0, 0.0, 0.0])

    # ---- seed-frame API (the drone SITL) ------------------------------------------------------------

    def reset(self, position, velocity, yaw: float = 0.0):
        """Trimmed hover at ``position``/``velocity`` (seed frame), level, heading ``yaw``."""
        self.t = 0.0
        self.s = rigidbody.initial_state(seed_to_ned(position), seed_to_ned(velocity), quat_from_yaw(yaw))
        w = math.sqrt(self.params.mass * rigidbody.GRAVITY / (8 * self._ct))
        self.omega = [min(max(w, self.params.omega_min), self.params.omega_max)] * 8
        self.filter.reset(_ZERO, yaw)
        self.last_command = (0.0, _ZERO)
        self._omega_wrench = None
        self._observe(reset=True)

    def step(self, accel_cmd_seed, yaw_cmd: float, dt_outer: float, wind_force_seed=None, surface_height=None):
        """Run the inner loop for ``dt_outer`` s (a multiple of 1/rate_hz) holding the guidance's acceleration setpoint (seed
        frame, m/s²) and yaw (rad). ``wind_force_seed`` (N, seed frame) acts on the body;
        ``surface_height`` (seed z of the landing surface under the drone, or None) gives ground effect."""
        a = tuple(float(x) for x in seed_to_ned(accel_cmd_seed))
        fext = _ZERO if wind_force_seed is None else tuple(float(x) for x in seed_to_ned(wind_force_seed))
        surf = None if surface_height is None else -float(surface_height)
        n = int(round(dt_outer / self.dt))
        if n < 1 or abs(n * self.dt - dt_outer) > 1e-9:
            raise ValueError(f"dt_outer must be a multiple of the {self.dt:g} s inner period, got {dt_outer}")
        for _ in range(n):
            self.step_accel_ned(a, float(yaw_cmd), fext, _ZERO, surf)

    @property
    def position(self) -> np.ndarray:
        return ned_to_seed(self.s[0:3])

    @property
    def velocity(self) -> np.ndarray:
        return ned_to_seed(self.s[3:6])

    @property
    def attitude(self) -> np.ndarray:
        """Body FRD → world NED rotation matrix (3×3)."""
        return np.array(quat_to_rot(self.s[6:10])).reshape(3, 3)

    @property
    def quaternion(self) -> np.ndarray:
        """(w, x, y, z), body FRD → world NED."""
        return np.array(self.s[6:10])

    @property
    def body_rates(self) -> np.ndarray:
        return np.array(self.s[10:13])

    @property
    def estimated_wrench(self) -> np.ndarray:
        """(f̂x, f̂y, f̂z, τ̂x, τ̂y, τ̂z): the observer's external force and torque, world NED (N, N·m)."""
        R = quat_to_rot(self.s[6:10])
        return np.array(self.observer.force + self.observer.world_torque(R))

    @property
    def estimated_force_seed(self) -> np.ndarray:
        return ned_to_seed(self.observer.force)

    # ---- NED inner loop (offline analyses call these directly) ---------------------------------------

    def step_accel_ned(self, a, yaw, fext=_ZERO, text=_ZERO, surface_down=None, derivatives=None):
        """One period holding the acceleration setpoint a (NED) and yaw. With ``derivatives`` =
        (ȧ, ä, ψ̇, ψ̈) of an analytic setpoint the filter is bypassed (offline comparisons)."""
        if derivatives is None:
            y, dy, ddy = self.filter.step(a, yaw)
        else:
            da, dda, dpsi, ddpsi = derivatives
            y, dy, ddy = (*a, yaw), (*da, dpsi), (*dda, ddpsi)
        R = quat_to_rot(self.s[6:10])
        fhat = self.observer.force if self.feedforward else _ZERO
        out = self.controller.accel(R, self._rates(), y, dy, ddy, y[3], dy[3], ddy[3], fhat)
        self._advance(R, out[0], out[1], fext, text, surface_down)
        return out

    def step_track_ned(self, ref, yaw, fext=_ZERO, text=_ZERO, surface_down=None):
        """One period tracking ref = (p_d, v_d, a_d, j_d, s_d) with yaw = (ψ, ψ̇, ψ̈), all NED."""
        s = self.s
        R = quat_to_rot(s[6:10])
        out = self.controller.track(s[0:3], s[3:6], R, self._rates(), ref, *yaw)
        self._advance(R, out[0], out[1], fext, text, surface_down)
        return out

    def step_attitude_ned(self, Rd, Wd, dWd, thrust, fext=_ZERO, text=_ZERO):
        """One period tracking an attitude reference at a fixed thrust (for the attitude-law comparison)."""
        R = quat_to_rot(self.s[6:10])
        out = self.controller.attitude(R, self._rates(), Rd, Wd, dWd, thrust)
        self._advance(R, out[0], out[1], fext, text, None)
        return out

    def _rates(self):
        """The body rate as the controller's gyro reports it."""
        W = self.s[10:13]
        if not self._gyro:
            return W
        e = self._rng.standard_normal(3)
        return [W[0] + self._gyro * e[0], W[1] + self._gyro * e[1], W[2] + self._gyro * e[2]]

    def _advance(self, R, f, tau, fext, text, surface_down):
        p = self.params
        self.last_command = (f, tau)
        wsq = allocation.allocate(self._cols, self._lo, self._hi, f, tau[0], tau[1], tau[2])
        wc = rotors.command(wsq, p.omega_min, p.omega_max)
        w0 = self.omega
        ge = aero.ground_factors(self.s[0:3], R, self._hubs, surface_down, p.rotor_radius, p.ground_clip)
        tb = tmul(R, text) if text is not _ZERO else _ZERO
        ct, ax, ay, az = self._ct, self._arm_x, self._arm_y, self._yaw
        # Rotor speeds and the wrench they make at the RK4 stage times (θ = 0, ½, 1 of the step).
        stages, wrenches = [], []
        for e in self._decay:
            w = [c + (a - c) * e for a, c in zip(w0, wc)]
            ft = tx = ty = tz = 0.0
            for i in range(8):
                sq = w[i] * w[i]
                T = ct * sq * ge[i]
                ft += T
                tx += ax[i] * T
                ty += ay[i] * T
                tz += az[i] * sq
            stages.append(w)
            wrenches.append((ft, (tx + tb[0], ty + tb[1], tz + tb[2])))
        self.s = rigidbody.rk4_step(self.s, self.dt, wrenches.__getitem__, fext, p.mass, p.inertia, self.drag)
        self.omega = stages[2]
        # Without ground effect or external torque the last stage's wrench is what the observer measures.
        self._omega_wrench = wrenches[2] if ge is aero.NO_EFFECT and tb is _ZERO else None
        self.t += self.dt
        self._observe()

    def _observe(self, reset=False):
        """Feed the observer what the onboard software measures: v, Ω, R and the rotor speeds
        (ESC telemetry) mapped through the nominal thrust model (it cannot see ground effect)."""
        s = self.s
        v, W = s[3:6], s[10:13]
        if self._rng is not None and any(self._noise):
            nv, nw = self._noise
            e = self._rng.standard_normal(6)
            v = [v[i] + nv * e[i] for i in range(3)]
            W = [W[i] + nw * e[3 + i] for i in range(3)]
        R = quat_to_rot(s[6:10])
        known = self._omega_wrench
        if known is not None and not reset:
            f, tau = known
        else:
            ct, ax, ay, az = self._ct, self._arm_x, self._arm_y, self._yaw
            sq = [x * x for x in self.omega]
            T = [ct * x for x in sq]
            f = sum(T)
            tau = (sum(ax[i] * T[i] for i in range(8)), sum(ay[i] * T[i] for i in range(8)),
                   sum(az[i] * sq[i] for i in range(8)))
        if reset:
            self.observer.reset(v, W, R, f, tau)
        else:
            self.observer.update(v, W, R, f, tau)


def from_scenario(scn, feedforward: bool | None = None) -> Octocopter:
    """The scenario's octocopter (``drone.octocopter`` validated, ``drone.drag``), reset to its
    nominal start ``drone.position``/``drone.velocity`` (the SITL resets it to the drawn truth).
    ``feedforward`` None takes ``drone.octocopter.wrench_feedforward``."""
    from sitl.octocopter.params import parse

    p = parse(scn.drone.octocopter, scn.source)
    ff = p.wrench_feedforward if feedforward is None else feedforward
    v = Octocopter(p, drag=scn.drone.drag, feedforward=ff)
    v.reset(scn.drone.position, scn.drone.velocity)
    return v
