"""The drone's relative sensor of the pad (scenario ``drone.target_sensor``): what it sees, when, and
with what error. Pure: the world hands it the truth at each control tick, it hands back frames.

Two kinds (roost.scenario.TargetSensor):

* **camera**: a downward camera on a gimbal that keeps it pointing straight down (NED +d) whatever the
  drone's attitude, detecting a fiducial on the pad. It sees the pad's centre when the line of sight
  r (pad − drone, NED) lies within the cone of half-angle fov/2 about straight down, its range
  ρ = |r| is within [min_range, max_range], and the pad faces it (the angle γ between the pad's
  normal, which tilts with the aircraft's bank, and the line of sight back to the drone is below
  MAX_VIEW_ANGLE). Detection probability per frame:

      p = p₀ · (1 − (ρ/ρ_max)²) · (1 − (θ/θ_½)²) · cos γ

  with θ the off-axis angle. Why this law: a fiducial is decoded when it spans enough pixels; its
  image area goes as cos γ / ρ², so the margin above the decoder's threshold shrinks quadratically
  in ρ up to the range at which it is lost (ρ_max), and towards the edge of the image lens
  distortion, vignetting and a partly cut-off tag do the same in θ. The quadratic tapers are the
  simplest smooth laws with p = p₀ on boresight at close range and p = 0 at the limits.
  Noise, per NED axis, isotropic: σ = noise_scale · (z (0.01 + 0.01 |ω|) + 0.02) m (roost.target,
  ArduPilot SITL's precision-landing model), z the drone's height above the pad, |ω| the body rate:
  the octocopter's true |Ω|; the point mass has no attitude dynamics, its |ω| is 0.
* **beacon**: an omnidirectional radio beacon on the pad: range and bearing (azimuth, elevation),
  each with Gaussian noise (range_std, bearing_std), within [min_range, max_range], with
  p = p₀ · (1 − (ρ/ρ_max)²) (the link budget's margin, which falls as the path loss grows).

Outliers: in each measurement slot a false detection with probability outlier_rate / rate_hz (so
outlier_rate per second), uniform over the field of view (the beacon: the sphere) in solid angle and
uniform in range over [min_range, max_range]; it is reported instead of the pad.

Timing (docs/protocol.md): slot j at j / rate_hz is measured at the first control tick at or after
it, m_j = ⌈j R / rate_hz⌉ (R the control rate), from the tick's true state; it arrives at the
first tick at or after its time + latency, a_j = ⌈m_j + latency R⌉, carrying its own time.
:func:`arrival_ticks` gives those ticks ahead, for the lockstep's schedule (sitl.lookahead).

Random draws: streams "drone.target_sensor.detect", ".noise", ".outlier" (roost.rng), the same count
in every slot whatever happens, so one draw never shifts another.
"""

from __future__ import annotations

import math
from collections import deque
from dataclasses import dataclass

import numpy as np

from roost import rng, target
from roost.scenario import TargetSensor as Spec

MAX_VIEW_ANGLE = math.radians(80.0)   # a fiducial seen flatter than this is not decoded
_EPS = 1e-9


@dataclass(frozen=True)
class Frame:
    """One detection as the companion computer reports it."""

    t: float              # measurement time, s (a tick's time)
    arrival_tick: int     # the control tick at which it reaches the guidance
    r_ned: np.ndarray     # measured pad − drone, NED, m
    q: np.ndarray         # the body attitude used (w, x, y, z), body FRD → NED
    kind: str             # "camera" | "beacon"
    outlier: bool         # a false detection (truth: for counting, never on the wire)


def measure_tick(j: int, spec: Spec, control_rate_hz: int) -> int:
    """m_j: the control tick of measurement slot j."""
    return math.ceil(j * control_rate_hz / spec.rate_hz - _EPS)


def arrival_tick(m: int, spec: Spec, control_rate_hz: int) -> int:
    """a_j: the tick at which a measurement of tick m arrives."""
    return math.ceil(m + spec.latency * control_rate_hz - _EPS)


def arrival_ticks(spec: Spec, control_rate_hz: int):
    """Every tick at which a frame may arrive, in increasing order (an endless generator)."""
    j = 0
    while True:
        yield arrival_tick(measure_tick(j, spec, control_rate_hz), spec, control_rate_hz)
        j += 1


class FrameSchedule:
    """Which ticks may bring a frame, for the lockstep (sitl.lookahead): slot j's arrival tick a_j,
    when the slot may detect anything. It may if it draws a false detection — the outlier stream
    replayed here, the same draws in the same order as :class:`TargetSensor` — or if
    ``in_reach(m_j)``: the pad may be within max_range at the slot's tick (the caller bounds what
    the drone can do in between). Ask :meth:`may_arrive` about ticks in increasing order."""

    def __init__(self, spec: Spec, seed: int, control_rate_hz: int, in_reach):
        self.spec, self.rate, self.in_reach = spec, control_rate_hz, in_reach
        self._outlier = rng.stream(seed, "drone.target_sensor.outlier")
        self._p_outlier = spec.outlier_rate / spec.rate_hz
        self._slot = 0

    def may_arrive(self, k: int) -> bool:
        while True:
            m = measure_tick(self._slot, self.spec, self.rate)
            a = arrival_tick(m, self.spec, self.rate)
            if a > k:
                return False
            self._slot += 1
            outlier = self._outlier.random(4)[0] < self._p_outlier
            if a == k:
                return outlier or self.in_reach(m)


def pad_normal(roll: float, pitch: float, yaw: float) -> np.ndarray:
    """The aircraft body's up axis (the pad's normal), NED, from its 3-2-1 Euler angles."""
    return -target.quat_to_rot(target.quat_from_euler(roll, pitch, yaw))[:, 2]


def detection_probability(spec: Spec, r_ned, normal_ned) -> float:
    """p of a detection of the pad at the true line of sight ``r_ned`` (pad − drone), with the pad's
    normal ``normal_ned``; 0 outside the field of view, the range or the fiducial's view angle."""
    r = np.asarray(r_ned, float)
    rho = float(np.linalg.norm(r))
    if not spec.min_range <= rho <= spec.max_range or rho == 0.0:
        return 0.0
    p = spec.detection_probability * (1.0 - (rho / spec.max_range) ** 2)
    if spec.kind == target.BEACON:
        return p
    half = math.radians(spec.fov) / 2.0
    theta = math.acos(max(-1.0, min(1.0, r[2] / rho)))
    if theta > half:
        return 0.0
    gamma = math.acos(max(-1.0, min(1.0, float(-r @ normal_ned) / rho)))   # normal vs pad → drone
    if gamma > MAX_VIEW_ANGLE:
        return 0.0
    return p * (1.0 - (theta / half) ** 2) * math.cos(gamma)


def noisy(spec: Spec, r_ned, omega: float, normals: np.ndarray) -> np.ndarray:
    """The measured line of sight: the truth plus the model's noise, from three standard normals."""
    r = np.asarray(r_ned, float)
    if spec.kind == target.CAMERA:
        return r + target.camera_sigma(r[2], omega, spec.noise_scale) * normals
    rho, az, el = target.spherical(r)
    return target.from_spherical(rho + spec.range_std * normals[0], az + spec.bearing_std * normals[1],
                                 el + spec.bearing_std * normals[2])


def false_detection(spec: Spec, u: np.ndarray) -> np.ndarray:
    """A false line of sight from three uniforms: uniform in solid angle over the field of view (the
    sphere for the beacon), uniform in range."""
    cos_max = math.cos(math.radians(spec.fov) / 2.0) if spec.kind == target.CAMERA else -1.0
    c = 1.0 - u[0] * (1.0 - cos_max)       # cos θ uniform on [cos θ_max, 1]: uniform in solid angle
    s = math.sqrt(max(0.0, 1.0 - c * c))
    phi = 2.0 * math.pi * u[1]
    rho = spec.min_range + u[2] * (spec.max_range - spec.min_range)
    return rho * np.array([s * math.cos(phi), s * math.sin(phi), c])


class TargetSensor:
    """The sensor's schedule and draws. At each control tick k: :meth:`tick` with the truth (it
    measures when a slot falls on k), then :meth:`arrivals` for the frames reaching the guidance."""

    def __init__(self, spec: Spec, seed: int, control_rate_hz: int):
        self.spec = spec
        self.rate = control_rate_hz
        self._detect = rng.stream(seed, "drone.target_sensor.detect")
        self._noise = rng.stream(seed, "drone.target_sensor.noise")
        self._outlier = rng.stream(seed, "drone.target_sensor.outlier")
        self._p_outlier = spec.outlier_rate / spec.rate_hz
        self._slot = 0
        self._pending: deque[Frame] = deque()
        self.slots = 0          # measurement slots so far
        self.detections = 0     # frames of the pad
        self.outliers = 0       # false frames

    def due(self, k: int) -> bool:
        """Whether tick k measures (a slot falls on it)."""
        return measure_tick(self._slot, self.spec, self.rate) == k

    def tick(self, k: int, t: float, r_ned, q, omega: float, normal_ned) -> None:
        """Measure at tick k (time t) if a slot falls on it, from the true line of sight ``r_ned``
        (pad − drone, NED), the body attitude ``q`` (w, x, y, z), its rate |ω| and the pad's normal."""
        if not self.due(k):
            return
        self._slot += 1
        self.slots += 1
        u_detect = self._detect.random()
        normals = self._noise.standard_normal(3)
        u_out = self._outlier.random(4)
        if u_out[0] < self._p_outlier:
            r, outlier = false_detection(self.spec, u_out[1:]), True
        elif u_detect < detection_probability(self.spec, r_ned, normal_ned):
            r, outlier = noisy(self.spec, r_ned, omega, normals), False
        else:
            return
        self.outliers += outlier
        self.detections += not outlier
        self._pending.append(Frame(t, arrival_tick(k, self.spec, self.rate), r, np.asarray(q, float),
                                   self.spec.kind, outlier))

    def arrivals(self, k: int) -> list[Frame]:
        """The frames that reach the guidance at tick k, oldest first."""
        out = []
        while self._pending and self._pending[0].arrival_tick <= k:
            out.append(self._pending.popleft())
        return out
