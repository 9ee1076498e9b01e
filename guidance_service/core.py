"""The guidance service's brain, without I/O: history, comms-loss detection, estimate, filter, landing.

The service process (service.py) and the in-process closed loop (harness/closedloop.py) feed it the
same decoded messages in the same order at each control tick:

    core.on_aircraft_heartbeat(t) / core.on_aircraft_sample(t, t_sample, y)   # from sysid 2
    core.on_battery_low(t)                                                    # drone's event
    core.on_gps(t_fix, r)                                                     # GPS_RAW_INT
    u = core.tick(t)                                                          # the setpoint

It knows only what the drone may know: the aircraft's broadcast noise, its own model and sensors,
the pad's geometry. It is never told the aircraft's circle or t_comms_loss: comms loss is detected
by silence (``comms_timeout`` of sim time without any message from the aircraft).

Flying on a prediction (GPS dropout, or a restart from the journal): the filter predicts through
missing fixes and its position σ (√trace P_rr) grows. The rule: the landing does not start while σ
exceeds ``sigma_max`` (half the pad radius); during the descent, once σ exceeds ``sigma_max`` the
drone stops sinking and climbs (at twice the descent rate) to the approach height + ``wait_margin``
× σ above the predicted pad — clear of the pad whatever the error — while it keeps tracking the pad
horizontally on the predicted state, and sinks again once σ is back below ``resume_fraction`` ×
``sigma_max``. The rendezvous itself goes on, its reference raised by whatever wait_margin × σ
exceeds the approach height (0 while navigation is good). In the descent, being off the predicted pad
(horizontal distance, or speed error × ``OFF_PAD_TIME``) by more than ``sigma_max`` holds it the same
way: after a restart or a failsafe the drone may be far behind the pad.
"""

from __future__ import annotations

import functools
import math
from dataclasses import dataclass

import numpy as np

from guidance_service import consistency, error_analysis, estimation, fit_result, guidance, kalman, landing
from guidance_service import loiter_fit, precision, schedule_lag, target_filter, unmodelled, view_hold
from guidance_service.kalman import KalmanFilter
from roost.pointmass import DisturbedPointMass, PointMass
from roost.scenario import Disturbance, Scenario, TargetSensor

COMMS_TIMEOUT = 3.0   # s: three missed 1 Hz heartbeats, as ground stations judge a link lost
# The octocopter realises the setpoint through its attitude loop and motors (≈ 0.14 s of lag, and an
# altitude dip while the thrust swings): the point-mass brain ends its rendezvous lower and with more
# velocity error than it believes. It knows its own airframe, so it starts the descent higher and
# sinks slower. Measured in-process on octocopter1, seeds 1-8: 8/8 landed, touchdown speed 0.28 m/s
# mean (0.45 max) against 12/20 "too fast"-limited landings with the point-mass values.
DESCENT = {"point_mass": (1.5, 0.5), "octocopter": (3.0, 0.3)}   # (approach height m, × max touchdown speed)
SIGMA_PAD_FRACTION = 0.5   # sigma_max = this × pad_radius: beyond it the drone does not go down
OFF_PAD_TIME = 1.0         # s: a horizontal speed error counts as the offset it makes in this time
PRECISION_SINK_GAIN = 0.15  # 1/s: the tracked descent's sink above the approach height (landing.LandingConfig)
# Tracking the pad it sees, the drone flies a stiffer loop than the history's law (LQR position weight
# 1, ω_n = 1 rad/s): Q = diag(4 I, I), R = I (ω_n = 1.4 rad/s) in the final metre, and for the point
# mass Q = diag(16 I, I) (ω_n = 2 rad/s) above it. In turbulence the pad wanders about a metre over a
# few seconds; the ω_n = 1.4 loop trailed it by 0.4-0.5 m RMS per axis below 3 m (moderate
# turbulence), and at 1.5 m the camera sees only 0.9 m around its axis, so the pad slid out of view
# and the drone climbed to find it again. In the final metre, where the contact speed is made, the
# stiffer loop's response to the filter's velocity noise made contacts too fast (light turbulence,
# seeds 6, 13, 14, 17, 19 of 20 at 1.04-1.28 m/s), and on the octocopter, whose attitude loop lags
# the setpoint, everywhere (octocopter_windy_camera seeds 1, 3, 5, 7, 10 of 10 too fast at
# 1.03-2.99 m/s; with Q = diag(4 I, I) all five landed at 0.06-0.16 m/s).
TRACKING_POSITION_WEIGHT = {"point_mass": (4.0, 16.0), "octocopter": (4.0, 4.0)}   # (final metre, above)
# That was with the camera blind over the final metre's last 0.75 m. A sensor that sees down to
# SEEN_FINAL_METRE × the final metre or lower (a nested fiducial, min_range 0.15 m: blind below
# 0.225 m) lets the point mass keep the stiff loop to the pad: with the soft one it followed a pad
# accelerating away at about 1 m/s² a second late, and that made its contacts too fast. Seeds 1-30,
# the JSBSim camera scenarios at min_range 0.15 m: light turbulence 27/30 with the stiff loop against
# 23/30 at 0.5 m with the soft one (3 too fast against 7; the stiff loop at 0.5 m: 26/30, its touchdown
# speed RMS 0.88 against 0.73 m/s), moderate 15/30 against 12/30
# (docs/precision_landing.md, "The contact speed in turbulence").
SEEN_FINAL_METRE = 0.5


def _sees_low(model: str, sensor: TargetSensor | None, gate_height: float) -> bool:
    """The point mass with a sensor blind only below SEEN_FINAL_METRE × the final metre."""
    return model == "point_mass" and sensor is not None and \
        precision.BLIND_MARGIN * sensor.min_range <= SEEN_FINAL_METRE * gate_height


def tracking_weights(model: str, sensor: TargetSensor | None, gate_height: float) -> tuple[float, float]:
    """The tracking loop's LQR position weights (final metre, above) for the airframe and its sensor."""
    final, above = TRACKING_POSITION_WEIGHT[model]
    return (above, above) if _sees_low(model, sensor, gate_height) else (final, above)


def view_hold_applies(model: str, sensor: TargetSensor | None, gate_height: float) -> bool:
    """Whether the descent waits for the pad to be well inside the camera's view close in
    (guidance_service.view_hold): where it was flown, the point mass on the stiff loop to the pad with a
    camera seeing down to the nested fiducial's 0.15 m, whose view there (R = 0.13 m at the 0.225 m blind
    zone, 60°) is narrower than the loop's tracking error in turbulence. Not with a single tag (blind
    below 0.75 m: the calm camera scenarios, the octocopter) nor with the omnidirectional beacon, whose
    flights are then those without the rule, bit for bit."""
    return sensor is not None and sensor.kind == "camera" and _sees_low(model, sensor, gate_height)


@dataclass(frozen=True)
class GuidanceConfig:
    noise_std: np.ndarray        # σ of the aircraft's broadcast (x, y, z, ψ[, v_x, v_y, v_z])
    drag: float
    accel_noise_density: float
    accel_limit: float
    gps_cov: np.ndarray
    r0: np.ndarray
    v0: np.ndarray
    pr0: np.ndarray              # diag P_r(0)
    pv0: np.ndarray              # diag P_v(0)
    landing: landing.LandingConfig
    comms_timeout: float = COMMS_TIMEOUT
    sigma_max: float = math.inf      # m, filter position σ above which the landing waits (see above)
    resume_fraction: float = 0.4
    wait_margin: float = 3.0
    estimator: str = "auto"          # the loiter model fitted to the history (guidance_service.loiter_fit)
    wind_compensation: str = "aircraft"   # "aircraft": the wind of the aircraft's fit is the drone's too
    disturbance: Disturbance | None = None   # the filter's Gauss–Markov disturbance state (None or all 0: none)
    gps_rate_hz: float = 10.0        # the drone's own GPS and control rates: its position error at contact
    control_rate_hz: float = 50.0
    target_sensor: TargetSensor | None = None   # the relative sensor's declared model (precision landing)
    pad_radius: float = 3.0                   # m: the relative σ the descent needs is a fraction of it
    tracking_weights: tuple = TRACKING_POSITION_WEIGHT["point_mass"]   # the tracking loop's (final metre, above)
    view_hold: bool = False                   # the descent close in waits for the pad well inside the view

    @classmethod
    def from_scenario(cls, scn: Scenario) -> "GuidanceConfig":
        """Only the drone's side of the scenario: never ``aircraft.*`` but the pad's geometry."""
        d = scn.drone
        approach, sink = DESCENT[d.model]
        sensor = d.target_sensor
        # with a relative sensor: the descent starts wherever the pad is tracked (guidance_service.precision)
        precise = {} if sensor is None else {"descent_start_cap": math.inf, "sink_gain": PRECISION_SINK_GAIN,
                                             "climb_rate": precision.CLIMB_RATE}
        return cls(
            noise_std=scn.history.noise_std.vector, drag=d.drag, accel_noise_density=d.accel_noise_density,
            accel_limit=d.accel_limit, gps_cov=d.gps.noise_cov, r0=d.position, v0=d.velocity,
            pr0=d.initial_cov.position, pv0=d.initial_cov.velocity,
            landing=landing.LandingConfig(pad_offset=scn.aircraft.pad_offset, drag=d.drag,
                                          accel_limit=d.accel_limit,
                                          approach_height=approach,
                                          descent_rate=sink * scn.mission.max_touchdown_speed,
                                          max_touchdown_speed=scn.mission.max_touchdown_speed, **precise),
            sigma_max=SIGMA_PAD_FRACTION * scn.aircraft.pad_radius,
            estimator=scn.guidance.estimator, wind_compensation=scn.guidance.wind_compensation,
            disturbance=scn.guidance.disturbance, gps_rate_hz=d.gps.rate_hz, control_rate_hz=scn.sim.control_rate_hz,
            target_sensor=sensor, pad_radius=scn.aircraft.pad_radius,
            tracking_weights=tracking_weights(d.model, sensor, landing.LandingConfig.gate_height),
            view_hold=view_hold_applies(d.model, sensor, landing.LandingConfig.gate_height),
        )


def _contact_cov(model, F: np.ndarray, cfg: GuidanceConfig) -> np.ndarray:
    """error_analysis.contact_covariance of the filter's model, the law and the GPS; 0 where the loop
    has no steady state (no process noise: the filter's error and the tracking lag both die out)."""
    try:
        return error_analysis.contact_covariance(model, F, cfg.gps_cov, cfg.gps_rate_hz, cfg.control_rate_hz)
    except (kalman.NoSteadyState, np.linalg.LinAlgError, ValueError):
        return np.zeros((3, 3))


@dataclass
class Event:
    t: float
    name: str
    text: str


@functools.cache
def _warm_up() -> None:
    kalman.warm_up()
    landing.warm_up()


class GuidanceCore:
    def __init__(self, cfg: GuidanceConfig):
        _warm_up()   # the compiled kernels, once per process: before the first tick, not in it
        self.cfg = cfg
        self.model = PointMass(cfg.drag, cfg.accel_noise_density)   # the plan's and the LQR's: still air
        dist = cfg.disturbance
        self.kf = KalmanFilter.from_initial(
            DisturbedPointMass(cfg.drag, cfg.accel_noise_density, dist.tau, dist.accel_std)
            if dist is not None and dist.active else self.model, cfg.gps_cov, cfg.r0, cfg.v0, cfg.pr0, cfg.pv0)
        self.estimates_disturbance = self.kf.x.size > 6
        self.t_kf = 0.0
        self.u = np.zeros(3)                          # the command sent
        self.u_model = np.zeros(3)                    # what it does to the drone in still air: u + C_d w
        self.disturbance = np.zeros(3)                # C_d w, the wind's acceleration through the drag
        F = guidance.lqr_gain(self.model)
        self.lander = landing.Lander(cfg.landing, F, cfg.r0)
        self.contact_cov = _contact_cov(self.kf.model, F, cfg)   # the drone's own error at contact, 3×3
        # the history's law, then the tracking loop's in the final metre and above it
        self._gains = (F, *(guidance.lqr_gain(self.model, position_weight=w) for w in cfg.tracking_weights))
        self.samples: dict[int, np.ndarray] = {}     # key: sample time in ms (duplicates dropped)
        self.t_last_aircraft: float | None = None
        self.t_comms_lost: float | None = None
        self.fit: fit_result.LoiterFit | None = None
        self.selection: loiter_fit.Selection | None = None   # every candidate's fit, with "auto"
        self.history_check: consistency.HistoryCheck | None = None   # of the history behind ``fit``
        self.wander: unmodelled.Wander | None = None   # the motion the fit's misfit reveals (None: none)
        # With the relative sensor: where the acquisition and the first search look for the pad, the fit
        # without a scheduled aircraft's lagging samples (guidance_service.schedule_lag; else the fit)
        self.acquisition_fit: fit_result.LoiterFit | None = None
        self._history_times = np.zeros(0)             # the sample times behind ``fit``
        self._fit_count = 0
        self.t_battery_low: float | None = None
        self.predicted_sigma: float | None = None
        self.events: list[Event] = []
        self.rejected_samples = 0
        self.last_nis: float | None = None
        self.waiting = False                          # the σ rule above holds the descent
        self.resumed_from: float | None = None        # set by guidance_service.journal.restore
        self.relative_fixes: list = []                # the relative sensor's fixes received (roost.target)
        self.precision = None if cfg.target_sensor is None else precision.Precision(
            cfg.target_sensor, cfg.pad_radius, cfg.landing.pad_offset, cfg.landing.approach_height,
            cfg.accel_limit, cfg.drag)
        # a camera's view shrinks with the height: close in, the descent waits for the pad to be well inside it
        self.view_hold = view_hold.ViewHold(cfg.target_sensor.fov, view_hold.FLOOR_BLIND * precision.BLIND_MARGIN *
                                            cfg.target_sensor.min_range) if cfg.view_hold else None

    # --- inputs --------------------------------------------------------------------------------------

    def on_aircraft_heartbeat(self, t: float) -> None:
        self._heard(t)

    def on_aircraft_sample(self, t: float, t_sample: float, y) -> None:
        y = np.asarray(y, float)
        n = self.cfg.noise_std.size          # the channels the estimator uses: 4, or 7 with the velocity
        if y.ndim == 1 and y.size >= n:
            y = y[:n]
        if y.shape != (n,) or not np.all(np.isfinite(y)) or not math.isfinite(t_sample) or t_sample > t + 1.0:
            self.rejected_samples += 1
            return
        self._heard(t)
        key = int(round(t_sample * 1000.0))
        if key not in self.samples:
            self.samples[key] = y

    def on_battery_low(self, t: float) -> None:
        if self.t_battery_low is None:
            self.t_battery_low = t
            self._event(t, "battery_low", "battery low: landing")

    def on_gps(self, t: float, r) -> None:
        r = np.asarray(r, float)
        if r.shape != (3,) or not all(map(math.isfinite, r.tolist())) or t < self.t_kf - 1e-9:
            return   # stale or malformed fixes never move the filter backwards
        self._predict_to(t)
        self.last_nis = self.kf.update(r)

    def on_relative_fix(self, t: float, fix) -> None:
        """A relative fix of the pad (roost.target.RelativeFix), measured at ``fix.t``, arriving at ``t``:
        to the precision landing (guidance_service.precision), which fuses it at its own time."""
        self.relative_fixes.append(fix)
        if self.precision is not None:
            self.precision.on_fix(fix)
            self._precision_events()

    def on_landed(self, t: float) -> None:
        self.lander.finish()

    # --- the control tick ----------------------------------------------------------------------------

    def tick(self, t: float) -> np.ndarray:
        self._predict_to(t)
        if (self.t_comms_lost is None and self.t_last_aircraft is not None
                and t - self.t_last_aircraft > self.cfg.comms_timeout):
            self.t_comms_lost = t
            self._event(t, "comms_loss", f"aircraft silent for {self.cfg.comms_timeout:.0f} s: history closed "
                                         f"with {len(self.samples)} samples")
        if self.t_comms_lost is not None and len(self.samples) != self._fit_count:
            self._estimate(t)
        self._sigma_rule(t)
        if self.t_battery_low is not None and self.lander.phase == landing.HOLD and not self.waiting:
            if self.fit is None and len(self.samples) != self._fit_count:
                self._estimate(t)
            if self.fit is not None:
                if self.precision is None:
                    self._plan_history_landing(t)
                else:
                    self._plan_acquisition(t)
        elif self.fit is not None and self.lander.path is not None and self.lander.path is not self.fit \
                and not self._precision_flies():
            self.lander.path = self.fit   # a late sample refined the estimate: follow it
        if self.estimates_disturbance:   # the contact gate reads the filter's velocity covariance
            self.lander.velocity_cov = self.kf.P[3:6, 3:6]
        if self.precision is not None:
            self._precision_tick(t)
        x = self.kf.x.tolist()     # the law runs on floats (guidance_service.guidance)
        u = self.lander.setpoint(t, x[:6])
        d = self.disturbance.tolist()
        if self.estimates_disturbance:
            # The filter's d̂ is the rest of the air's push (gusts, the fitted wind's error): fed forward
            # with C_d w, so the lander and the LQR see still air. d is a state of the filter's own
            # model, so its input stays the still-air equivalent u + C_d w.
            u = guidance.saturate3(u[0] - d[0] - x[6], u[1] - d[1] - x[7], u[2] - d[2] - x[8], self.cfg.accel_limit)
        elif d[0] or d[1] or d[2]:
            # The lander plans in still air; the wind adds C_d w through the drag, so command u − C_d w
            # and let the filter see the still-air equivalent of what was really sent.
            u = guidance.saturate3(u[0] - d[0], u[1] - d[1], u[2] - d[2], self.cfg.accel_limit)
        else:
            d = None
        self.u = np.array(u)
        self.u_model = self.u if d is None else np.array([u[0] + d[0], u[1] + d[1], u[2] + d[2]])
        if self.precision is not None and self.precision.filter is not None:
            self._precision_input(t)
        return self.u

    # --- precision landing (guidance_service.precision) ----------------------------------------------

    def _plan_history_landing(self, t: float) -> None:
        plan = self.lander.start_landing(t, self.kf.x[:6], self.fit)
        td = self.lander.planned_touchdown
        self.predicted_sigma = self.miss_sigma(td)
        self._event(t, "landing", f"rendezvous planned: T={plan.horizon:.1f} s, touchdown at "
                                  f"t={td:.1f} s, predicted miss sigma {self.predicted_sigma:.2f} m")

    def _plan_acquisition(self, t: float) -> None:
        """The rendezvous to the stand-off point, from which the camera sees the prediction's 3σ."""
        p = self.precision
        dist = self.cfg.disturbance
        # β's random walk: the drone's gusts (2σ²/τ of its disturbance model, the worst axis), at least the floor's
        q_beta = precision.Q_BETA_FLOOR if dist is None or not dist.active else max(
            precision.Q_BETA_FLOOR, max(2.0 * s * s / tau for s, tau in zip(dist.accel_std, dist.tau)))
        height = p.start(t, self.fit, self.kf.x[:6], self.kf.P[:6, :6], self.cfg.accel_noise_density ** 2, q_beta,
                         centre=self.acquisition_fit)
        plan = self.lander.start_landing(t, self.kf.x[:6], self.acquisition_fit, height=height, sink=0.0)
        self.predicted_sigma = self.miss_sigma(plan.t_end)
        self._event(t, "landing", f"rendezvous to the stand-off point {height:.1f} m above the predicted pad "
                                  f"planned: T={plan.horizon:.1f} s, predicted sigma there "
                                  f"{self.predicted_sigma:.2f} m")

    def _precision_flies(self) -> bool:
        """The precision landing, not the history's prediction, sets the lander's path."""
        return self.precision is not None and self.precision.state not in ("off", "fallback")

    def _precision_tick(self, t: float) -> None:
        p, lander = self.precision, self.lander
        if p.filter is None:
            return
        x, _ = p.filter.at(t)
        p.push = self.disturbance
        p.step(t, -float(x[2]), self.fit)
        if p.state == "acquiring" and lander.phase == landing.DESCENT and t >= lander.plan.t_end + \
                p.acquire_wait:
            P = unmodelled.prediction_covariance(self._history_times, self.fit, self.cfg.noise_std, self.wander, t)
            p.start_search(t, self.acquisition_fit, P)
        elif p.state == "searching" and t - p.t_sweep > precision.SEARCH_TIMEOUT:
            chance = precision.landing_chance(self.miss_sigma(t), self.cfg.pad_radius)
            if chance < precision.FALLBACK_CHANCE:
                p.search_on(t, chance)
            else:
                p.fall_back(t)
                lander.phase = landing.HOLD
                self._plan_history_landing(t)
        if p.tracking:
            if lander.phase == landing.RENDEZVOUS:
                lander.descend_now(t, self.kf.x[:6].tolist())
            x, P = p.filter.at(t)
            r = self.kf.x[:6]
            pad = r[:3] + x[:3]
            vel = r[3:6] + x[3:6]
            acc = target_filter.turn_matrix(target_filter.turn_rate(self.fit, t)) @ vel + x[6:9] + x[9:12]
            p.tracked.set(t, pad, vel, acc)
            if p.state == "tracking" and t - p.t_last_fused <= precision.LOST_TIMEOUT:
                p.seen = (t, p.tracked.pos.copy())
            lander.path = p.tracked
            gain = self._gains[1] if -float(x[2]) <= self.cfg.landing.gate_height else self._gains[2]
            if lander.F is not gain:
                lander.set_gain(gain)
            # The contact gate's input. With the drone filter's disturbance state it is that filter's P_vv,
            # set in tick(), and the gate acts in the camera's blind zone too: turned off there (the blind
            # zone crossed at the descent rate), seeds 1-100 landed fewer in light turbulence and with the
            # radio beacon, no more in moderate turbulence (docs/precision_landing.md, "The contact gate in
            # the blind zone"). Without that state, the relative filter's P_cc, and no gate in the blind zone.
            blind = p.blind(-float(x[2]))
            if not self.estimates_disturbance:
                lander.velocity_cov = None if blind else P[3:6, 3:6]
            if blind:
                lander.commit(t)
            if self.view_hold is not None:
                lander.view_sink = self._view_sink(t, x, P, blind)
            if lander.phase == landing.DESCENT:   # the miss the guidance expects if it touched down now
                self.predicted_sigma = math.sqrt(x[0] ** 2 + x[1] ** 2 + P[0, 0] + P[1, 1])
        elif lander.F is not self._gains[0]:
            lander.set_gain(self._gains[0])
        if p.state == "searching":
            lander.path = p.search
        elif p.state == "acquiring":
            lander.path = self.acquisition_fit
        self._precision_events()

    def _view_sink(self, t: float, x, P, blind: bool) -> float | None:
        """The sink the camera's view asks (guidance_service.view_hold), while the pad is tracked and the
        drone descends above the blind zone, within one budget for the landing (repeated descents after
        losses had each their own in the first flights, and ended in more timeouts)."""
        hold = self.view_hold
        if blind or self.waiting or self.precision.state != "tracking" or self.lander.phase != landing.DESCENT:
            hold.pause()
            return None
        sigma = math.sqrt(max(float(np.linalg.eigvalsh(P[:2, :2])[-1]), 0.0))
        hold.step(t, math.hypot(x[0], x[1]), sigma, -float(x[2]))
        return hold.sink

    def _precision_events(self) -> None:
        for t_e, name, text in self.precision.events:
            self._event(t_e, name, text)
        self.precision.events.clear()

    def _precision_input(self, t: float) -> None:
        """The relative filter's known input from this tick's command: u = Ω v̂_d − â_d, â_d the drone's
        acceleration as far as it is known: the command, the fitted wind's push, the drag. Not the drone
        filter's d̂: the truth has the gust itself, not its estimate, and d̂ moves with every GPS fix,
        which would shake the relative prediction for nothing; the gust's push is the relative filter's
        β (its random walk matched to the disturbance's Gauss–Markov law)."""
        x = self.kf.x
        a = self.u_model - self.cfg.drag * x[3:6]
        omega = target_filter.turn_rate(self.fit, t)
        self.precision.inputs.set(t, target_filter.turn_matrix(omega) @ x[3:6] - a, omega)

    def _precision_rule(self, t: float) -> None:
        """The σ rule of the precision landing: down only while tracked, with the relative σ below
        precision.SIGMA_FRACTION × pad_radius and over the pad; lost, climb to reacquire."""
        p, cfg, lander = self.precision, self.cfg, self.lander
        limit = precision.SIGMA_FRACTION * cfg.pad_radius
        if not p.tracking:
            self.waiting = True
            height = p.standoff if p.state == "acquiring" else p.geometry.best_height
            lander.waiting, lander.wait_height, lander.clearance = True, height, 0.0
            return
        x, P = p.filter.at(t)
        sigma = math.sqrt(max(P[0, 0] + P[1, 1], 0.0))
        off = max(math.hypot(x[0], x[1]), math.hypot(x[3], x[4]) * OFF_PAD_TIME)
        # below the camera's minimum range the descent is committed: not seeing the pad is expected there
        # (while the relative σ stays within half the pad radius)
        blind = p.blind(-float(x[2])) and lander.phase == landing.DESCENT and not self.waiting and \
            sigma < 0.5 * cfg.pad_radius
        hold = not blind and (sigma > limit or off > cfg.sigma_max)
        resume = p.state == "tracking" and sigma < precision.RESUME_FRACTION * limit and \
            off < precision.RESUME_FRACTION * cfg.sigma_max
        if not self.waiting and hold:
            self.waiting = True
            self._event(t, "nav_wait", f"relative sigma {sigma:.2f} m, off the pad by {off:.2f} m, target "
                                       f"{p.state}: not going down")
        elif self.waiting and resume:
            self.waiting = False
            self._event(t, "nav_resume", f"relative sigma {sigma:.2f} m: descent resumes")
        lander.waiting = self.waiting
        reacquire = p.geometry.standoff_height(p.sigma_major(t), cfg.landing.approach_height)
        lander.wait_height = reacquire if p.state == "lost" else cfg.landing.approach_height + cfg.wait_margin * sigma
        lander.clearance = 0.0

    # --- internals -----------------------------------------------------------------------------------

    def _sigma_rule(self, t: float) -> None:
        if self._precision_flies() and self.precision.filter is not None:
            self._precision_rule(t)
            return
        sigma = self.kf.position_sigma
        # In the descent, being off the predicted pad counts like uncertainty (after a restart or a
        # failsafe the drone may be far behind it): going down is for over the pad, at its speed.
        off = 0.0
        if self.lander.phase == landing.DESCENT and self.lander.path is not None:
            pad, vel, _ = self.lander.path.state_at(t)
            x0, x1, _, v0, v1 = self.kf.x[:5].tolist()
            off = max(math.hypot(x0 - pad[0], x1 - pad[1]), math.hypot(v0 - vel[0], v1 - vel[1]) * OFF_PAD_TIME)
        worst = max(sigma, off)
        if not self.waiting and worst > self.cfg.sigma_max:
            self.waiting = True
            self._event(t, "nav_wait", f"position sigma {sigma:.2f} m, off the pad by {off:.2f} m "
                                       f"(limit {self.cfg.sigma_max:.2f} m): not going down")
        elif self.waiting and worst < self.cfg.resume_fraction * self.cfg.sigma_max:
            self.waiting = False
            self._event(t, "nav_resume", f"position sigma {sigma:.2f} m: landing resumes")
        self.lander.waiting = self.waiting
        self.lander.wait_height = self.cfg.landing.approach_height + self.cfg.wait_margin * sigma
        self.lander.clearance = max(0.0, self.cfg.wait_margin * sigma - self.cfg.landing.approach_height)

    def miss_sigma(self, t: float) -> float:
        """The RMS horizontal miss predicted for a touchdown at t: √trace of the horizontal blocks of
        the predicted pad's covariance (the fit's parameters and the unmodelled motion its misfit
        reveals, guidance_service.unmodelled) and of the drone's own error at contact (``contact_cov``)."""
        P = unmodelled.prediction_covariance(self._history_times, self.fit, self.cfg.noise_std, self.wander, t)
        return math.sqrt(max(float(P[0, 0] + P[1, 1] + self.contact_cov[0, 0] + self.contact_cov[1, 1]), 0.0))

    def refit(self, t: float) -> None:
        """Estimate the circle from the history as it stands (used when resuming from the journal)."""
        self._estimate(t)

    def _heard(self, t: float) -> None:
        self.t_last_aircraft = t if self.t_last_aircraft is None else max(self.t_last_aircraft, t)
        if self.t_comms_lost is not None and t > self.t_comms_lost:
            self._event(t, "comms_restored", "aircraft heard again after the history was closed")
            self.t_comms_lost = None

    def _predict_to(self, t: float) -> None:
        if t > self.t_kf:
            self.kf.predict(self.u_model, t - self.t_kf)
            self.t_kf = t

    def _estimate(self, t: float) -> None:
        self._fit_count = len(self.samples)
        keys = sorted(self.samples)
        ts = np.array(keys, float) / 1000.0
        Y = np.array([self.samples[k] for k in keys])
        try:
            self.fit, self.selection = loiter_fit.estimate(ts, Y, self.cfg.noise_std, self.cfg.estimator)
        except estimation.EstimationError as exc:
            self._event(t, "estimate_failed", str(exc))
            return
        if self.cfg.wind_compensation == "aircraft":
            # the same air mass: the aircraft's fitted wind (horizontal; the loiters hold altitude)
            wind = self.cfg.drag * np.r_[self.fit.wind, 0.0]
            if self.estimates_disturbance:
                # d̂ carried the whole push until now; what the fitted wind explains moves into the known
                # input, and d goes back to what its zero-mean Gauss–Markov model describes: the gusts.
                self.kf.x[6:] -= wind - self.disturbance
            self.disturbance = wind
        self.history_check = consistency.check(ts, Y, self.fit, self.cfg.noise_std)
        try:
            self.wander = unmodelled.estimate(ts, Y, self.fit, self.cfg.noise_std)
        except (np.linalg.LinAlgError, ValueError) as exc:   # a report must never stop the service
            self.wander = None
            self._event(t, "wander_failed", f"unmodelled motion not estimated ({exc}): predicted sigma without it")
        self._history_times = ts
        self.acquisition_fit = self.fit if self.precision is None else \
            schedule_lag.leading_fit(ts, Y, self.cfg.noise_std, self.fit)
        if not self.history_check.consistent:
            self._event(t, "history_inconsistent", f"the history is not one loiter (p={self.history_check.p_value:.1e}:"
                                                   f" chi2 {self.history_check.chi2:.0f} on {self.history_check.dof}"
                                                   f" dof, lag-1 z {self.history_check.lag1_z:.1f}): forged?")
        f, s = self.fit, self.fit.std
        text = (f"{f.model} estimated from {len(keys)} samples: rho={f.q[5]:.1f}+-{s[5]:.1f} m, "
                f"v={f.q[4]:.2f}+-{s[4]:.2f} m/s")
        if f.q.size == 8:
            text += f", wind=({f.q[6]:.2f}, {f.q[7]:.2f})+-({s[6]:.2f}, {s[7]:.2f}) m/s"
        if self.wander is not None:
            w = self.wander
            text += (f"; chi2/dof {f.chi2 / f.dof:.1f}: the model does not explain the history, unmodelled motion "
                     f"along {w.std[0]:.1f} m (tau {w.tau[0]:.0f} s), across {w.std[1]:.1f} m (tau {w.tau[1]:.0f} s)"
                     f" in the predicted sigma")
        if self.selection is not None:
            text += " (" + ", ".join(f"{k} chi2={v.chi2:.0f}" for k, v in self.selection.fits.items()) + \
                f"; {loiter_fit.CRITERION} chose {f.model})"
        self._event(t, "estimate", text)

    def _event(self, t: float, name: str, text: str) -> None:
        self.events.append(Event(t, name, text))

    # --- what the service publishes ------------------------------------------------------------------

    def estimate_message(self, t: float) -> dict | None:
        if self.fit is None:
            return None
        out = self.fit.as_dict()
        out.update(t=t, residual_rms=self.fit.residual_rms.tolist(), samples=self._fit_count)
        if self.selection is not None:
            out["selection"] = self.selection.as_dict()
        return out

    def nav_message(self, t: float) -> dict:
        kf = self.kf
        out = {"t": t, "x": kf.x[:6].tolist(), "P": kf.P[:6, :6].tolist(), "position_sigma": kf.position_sigma,
               "nis": self.last_nis}   # of the last GPS fix: χ²₃ when the filter is consistent
        if self.estimates_disturbance:   # [r; v] and their marginal covariance as always, d beside them
            out.update(disturbance=kf.x[6:].tolist(), disturbance_cov=kf.P[6:, 6:].tolist())
        return out

    def plan_message(self, t: float) -> dict:
        out = {"t": t, "phase": self.lander.phase, "predicted_miss_sigma": self.predicted_sigma,
               "touchdown_time": self.lander.planned_touchdown,
               # comms state for the ground station, which hears the aircraft only through us
               "t_last_aircraft": self.t_last_aircraft, "t_comms_lost": self.t_comms_lost,
               "samples": len(self.samples)}
        if self.precision is not None:
            out["precision"] = self.precision.message(t)
        if self.lander.path is not None:
            pos, vel, _ = self.lander.path.state_at(t)
            pad = pos + [0.0, 0.0, self.cfg.landing.pad_offset]
            out.update(pad=pad.tolist(), pad_velocity=vel.tolist(),
                       distance_to_pad=float(np.linalg.norm(self.kf.x[:3] - pad)))
        return out
