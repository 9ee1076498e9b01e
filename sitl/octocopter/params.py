"""The ``drone.octocopter`` block of a scenario: schema, defaults, validation (docs/scenario.md).

Every key is optional, so ``model: octocopter`` alone is a valid scenario. The defaults describe a
1.5 kg, 0.5 m-span octocopter with 7-inch propellers:

============================  ===============  ==================================================
key                           default          why
============================  ===============  ==================================================
mass                          1.5 kg           the problem's nominal mass
inertia                       [0.021, 0.021,   eight 50 g motors on 0.25 m arms (Σ m r² = 0.025
                              0.037] kg·m²     about z, half that about x, y) plus a 0.9 kg core
frame                         plus             arm 1 along body x (the problem's); ``x`` turns every
                                               arm by 22.5° so body x bisects arms 1 and 8
arm_length                    0.25 m           adjacent rotor hubs 0.19 m apart > 2 × rotor_radius
rotor_radius                  0.09 m           7-inch propeller (ground-effect scale R)
thrust_coefficient c_T        3.7e-6 N·s²      3.7 N per rotor at omega_max: 29.6 N in all
torque_coefficient c_Q        6.0e-8 N·m·s²    c_Q / c_T = 16 mm, typical of 7–10 inch propellers
omega_min / omega_max         100 / 1000 rad/s idle and full speed (≈ 950 and 9500 rpm)
motor_time_constant           0.02 s           first-order ESC + motor lag of a 7-inch drive
ground_clip                   0.5              z/R below which the ground-effect ratio is held
gear_height                   0.1 m            rotor plane above the landing gear's feet (the
                                               point the judge sees touch down): z/R = 1.1 at
                                               contact, a 5 % ground-effect cushion
ceiling_k1 / ceiling_k2       16, 0 m          make the ceiling ratio the image-method mirror of
                                               Cheeseman–Bennett's; the problem leaves them to tune
controller                    geometric        geometric | hierarchical | passivity
attitude_bandwidth            14 rad/s         natural frequency of the attitude loop, below the
                                               50 rad/s motor bandwidth
yaw_bandwidth                 5 rad/s
attitude_damping              0.8
position_bandwidth            2.5 rad/s        position-hold/trajectory mode only
position_damping              0.9
setpoint_filter               40 rad/s         critically damped filter on the guidance's
                                               acceleration and yaw: its states give the jerk and
                                               snap that the desired body rates need
estimator_order               1                r of (c0/(s + c0))^r
estimator_c0                  10 rad/s
rate_hz                       1000             the onboard loop (the problem's 1 ms)
wrench_feedforward            false            subtract the observer's force estimate from the
                                               thrust vector (wind, mass error); the landing
                                               mission's windy scenarios compare both
============================  ===============  ==================================================

Thrust margin: hover needs 1.5 × 9.81 = 14.7 N; the point-mass scenario's 8 m/s² horizontal command
plus gravity needs 1.5 × √(8² + 9.81²) = 19.0 N, 64 % of the 29.6 N available, which leaves the
attitude loop about 10 N of differential thrust. Each rotor hovers at 705 rad/s.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, fields

from roost.scenario import ScenarioError, _Reader  # one home for the validation wording
from sitl.octocopter.rigidbody import GRAVITY

CONTROLLERS = ("geometric", "hierarchical", "passivity")
FRAMES = ("plus", "x")


@dataclass(frozen=True)
class OctocopterParams:
    mass: float = 1.5
    inertia: tuple[float, float, float] = (0.021, 0.021, 0.037)
    frame: str = "plus"
    arm_length: float = 0.25
    rotor_radius: float = 0.09
    thrust_coefficient: float = 3.7e-6
    torque_coefficient: float = 6.0e-8
    omega_min: float = 100.0
    omega_max: float = 1000.0
    motor_time_constant: float = 0.02
    ground_clip: float = 0.5
    gear_height: float = 0.1
    ceiling_k1: float = 16.0
    ceiling_k2: float = 0.0
    controller: str = "geometric"
    attitude_bandwidth: float = 14.0
    yaw_bandwidth: float = 5.0
    attitude_damping: float = 0.8
    position_bandwidth: float = 2.5
    position_damping: float = 0.9
    setpoint_filter: float = 40.0
    estimator_order: int = 1
    estimator_c0: float = 10.0
    rate_hz: int = 1000
    wrench_feedforward: bool = False

    @property
    def max_thrust(self) -> float:
        return 8 * self.thrust_coefficient * self.omega_max ** 2

    @property
    def hover_omega(self) -> float:
        return math.sqrt(self.mass * GRAVITY / (8 * self.thrust_coefficient))


DEFAULTS = OctocopterParams()
_KEYS = {f.name for f in fields(OctocopterParams)}


def _pos(v):
    return None if v > 0 else "must be > 0"


def _range(lo, hi):
    return lambda v: None if lo <= v <= hi else f"must be in [{lo}, {hi}]"


def parse(raw: dict, source: str = "<memory>") -> OctocopterParams:
    """Validate the raw ``drone.octocopter`` mapping; missing keys take the defaults above."""
    r = _Reader(source)
    base = "drone.octocopter"
    raw = r.mapping({} if raw is None else raw, base, set(), _KEYS)
    key = lambda k: f"{base}.{k}"  # noqa: E731
    out = {}
    for k in ("mass", "arm_length", "rotor_radius", "thrust_coefficient", "torque_coefficient",
              "omega_max", "motor_time_constant", "ceiling_k1", "attitude_bandwidth", "yaw_bandwidth",
              "attitude_damping", "position_bandwidth", "position_damping", "setpoint_filter", "estimator_c0"):
        if k in raw:
            out[k] = r.number(raw[k], key(k), _pos)
    if "omega_min" in raw:
        out["omega_min"] = r.number(raw["omega_min"], key("omega_min"), lambda v: None if v >= 0 else "must be >= 0")
    if "gear_height" in raw:
        out["gear_height"] = r.number(raw["gear_height"], key("gear_height"), _range(0.0, 2.0))
    if "ceiling_k2" in raw:
        out["ceiling_k2"] = r.number(raw["ceiling_k2"], key("ceiling_k2"), lambda v: None if v >= 0 else "must be >= 0")
    if "ground_clip" in raw:
        # Cheeseman–Bennett diverges at z/R = 1/4; the clip must stay above it.
        out["ground_clip"] = r.number(raw["ground_clip"], key("ground_clip"),
                                      lambda v: None if v > 0.25 else "must be > 0.25 (the ratio diverges at z/R = 0.25)")
    if "inertia" in raw:
        out["inertia"] = tuple(float(x) for x in r.vector(raw["inertia"], key("inertia"), 3, _pos))
    if "frame" in raw:
        out["frame"] = r.string(raw["frame"], key("frame"), FRAMES)
    if "controller" in raw:
        out["controller"] = r.string(raw["controller"], key("controller"), CONTROLLERS)
    if "estimator_order" in raw:
        out["estimator_order"] = r.integer(raw["estimator_order"], key("estimator_order"), _range(1, 200))
    if "rate_hz" in raw:
        out["rate_hz"] = r.integer(raw["rate_hz"], key("rate_hz"), _range(100, 10000))
    if "wrench_feedforward" in raw:
        out["wrench_feedforward"] = r.boolean(raw["wrench_feedforward"], key("wrench_feedforward"))
    p = OctocopterParams(**out)

    if p.omega_min >= p.omega_max:
        r.fail(key("omega_min"), f"must be < omega_max ({p.omega_max}), got {p.omega_min}")
    Jx, Jy, Jz = p.inertia
    if Jx + Jy < Jz or Jy + Jz < Jx or Jz + Jx < Jy:
        r.fail(key("inertia"), f"must satisfy the triangle inequality of a rigid body, got {list(p.inertia)}")
    if p.rotor_radius >= p.arm_length * math.sin(math.pi / 8):
        r.fail(key("rotor_radius"), f"must be < arm_length·sin(22.5°) = {p.arm_length * math.sin(math.pi / 8):.4g} "
                                    f"(neighbouring propellers would overlap), got {p.rotor_radius}")
    hover = p.mass * GRAVITY
    if p.max_thrust < 1.2 * hover:
        r.fail(key("thrust_coefficient"), f"gives {p.max_thrust:.3g} N at omega_max, below 1.2 × the weight "
                                          f"({1.2 * hover:.3g} N), got {p.thrust_coefficient}")
    if 8 * p.thrust_coefficient * p.omega_min ** 2 > 0.8 * hover:
        r.fail(key("omega_min"), f"idle thrust must be < 0.8 × the weight, got {p.omega_min}")
    if p.motor_time_constant * p.rate_hz < 1:
        r.fail(key("motor_time_constant"), f"must be >= one loop period ({1 / p.rate_hz} s), got {p.motor_time_constant}")
    return p


__all__ = ["OctocopterParams", "DEFAULTS", "parse", "ScenarioError", "CONTROLLERS", "FRAMES"]
