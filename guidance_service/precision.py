"""Precision landing on a relative sensor: acquisition, search, tracking, as a pure object.

States (``Precision.state``, on ``guidance/plan``):

- ``acquiring``: the rendezvous flies to the stand-off point above the predicted pad, at the height
  from which the prediction's 3σ horizontal region lies inside the camera's usable cone (half-angle
  ``CONE_SHARE`` × fov/2, slant range ``RANGE_SHARE`` × max_range: where the detection probability
  has fallen to about half its boresight value), and waits there up to ``ACQUIRE_TIMEOUT`` (not at
  all when the 3σ region did not fit: the stand-off is then where the search starts);
- ``searching``: not seen; the reference runs along the predicted track, ahead of and behind the
  predicted pad (the along-track error dominates the prediction's), from rest to rest between turning
  points that step out by the larger of the footprint's width and σ along the track, to
  ``SEARCH_REACH`` σ of the prediction's along-track error, at up to ``SEARCH_SPEED`` relative to the
  predicted pad (ahead of it, what the drone's authority leaves: ``sweep_speeds``), at the height of
  the widest usable footprint; after ``SEARCH_TIMEOUT`` of one search without a track, the fallback,
  or, when the history-only landing would land with less than ``FALLBACK_CHANCE``, more search;
- ``tracking``: a track confirmed (``CONFIRM_HITS`` mutually consistent fixes within
  ``CONFIRM_WINDOW``, so a false detection, uniform in the field of view, cannot start one), the
  relative filter (guidance_service.target_filter) fuses the gated fixes and the guidance flies on it;
- ``lost``: no fix fused for ``LOST_TIMEOUT`` while the pad should be visible: the drone stops
  sinking and climbs to where the filter's 3σ region fits in the cone again, and reacquires; once
  the 3σ outgrows the widest footprint, a search centred where the pad was last seen, which climbs
  in place to the search height before it sweeps, ever wider;
- ``fallback``: never acquired by the end of the search, and the history-only landing has a chance
  (``landing_chance`` of its predicted miss at least ``FALLBACK_CHANCE``): that landing (a detection
  confirmed later is still taken).

Acquisition against the prior: the filter starts from the history's prediction (its prior). When a
track is confirmed, its fixes are fused into that filter if the track is consistent with it (NIS
within the gate); if not, the prediction was wrong beyond its σ (turbulence moves the aircraft
further than any fit of the history says) and the filter restarts from the confirmed track.
"""

from __future__ import annotations

import bisect
import math
from dataclasses import dataclass

import numpy as np

from guidance_service import target_filter as tf
from roost import target

CONE_SHARE = 0.75       # of fov/2: the detection probability is (1 − 0.75²) ≈ 0.44 of boresight there
RANGE_SHARE = 0.75      # of max_range, the same taper in range
ACQUIRE_TIMEOUT = 3.0   # s at the stand-off point without a track before the search
SEARCH_TIMEOUT = 60.0   # s of search before the history-only fallback, if that landing has a chance
# The history-only landing is flown only when it lands at least this often by its own predicted miss
# (landing_chance). In moderate turbulence that σ was 20-65 m at the fallback, and none of the 23
# fallbacks of seeds 1-100 landed (all no verdict by sim.duration), where a search that goes on can
# still find the pad; the calm scenarios' σ (1.6-1.9 m) and light turbulence's (about 5 m) keep it.
FALLBACK_CHANCE = 0.2
# The sweep relative to the predicted pad. At 20 m/s the usable footprint (17 m wide at the search
# height with the default camera) passes in 0.85 s, 21 frames at 25 Hz: the confirmation's 3 fixes in
# 0.6 s still fit. Ahead of the pad the drone flies faster than the loiter, whose turn and drag at
# 33 m/s already ask 3.3-4.6 m/s² (jsbsim_windy_scheduled): there the speed is what the budget allows.
SEARCH_SPEED = 20.0       # m/s, at most, relative to the predicted pad
SEARCH_SPEED_MIN = 3.0    # m/s: a sweep that creeps still covers the track
SEARCH_SHARE = 0.75       # of accel_limit for the sweep's feed-forward; the rest for its feedback
SEARCH_ACCEL = 3.0        # m/s² relative to the predicted pad (braking, and speeding up below the loiter's speed)
SEARCH_REACH = 6.0        # σ along the track: the sweep's turning points go out to it
SEARCH_ACCEL_AHEAD = 1.5  # m/s² speeding up beyond the loiter's speed: little authority is left there
CONFIRM_HITS = 3
CONFIRM_WINDOW = 0.6    # s
LOST_TIMEOUT = 0.6      # s without a fused fix while the pad should be in view
LOCKOUT = 8             # consecutive gated fixes on a track: it has lost the pad, start again
SIGMA_FRACTION = 0.3    # the descent needs the relative σ below this × pad_radius
RESUME_FRACTION = 0.6   # and resumes below this × the limits (σ, and the offset's sigma_max)
MIN_HEIGHT = 4.0        # m: the lowest stand-off (above the approach height, below it the cone is narrow)
BLIND_MARGIN = 1.5      # × min_range: below it the camera sees nothing, and not seeing is no loss

# The filter's Singer acceleration (see turbulence_model), measured on the JSBSim loiter's true pad
# (docs/precision_landing.md): its acceleration off the coordinated turn, seeds 1-3, t = 140-200 s,
# σ = (1.2-1.5, 1.6-1.7, 1.2-1.4) m/s² with a 1/e time of 0.14 s. That acceleration does not integrate
# into velocity as a Singer process of that σ would: the pad's velocity increments off the turn over
# Δ = 0.5 / 1 / 1.5 s are 0.34-0.45 / 0.42-0.65 / 0.55-0.91 m/s horizontally and 0.28-0.31 / 0.25-0.29 /
# 0.28-0.32 m/s vertically (seeds 1, 2, 3, 5, t = 140-230 s), against 0.52 / 0.81 / 0.99 m/s of the
# Singer law 2σ²τ(Δ − τ(1 − e^{−Δ/τ})) at σ = 1.6. Those horizons are what the filter predicts over
# (the camera's blind zone, a lost pad), so σ_b is the Singer σ that matches them: 1.2 m/s²
# horizontally (0.39 / 0.60 / 0.74 m/s) and 0.6 m/s² vertically (0.20 / 0.30 / 0.37 m/s).
TAU = 0.15                                     # s (the measured autocorrelation falls to 1/e in 0.14 s)
SIGMA_B_TURBULENT = np.array([1.2, 1.2, 0.6])  # m/s²: moderate turbulence (also flown in light)
SIGMA_B_FLOOR = np.array([0.15, 0.15, 0.1])    # m/s²: the drone's gusts and the loiter model's own error
SIGMA_BETA = np.array([0.3, 0.3, 0.2])         # m/s²: β's prior, the fed-forward wind's error (3 m/s × C_d)
Q_BETA_FLOOR = 0.01 ** 2   # (m/s²)²/s: β's random walk without a disturbance model (0.1 m/s² in 100 s)
# m/s: the climb to reacquire, and the hold's. The filter's 3σ grows as t^1.5 without fixes and the pad
# leaves a lost pad's best guess at 1-3 m/s, while the footprint grows only with the height (0.41 m per
# m): at 2 m/s the drone reached the search height 8-10 s after a loss close in, the pad 15-25 m away
# by then. At 5 m/s (of 8 m/s² of authority) it is there in about 4 s.
CLIMB_RATE = 5.0


@dataclass(frozen=True)
class Geometry:
    """What the camera's spec sheet allows: the usable cone and range."""

    half_angle: float     # rad
    max_range: float      # m
    min_range: float      # m

    @classmethod
    def from_spec(cls, spec) -> "Geometry":
        half = math.radians(spec.fov) / 2.0 if spec.kind == target.CAMERA else math.pi / 2.0 * 0.9
        return cls(CONE_SHARE * half, RANGE_SHARE * spec.max_range, spec.min_range)

    @property
    def best_height(self) -> float:
        """The height of the widest usable footprint: the cone's edge at the usable range."""
        return self.max_range * math.cos(self.half_angle)

    def footprint(self, height: float) -> float:
        """The radius seen at ``height`` above the pad (m)."""
        h = min(height, self.best_height)
        return h * math.tan(self.half_angle)

    def standoff_height(self, sigma_major: float, floor: float = MIN_HEIGHT) -> float:
        """The lowest height ≥ ``floor`` whose footprint holds 3σ, at most the best height."""
        need = 3.0 * sigma_major / math.tan(self.half_angle)
        return min(max(need, floor, BLIND_MARGIN * self.min_range), self.best_height)


def landing_chance(miss_sigma: float, pad_radius: float) -> float:
    """P(a landing within ``pad_radius``) for a horizontal miss of RMS ``miss_sigma`` (isotropic: the
    Rayleigh law, 1 − exp(−R²/σ²) with σ² the sum of both axes' variances)."""
    if miss_sigma <= 0.0:
        return 1.0
    return -math.expm1(-(pad_radius / miss_sigma) ** 2)


def turbulence_model(misfit: float, q_c: float, q_beta: float = Q_BETA_FLOOR) -> tf.Model:
    """The filter's Singer acceleration, chosen by the history's misfit.

    When the fitted loiter explains the history (χ² within its 99.9 % point: guidance_service.loiter_fit),
    the pad's acceleration off the turn is the model's own error and the drone's gusts: the floor. When
    it does not, the aircraft is being pushed about by something no loiter model holds, and the filter
    takes the strength measured in moderate turbulence. Fifty broadcasts 2.6 s apart say whether the
    air is turbulent, not reliably how much (the acceleration's correlation time is a tenth of their
    spacing), and a filter with more process noise than the truth stays consistent, only noisier."""
    sigma_b = SIGMA_B_TURBULENT if misfit > 1.0 else SIGMA_B_FLOOR
    return tf.Model(tau=TAU, sigma_b=np.sqrt(sigma_b ** 2 + SIGMA_B_FLOOR ** 2 * (misfit > 1.0)), q_c=q_c,
                    q_beta=q_beta)


class SearchPath:
    """The predicted path shifted along itself by ξ(t) metres: a sweep of the predicted track.

    ξ runs from rest to rest between turning points 0 → +A₁ → −A₂ → +A₃ …, A_k = min(k S, A_max), S
    the step: each leg accelerates to its cruise speed relative to the predicted pad, cruises and
    brakes to rest at the turning point, so the reference's velocity is continuous and its
    acceleration bounded. A leg ahead (the drone faster than the loiter) cruises at ``ahead`` and
    speeds up at ``SEARCH_ACCEL_AHEAD``: the loiter's turn and the drag at its ground speed already take
    most of the drone's authority; every other change of speed is at ``SEARCH_ACCEL``. The reference is
    the path at t + θ, θ = ξ/V with V the predicted ground speed at the search's start."""

    def __init__(self, path, t0: float, step: float, reach: float, delay: float = 0.0,
                 ahead: float = SEARCH_SPEED, behind: float = SEARCH_SPEED):
        self.path = path
        self.t0 = t0 + max(delay, 0.0)    # ξ = 0 until then: the climb to the search height, in place
        _, v, _ = path.state_at(t0)
        self.V = max(float(np.hypot(v[0], v[1])), 1.0)
        self.step = max(step, 1.0)                       # m
        self.reach = max(reach, self.step)               # m
        self.ahead, self.behind = ahead, behind          # m/s, relative to the predicted pad
        self._segments = self._make_segments()
        self._starts = [s[0] for s in self._segments]

    def _make_segments(self) -> list[tuple[float, float, float, float]]:
        """(start time, ξ, ξ̇, ξ̈) of each constant-acceleration piece, over 200 legs."""
        segs, t, xi, k, sign = [], self.t0, 0.0, 1, 1.0
        for _ in range(200):
            target = sign * min(k * self.step, self.reach)
            d = math.copysign(1.0, target - xi)
            length = abs(target - xi)
            speed, a_up = (self.ahead, SEARCH_ACCEL_AHEAD) if d > 0 else (self.behind, SEARCH_ACCEL)
            a_down = SEARCH_ACCEL
            peak = min(speed, math.sqrt(2.0 * length / (1.0 / a_up + 1.0 / a_down)))
            cruise = (length - 0.5 * peak * peak * (1.0 / a_up + 1.0 / a_down)) / peak
            segs.append((t, xi, 0.0, d * a_up))
            t, xi = t + peak / a_up, xi + d * 0.5 * peak * peak / a_up
            if cruise > 0.0:
                segs.append((t, xi, d * peak, 0.0))
                t, xi = t + cruise, xi + d * peak * cruise
            segs.append((t, xi, d * peak, -d * a_down))
            t, xi = t + peak / a_down, target
            k, sign = k + 1, -sign
        segs.append((t, xi, 0.0, 0.0))
        return segs

    def along(self, t: float) -> tuple[float, float, float]:
        """(ξ, ξ̇, ξ̈) at t: metres along the track ahead of the predicted pad, and their rates."""
        if t < self.t0:
            return 0.0, 0.0, 0.0
        t_s, xi, rate, acc = self._segments[bisect.bisect_right(self._starts, t) - 1]
        dt = t - t_s
        return xi + rate * dt + 0.5 * acc * dt * dt, rate + acc * dt, acc

    def offset(self, t: float) -> tuple[float, float]:
        """(θ(t), θ̇(t)): the shift in time along the predicted path."""
        xi, rate, _ = self.along(t)
        return xi / self.V, rate / self.V

    def state_at(self, t: float):
        xi, rate, acc = self.along(t)
        p, v, a = self.path.state_at(t + xi / self.V)
        v = np.asarray(v, float)
        return p, v * (1.0 + rate / self.V), np.asarray(a) * (1.0 + rate / self.V) ** 2 + v * (acc / self.V)

    def kinematics(self, t):
        rows = [self.state_at(float(s)) for s in np.atleast_1d(t)]
        return tuple(np.array([r[i] for r in rows]) for i in range(3))


def sweep_speeds(path, t: float, accel_limit: float, drag: float, push, horizon: float = 60.0) -> tuple[float, float]:
    """(ahead, behind): the sweep's cruise speeds relative to the predicted pad (m/s, at most
    ``SEARCH_SPEED``) whose feed-forward, the path's turn and drag at the shifted ground speed less the
    fed-forward wind's push ``push`` (C_d w), stays within ``SEARCH_SHARE`` × accel_limit over the
    next ``horizon`` s of the path, so the feedback and the sweep's own accelerations keep the rest."""
    ts = t + np.arange(0.0, horizon + 1e-9, 2.0)
    _, v, a = path.kinematics(ts)
    V = max(float(np.hypot(*np.asarray(path.state_at(t)[1])[:2])), 1.0)
    budget = SEARCH_SHARE * accel_limit
    push = np.asarray(push, float)

    def ok(rate: float) -> bool:
        u = a * (1.0 + rate) ** 2 + drag * v * (1.0 + rate) - push
        return float(np.max(np.linalg.norm(u, axis=1))) <= budget

    def largest(sign: float) -> float:
        top = SEARCH_SPEED / V
        if ok(sign * top):
            return SEARCH_SPEED
        lo, hi = 0.0, top
        if not ok(0.0):
            return SEARCH_SPEED_MIN
        for _ in range(20):
            mid = 0.5 * (lo + hi)
            lo, hi = (mid, hi) if ok(sign * mid) else (lo, mid)
        return max(lo * V, SEARCH_SPEED_MIN)

    return largest(1.0), largest(-1.0)


class OffsetPath:
    """The history's prediction moved by where the filter last had the pad: a lost pad's best guess
    to search along (the filter's own prediction is meaningless once its σ outgrows the view)."""

    def __init__(self, path, t: float, position):
        self.path = path
        self.shift = np.asarray(position, float) - np.asarray(path.state_at(t)[0], float)

    def state_at(self, t: float):
        p, v, a = self.path.state_at(t)
        return np.asarray(p) + self.shift, v, a

    def kinematics(self, t):
        p, v, a = self.path.kinematics(t)
        return p + self.shift, v, a


class TrackedPad:
    """The pad as the relative filter puts it, in the mission frame (the drone's estimate + s), set once
    per tick; ``state_at`` is the aircraft's centre (the pad minus its offset), as a path's is."""

    def __init__(self, pad_offset: float):
        self.pad_offset = pad_offset
        self.t = -math.inf
        self.pos = np.zeros(3)
        self.vel = np.zeros(3)
        self.acc = np.zeros(3)

    def set(self, t: float, pad, vel, acc) -> None:
        self.t = t
        self.pos = np.asarray(pad, float) - [0.0, 0.0, self.pad_offset]
        self.vel = np.asarray(vel, float)
        self.acc = np.asarray(acc, float)

    def state_at(self, t: float):
        dt = t - self.t     # 0 within the tick it was set; a constant-acceleration extrapolation else
        return self.pos + self.vel * dt + 0.5 * self.acc * dt * dt, self.vel + self.acc * dt, self.acc

    def kinematics(self, t):
        rows = [self.state_at(float(s)) for s in np.atleast_1d(t)]
        return tuple(np.array([r[i] for r in rows]) for i in range(3))


class Candidate:
    """A tentative track: a filter started at one fix, confirmed by the next consistent ones."""

    def __init__(self, model: tf.Model, inputs: tf.Inputs, fix, c0, Pcc, Pbb):
        x0 = np.concatenate([np.asarray(fix.r, float), np.asarray(c0, float), np.zeros(6)])
        P0 = np.zeros((tf.N, tf.N))
        P0[:3, :3] = fix.cov
        P0[3:6, 3:6] = Pcc
        P0[6:, 6:] = Pbb
        self.filter = tf.RelativeTargetFilter(model, inputs, fix.t, x0, P0)
        self.t0 = fix.t
        self.fixes = [fix]

    def offer(self, fix) -> bool:
        if fix.t <= self.filter.t:
            return False
        res = self.filter.fuse(fix.t, fix.r, fix.cov)
        if res.accepted:
            self.fixes.append(fix)
        return res.accepted


class Precision:
    """The states of the module docstring. The core calls ``start`` when the landing starts, ``on_fix``
    for each relative fix, ``step`` at every tick (with the drone's state and the known input), and
    reads ``state``, ``filter``, ``events``."""

    def __init__(self, spec, pad_radius: float, pad_offset: float, approach_height: float,
                 accel_limit: float = math.inf, drag: float = 0.0):
        self.spec = spec
        self.accel_limit, self.drag = accel_limit, drag   # the sweep's budget (sweep_speeds)
        self.push = np.zeros(3)   # C_d w, the fitted wind's push the core feeds forward (set by it)
        self.geometry = Geometry.from_spec(spec)
        self.pad_radius = pad_radius
        self.pad_offset = pad_offset
        self.approach_height = approach_height
        self.state = "off"
        self.inputs = tf.Inputs()
        self.filter: tf.RelativeTargetFilter | None = None
        self.model: tf.Model | None = None
        self.candidates: list[Candidate] = []
        self.tracked = TrackedPad(pad_offset)
        self.search: SearchPath | None = None
        self.events: list[tuple[float, str, str]] = []
        self.t_state = 0.0
        self.t_last_fused: float | None = None
        self.fixes = 0           # received
        self.rejected = 0        # gated out by the tracking filter
        self.unused = 0          # received before the landing, or not taken by any candidate
        self.tracks = 0          # tracks confirmed
        self.prior_rejected = 0  # confirmed tracks inconsistent with the prior (the filter restarted)
        self._streak = 0         # consecutive rejections on the track
        self.standoff = MIN_HEIGHT
        self.fit = None
        self.last_nis: float | None = None
        self.t_search: float | None = None   # the first search's start
        self.t_sweep: float | None = None    # the current search's start (the fallback's clock)
        self.seen: tuple | None = None       # (t, the aircraft's centre) at the last tick with a fresh fix
        self.gate_radius = math.inf          # the gate's radius (m) at the confirmed track's last fused fix
        self.fused_times: list[float] = []   # measurement times of the fixes the guidance flew on

    # --- the landing starts ---------------------------------------------------------------------

    def start(self, t: float, fit, drone_x, drone_P, q_c: float, q_beta: float = Q_BETA_FLOOR,
              centre=None) -> float:
        """Initialise the filter from the history's prediction (``fit``'s covariance, the mean of
        ``centre``, by default ``fit``); returns the stand-off height."""
        self.fit = fit
        self.model = turbulence_model(fit.misfit, q_c, q_beta)
        x0, P0 = tf.prior(fit, t, self.pad_offset, drone_x, drone_P, self.model.sigma_b, SIGMA_BETA, centre)
        self.filter = tf.RelativeTargetFilter(self.model, self.inputs, t, x0, P0)
        self.standoff = self.geometry.standoff_height(self.sigma_major(t))
        self._to(t, "acquiring")
        return self.standoff

    @property
    def acquire_wait(self) -> float:
        """How long the drone waits at the stand-off point for a track before it searches: there is no
        point when the prediction's 3σ did not fit in the footprint (the stand-off is the widest one
        and the search starts on the same spot)."""
        return ACQUIRE_TIMEOUT if self.standoff < self.geometry.best_height else 0.0

    def _spread(self, t: float, cov=None) -> float:
        """The largest σ of the filter's s at t (of its innovation, with a fix's ``cov``), m."""
        P = self.filter.at(t)[1][:3, :3] + (0.0 if cov is None else np.asarray(cov, float))
        return math.sqrt(max(float(np.linalg.eigvalsh(P)[-1]), 0.0))

    def sigma_major(self, t: float) -> float:
        """The largest horizontal σ of the filter's s (m)."""
        P = self.filter.at(t)[1][:2, :2]
        return math.sqrt(max(float(np.linalg.eigvalsh(P)[-1]), 0.0))

    # --- inputs -------------------------------------------------------------------------------

    def on_fix(self, fix) -> None:
        self.fixes += 1
        if self.filter is None:
            self.unused += 1
            return
        if self.state in ("tracking", "lost") and fix.t >= self.filter.t and self._spread(fix.t) > self.gate_radius:
            # the filter's gate has grown wider than a confirmed track's at its last fused fix (the pad
            # unseen for a while, or lost): a false detection would pass it and pull the track off, so
            # the pad is confirmed again as at the first time, whether or not the track is declared lost
            self._acquire(fix)
            return
        if self.state in ("tracking", "lost"):
            if fix.t <= self.filter.t - self.filter.horizon:
                self.unused += 1
                return
            radius = math.sqrt(self.filter.threshold) * self._spread(fix.t, fix.cov) \
                if self.state == "tracking" and fix.t >= self.filter.t else None
            res = self.filter.fuse(fix.t, fix.r, fix.cov)
            self.last_nis = res.nis
            if res.accepted:
                if radius is not None:
                    self.gate_radius = radius
                self.fused_times.append(fix.t)
                self.t_last_fused = max(self.t_last_fused or fix.t, fix.t)
                self._streak = 0
                if self.state == "lost":
                    self._to(fix.t, "tracking", "target_acquired", "pad reacquired")
                return
            self.rejected += 1
            self._streak += 1
            if self._streak < LOCKOUT:
                return
            self._to(fix.t, "lost", "target_lost", f"{LOCKOUT} fixes in a row outside the gate: track dropped")
            self.t_last_fused = None
        self._acquire(fix)

    def _acquire(self, fix) -> None:
        for cand in self.candidates:
            if cand.offer(fix):
                if len(cand.fixes) >= CONFIRM_HITS:
                    self._confirm(fix.t, cand)
                return
        x, P = self.filter.at(fix.t)
        self.candidates.append(Candidate(self.model, self.inputs, fix, x[3:6], P[3:6, 3:6], P[6:, 6:]))
        self.candidates = [c for c in self.candidates if fix.t - c.t0 <= CONFIRM_WINDOW]

    def _confirm(self, t: float, cand: Candidate) -> None:
        x_c, P_c = cand.filter.at(t)
        x_m, P_m = self.filter.at(t)
        d = x_c[:3] - x_m[:3]
        nis = float(d @ np.linalg.solve(P_c[:3, :3] + P_m[:3, :3], d))
        if nis <= self.filter.threshold and t - cand.t0 < self.filter.horizon and cand.t0 >= self.filter.t:
            for f in cand.fixes:      # consistent with the prior: the prior is the prior
                self.filter.fuse(f.t, f.r, f.cov, gated=False)
            how = f"consistent with the prediction (NIS {nis:.1f})"
        else:                          # the prediction was off beyond its σ: start from the track
            self.prior_rejected += 1
            self.filter = cand.filter
            how = f"{math.hypot(d[0], d[1]):.1f} m from the prediction (NIS {nis:.0f}): filter restarted on the track"
        self.fused_times.extend(f.t for f in cand.fixes)
        self.candidates = []
        self.tracks += 1
        self.t_last_fused = t
        self._streak = 0
        self._to(t, "tracking", "target_acquired", f"pad acquired after {CONFIRM_HITS} consistent fixes, {how}")

    # --- every tick -----------------------------------------------------------------------------

    def blind(self, height: float) -> bool:
        """Below the camera's minimum range (with a margin) nothing is seen: the descent is committed."""
        return height < BLIND_MARGIN * self.geometry.min_range

    def step(self, t: float, height: float, path=None) -> None:
        """The state's clock: ``height`` is the drone's height above the pad as the filter has it;
        ``path`` the history's prediction, for a search when a lost pad's 3σ outgrows the view."""
        if self.filter is None:
            return
        if self.state == "tracking" and self.t_last_fused is not None and t - self.t_last_fused > LOST_TIMEOUT:
            if not self.blind(height):
                self._to(t, "lost", "target_lost", f"no fix for {t - self.t_last_fused:.1f} s: climbing to reacquire")
        if self.state == "lost" and path is not None and \
                3.0 * self.sigma_major(t) > self.geometry.footprint(self.geometry.best_height):
            # centred where the pad was last seen, not where the lost filter's drifting mean has it now
            # and only once up at the search height: the pad is most likely still close by
            t_seen, seen = self.seen if self.seen is not None else (t, self.tracked.state_at(t)[0])
            climb = (self.geometry.best_height - height) / CLIMB_RATE
            # no reach: the pad wanders off that point by tens of metres in 10-20 s (docs/precision_landing.md)
            self.start_search(t, OffsetPath(path, t_seen, seen), delay=climb, reach=math.inf)
        self.candidates = [c for c in self.candidates if t - c.t0 <= CONFIRM_WINDOW]
        earliest = min([self.filter.earliest] + [c.filter.earliest for c in self.candidates])
        self.inputs.prune(earliest)

    def start_search(self, t: float, path, cov=None, delay: float = 0.0, reach: float | None = None) -> None:
        """Sweep along ``path``, in steps of the larger of the footprint's width and σ along its track,
        out to ``reach`` (m; by default ``SEARCH_REACH`` σ, at least two footprints); σ from ``cov`` (the
        horizontal 2×2 of where the pad may be: the prediction's, unmodelled motion included) or else
        the filter's."""
        P = self.filter.at(t)[1][:2, :2] if cov is None else np.asarray(cov, float)[:2, :2]
        _, v, _ = path.state_at(t)
        along = np.array([v[0], v[1]]) / max(float(np.hypot(v[0], v[1])), 1e-9)
        sigma_along = math.sqrt(max(float(along @ P @ along), 0.0))
        width = 2.0 * self.geometry.footprint(self.geometry.best_height)
        reach = max(SEARCH_REACH * sigma_along, 2.0 * width) if reach is None else reach
        ahead, behind = (SEARCH_SPEED, SEARCH_SPEED) if not math.isfinite(self.accel_limit) else \
            sweep_speeds(path, t, self.accel_limit, self.drag, self.push, SEARCH_TIMEOUT)
        self.search = SearchPath(path, t, max(width, sigma_along), reach, delay, ahead, behind)
        extent = f"±{reach:.0f} m" if math.isfinite(reach) else "ever further"
        self.t_search = t if self.t_search is None else self.t_search
        self.t_sweep = t
        self._to(t, "searching", "search_started",
                 f"pad not seen: searching {extent} along the predicted track at "
                 f"{self.geometry.best_height:.0f} m, {ahead:.0f} m/s ahead and {behind:.0f} m/s behind the pad")

    def search_on(self, t: float, chance: float) -> None:
        """The search's clock runs out, but the history-only landing would land with only ``chance``:
        the sweep goes on, its clock restarted."""
        self.t_sweep = t
        self._to(t, "searching", "search_started",
                 f"pad not found in {SEARCH_TIMEOUT:.0f} s of search, the history-only landing would land with "
                 f"p = {chance:.2f}: searching on")

    def fall_back(self, t: float) -> None:
        self._to(t, "fallback", "precision_fallback",
                 f"pad not found in {SEARCH_TIMEOUT:.0f} s of search: history-only landing")

    def _to(self, t: float, state: str, event: str | None = None, text: str = "") -> None:
        self.state, self.t_state = state, t
        if event is not None:
            self.events.append((t, event, text))

    # --- what the guidance reads ----------------------------------------------------------------

    @property
    def tracking(self) -> bool:
        return self.state in ("tracking", "lost")

    def rel_sigma(self, t: float) -> float | None:
        return None if self.filter is None else self.filter.sigma(t)

    def summary(self) -> dict:
        """The run summary's counters."""
        return {"state": self.state, "fixes": self.fixes, "fused": len(self.fused_times), "rejected": self.rejected,
                "tracks": self.tracks, "prior_rejected": self.prior_rejected, "searched": self.t_search is not None}

    def message(self, t: float) -> dict:
        sigma = self.rel_sigma(t)
        return {"state": self.state, "rel_sigma": sigma, "nis": self.last_nis, "fixes": self.fixes,
                "rejected": self.rejected}
