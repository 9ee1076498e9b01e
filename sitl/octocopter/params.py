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
from dataclasses import dataclass
from typing import Annotated, Literal, get_args

from roost import schema
from roost.schema import FORBID, Key, Rule, ScenarioError, interval, non_negative, positive
from sitl.octocopter.rigidbody import GRAVITY

Controller = Literal["geometric", "hierarchical", "passivity"]
Frame = Literal["plus", "x"]
CONTROLLERS = get_args(Controller)
FRAMES = get_args(Frame)
# Cheeseman–Bennett diverges at z/R = 1/4; the clip must stay above it.
_ABOVE_DIVERGENCE = Rule("> 0.25 (the ratio diverges at z/R = 0.25)", lambda v: v > 0.25, {"exclusiveMinimum": 0.25})


@dataclass(frozen=True)
class OctocopterParams:
    """The ``drone.octocopter`` section: every key optional, each declared once (roost.schema)."""

    __pydantic_config__ = FORBID

    mass: Annotated[float, Key(
        "the vehicle's true mass (the problem's nominal mass)", "kg", positive)] = 1.5
    inertia: Annotated[tuple[float, float, float], Key(
        "diagonal of the body inertia: eight 50 g motors on 0.25 m arms (Σ m r² = 0.025 about z, half "
        "that about x, y) plus a 0.9 kg core", "kg·m²", positive)] = (0.021, 0.021, 0.037)
    frame: Annotated[Frame, Key(
        "plus: arm 1 along body x (the problem's); x turns every arm by 22.5° so body x bisects arms 1 "
        "and 8", "")] = "plus"
    arm_length: Annotated[float, Key(
        "rotor hub distance from the centre (adjacent hubs 0.19 m apart > 2 × rotor_radius)", "m", positive)] = 0.25
    rotor_radius: Annotated[float, Key(
        "propeller radius R, the ground effect's length scale (7-inch propeller)", "m", positive)] = 0.09
    thrust_coefficient: Annotated[float, Key(
        "c_T: a rotor's thrust c_T ω² (3.7 N per rotor at omega_max: 29.6 N in all)", "N·s²", positive)] = 3.7e-6
    torque_coefficient: Annotated[float, Key(
        "c_Q: a rotor's drag torque c_Q ω² (c_Q / c_T = 16 mm, typical of 7–10 inch propellers)", "N·m·s²", positive)] = 6.0e-8
    omega_min: Annotated[float, Key(
        "idle rotor speed (≈ 950 rpm); < omega_max, idle thrust < 0.8 × the weight", "rad/s", non_negative)] = 100.0
    omega_max: Annotated[float, Key(
        "full rotor speed (≈ 9500 rpm); full thrust >= 1.2 × the weight", "rad/s", positive)] = 1000.0
    motor_time_constant: Annotated[float, Key(
        "first-order ESC + motor lag; >= one loop period", "s", positive)] = 0.02
    ground_clip: Annotated[float, Key(
        "z/R below which the ground-effect ratio is held (Cheeseman–Bennett diverges at 0.25)", "", _ABOVE_DIVERGENCE)] = 0.5
    gear_height: Annotated[float, Key(
        "rotor plane above the landing gear's feet (the point the judge sees touch down): z/R = 1.1 at "
        "contact, a 5 % ground-effect cushion", "m", interval(0.0, 2.0))] = 0.1
    ceiling_k1: Annotated[float, Key(
        "ceiling-effect coefficient k1: 16 makes the ceiling ratio the image-method mirror of "
        "Cheeseman–Bennett's", "", positive)] = 16.0
    ceiling_k2: Annotated[float, Key(
        "ceiling-effect coefficient k2 (the problem leaves k1, k2 to tune)", "m", non_negative)] = 0.0
    controller: Annotated[Controller, Key(
        "the attitude/position law that tracks the guidance's acceleration setpoint", "")] = "geometric"
    attitude_bandwidth: Annotated[float, Key(
        "natural frequency of the attitude loop, below the 50 rad/s motor bandwidth", "rad/s", positive)] = 14.0
    yaw_bandwidth: Annotated[float, Key(
        "natural frequency of the yaw loop", "rad/s", positive)] = 5.0
    attitude_damping: Annotated[float, Key(
        "damping ratio of the attitude loop", "", positive)] = 0.8
    position_bandwidth: Annotated[float, Key(
        "natural frequency of the position loop (position-hold/trajectory mode only)", "rad/s", positive)] = 2.5
    position_damping: Annotated[float, Key(
        "damping ratio of the position loop", "", positive)] = 0.9
    setpoint_filter: Annotated[float, Key(
        "critically damped filter on the guidance's acceleration and yaw: its states give the jerk and "
        "snap the desired body rates need", "rad/s", positive)] = 40.0
    estimator_order: Annotated[int, Key(
        "r of the wrench observer's (c0/(s + c0))^r", "", interval(1, 200))] = 1
    estimator_c0: Annotated[float, Key(
        "c0 of the wrench observer", "rad/s", positive)] = 10.0
    rate_hz: Annotated[int, Key(
        "the onboard loop's rate (the problem's 1 ms)", "Hz", interval(100, 10000))] = 1000
    wrench_feedforward: Annotated[bool, Key(
        "subtract the observer's force estimate from the thrust vector (wind, mass error); the landing "
        "mission's windy scenarios compare both", "")] = False

    @property
    def max_thrust(self) -> float:
        return 8 * self.thrust_coefficient * self.omega_max ** 2

    @property
    def hover_omega(self) -> float:
        return math.sqrt(self.mass * GRAVITY / (8 * self.thrust_coefficient))


DEFAULTS = OctocopterParams()
SECTION = "drone.octocopter"


def parse(raw: dict | None, source: str = "<memory>") -> OctocopterParams:
    """Validate the raw ``drone.octocopter`` mapping (missing keys take the defaults above), then the
    checks that relate its keys."""
    p = schema.parse(OctocopterParams, {} if raw is None else raw, source, SECTION)

    def fail(key: str, msg: str):
        raise ScenarioError(f"{source}: {SECTION}.{key}: {msg}")

    if p.omega_min >= p.omega_max:
        fail("omega_min", f"must be < omega_max ({p.omega_max}), got {p.omega_min}")
    Jx, Jy, Jz = p.inertia
    if Jx + Jy < Jz or Jy + Jz < Jx or Jz + Jx < Jy:
        fail("inertia", f"must satisfy the triangle inequality of a rigid body, got {list(p.inertia)}")
    if p.rotor_radius >= p.arm_length * math.sin(math.pi / 8):
        fail("rotor_radius", f"must be < arm_length·sin(22.5°) = {p.arm_length * math.sin(math.pi / 8):.4g} "
                             f"(neighbouring propellers would overlap), got {p.rotor_radius}")
    hover = p.mass * GRAVITY
    if p.max_thrust < 1.2 * hover:
        fail("thrust_coefficient", f"gives {p.max_thrust:.3g} N at omega_max, below 1.2 × the weight "
                                   f"({1.2 * hover:.3g} N), got {p.thrust_coefficient}")
    if 8 * p.thrust_coefficient * p.omega_min ** 2 > 0.8 * hover:
        fail("omega_min", f"idle thrust must be < 0.8 × the weight, got {p.omega_min}")
    if p.motor_time_constant * p.rate_hz < 1:
        fail("motor_time_constant", f"must be >= one loop period ({1 / p.rate_hz} s), got {p.motor_time_constant}")
    return p


__all__ = ["OctocopterParams", "DEFAULTS", "parse", "ScenarioError", "CONTROLLERS", "FRAMES"]
