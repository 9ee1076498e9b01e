"""The scenario file (docs/scenario.md): schema, loading, and its error messages.

Every run is one YAML file. Anything wrong with it — an unknown key, a missing key, a wrong type, a
value out of range — raises :class:`ScenarioError` whose text names the file and the dotted key, e.g.
``scenarios/x.yaml: aircraft.speed: must be > 0, got -3``. The command line turns it into exit 2.

The loaded scenario is a tree of frozen dataclasses holding plain floats and numpy arrays, so the
maths never sees YAML.
"""

from __future__ import annotations

import math
from dataclasses import asdict, dataclass, field, replace
from pathlib import Path
from typing import Any, Callable

import numpy as np
import yaml

from roost import jsbsim_section
from roost.errors import InputError


class ScenarioError(InputError):
    """A scenario file that cannot be used; the message is one line naming the key."""


# --------------------------------------------------------------------------------------------------
# The schema
# --------------------------------------------------------------------------------------------------


@dataclass(frozen=True)
class Origin:
    lat: float
    lon: float
    alt: float


@dataclass(frozen=True)
class Aircraft:
    x0: float
    y0: float
    z0: float
    psi0: float
    speed: float
    radius: float
    pad_offset: float
    pad_radius: float
    footprint_radius: float
    # How the aircraft flies the loiter (roost.loiter): "circle" at constant ground speed (the
    # idealised problem), "orbit" (the ground circle at constant airspeed in the mean wind, as a loiter
    # autopilot flies it; ψ0 is then the course) or "drift" (a constant-bank turn in the air mass,
    # whose ground track drifts with the mean wind; speed is the airspeed) or "jsbsim" (a JSBSim
    # airframe under our loiter autopilot holds the orbit's ground circle, section ``jsbsim``).
    model: str = "circle"
    # With model jsbsim: its section ``aircraft.jsbsim`` (roost.jsbsim_section), defaults filled in.
    jsbsim: Any = None

    @property
    def q(self) -> np.ndarray:
        """True parameter vector q = (x0, y0, z0, ψ0, v, ρ) (docs/problem.md)."""
        return np.array([self.x0, self.y0, self.z0, self.psi0, self.speed, self.radius])


@dataclass(frozen=True)
class NoiseStd:
    x: float
    y: float
    z: float
    psi: float
    # Optional: σ of the broadcast ground velocity (GLOBAL_POSITION_INT vx, vy, vz), m/s. Absent, the
    # broadcast carries no velocity (zeros) and the estimator uses positions and headings only.
    vx: float | None = None
    vy: float | None = None
    vz: float | None = None

    @property
    def vector(self) -> np.ndarray:
        """σ of the measured channels: (x, y, z, ψ), then (v_x, v_y, v_z) when the velocity is broadcast."""
        if self.has_velocity:
            return np.array([self.x, self.y, self.z, self.psi, self.vx, self.vy, self.vz])
        return np.array([self.x, self.y, self.z, self.psi])

    @property
    def has_velocity(self) -> bool:
        return self.vx is not None


@dataclass(frozen=True)
class History:
    t_start: float
    t_comms_loss: float
    samples: int
    noise_std: NoiseStd
    # Optional, not in the problem set: each sample time moved by U(-jitter, +jitter) × the nominal spacing,
    # for testing the estimator on uneven sampling. 0 gives the evenly spaced history.
    jitter: float = 0.0


@dataclass(frozen=True)
class InitialCov:
    position: np.ndarray  # diagonal of P_r(0), m²
    velocity: np.ndarray  # diagonal of P_v(0), (m/s)²


@dataclass(frozen=True)
class Gps:
    rate_hz: float
    noise_cov: np.ndarray  # R_ε, 3×3, m², mission frame
    # Optional: sim-time windows [start, end) with no fix (GPS dropout).
    dropouts: tuple[tuple[float, float], ...] = ()


@dataclass(frozen=True)
class TargetSensor:
    # The drone's relative sensor of the pad (sitl.target_sensor, roost.target): a downward,
    # gimbal-stabilised camera that sees a fiducial on the pad, or an omnidirectional radio beacon on
    # it. Its frames go to the guidance as LANDING_TARGET. The guidance knows this declared model (its
    # own sensor's spec sheet), never the truth.
    kind: str = "camera"               # camera | beacon
    rate_hz: float = 25.0              # Hz: measurements per second at most, taken on the control ticks
    latency: float = 0.05              # s from the measurement to its arrival at the guidance
    fov: float = 60.0                  # deg, full cone angle about the gimbal axis (straight down); camera
    min_range: float = 0.5             # m
    max_range: float = 30.0            # m
    detection_probability: float = 0.9  # at boresight and close range; falls with range and off-axis angle
    noise_scale: float = 1.0           # × σ = z (0.01 + 0.01 |ω|) + 0.02 m per axis; camera
    outlier_rate: float = 0.0          # false detections per second, uniform in the field of view and range
    range_std: float = 0.5             # m; beacon
    bearing_std: float = 0.02          # rad, azimuth and elevation each; beacon


@dataclass(frozen=True)
class Drone:
    model: str
    position: np.ndarray
    velocity: np.ndarray
    initial_cov: InitialCov
    drag: float
    accel_limit: float
    accel_noise_density: float
    gps: Gps
    # Raw, validated later by sitl.octocopter: only meaningful when model == "octocopter".
    octocopter: dict = field(default_factory=dict)
    # Optional: the relative sensor of the pad; None: none (the history-only problem).
    target_sensor: TargetSensor | None = None


@dataclass(frozen=True)
class Mission:
    t_battery_low: float
    max_touchdown_speed: float


@dataclass(frozen=True)
class Sim:
    duration: float
    physics_rate_hz: int
    control_rate_hz: int


@dataclass(frozen=True)
class Link:
    # Optional: the MAVLink 2 signing key of the guidance ↔ drone link, and the fleet key that signs
    # the aircraft's broadcasts (roost.signing), resolved against the scenario file's folder. The
    # keys themselves never enter the scenario tree.
    signing_key_file: str | None = None
    fleet_key_file: str | None = None


@dataclass(frozen=True)
class Wind:
    # Optional: the air's velocity, mission frame, m/s = mean + gust. The gust is a first-order
    # Gauss–Markov process per axis (stationary std ``gust_std``, correlation time ``gust_tau``), drawn
    # from the run's "wind" stream. The drone feels it through its drag, C_d (v_wind − v): the
    # acceleration C_d v_wind on the point mass, the force m C_d v_wind on the octocopter (sitl.wind).
    mean: np.ndarray                   # m/s
    gust_std: np.ndarray               # m/s per axis (0 allowed: constant wind)
    gust_tau: float                    # s


ESTIMATORS = ("auto", "circle", "drift", "orbit", "schedule")
WIND_COMPENSATIONS = ("aircraft", "none")


@dataclass(frozen=True)
class Disturbance:
    # The drone filter's acceleration-disturbance state d (guidance_service.kalman, roost.pointmass):
    # per axis a first-order Gauss–Markov process, ḋ = −d/τ + √(2/τ) σ η, of correlation time ``tau``
    # and stationary standard deviation ``accel_std``. Its estimate is fed forward. The filter's own
    # tuning, in its own units: for gusts felt through the drag it is C_d × the gusts' σ and their τ.
    tau: tuple[float, float, float]          # s per axis
    accel_std: tuple[float, float, float]    # m/s² per axis; all 0: no disturbance state

    @property
    def active(self) -> bool:
        return any(s > 0 for s in self.accel_std)


@dataclass(frozen=True)
class Guidance:
    # Optional: which loiter model the guidance service fits to the history (roost.loiter);
    # "auto" fits circle, drift and orbit and keeps the one with the smallest BIC (guidance_service.loiter_fit);
    # "schedule" is never chosen automatically (roost.loiter).
    estimator: str = "auto"
    # Optional: how the guidance meets the wind on its own drag. "aircraft": the horizontal wind of the
    # aircraft's fit (drift and orbit models; the same air) is fed forward and into the filter's model;
    # "none": the drone ignores the wind (the feedback alone fights it).
    wind_compensation: str = "aircraft"
    # Optional: the disturbance state of the drone's filter; None: the 6-state filter [r; v].
    disturbance: Disturbance | None = None


@dataclass(frozen=True)
class Scenario:
    name: str
    seed: int
    origin: Origin
    aircraft: Aircraft
    history: History
    drone: Drone
    mission: Mission
    sim: Sim
    source: str = "<memory>"  # where it was loaded from, for messages
    link: Link = Link()
    wind: Wind | None = None           # None: still air
    guidance: Guidance = Guidance()


# --------------------------------------------------------------------------------------------------
# Validation helpers: each takes the raw value and the dotted key, returns the clean value
# --------------------------------------------------------------------------------------------------


@dataclass(frozen=True)
class KeyDoc:
    """One key as the loader reads it: what harness.scenario_doc turns into docs/scenario.md."""

    key: str                    # dotted, e.g. "aircraft.speed"
    kind: str                   # number | integer | string | boolean | list of n numbers | mapping | ...
    doc: str                    # its meaning, in a sentence
    unit: str = ""
    allowed: str = ""           # the range the check enforces ("> 0", "in [0.1, 1000.0]", "one of a, b")
    value: Any = None           # the raw value read (the default, when the key was absent)
    keys: tuple = ()            # for a mapping: ((key, required, present), ...) it accepts


class _Reader:
    """Reads and checks raw values. With ``record`` (a list), it also appends a :class:`KeyDoc` for
    every key it reads: the loader's own reads are the schema's definition, so docs cannot drift."""

    def __init__(self, source: str, record: list | None = None):
        self.source = source
        self.record = record

    def note(self, key: str, kind: str, raw: Any = None, *, doc: str = "", unit: str = "", allowed: str = "",
             keys: tuple = ()) -> None:
        """Document a key (also one read only when present, whose absence has a meaning of its own)."""
        if self.record is not None and "[" not in key:   # an element (key[i]) is its key's, not a key
            self.record.append(KeyDoc(key, kind, doc, unit, allowed, raw, keys))

    def fail(self, key: str, msg: str) -> None:
        raise ScenarioError(f"{self.source}: {key}: {msg}")

    def mapping(self, raw: Any, key: str, required: set[str], optional: set[str] = frozenset(), *,
                doc: str = "") -> dict:
        present = raw if isinstance(raw, dict) else {}
        self.note(key, "mapping", doc=doc,
                  keys=tuple((k, k in required, k in present) for k in sorted(required | set(optional))))
        if not isinstance(raw, dict):
            self.fail(key or "<top>", f"must be a mapping, got {type(raw).__name__}")
        for k in raw:
            if not isinstance(k, str):
                self.fail(key or "<top>", f"keys must be strings, got {k!r}")
            if k not in required and k not in optional:
                self.fail(_join(key, k), "unknown key")
        for k in sorted(required):
            if k not in raw:
                self.fail(_join(key, k), "missing")
        return raw

    def number(self, raw: Any, key: str, check: Callable[[float], str | None] | None = None, *, doc: str = "",
               unit: str = "") -> float:
        self.note(key, "number", raw, doc=doc, unit=unit, allowed=_allowed(check))
        if isinstance(raw, bool) or not isinstance(raw, (int, float)):
            self.fail(key, f"must be a number, got {_show(raw)}")
        value = float(raw)
        if not math.isfinite(value):
            self.fail(key, f"must be finite, got {raw}")
        if check is not None:
            problem = check(value)
            if problem:
                self.fail(key, f"{problem}, got {_fmt(raw)}")
        return value

    def integer(self, raw: Any, key: str, check: Callable[[float], str | None] | None = None, *, doc: str = "",
                unit: str = "") -> int:
        self.note(key, "integer", raw, doc=doc, unit=unit, allowed=_allowed(check))
        if isinstance(raw, bool) or not isinstance(raw, int):
            self.fail(key, f"must be an integer, got {_show(raw)}")
        if check is not None:
            problem = check(raw)
            if problem:
                self.fail(key, f"{problem}, got {raw}")
        return int(raw)

    def boolean(self, raw: Any, key: str, *, doc: str = "") -> bool:
        self.note(key, "boolean", raw, doc=doc, allowed="true, false")
        if not isinstance(raw, bool):
            self.fail(key, f"must be true or false, got {_show(raw)}")
        return raw

    def string(self, raw: Any, key: str, choices: tuple[str, ...] | None = None, *, doc: str = "") -> str:
        self.note(key, "string", raw, doc=doc, allowed=", ".join(choices) if choices else "")
        if not isinstance(raw, str) or not raw:
            self.fail(key, f"must be a non-empty string, got {_show(raw)}")
        if choices is not None and raw not in choices:
            self.fail(key, f"must be one of {', '.join(choices)}, got {raw!r}")
        return raw

    def vector(self, raw: Any, key: str, n: int, check: Callable[[float], str | None] | None = None, *,
               doc: str = "", unit: str = "") -> np.ndarray:
        self.note(key, f"list of {n} numbers", raw, doc=doc, unit=unit, allowed=_allowed(check, "each "))
        if not isinstance(raw, (list, tuple)) or len(raw) != n:
            self.fail(key, f"must be a list of {n} numbers, got {_show(raw)}")
        return np.array([self.number(v, f"{key}[{i}]", check) for i, v in enumerate(raw)])


def rule(text: str, ok: Callable[[float], bool]) -> Callable[[float], str | None]:
    """A check that fails with "must be <text>"; the docs list ``text`` as the allowed range."""
    def check(v: float) -> str | None:
        return None if ok(v) else f"must be {text}"
    check.allowed = text
    return check


def _allowed(check, prefix: str = "") -> str:
    text = getattr(check, "allowed", "")
    return prefix + text if text else ""


def _join(prefix: str, key: str) -> str:
    return f"{prefix}.{key}" if prefix else key


def _show(raw: Any) -> str:
    text = repr(raw)
    return text if len(text) <= 40 else text[:37] + "..."


def _fmt(raw: Any) -> str:
    return str(raw)


_positive = rule("> 0", lambda v: v > 0)
_non_negative = rule(">= 0", lambda v: v >= 0)
_nonzero = rule("non-zero", lambda v: v != 0)


def _between(lo: float, hi: float) -> Callable[[float], str | None]:
    return rule(f"in [{lo}, {hi}]", lambda v: lo <= v <= hi)


# --------------------------------------------------------------------------------------------------
# Loading
# --------------------------------------------------------------------------------------------------

AIRCRAFT_MODELS = ("circle", "orbit", "drift", "jsbsim")
_NOISE_DOC = {
    "x": {"unit": "m", "doc": "σ of the broadcast x"},
    "y": {"unit": "m", "doc": "σ of the broadcast y"},
    "z": {"unit": "m", "doc": "σ of the broadcast z"},
    "psi": {"unit": "rad", "doc": "σ of the broadcast heading"},
    "vx": {"unit": "m/s", "doc": "σ of the broadcast ground velocity's x; absent (with vy, vz): no velocity broadcast"},
    "vy": {"unit": "m/s", "doc": "σ of the broadcast ground velocity's y; all three of vx, vy, vz or none"},
    "vz": {"unit": "m/s", "doc": "σ of the broadcast ground velocity's z; all three of vx, vy, vz or none"},
}
_KEY_FILE_DOC = {
    "signing_key_file": "file of the guidance ↔ drone link's MAVLink 2 signing key (32 raw bytes or 64 hex "
                        "digits), relative to the scenario file; ROOST_SIGNING_KEY / ROOST_SIGNING_KEY_FILE win "
                        "over it; none anywhere: `roost up` makes a fresh key per run",
    "fleet_key_file": "file of the fleet key that signs the aircraft's broadcasts (32 raw bytes or 64 hex "
                      "digits), relative to the scenario file; ROOST_FLEET_KEY / ROOST_FLEET_KEY_FILE win over "
                      "it; ROOST_FLEET_KEY=off: unsigned broadcasts; none anywhere: `roost up` makes a fresh key "
                      "per run",
}
_TOP = {"name", "seed", "origin", "aircraft", "history", "drone", "mission", "sim"}


def parse(raw: Any, source: str = "<memory>", *, record: list | None = None) -> Scenario:
    """Validate a raw YAML tree and build the :class:`Scenario`; ``record`` collects a :class:`KeyDoc`
    for every key read (harness.scenario_doc)."""
    r = _Reader(source, record)
    top = r.mapping(raw, "", _TOP, {"link", "wind", "guidance"}, doc="the scenario: one YAML mapping")

    name = r.string(top["name"], "name", doc="the scenario's name: run directories and Zenoh run names start with it")
    seed = r.integer(top["seed"], "seed", rule("in [0, 2**63)", lambda v: 0 <= v < 2**63),
                     doc="every random draw of the run derives from it (named streams, roost.rng); --seed overrides it")

    o = r.mapping(top["origin"], "origin", {"lat", "lon", "alt"},
                  doc="WGS-84 point that is the mission frame's origin (and the NED origin of every MAVLink position)")
    origin = Origin(
        lat=r.number(o["lat"], "origin.lat", _between(-89.0, 89.0), unit="deg", doc="latitude"),
        lon=r.number(o["lon"], "origin.lon", _between(-180.0, 180.0), unit="deg", doc="longitude"),
        alt=r.number(o["alt"], "origin.alt", _between(-500.0, 9000.0), unit="m", doc="altitude above mean sea level"),
    )

    a = r.mapping(top["aircraft"], "aircraft",
                  {"x0", "y0", "z0", "psi0", "speed", "radius", "pad_offset", "pad_radius", "footprint_radius"},
                  {"model", "jsbsim"},
                  doc="the truth of the loitering aircraft: only the aircraft simulator and the judge read it")
    aircraft = Aircraft(
        x0=r.number(a["x0"], "aircraft.x0", unit="m", doc="x (north) of the aircraft at t = 0, mission frame"),
        y0=r.number(a["y0"], "aircraft.y0", unit="m", doc="y (east) of the aircraft at t = 0"),
        z0=r.number(a["z0"], "aircraft.z0", unit="m", doc="height (up) of the loiter above the origin"),
        psi0=r.number(a["psi0"], "aircraft.psi0", _between(-4 * math.pi, 4 * math.pi), unit="rad",
                       doc="heading at t = 0, from north towards east (the course, for model orbit)"),
        speed=r.number(a["speed"], "aircraft.speed", _positive, unit="m/s",
                        doc="speed v: over the ground for model circle (and jsbsim with aircraft.jsbsim.hold schedule), "
                            "through the air for orbit, drift and jsbsim"),
        radius=r.number(a["radius"], "aircraft.radius", _nonzero, unit="m",
                         doc="signed loiter radius ρ: > 0 turns right (clockwise seen from above), < 0 left"),
        pad_offset=r.number(a["pad_offset"], "aircraft.pad_offset", _non_negative, unit="m",
                             doc="z_l: height of the landing pad above the aircraft's centre"),
        pad_radius=r.number(a["pad_radius"], "aircraft.pad_radius", _positive, unit="m",
                             doc="radius of the pad: a touchdown within it (horizontally) can be a landing"),
        footprint_radius=r.number(a["footprint_radius"], "aircraft.footprint_radius", _positive, unit="m",
                                   doc="how far from the pad the aircraft's body reaches (contact outside the pad there is a miss); >= pad_radius"),
        model=r.string(a.get("model", "circle"), "aircraft.model", AIRCRAFT_MODELS,
                       doc="how the aircraft flies the loiter: circle at constant ground speed, orbit (the ground "
                           "circle at constant airspeed in the mean wind), drift (constant-bank turn in the air "
                           "mass), jsbsim (a JSBSim airframe on the orbit, section aircraft.jsbsim)"),
    )
    if aircraft.footprint_radius < aircraft.pad_radius:
        r.fail("aircraft.footprint_radius", f"must be >= aircraft.pad_radius ({aircraft.pad_radius}), "
                                            f"got {aircraft.footprint_radius}")

    h = r.mapping(top["history"], "history", {"t_start", "t_comms_loss", "samples", "noise_std"}, {"jitter"},
                  doc="the aircraft's broadcasts before comms loss: what the drone receives")
    ns = r.mapping(h["noise_std"], "history.noise_std", {"x", "y", "z", "psi"}, {"vx", "vy", "vz"},
                   doc="standard deviations of the broadcast's additive Gaussian noise, per channel")
    given = [k for k in ("vx", "vy", "vz") if k in ns]
    if given and len(given) < 3:
        missing = next(k for k in ("vx", "vy", "vz") if k not in ns)
        r.fail(f"history.noise_std.{missing}", f"missing (the broadcast velocity needs all of vx, vy, vz; "
                                               f"got {', '.join(given)})")
    if not given:   # no velocity broadcast; the keys are documented all the same
        for k in ("vx", "vy", "vz"):
            r.note(f"history.noise_std.{k}", "number", None, allowed=">= 0", **_NOISE_DOC[k])
    noise = NoiseStd(**{k: r.number(ns[k], f"history.noise_std.{k}", _non_negative, **_NOISE_DOC[k])
                        for k in ("x", "y", "z", "psi", "vx", "vy", "vz") if k in ns})
    history = History(
        t_start=r.number(h["t_start"], "history.t_start", _non_negative, unit="s", doc="time of the first broadcast"),
        t_comms_loss=r.number(h["t_comms_loss"], "history.t_comms_loss", _positive, unit="s",
                               doc="t_c: the last broadcast; nothing is received after it; > t_start"),
        samples=r.integer(h["samples"], "history.samples", rule("in [4, 100000]", lambda v: 4 <= v <= 100_000),
                          doc="N: broadcasts, evenly spaced on [t_start, t_comms_loss]"),
        noise_std=noise,
        jitter=r.number(h.get("jitter", 0.0), "history.jitter", _between(0.0, 0.45), unit="× spacing",
                        doc="each sample time moved by U(−jitter, +jitter) × the nominal spacing (uneven sampling)"),
    )
    if history.t_comms_loss <= history.t_start:
        r.fail("history.t_comms_loss", f"must be > history.t_start ({history.t_start}), got {history.t_comms_loss}")

    d = r.mapping(top["drone"], "drone",
                  {"model", "position", "velocity", "initial_cov", "drag", "accel_limit", "accel_noise_density", "gps"},
                  {"octocopter", "target_sensor"}, doc="the drone: its model, what it believes at t = 0, its GPS")
    ic = r.mapping(d["initial_cov"], "drone.initial_cov", {"position", "velocity"},
                   doc="the initial estimate's covariance; the true start is drawn from it")
    g = r.mapping(d["gps"], "drone.gps", {"rate_hz", "noise_cov"}, {"dropouts"}, doc="the drone's GPS (position only)")
    noise_cov = _covariance(r, g["noise_cov"], "drone.gps.noise_cov")
    dropouts = _windows(r, g.get("dropouts", []), "drone.gps.dropouts")
    octo = d.get("octocopter", {})
    r.note("drone.octocopter", "mapping", doc="the octocopter's parameters (model octocopter), every key optional "
                                              "(sitl.octocopter.params, below)")
    if not isinstance(octo, dict):
        r.fail("drone.octocopter", f"must be a mapping, got {_show(octo)}")
    drone = Drone(
        model=r.string(d["model"], "drone.model", ("point_mass", "octocopter"),
                       doc="the true drone: the point mass ṙ = v, v̇ = u − C_d v, or the eight-rotor rigid body"),
        position=r.vector(d["position"], "drone.position", 3, unit="m",
                          doc="r̂(0), the initial position estimate; the true r(0) ~ N(r̂(0), P_r(0))"),
        velocity=r.vector(d["velocity"], "drone.velocity", 3, unit="m/s",
                          doc="v̂(0), the initial velocity estimate; the true v(0) ~ N(v̂(0), P_v(0))"),
        initial_cov=InitialCov(
            position=r.vector(ic["position"], "drone.initial_cov.position", 3, _non_negative, unit="m²",
                              doc="diagonal of P_r(0)"),
            velocity=r.vector(ic["velocity"], "drone.initial_cov.velocity", 3, _non_negative, unit="(m/s)²",
                              doc="diagonal of P_v(0)"),
        ),
        drag=r.number(d["drag"], "drone.drag", _non_negative, unit="1/s", doc="C_d, the linear drag coefficient"),
        accel_limit=r.number(d["accel_limit"], "drone.accel_limit", _positive, unit="m/s²",
                             doc="bound on the commanded acceleration |u|"),
        accel_noise_density=r.number(d["accel_noise_density"], "drone.accel_noise_density", _non_negative,
                                     unit="m/s²/√Hz", doc="white acceleration noise on the true drone, per axis "
                                                         "(its spectral density is this squared)"),
        gps=Gps(rate_hz=r.number(g["rate_hz"], "drone.gps.rate_hz", _between(0.1, 1000.0), unit="Hz",
                                 doc="GPS fix rate"),
                noise_cov=noise_cov, dropouts=dropouts),
        octocopter=dict(octo),
    )

    m = r.mapping(top["mission"], "mission", {"t_battery_low", "max_touchdown_speed"}, doc="when and how to land")
    mission = Mission(
        t_battery_low=r.number(m["t_battery_low"], "mission.t_battery_low", _non_negative, unit="s",
                               doc="t_w: the battery-low event; the landing starts; >= history.t_comms_loss"),
        max_touchdown_speed=r.number(m["max_touchdown_speed"], "mission.max_touchdown_speed", _positive, unit="m/s",
                                     doc="the fastest touchdown, relative to the pad, that is still a landing"),
    )
    if mission.t_battery_low < history.t_comms_loss:
        r.fail("mission.t_battery_low",
               f"must be >= history.t_comms_loss ({history.t_comms_loss}), got {mission.t_battery_low}")

    s = r.mapping(top["sim"], "sim", {"duration", "physics_rate_hz", "control_rate_hz"}, doc="the simulation's clock")
    sim = Sim(
        duration=r.number(s["duration"], "sim.duration", _positive, unit="s",
                           doc="sim time after which a run without verdict is a timeout; > mission.t_battery_low"),
        physics_rate_hz=r.integer(s["physics_rate_hz"], "sim.physics_rate_hz", _between(1, 100_000), unit="Hz",
                                  doc="the true dynamics' step rate; a multiple of control_rate_hz"),
        control_rate_hz=r.integer(s["control_rate_hz"], "sim.control_rate_hz", _between(1, 10_000), unit="Hz",
                                  doc="the lockstep's tick rate: one guidance setpoint per tick"),
    )
    if sim.physics_rate_hz % sim.control_rate_hz:
        r.fail("sim.physics_rate_hz",
               f"must be a multiple of sim.control_rate_hz ({sim.control_rate_hz}), got {sim.physics_rate_hz}")
    if sim.duration <= mission.t_battery_low:
        r.fail("sim.duration", f"must be > mission.t_battery_low ({mission.t_battery_low}), got {sim.duration}")
    if "target_sensor" in d:
        drone = replace(drone, target_sensor=_target_sensor(r, d["target_sensor"], sim))
    else:
        _target_sensor(r, None, sim)    # documents the section all the same

    wind = _wind(r, top["wind"]) if "wind" in top else None
    if aircraft.model == "orbit" and wind is not None:
        w = float(np.hypot(*wind.mean[:2]))
        if not aircraft.speed > w:
            r.fail("aircraft.speed", f"must be above the mean wind speed ({w:.3g} m/s) for model orbit "
                                     f"(the aircraft must make headway at every course), got {aircraft.speed:g}")
    if "jsbsim" in a and aircraft.model != "jsbsim":
        r.fail("aircraft.jsbsim", f"only with aircraft.model jsbsim, got model {aircraft.model!r}")
    if aircraft.model == "jsbsim":
        aircraft = replace(aircraft, jsbsim=_jsbsim(r, a.get("jsbsim"), aircraft,
                                                    np.zeros(3) if wind is None else wind.mean))
    g = r.mapping(top.get("guidance", {}), "guidance", set(), {"estimator", "wind_compensation", "disturbance"},
                  doc="the guidance service's choices")
    guidance = Guidance(estimator=r.string(g.get("estimator", "auto"), "guidance.estimator", ESTIMATORS,
                                           doc="the loiter model fitted to the history; auto fits circle, drift "
                                               "and orbit and keeps the smallest BIC; schedule is the circle flown "
                                               "on a time schedule in wind (yaw crabbed), for an aircraft known "
                                               "to fly one"),
                        wind_compensation=r.string(g.get("wind_compensation", "aircraft"),
                                                   "guidance.wind_compensation", WIND_COMPENSATIONS,
                                                   doc="how the guidance meets the wind on its own drag: "
                                                       "aircraft feeds the aircraft fit's horizontal wind forward "
                                                       "(and into the filter's model); none ignores it"),
                        disturbance=_disturbance(r, g["disturbance"]) if "disturbance" in g else None)
    return Scenario(name=name, seed=seed, origin=origin, aircraft=aircraft, history=history, drone=drone,
                    mission=mission, sim=sim, source=source, link=_link(r, top.get("link", {}), source),
                    wind=wind, guidance=guidance)


def _wind(r: _Reader, raw: Any) -> Wind:
    w = r.mapping(raw, "wind", {"mean"}, {"gust_std", "gust_tau"},
                  doc="the air's velocity = mean + first-order Gauss–Markov gust per axis; absent: still air")
    speed_ok = rule("within ±40 m/s", lambda v: abs(v) <= 40.0)
    gust_std = r.vector(w.get("gust_std", [0.0, 0.0, 0.0]), "wind.gust_std", 3,
                        rule("in [0, 20] m/s", lambda v: 0.0 <= v <= 20.0), unit="m/s",
                        doc="stationary standard deviation of the gust, per axis (0: constant wind)")
    if "gust_tau" not in w and gust_std.any():
        r.fail("wind.gust_tau", "missing (needed when wind.gust_std is non-zero)")
    return Wind(mean=r.vector(w["mean"], "wind.mean", 3, speed_ok, unit="m/s", doc="mean wind, mission frame"),
                gust_std=gust_std,
                gust_tau=r.number(w.get("gust_tau", 1.0), "wind.gust_tau", _positive, unit="s",
                                  doc="correlation time of the gust; needed when gust_std is non-zero"))


def _disturbance(r: _Reader, raw: Any) -> Disturbance:
    d = r.mapping(raw, "guidance.disturbance", {"tau", "accel_std"},
                  doc="an acceleration-disturbance state in the drone's filter, per axis first-order "
                      "Gauss–Markov, its estimate fed forward, and the final metre's contact rule on its velocity "
                      "covariance (docs/wind.md); absent: the 6-state filter")
    tau = r.vector(d["tau"], "guidance.disturbance.tau", 3, rule("in (0, 1000] s", lambda v: 0.0 < v <= 1000.0),
                   unit="s", doc="correlation time of the disturbance, per axis (for gusts: wind.gust_tau)")
    std = r.vector(d["accel_std"], "guidance.disturbance.accel_std", 3,
                   rule("in [0, 10] m/s²", lambda v: 0.0 <= v <= 10.0), unit="m/s²",
                   doc="stationary standard deviation of the disturbance, per axis (for gusts felt through "
                       "the drag: drone.drag × wind.gust_std); all 0: no disturbance state")
    return Disturbance(tau=tuple(float(v) for v in tau), accel_std=tuple(float(v) for v in std))


_SENSOR_KEYS = {"kind", "rate_hz", "latency", "fov", "min_range", "max_range", "detection_probability",
                "noise_scale", "outlier_rate", "range_std", "bearing_std"}
_CAMERA_ONLY, _BEACON_ONLY = ("fov", "noise_scale"), ("range_std", "bearing_std")


def _target_sensor(r: _Reader, raw: Any, sim: Sim) -> TargetSensor | None:
    """``drone.target_sensor``: validated into a :class:`TargetSensor`; ``raw`` None documents the keys
    (with their defaults) and returns None."""
    key = "drone.target_sensor"
    doc = ("the drone's relative sensor of the pad, sent to the guidance as LANDING_TARGET "
           "(docs/protocol.md); absent: none, the history-only problem")
    if raw is None:
        r.note(key, "mapping", doc=doc, keys=tuple((k, False, False) for k in sorted(_SENSOR_KEYS)))
        m = {}
    else:
        m = r.mapping(raw, key, set(), _SENSOR_KEYS, doc=doc)
    dflt = TargetSensor()
    kind = r.string(m.get("kind", dflt.kind), f"{key}.kind", ("camera", "beacon"),
                         doc="camera: a downward gimbal-stabilised camera seeing a fiducial on the pad; beacon: an "
                             "omnidirectional radio beacon on the pad giving range and bearing")
    for k in _CAMERA_ONLY if kind == "beacon" else _BEACON_ONLY:
        if k in m:
            r.fail(f"{key}.{k}", f"only with kind {'camera' if kind == 'beacon' else 'beacon'}, got kind {kind!r}")

    def num(k: str, check, unit: str, text: str) -> float:
        return r.number(m.get(k, getattr(dflt, k)), f"{key}.{k}", check, unit=unit, doc=text)

    rate = sim.control_rate_hz
    out = TargetSensor(
        kind=kind,
        rate_hz=num("rate_hz", rule("in (0, sim.control_rate_hz]", lambda v: 0 < v <= rate), "Hz",
                    "measurements per second at most; each is taken at the first control tick at or after its "
                    "slot k / rate_hz (a divisor of sim.control_rate_hz gives an even spacing)"),
        latency=num("latency", _between(0.0, 2.0), "s",
                    "from the measurement to its arrival at the guidance; the frame arrives at the first tick at or "
                    "after measurement + latency, and carries the measurement's time"),
        fov=num("fov", rule("in (0, 180)", lambda v: 0 < v < 180), "deg",
                "full cone angle of the camera about its gimbal axis (stabilised, straight down); camera only"),
        min_range=num("min_range", _between(0.0, 1000.0), "m", "closest range at which the pad is detected"),
        max_range=num("max_range", _between(0.1, 5000.0), "m",
                      "farthest range at which the pad is detected; > min_range"),
        detection_probability=num("detection_probability", _between(0.0, 1.0), "",
                                  "probability of a detection per frame at boresight and close range; it falls "
                                  "with range and off-axis angle (sitl.target_sensor)"),
        noise_scale=num("noise_scale", rule("in (0, 100]", lambda v: 0 < v <= 100), "× model",
                        "multiplies the camera's σ = z (0.01 + 0.01 |ω|) + 0.02 m per axis (z the height above the "
                        "pad, |ω| the body rate); camera only"),
        outlier_rate=num("outlier_rate", rule("in [0, rate_hz]", lambda v: v >= 0), "1/s",
                         "false detections per second, uniform in the field of view (the beacon: in the sphere) and "
                         "the range; a frame with one reports it instead of the pad"),
        range_std=num("range_std", rule("in (0, 100]", lambda v: 0 < v <= 100), "m", "σ of the beacon's range; beacon only"),
        bearing_std=num("bearing_std", rule("in (0, 1]", lambda v: 0 < v <= 1), "rad",
                        "σ of the beacon's azimuth and of its elevation; beacon only"),
    )
    if raw is None:
        return None
    if out.max_range <= out.min_range:
        r.fail(f"{key}.max_range", f"must be > {key}.min_range ({out.min_range:g}), got {out.max_range:g}")
    if out.outlier_rate > out.rate_hz:
        r.fail(f"{key}.outlier_rate", f"must be in [0, rate_hz] ({out.rate_hz:g}), got {out.outlier_rate:g}")
    return out


def _link(r: _Reader, raw: Any, source: str) -> Link:
    from roost import signing
    lk = r.mapping(raw, "link", set(), {"signing_key_file", "fleet_key_file"},
                  doc="the keys that sign the command link and the aircraft's broadcasts")
    files = {}
    for name in ("signing_key_file", "fleet_key_file"):
        r.note(f"link.{name}", "string", doc=_KEY_FILE_DOC[name])
        if name not in lk:
            continue
        path = Path(r.string(lk[name], f"link.{name}", doc=_KEY_FILE_DOC[name])).expanduser()
        if not path.is_absolute() and source != "<memory>":
            path = Path(source).parent / path
        try:
            signing.read_key(path, "key")
        except signing.SigningKeyError as exc:
            r.fail(f"link.{name}", str(exc).removeprefix("key: "))
        files[name] = str(path.resolve())
    return Link(**files)


def _covariance(r: _Reader, raw: Any, key: str) -> np.ndarray:
    r.note(key, "3×3 list of lists", raw, unit="m²", allowed="symmetric, positive definite",
           doc="R_ε, the covariance of the GPS fix's noise, mission frame")
    if not isinstance(raw, (list, tuple)) or len(raw) != 3:
        r.fail(key, f"must be a 3×3 list of lists, got {_show(raw)}")
    m = np.array([r.vector(row, f"{key}[{i}]", 3) for i, row in enumerate(raw)])
    if not np.allclose(m, m.T, rtol=0, atol=1e-12):
        r.fail(key, "must be symmetric")
    if np.linalg.eigvalsh(m).min() <= 0:
        r.fail(key, "must be positive definite")
    return m


def _jsbsim(r: _Reader, raw: Any, aircraft: Aircraft, wind_mean) -> jsbsim_section.JsbsimLoiter:
    """Validate ``aircraft.jsbsim`` and the bank its loiter needs; the airframe's own limits (stall,
    top level speed) need its flight model and are checked by sitl/jsbsim_aircraft/airframe.py."""
    js = jsbsim_section
    key = "aircraft.jsbsim"
    raw = {} if raw is None else raw
    m = r.mapping(raw, key, set(), {"aircraft", "turbulence", "max_bank", "hold"},
                  doc="the JSBSim airframe under our loiter autopilot (aircraft.model jsbsim only)")
    try:
        names = js.available()
    except js.MissingPackage as exc:
        r.fail(key, str(exc))
    name = m.get("aircraft", js.DEFAULT_AIRCRAFT)
    r.note(f"{key}.aircraft", "string", name, allowed="an aircraft the jsbsim package ships",
           doc="the JSBSim aircraft model; its lift curve sets the stall check")
    if not isinstance(name, str) or name not in names:
        r.fail(f"{key}.aircraft", f"unknown aircraft {name!r}; the jsbsim package ships: {', '.join(names)}")
    spec = js.JsbsimLoiter(
        aircraft=name,
        turbulence=r.string(m.get("turbulence", "none"), f"{key}.turbulence", tuple(js.TURBULENCE),
                            doc="MIL-F-8785C turbulence severity"),
        max_bank=r.number(m.get("max_bank", 30.0), f"{key}.max_bank",
                          rule(f"in (0, {js.MAX_BANK_LIMIT:g}]", lambda v: 0 < v <= js.MAX_BANK_LIMIT), unit="deg",
                          doc="the autopilot's bank limit; the loiter's steady bank must fit within a share of it"),
        hold=r.string(m.get("hold", "airspeed"), f"{key}.hold", js.HOLDS,
                      doc="what the autopilot holds along the circle: airspeed (aircraft.speed is the airspeed; "
                          "the ground speed varies in wind) or schedule (aircraft.speed is the ground speed; "
                          "it flies where the circle model of the same keys puts it at t, the airspeed varies)"),
    )
    v = aircraft.speed
    w = math.hypot(float(wind_mean[0]), float(wind_mean[1]))
    if spec.hold == "schedule":
        bank = math.degrees(float(js.schedule_needs(v, wind_mean, aircraft.radius)[3].max()))
        needs = f"a {bank:.1f}° bank on schedule (V_g² / (g |ρ| cos κ) with V_g = {v:g} m/s, |w| = {w:g} m/s)"
    else:
        if not v > w:
            r.fail("aircraft.speed", f"airspeed must exceed the mean wind speed ({w:g} m/s) with model jsbsim, got {v:g}")
        bank = math.degrees(js.steady_bank(v, w, aircraft.radius))
        needs = (f"a {bank:.1f}° bank downwind ((v + |w|)² / (g |ρ|) with v = {v:g} m/s, "
                 f"|w| = {w:g} m/s)")
    if bank > js.BANK_SHARE * spec.max_bank:
        r.fail("aircraft.radius", f"the loiter needs {needs}, more than {js.BANK_SHARE:g} × aircraft.jsbsim.max_bank "
                                  f"({spec.max_bank:g}°), got {aircraft.radius:g}")
    return spec


def _windows(r: _Reader, raw: Any, key: str) -> tuple[tuple[float, float], ...]:
    r.note(key, "list of [start, end] pairs", raw, unit="s", allowed="each >= 0, end > start",
           doc="sim-time windows [start, end) without a GPS fix (dropouts)")
    if not isinstance(raw, (list, tuple)):
        r.fail(key, f"must be a list of [start, end] pairs, got {_show(raw)}")
    out = []
    for i, w in enumerate(raw):
        v = r.vector(w, f"{key}[{i}]", 2, _non_negative)
        if v[1] <= v[0]:
            r.fail(f"{key}[{i}]", f"end must be > start, got {list(v)}")
        out.append((float(v[0]), float(v[1])))
    return tuple(out)


def load(path: str | Path) -> Scenario:
    """Load and validate a scenario file; a bare name such as ``scenario1`` looks in ``scenarios/``."""
    return parse(read_raw(path), str(path))


def read_raw(path: str | Path) -> Any:
    """The scenario file's YAML tree, not yet validated (``parse`` does that)."""
    p = resolve(path)
    try:
        text = p.read_text()
    except OSError as exc:
        raise ScenarioError(f"{path}: cannot read: {exc.strerror or exc}") from None
    try:
        raw = yaml.safe_load(text)
    except yaml.YAMLError as exc:
        mark = getattr(exc, "problem_mark", None)
        where = f"line {mark.line + 1}: " if mark is not None else ""
        problem = getattr(exc, "problem", None) or str(exc).splitlines()[0]
        raise ScenarioError(f"{path}: {where}not valid YAML: {problem}") from None
    return raw


def resolve(path: str | Path) -> Path:
    p = Path(path)
    if p.exists() or p.suffix:
        return p
    for candidate in (Path("scenarios") / f"{p}.yaml", _BUNDLED / f"{p}.yaml"):
        if candidate.exists():
            return candidate
    return p


_BUNDLED = Path(__file__).resolve().parent.parent / "scenarios"


def to_dict(scn: Scenario) -> dict:
    """The scenario as a plain YAML-able tree (written into every run directory)."""
    d = scn.drone
    out = {
        "name": scn.name,
        "seed": scn.seed,
        "origin": {"lat": scn.origin.lat, "lon": scn.origin.lon, "alt": scn.origin.alt},
        "aircraft": {k: getattr(scn.aircraft, k) for k in
                     ("x0", "y0", "z0", "psi0", "speed", "radius", "pad_offset", "pad_radius", "footprint_radius")},
        "history": {"t_start": scn.history.t_start, "t_comms_loss": scn.history.t_comms_loss,
                    "samples": scn.history.samples,
                    "noise_std": {k: getattr(scn.history.noise_std, k) for k in ("x", "y", "z", "psi", "vx", "vy", "vz")
                                  if getattr(scn.history.noise_std, k) is not None}},
        "drone": {"model": d.model, "position": d.position.tolist(), "velocity": d.velocity.tolist(),
                  "initial_cov": {"position": d.initial_cov.position.tolist(),
                                  "velocity": d.initial_cov.velocity.tolist()},
                  "drag": d.drag, "accel_limit": d.accel_limit, "accel_noise_density": d.accel_noise_density,
                  "gps": {"rate_hz": d.gps.rate_hz, "noise_cov": d.gps.noise_cov.tolist()}},
        "mission": {"t_battery_low": scn.mission.t_battery_low,
                    "max_touchdown_speed": scn.mission.max_touchdown_speed},
        "sim": {"duration": scn.sim.duration, "physics_rate_hz": scn.sim.physics_rate_hz,
                "control_rate_hz": scn.sim.control_rate_hz},
    }
    if scn.aircraft.model != "circle":
        out["aircraft"]["model"] = scn.aircraft.model
    if scn.guidance != Guidance():
        out["guidance"] = {"estimator": scn.guidance.estimator,
                           "wind_compensation": scn.guidance.wind_compensation}
        if scn.guidance.disturbance is not None:
            out["guidance"]["disturbance"] = {"tau": list(scn.guidance.disturbance.tau),
                                              "accel_std": list(scn.guidance.disturbance.accel_std)}
    if scn.aircraft.jsbsim is not None:
        out["aircraft"]["jsbsim"] = scn.aircraft.jsbsim.as_dict()
    if scn.history.jitter:
        out["history"]["jitter"] = scn.history.jitter
    if d.gps.dropouts:
        out["drone"]["gps"]["dropouts"] = [list(w) for w in d.gps.dropouts]
    if d.octocopter:
        out["drone"]["octocopter"] = d.octocopter
    if d.target_sensor is not None:
        other = _BEACON_ONLY if d.target_sensor.kind == "camera" else _CAMERA_ONLY
        out["drone"]["target_sensor"] = {k: v for k, v in asdict(d.target_sensor).items() if k not in other}
    link = {name: getattr(scn.link, name) for name in ("signing_key_file", "fleet_key_file")
            if getattr(scn.link, name)}
    if link:
        out["link"] = link
    if scn.wind is not None:
        out["wind"] = {"mean": scn.wind.mean.tolist(), "gust_std": scn.wind.gust_std.tolist(),
                       "gust_tau": scn.wind.gust_tau}
    return out
