"""The octocopter as the drone SITL steps it: a 1 kHz onboard loop behind a mission-frame API.

Each inner period: setpoint filter → controller (believing the nominal mass/inertia) → saturation-
aware allocation → first-order motors → rigid body (RK4 on SO(3), rotor speeds exact within the
step, ground effect per rotor over the landing surface) → wrench observer, run by the compiled loop
of :mod:`sitl.octocopter.loop` on state arrays this class owns (``s``, ``omega``, the filter's and
the observer's). Internally everything is
world NED / body FRD (see :mod:`sitl.octocopter`); this class is the one place that converts from and
to the mission frame (x north, y east, z up): via :func:`roost.frames.mission_to_ned`, and in
:meth:`Octocopter.step`, which the SITL calls at every physics step, by the same z flip on floats.

    v = Octocopter(params, drag=0.1)
    v.reset(position=[13, 12, 112], velocity=[0, 0, 0])
    v.step(accel_cmd_mission=np.array([1.0, 0, 0]), yaw_cmd=0.0, dt_outer=0.02, surface_height=104.0)
    v.position, v.velocity, v.attitude, v.estimated_wrench
"""

from __future__ import annotations

import math

import numpy as np

from roost.frames import ned_to_mission, mission_to_ned
from sitl.octocopter import allocation, loop, rigidbody, rotors
from sitl.octocopter.controllers import base
from sitl.octocopter.controllers.setpoint import SetpointFilter
from sitl.octocopter.so3 import quat_from_yaw, quat_to_rot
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
        self._ct = float(params.thrust_coefficient)
        A = alloc.A
        # τx, τy per newton of rotor i, τz per ω².
        self._rot = np.ascontiguousarray(np.vstack([A[1] / self._ct, A[2] / self._ct, A[3]]))
        self._hubs = np.ascontiguousarray(allocation.positions(table), dtype=float)
        self._cols = alloc.columns()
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
        # Standard normals per inner period: gyro (3), then observer (6).
        self._draws = (3 if self._gyro else 0) + (6 if any(self._noise) else 0)
        self._veh = np.zeros(loop.N_VEH)
        self._veh[:loop.V_LO] = (self._ct, params.mass, *params.inertia, self.drag, self.dt, params.omega_min,
                                 params.omega_max, params.rotor_radius, params.ground_clip,
                                 *rotors.decay(self.dt, params.motor_time_constant))
        self._veh[loop.V_LO:] = (alloc.lo, alloc.hi, self._gyro, *self._noise, float(self.feedforward))
        c = self.controller
        self._ctl = np.array([c.mass, c.drag, *c.gains.kp, *c.gains.kv])
        self._law, self._lawg = _law_arrays(c.law)
        self._u = np.zeros(18)
        self._fext = np.zeros(3)
        self._text = np.zeros(3)
        self._out = np.zeros(16)
        self.reset([0.0, 0.0, 0.0], [0.0, 0.0, 0.0])
        # Compile or load the loop now, so that its first-call cost never lands in a lockstep tick.
        self._run(0, 0, _ZERO, _ZERO, None)

    # ---- mission-frame API (the drone SITL) ------------------------------------------------------------

    def reset(self, position, velocity, yaw: float = 0.0):
        """Trimmed hover at ``position``/``velocity`` (mission frame), level, heading ``yaw``."""
        self.t = 0.0
        self.s = np.array(rigidbody.initial_state(mission_to_ned(position), mission_to_ned(velocity), quat_from_yaw(yaw)))
        w = math.sqrt(self.params.mass * rigidbody.GRAVITY / (8 * self._ct))
        self.omega = np.full(8, min(max(w, self.params.omega_min), self.params.omega_max))
        self.filter.reset(_ZERO, yaw)
        self.last_command = (0.0, _ZERO)
        e = self._rng.standard_normal(6) if self._draws >= 6 else np.zeros(0)
        o = self.observer
        loop.start_observer(self._veh, self._rot, self.s, self.omega, o.model, o.K, o.gamma, o.q, o.known, e)

    def step(self, accel_cmd_mission, yaw_cmd: float, dt_outer: float, wind_force_mission=None, surface_height=None):
        """Run the inner loop for ``dt_outer`` s (a multiple of 1/rate_hz) holding the guidance's acceleration setpoint (seed
        frame, m/s²) and yaw (rad). ``wind_force_mission`` (N, mission frame) acts on the body;
        ``surface_height`` (mission-frame z of the landing surface under the drone, or None) gives ground effect."""
        ax, ay, az = accel_cmd_mission        # mission (x, y, z) to NED (n, e, d): z flips sign
        a = (float(ax), float(ay), -float(az))
        if wind_force_mission is None:
            fext = _ZERO
        else:
            fx, fy, fz = wind_force_mission
            fext = (float(fx), float(fy), -float(fz))
        surf = None if surface_height is None else -float(surface_height)
        n = int(round(dt_outer / self.dt))
        if n < 1 or abs(n * self.dt - dt_outer) > 1e-9:
            raise ValueError(f"dt_outer must be a multiple of the {self.dt:g} s inner period, got {dt_outer}")
        self._u[:4] = (*a, float(yaw_cmd))
        self._run(n, 0, fext, _ZERO, surf)

    def state_mission(self) -> np.ndarray:
        """[position; velocity] in the mission frame."""
        x = self.s[:6].copy()
        x[2], x[5] = -x[2], -x[5]
        return x

    @property
    def position(self) -> np.ndarray:
        return ned_to_mission(self.s[0:3])

    @property
    def velocity(self) -> np.ndarray:
        return ned_to_mission(self.s[3:6])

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
    def estimated_force_mission(self) -> np.ndarray:
        return ned_to_mission(self.observer.force)

    # ---- NED inner loop (offline analyses call these directly) ---------------------------------------

    def step_accel_ned(self, a, yaw, fext=_ZERO, text=_ZERO, surface_down=None, derivatives=None):
        """One period holding the acceleration setpoint a (NED) and yaw. With ``derivatives`` =
        (ȧ, ä, ψ̇, ψ̈) of an analytic setpoint the filter is bypassed (offline comparisons)."""
        u = self._u
        u[:4] = (a[0], a[1], a[2], yaw)
        if derivatives is None:
            return self._run(1, 0, fext, text, surface_down)
        da, dda, dpsi, ddpsi = derivatives
        u[4:12] = (*da, *dda, dpsi, ddpsi)
        return self._run(1, 1, fext, text, surface_down)

    def step_track_ned(self, ref, yaw, fext=_ZERO, text=_ZERO, surface_down=None):
        """One period tracking ref = (p_d, v_d, a_d, j_d, s_d) with yaw = (ψ, ψ̇, ψ̈), all NED."""
        u = self._u
        for i in range(5):
            u[3 * i:3 * i + 3] = ref[i]
        u[15:18] = yaw
        return self._run(1, 2, fext, text, surface_down)

    def step_attitude_ned(self, Rd, Wd, dWd, thrust, fext=_ZERO, text=_ZERO):
        """One period tracking an attitude reference at a fixed thrust (for the attitude-law comparison)."""
        u = self._u
        u[:9], u[9:12], u[12:15], u[15] = tuple(Rd), Wd, dWd, thrust
        return self._run(1, 3, fext, text, None)

    def _run(self, n, mode, fext, text, surface_down):
        """``n`` inner periods of the compiled loop in ``mode``; returns the last (f, τ, R_d, Ω_d)."""
        self._fext[:] = fext
        self._text[:] = text
        noise = self._rng.standard_normal((n, self._draws)) if self._draws else np.empty((n, 0))
        surf = math.nan if surface_down is None else float(surface_down)
        o, f, out = self.observer, self.filter, self._out
        loop.run(n, mode, self._u, self._fext, self._text, surf, noise, self._veh, self._rot, self._hubs,
                 self._cols, self._ctl, self._law, self._lawg, f.coef, f.y, f.dy, self.s, self.omega,
                 o.model, o.K, o.gamma, o.q, o.known, out)
        for _ in range(n):
            self.t += self.dt
        o = out.tolist()
        tau = (o[1], o[2], o[3])
        self.last_command = (o[0], tau)
        return o[0], tau, tuple(o[4:13]), (o[13], o[14], o[15])


def _law_arrays(law):
    """The attitude law as the compiled loop takes it: its code and a 4 × 3 gain array."""
    if law.name == "geometric":
        return loop.GEOMETRIC, np.array([law.J, law.kR, law.kW, (0.0, 0.0, 0.0)])
    if law.name == "hierarchical":
        return loop.HIERARCHICAL, np.array([law.J, law.kp, law.kd, (0.0, 0.0, 0.0)])
    return loop.PASSIVITY, np.array([law.J, law.nu, law.Do, law.Ko])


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
