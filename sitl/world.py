"""The drone's world: true dynamics, GPS, battery, command acceptance, failsafe and the judge.

Pure and clocked from outside, one control period at a time, so the drone SITL process and the
in-process closed loop drive the very same object (the noise streams live here, not in the I/O):

    fix = world.gps_fix()            # None unless a fix is due at world.t
    frames = world.target_frames()   # the relative sensor's frames arriving at world.t
    world.command(u, t_received)     # an accepted setpoint (the process checks who sent it)
    verdict = world.advance()        # physics over one control period; a Verdict ends the run

The true drone is the scenario's ``drone.model``. ``point_mass``: the exact discrete step of
roost.pointmass with its white process noise. ``octocopter``: sitl.octocopter's rigid body with
rotors, geometric controller and wrench observer, stepped physics step by physics step (its 1 kHz
inner loop runs inside) holding the guidance's acceleration setpoint and heading 0; the judge
reads its [r; v] after every physics step, as for the point mass. For the octocopter the point
mass's process noise w (density ``accel_noise_density``) becomes a random force m·w, white, held
over each physics step (variance q²/h per axis); the ground effect acts over the true landing
surface while the drone is within the aircraft's footprint, its rotors ``gear_height`` above the
point that touches down (the judged [r; v]). An optional ``wind`` (sitl.wind) acts on both models
through their drag.
"""

from __future__ import annotations

import math

import numpy as np

from roost import rng
from roost.frames import mission_to_ned
from roost.target import quat_from_euler
from roost.pointmass import PointMass
from roost.scenario import Scenario, ScenarioError
from sitl import wind
from sitl.judge import TIMEOUT, Judge, Verdict, pad_track
from sitl.target_sensor import TargetSensor, pad_normal

COMMAND_HOLD = 0.5      # s of sim time a silent link keeps the last setpoint
BRAKE_GAIN = 1.0        # 1/s: failsafe deceleration towards hover, u = −k v (bounded by accel_limit)
FAILSAFE_CLIMB = 1.0    # m/s: the failsafe first climbs at this rate...
FAILSAFE_CLIMB_TIME = 3.0   # s: ...for this long, holding its horizontal velocity, before it brakes
BATTERY_LOW_LEVEL = 20  # % remaining at the low-battery event


class DroneWorld:
    def __init__(self, scn: Scenario, seed: int | None = None):
        self.scn = scn
        seed = scn.seed if seed is None else seed
        d = scn.drone
        self.model = PointMass(d.drag, d.accel_noise_density)
        init = rng.stream(seed, "drone.initial")
        r0 = d.position + np.sqrt(d.initial_cov.position) * init.standard_normal(3)
        v0 = d.velocity + np.sqrt(d.initial_cov.velocity) * init.standard_normal(3)
        self.x = np.concatenate([r0, v0])
        self.t = 0.0
        self.tick = 0
        self.control_dt = 1.0 / scn.sim.control_rate_hz
        self.substeps = scn.sim.physics_rate_hz // scn.sim.control_rate_hz
        self.physics_dt = self.control_dt / self.substeps
        self._period_steps = np.arange(self.substeps + 1)
        self._process = rng.stream(seed, "drone.process")
        self.wind = None if scn.wind is None else wind.WindField(scn.wind, rng.stream(seed, "wind"))
        self.vehicle = None
        if d.model == "octocopter":
            from sitl.octocopter.vehicle import from_scenario
            self.vehicle = from_scenario(scn)
            inner = self.vehicle.dt
            if abs(round(self.physics_dt / inner) * inner - self.physics_dt) > 1e-9:
                raise ScenarioError(f"{scn.source}: sim.physics_rate_hz: must divide drone.octocopter.rate_hz "
                                    f"({self.vehicle.params.rate_hz}) with model octocopter, "
                                    f"got {scn.sim.physics_rate_hz}")
            self.vehicle.reset(r0, v0)
        self._gps = rng.stream(seed, "drone.gps")
        self._gps_chol = np.linalg.cholesky(d.gps.noise_cov)
        self._gps_period = 1.0 / d.gps.rate_hz
        self._next_fix = 0
        self.judge = Judge.from_scenario(scn, seed)
        spec = d.target_sensor
        self.target_sensor = None if spec is None else TargetSensor(spec, seed, scn.sim.control_rate_hz)
        self.u_last = np.zeros(3)
        self.t_command: float | None = None
        self.failsafe = False
        self.verdict: Verdict | None = None
        self.battery_low_sent = False
        # What the vehicle's parameters set (sitl.vehicle.params); the defaults are the constants above.
        self.command_hold = COMMAND_HOLD
        self.brake_gain = BRAKE_GAIN
        self.failsafe_climb = FAILSAFE_CLIMB
        self.failsafe_climb_time = FAILSAFE_CLIMB_TIME
        self.accel_limit = d.accel_limit

    def time_at(self, k: int) -> float:
        """The sim time of control tick k, counted as the world counts its own (physics steps × their
        dt, from an integer: no rounding drift), so a clock put ahead carries the time it will have."""
        return (k * self.substeps) * self.physics_dt

    # --- sensors -----------------------------------------------------------------------------------

    def gps_fix(self) -> np.ndarray | None:
        """A noisy position fix if one is due at the current tick (GPS runs on its own schedule)."""
        due = self._next_fix * self._gps_period
        if self.t + 1e-9 < due:
            return None
        while self._next_fix * self._gps_period <= self.t + 1e-9:
            self._next_fix += 1
        noise = self._gps_chol @ self._gps.standard_normal(3)   # drawn even in a dropout: streams stay aligned
        if any(a <= self.t < b for a, b in self.scn.drone.gps.dropouts):
            return None
        return self.x[:3] + noise

    def target_frames(self) -> list:
        """The relative sensor's frames (sitl.target_sensor.Frame) that reach the guidance at this
        tick, after it measured, if a slot falls on it, from this tick's true state; [] without one."""
        sensor = self.target_sensor
        if sensor is None:
            return []
        k = self.tick // self.substeps
        if sensor.due(k):
            t = self.t
            pad, _ = self.judge.aircraft.pad_at(t, self.judge.pad_offset)
            roll, pitch, yaw = self.judge.aircraft.attitude(t)[0]
            q, omega = self.body_attitude()
            sensor.tick(k, t, mission_to_ned(pad - self.x[:3]), q, omega, pad_normal(roll, pitch, yaw))
        return sensor.arrivals(k)

    def body_attitude(self) -> tuple[np.ndarray, float]:
        """(q, |ω|): the body attitude (w, x, y, z), body FRD → NED, and the body rate, rad/s. The
        octocopter's own. The point mass has no attitude of its own: level, its yaw along its ground
        track (as its ATTITUDE telemetry says), |ω| that track's turn rate ψ̇ = (v_n a_e − v_e a_n) / |v_h|²
        under the last commanded acceleration less the drag, a = u − C_d v (0 below 0.1 m/s)."""
        if self.vehicle is not None:
            return self.vehicle.quaternion, float(np.linalg.norm(self.vehicle.body_rates))
        vn, ve = self.x[3], self.x[4]
        speed = math.hypot(vn, ve)
        if speed <= 0.1:
            return quat_from_euler(0.0, 0.0, 0.0), 0.0
        an, ae = (self.u_last[0] - self.model.drag * vn), (self.u_last[1] - self.model.drag * ve)
        return quat_from_euler(0.0, 0.0, math.atan2(ve, vn)), abs(vn * ae - ve * an) / (speed * speed)

    def battery(self) -> float:
        """Remaining charge, %: a linear drain that reaches the low level at t_battery_low."""
        tw = self.scn.mission.t_battery_low
        return max(0.0, 100.0 - (100.0 - BATTERY_LOW_LEVEL) * self.t / tw) if tw > 0 else BATTERY_LOW_LEVEL

    def battery_low_due(self) -> bool:
        """True once, at the first tick at or after t_battery_low."""
        if not self.battery_low_sent and self.t + 1e-9 >= self.scn.mission.t_battery_low:
            self.battery_low_sent = True
            return True
        return False

    # --- commands ----------------------------------------------------------------------------------

    def command(self, u: np.ndarray, t: float | None = None) -> None:
        u = np.asarray(u, float)
        if u.shape != (3,) or not np.isfinite(u).all():
            return
        self.u_last = u
        self.t_command = self.t if t is None else t
        self.failsafe = False

    def effective_command(self) -> np.ndarray:
        """The acceleration the vehicle flies: the last setpoint, or the failsafe (climb clear, then brake to hover)."""
        limit = self.accel_limit
        if self.t_command is None or self.t - self.t_command > self.command_hold:
            self.failsafe = self.t_command is not None
            u = -self.brake_gain * self.x[3:] + self.model.drag * self.x[3:]
            if self.failsafe and self.t - self.t_command - self.command_hold < self.failsafe_climb_time:
                # Climb clear first, keeping the horizontal velocity: braking right above the pad of a
                # 24 m/s aircraft would slam the drone into it sideways before a sink is stopped.
                u[:2] = self.model.drag * self.x[3:5]
                u[2] = -self.brake_gain * (self.x[5] - self.failsafe_climb) + self.model.drag * self.x[5]
        else:
            u = self.u_last
        n = math.sqrt(u.dot(u))            # np.linalg.norm's own arithmetic, without its dispatch
        return u if n <= limit else u * (limit / n)

    # --- physics -----------------------------------------------------------------------------------

    def advance(self) -> Verdict | None:
        """Fly one control period; returns the verdict if one falls in it (or at the timeout)."""
        if self.verdict is not None:
            return self.verdict
        u = self.effective_command()
        if self.vehicle is None:
            self._advance_point_mass(u)
        else:
            self._advance_vehicle(u)
        if self.verdict is None and self.t >= self.scn.sim.duration - 1e-9:
            self.verdict = Verdict(TIMEOUT, self.t, reason="no verdict by sim.duration")
        return self.verdict

    def _advance_point_mass(self, u: np.ndarray) -> None:
        """The point mass over one control period in one compiled propagation and one judge scan; the
        world stops at the step a verdict falls in. The process noise of the whole period is one draw
        (the same numbers, in the same order, as one draw per physics step)."""
        n, h = self.substeps, self.physics_dt
        noise = self._process.standard_normal((n, 6))
        if self.wind is not None:      # the gust is held over each physics step
            u = u + wind.drag_acceleration(self.model.drag, self.wind.steps(h, n))
        xs = self.model.propagate(self.x, u, h, noise, n)
        ts = (self.tick + self._period_steps) * h    # from the integer count, as self.t
        k, v = self.judge.scan(ts, xs)
        steps = n if v is None else k + 1
        self.tick += steps
        self.t = self.tick * self.physics_dt
        self.x = xs[steps]
        self.verdict = v

    def _advance_vehicle(self, u: np.ndarray) -> None:
        """The octocopter over one control period, physics step by physics step (its ground effect
        and the verdict need every step's state); what does not depend on the state is taken for the
        whole period at once, as for the point mass: the pad's track (one compiled call), the process
        noise (one draw: the same numbers, in the same order, as one per step) and the wind."""
        n, h = self.substeps, self.physics_dt
        ts = (self.tick + self._period_steps) * h    # from the integer count, as self.t
        pads = pad_track(self.judge.aircraft, ts, self.judge.pad_offset)
        accel = self.model.accel_noise_density / np.sqrt(h) * self._process.standard_normal((n, 3))
        if self.wind is not None:      # the gust is held over each physics step
            accel = accel + wind.drag_acceleration(self.model.drag, self.wind.steps(h, n))
        force = self.vehicle.params.mass * accel
        xs = np.empty((n + 1, 6))
        xs[0] = self.x
        for k in range(n):
            xs[k + 1] = self._physics_step(xs[k], pads[k], u, force[k])
            self.tick += 1
            _, v = self.judge.scan(ts[k:k + 2], xs[k:k + 2], pads[k:k + 2])
            if v is not None:
                self.verdict = v
                break
        self.t = self.tick * self.physics_dt   # from an integer count: no rounding drift
        self.x = xs[k + 1]

    def _physics_step(self, x: np.ndarray, pad: np.ndarray, u: np.ndarray, force: np.ndarray) -> np.ndarray:
        """The octocopter's true state one physics step after x, the command u and the external force
        (N, mission frame) held, over the true pad's [position; velocity] ``pad`` at the step's start."""
        v = self.vehicle
        rel = x[:3] - pad[:3]
        near = np.hypot(rel[0], rel[1]) <= self.judge.footprint_radius
        surface = x[2] - rel[2] - v.params.gear_height      # the pad, seen from the rotor plane
        v.step(u, 0.0, self.physics_dt, wind_force_mission=force, surface_height=surface if near else None)
        return v.state_mission()
