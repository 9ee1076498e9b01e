"""The ``drone.octocopter`` block of a scenario: schema, defaults, validation (docs/scenario.md).

Every key is optional, so ``model: octocopter`` alone is a valid scenario. The defaults describe a
1.5 kg, 0.5 m-span octocopter with 7-inch propellers; each field of :class:`OctocopterParams` carries
its unit and meaning next to its default (docs/scenario.md lists them, generated from here).

Thrust margin: hover needs 1.5 × 9.81 = 14.7 N; the point-mass scenario's 8 m/s² horizontal command
plus gravity needs 1.5 × √(8² + 9.81²) = 19.0 N, 64 % of the 29.6 N available, which leaves the
attitude loop about 10 N of differential thrust. Each rotor hovers at 705 rad/s.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field, fields

from roost.scenario import ScenarioError, _Reader, rule  # one home for the validation wording
from sitl.octocopter.rigidbody import GRAVITY

CONTROLLERS = ("geometric", "hierarchical", "passivity")
FRAMES = ("plus", "x")


def _doc(unit: str, doc: str) -> dict:
    """A field's meaning and unit, next to its default (docs/scenario.md is generated from them)."""
    return {"unit": unit, "doc": doc}


@dataclass(frozen=True)
class OctocopterParams:
    mass: float = field(default=1.5, metadata=_doc("kg",
        "the vehicle's true mass (the problem's nominal mass)"))
    inertia: tuple[float, float, float] = field(default=(0.021, 0.021, 0.037), metadata=_doc("kg·m²",
        "diagonal of the body inertia: eight 50 g motors on 0.25 m arms (Σ m r² = 0.025 about z, half "
        "that about x, y) plus a 0.9 kg core"))
    frame: str = field(default="plus", metadata=_doc("",
        "plus: arm 1 along body x (the problem's); x turns every arm by 22.5° so body x bisects arms 1 "
        "and 8"))
    arm_length: float = field(default=0.25, metadata=_doc("m",
        "rotor hub distance from the centre (adjacent hubs 0.19 m apart > 2 × rotor_radius)"))
    rotor_radius: float = field(default=0.09, metadata=_doc("m",
        "propeller radius R, the ground effect's length scale (7-inch propeller)"))
    thrust_coefficient: float = field(default=3.7e-6, metadata=_doc("N·s²",
        "c_T: a rotor's thrust c_T ω² (3.7 N per rotor at omega_max: 29.6 N in all)"))
    torque_coefficient: float = field(default=6.0e-8, metadata=_doc("N·m·s²",
        "c_Q: a rotor's drag torque c_Q ω² (c_Q / c_T = 16 mm, typical of 7–10 inch propellers)"))
    omega_min: float = field(default=100.0, metadata=_doc("rad/s",
        "idle rotor speed (≈ 950 rpm); < omega_max, idle thrust < 0.8 × the weight"))
    omega_max: float = field(default=1000.0, metadata=_doc("rad/s",
        "full rotor speed (≈ 9500 rpm); full thrust >= 1.2 × the weight"))
    motor_time_constant: float = field(default=0.02, metadata=_doc("s",
        "first-order ESC + motor lag; >= one loop period"))
    ground_clip: float = field(default=0.5, metadata=_doc("",
        "z/R below which the ground-effect ratio is held (Cheeseman–Bennett diverges at 0.25)"))
    gear_height: float = field(default=0.1, metadata=_doc("m",
        "rotor plane above the landing gear's feet (the point the judge sees touch down): z/R = 1.1 at "
        "contact, a 5 % ground-effect cushion"))
    ceiling_k1: float = field(default=16.0, metadata=_doc("",
        "ceiling-effect coefficient k1: 16 makes the ceiling ratio the image-method mirror of "
        "Cheeseman–Bennett's"))
    ceiling_k2: float = field(default=0.0, metadata=_doc("m",
        "ceiling-effect coefficient k2 (the problem leaves k1, k2 to tune)"))
    controller: str = field(default="geometric", metadata=_doc("",
        "the attitude/position law that tracks the guidance's acceleration setpoint"))
    attitude_bandwidth: float = field(default=14.0, metadata=_doc("rad/s",
        "natural frequency of the attitude loop, below the 50 rad/s motor bandwidth"))
    yaw_bandwidth: float = field(default=5.0, metadata=_doc("rad/s",
        "natural frequency of the yaw loop"))
    attitude_damping: float = field(default=0.8, metadata=_doc("",
        "damping ratio of the attitude loop"))
    position_bandwidth: float = field(default=2.5, metadata=_doc("rad/s",
        "natural frequency of the position loop (position-hold/trajectory mode only)"))
    position_damping: float = field(default=0.9, metadata=_doc("",
        "damping ratio of the position loop"))
    setpoint_filter: float = field(default=40.0, metadata=_doc("rad/s",
        "critically damped filter on the guidance's acceleration and yaw: its states give the jerk and "
        "snap the desired body rates need"))
    estimator_order: int = field(default=1, metadata=_doc("",
        "r of the wrench observer's (c0/(s + c0))^r"))
    estimator_c0: float = field(default=10.0, metadata=_doc("rad/s",
        "c0 of the wrench observer"))
    rate_hz: int = field(default=1000, metadata=_doc("Hz",
        "the onboard loop's rate (the problem's 1 ms)"))
    wrench_feedforward: bool = field(default=False, metadata=_doc("",
        "subtract the observer's force estimate from the thrust vector (wind, mass error); the landing "
        "mission's windy scenarios compare both"))

    @property
    def max_thrust(self) -> float:
        return 8 * self.thrust_coefficient * self.omega_max ** 2

    @property
    def hover_omega(self) -> float:
        return math.sqrt(self.mass * GRAVITY / (8 * self.thrust_coefficient))


DEFAULTS = OctocopterParams()
_KEYS = {f.name for f in fields(OctocopterParams)}


_pos = rule("> 0", lambda v: v > 0)
_non_negative = rule(">= 0", lambda v: v >= 0)


def _range(lo, hi):
    return rule(f"in [{lo}, {hi}]", lambda v: lo <= v <= hi)


# Cheeseman–Bennett diverges at z/R = 1/4; the clip must stay above it.
_CHECKS = {"omega_min": _non_negative, "gear_height": _range(0.0, 2.0), "ceiling_k2": _non_negative,
           "ground_clip": rule("> 0.25 (the ratio diverges at z/R = 0.25)", lambda v: v > 0.25),
           "inertia": _pos, "estimator_order": _range(1, 200), "rate_hz": _range(100, 10000)}
_CHOICES = {"frame": FRAMES, "controller": CONTROLLERS}


def parse(raw: dict, source: str = "<memory>", *, record: list | None = None) -> OctocopterParams:
    """Validate the raw ``drone.octocopter`` mapping; missing keys take the defaults above.
    ``record``: as in roost.scenario.parse."""
    r = _Reader(source, record)
    base = "drone.octocopter"
    raw = r.mapping({} if raw is None else raw, base, set(), _KEYS, doc="the octocopter's parameters")
    key = lambda k: f"{base}.{k}"
    out = {}
    for f in fields(OctocopterParams):
        k = f.name
        value = raw.get(k, f.default)
        if f.type == "bool":
            out[k] = r.boolean(value, key(k), doc=f.metadata["doc"])
        elif f.type == "str":
            out[k] = r.string(value, key(k), _CHOICES[k], doc=f.metadata["doc"])
        elif f.type == "int":
            out[k] = r.integer(value, key(k), _CHECKS.get(k, _pos), **f.metadata)
        elif f.type.startswith("tuple"):
            out[k] = tuple(float(x) for x in r.vector(value, key(k), 3, _CHECKS.get(k, _pos), **f.metadata))
        else:
            out[k] = r.number(value, key(k), _CHECKS.get(k, _pos), **f.metadata)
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
