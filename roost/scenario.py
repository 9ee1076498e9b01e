"""The scenario file (docs/scenario.md): its keys, loading, and the checks across keys.

Every run is one YAML file. Each key is declared once, as a field of the frozen dataclasses below: its
type and default are the field's, its meaning, unit and range its :class:`~roost.schema.Key`. The
parser, the JSON Schema (``roost scenario-schema``), docs/scenario.md (``roost scenario-doc``) and
:func:`to_dict` all derive from that declaration (roost.schema). Anything wrong with a file — an
unknown key, a missing key, a wrong type, a value out of range, two keys that contradict each other —
raises :class:`ScenarioError` whose one line names the file, the dotted key, the rule and the value,
e.g. ``scenarios/x.yaml: aircraft.speed: must be > 0, got -3``. The command line turns it into exit 2.

The rules that relate two keys are all in :func:`_checked`. The octocopter's section
(``drone.octocopter``) is declared and checked by sitl.octocopter.params; here it stays the raw
mapping, and harness.scenario_doc splices its declaration into the docs and the JSON Schema.

The loaded scenario is a tree of frozen dataclasses holding plain floats and numpy arrays, so the
maths never sees YAML.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field, replace
from pathlib import Path
from typing import Annotated, Any, Literal, get_args

import numpy as np
import yaml

from roost import jsbsim_section, schema
from roost.jsbsim_section import JsbsimLoiter
from roost.schema import FORBID, FORBID_VALIDATING_DEFAULTS, Key, NotAKey, Rule, ScenarioError, interval, non_negative, nonzero, positive

AircraftModel = Literal["circle", "orbit", "drift", "jsbsim"]
DroneModel = Literal["point_mass", "octocopter"]
Estimator = Literal["auto", "circle", "drift", "orbit", "schedule"]
WindCompensation = Literal["aircraft", "none"]
SensorKind = Literal["camera", "beacon"]
AIRCRAFT_MODELS = get_args(AircraftModel)
ESTIMATORS = get_args(Estimator)
WIND_COMPENSATIONS = get_args(WindCompensation)

# The numpy fields, as the maths reads them; their Key gives the shape the file must have.
Vector = np.ndarray
Matrix = np.ndarray


@dataclass(frozen=True)
class Origin:
    __pydantic_config__ = FORBID

    lat: Annotated[float, Key("latitude", "deg", interval(-89.0, 89.0))]
    lon: Annotated[float, Key("longitude", "deg", interval(-180.0, 180.0))]
    alt: Annotated[float, Key("altitude above mean sea level", "m", interval(-500.0, 9000.0))]


@dataclass(frozen=True)
class Aircraft:
    __pydantic_config__ = FORBID

    x0: Annotated[float, Key("x (north) of the aircraft at t = 0, mission frame", "m")]
    y0: Annotated[float, Key("y (east) of the aircraft at t = 0", "m")]
    z0: Annotated[float, Key("height (up) of the loiter above the origin", "m")]
    psi0: Annotated[float, Key("heading at t = 0, from north towards east (the course, for model orbit)", "rad",
                               interval(-4 * math.pi, 4 * math.pi))]
    speed: Annotated[float, Key("speed v: over the ground for model circle (and jsbsim with aircraft.jsbsim.hold "
                                "schedule), through the air for orbit, drift and jsbsim", "m/s", positive)]
    radius: Annotated[float, Key("signed loiter radius ρ: > 0 turns right (clockwise seen from above), < 0 left",
                                 "m", nonzero)]
    pad_offset: Annotated[float, Key("z_l: height of the landing pad above the aircraft's centre", "m", non_negative)]
    pad_radius: Annotated[float, Key("radius of the pad: a touchdown within it (horizontally) can be a landing", "m",
                                     positive)]
    footprint_radius: Annotated[float, Key("how far from the pad the aircraft's body reaches (contact outside the "
                                           "pad there is a miss); >= pad_radius", "m", positive)]
    # How the aircraft flies the loiter (roost.loiter); ψ0 is the course for orbit, speed the airspeed
    # for orbit, drift and jsbsim.
    model: Annotated[AircraftModel, Key(
        "how the aircraft flies the loiter: circle at constant ground speed, orbit (the ground circle at constant "
        "airspeed in the mean wind), drift (constant-bank turn in the air mass), jsbsim (a JSBSim airframe on the "
        "orbit, section aircraft.jsbsim)")] = "circle"
    # With model jsbsim the section, its defaults filled in when absent (_checked).
    jsbsim: Annotated[JsbsimLoiter | None, Key(
        "the JSBSim airframe under our loiter autopilot (aircraft.model jsbsim only)")] = None

    @property
    def q(self) -> np.ndarray:
        """True parameter vector q = (x0, y0, z0, ψ0, v, ρ) (docs/problem.md)."""
        return np.array([self.x0, self.y0, self.z0, self.psi0, self.speed, self.radius])


@dataclass(frozen=True)
class NoiseStd:
    __pydantic_config__ = FORBID

    x: Annotated[float, Key("σ of the broadcast x", "m", non_negative)]
    y: Annotated[float, Key("σ of the broadcast y", "m", non_negative)]
    z: Annotated[float, Key("σ of the broadcast z", "m", non_negative)]
    psi: Annotated[float, Key("σ of the broadcast heading", "rad", non_negative)]
    # The broadcast ground velocity (GLOBAL_POSITION_INT vx, vy, vz): all three or none; none, the
    # broadcast carries zeros and the estimator uses positions and headings only.
    vx: Annotated[float | None, Key("σ of the broadcast ground velocity's x; absent (with vy, vz): no velocity "
                                    "broadcast", "m/s", non_negative)] = None
    vy: Annotated[float | None, Key("σ of the broadcast ground velocity's y; all three of vx, vy, vz or none",
                                    "m/s", non_negative)] = None
    vz: Annotated[float | None, Key("σ of the broadcast ground velocity's z; all three of vx, vy, vz or none",
                                    "m/s", non_negative)] = None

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
    __pydantic_config__ = FORBID

    t_start: Annotated[float, Key("time of the first broadcast", "s", non_negative)]
    t_comms_loss: Annotated[float, Key("t_c: the last broadcast; nothing is received after it; > t_start", "s",
                                       positive)]
    samples: Annotated[int, Key("N: broadcasts, evenly spaced on [t_start, t_comms_loss]", "", interval(4, 100_000))]
    noise_std: Annotated[NoiseStd, Key("standard deviations of the broadcast's additive Gaussian noise, per channel")]
    # Not in the problem set: uneven sampling for testing the estimator; 0, the evenly spaced history.
    jitter: Annotated[float, Key("each sample time moved by U(−jitter, +jitter) × the nominal spacing (uneven "
                                 "sampling)", "× spacing", interval(0.0, 0.45))] = 0.0


@dataclass(frozen=True)
class InitialCov:
    __pydantic_config__ = FORBID

    position: Annotated[Vector, Key("diagonal of P_r(0)", "m²", non_negative, shape=(3,))]
    velocity: Annotated[Vector, Key("diagonal of P_v(0)", "(m/s)²", non_negative, shape=(3,))]


@dataclass(frozen=True)
class Gps:
    __pydantic_config__ = FORBID

    rate_hz: Annotated[float, Key("GPS fix rate", "Hz", interval(0.1, 1000.0))]
    noise_cov: Annotated[Matrix, Key("R_ε, the covariance of the GPS fix's noise, mission frame", "m²",
                                     allowed="symmetric, positive definite", shape=(3, 3))]
    dropouts: Annotated[tuple[tuple[float, float], ...], Key(
        "sim-time windows [start, end) without a GPS fix (dropouts)", "s", non_negative,
        allowed="each >= 0, end > start")] = ()


@dataclass(frozen=True)
class TargetSensor:
    """The drone's relative sensor of the pad (sitl.target_sensor, roost.target): a downward,
    gimbal-stabilised camera that sees a fiducial on the pad, or an omnidirectional radio beacon on it.
    Its frames go to the guidance as LANDING_TARGET. The guidance knows this declared model (its own
    sensor's spec sheet), never the truth."""

    __pydantic_config__ = FORBID

    kind: Annotated[SensorKind, Key(
        "camera: a downward gimbal-stabilised camera seeing a fiducial on the pad; beacon: an omnidirectional radio "
        "beacon on the pad giving range and bearing")] = "camera"
    rate_hz: Annotated[float, Key(
        "measurements per second at most; each is taken at the first control tick at or after its slot k / rate_hz "
        "(a divisor of sim.control_rate_hz gives an even spacing)", "Hz", positive,
        allowed="in (0, sim.control_rate_hz]")] = 25.0
    latency: Annotated[float, Key(
        "from the measurement to its arrival at the guidance; the frame arrives at the first tick at or after "
        "measurement + latency, and carries the measurement's time", "s", interval(0.0, 2.0))] = 0.05
    fov: Annotated[float, Key(
        "full cone angle of the camera about its gimbal axis (stabilised, straight down); camera only", "deg",
        interval(0, 180, open_lo=True, open_hi=True))] = 60.0
    min_range: Annotated[float, Key("closest range at which the pad is detected", "m", interval(0.0, 1000.0))] = 0.5
    max_range: Annotated[float, Key("farthest range at which the pad is detected; > min_range", "m",
                                    interval(0.1, 5000.0))] = 30.0
    detection_probability: Annotated[float, Key(
        "probability of a detection per frame at boresight and close range; it falls with range and off-axis angle "
        "(sitl.target_sensor)", "", interval(0.0, 1.0))] = 0.9
    noise_scale: Annotated[float, Key(
        "multiplies the camera's σ = z (0.01 + 0.01 |ω|) + 0.02 m per axis (z the height above the pad, |ω| the "
        "body rate); camera only", "× model", interval(0, 100, open_lo=True))] = 1.0
    outlier_rate: Annotated[float, Key(
        "false detections per second, uniform in the field of view (the beacon: in the sphere) and the range; a "
        "frame with one reports it instead of the pad", "1/s", non_negative, allowed="in [0, rate_hz]")] = 0.0
    range_std: Annotated[float, Key("σ of the beacon's range; beacon only", "m",
                                    interval(0, 100, open_lo=True))] = 0.5
    bearing_std: Annotated[float, Key("σ of the beacon's azimuth and of its elevation; beacon only", "rad",
                                      interval(0, 1, open_lo=True))] = 0.02


# The keys of one kind of sensor only: given with the other kind, an error (_checked).
_ONLY = {"camera": ("fov", "noise_scale"), "beacon": ("range_std", "bearing_std")}


@dataclass(frozen=True)
class Drone:
    __pydantic_config__ = FORBID

    model: Annotated[DroneModel, Key(
        "the true drone: the point mass ṙ = v, v̇ = u − C_d v, or the eight-rotor rigid body")]
    position: Annotated[Vector, Key("r̂(0), the initial position estimate; the true r(0) ~ N(r̂(0), P_r(0))", "m",
                                    shape=(3,))]
    velocity: Annotated[Vector, Key("v̂(0), the initial velocity estimate; the true v(0) ~ N(v̂(0), P_v(0))", "m/s",
                                    shape=(3,))]
    initial_cov: Annotated[InitialCov, Key("the initial estimate's covariance; the true start is drawn from it")]
    drag: Annotated[float, Key("C_d, the linear drag coefficient", "1/s", non_negative)]
    accel_limit: Annotated[float, Key("bound on the commanded acceleration |u|", "m/s²", positive)]
    accel_noise_density: Annotated[float, Key(
        "white acceleration noise on the true drone, per axis (its spectral density is this squared)", "m/s²/√Hz",
        non_negative)]
    gps: Annotated[Gps, Key("the drone's GPS (position only)")]
    # The raw mapping: sitl.octocopter.params declares and checks it (model octocopter).
    octocopter: Annotated[dict, Key("the octocopter's parameters (model octocopter), every key optional "
                                    "(sitl.octocopter.params)")] = field(default_factory=dict)
    target_sensor: Annotated[TargetSensor | None, Key(
        "the drone's relative sensor of the pad, sent to the guidance as LANDING_TARGET (docs/protocol.md); absent: "
        "none, the history-only problem")] = None


@dataclass(frozen=True)
class Mission:
    __pydantic_config__ = FORBID

    t_battery_low: Annotated[float, Key("t_w: the battery-low event; the landing starts; >= history.t_comms_loss",
                                        "s", non_negative)]
    max_touchdown_speed: Annotated[float, Key("the fastest touchdown, relative to the pad, that is still a landing",
                                              "m/s", positive)]


@dataclass(frozen=True)
class Sim:
    __pydantic_config__ = FORBID

    duration: Annotated[float, Key("sim time after which a run without verdict is a timeout; > mission.t_battery_low",
                                   "s", positive)]
    physics_rate_hz: Annotated[int, Key("the true dynamics' step rate; a multiple of control_rate_hz", "Hz",
                                        interval(1, 100_000))]
    control_rate_hz: Annotated[int, Key("the lockstep's tick rate: one guidance setpoint per tick", "Hz",
                                        interval(1, 10_000))]


_KEY_FILE = ("file of the {what} (32 raw bytes or 64 hex digits), relative to the scenario file; {env} / {env}_FILE "
             "win over it{off}; none anywhere: `roost up` makes a fresh key per run")


@dataclass(frozen=True)
class Link:
    """The MAVLink 2 signing key of the guidance ↔ drone link and the fleet key that signs the
    aircraft's broadcasts (roost.signing): resolved against the scenario file's folder, read and
    checked when loading; the keys themselves never enter the scenario tree."""

    __pydantic_config__ = FORBID

    signing_key_file: Annotated[str | None, Key(_KEY_FILE.format(
        what="guidance ↔ drone link's MAVLink 2 signing key", env="ROOST_SIGNING_KEY", off=""))] = None
    fleet_key_file: Annotated[str | None, Key(_KEY_FILE.format(
        what="fleet key that signs the aircraft's broadcasts", env="ROOST_FLEET_KEY",
        off="; ROOST_FLEET_KEY=off: unsigned broadcasts"))] = None


@dataclass(frozen=True)
class Wind:
    """The air's velocity, mission frame, m/s = mean + gust. The gust is a first-order Gauss–Markov
    process per axis (stationary std ``gust_std``, correlation time ``gust_tau``), drawn from the run's
    "wind" stream. The drone feels it through its drag, C_d (v_wind − v): the acceleration C_d v_wind on
    the point mass, the force m C_d v_wind on the octocopter (sitl.wind)."""

    __pydantic_config__ = FORBID_VALIDATING_DEFAULTS   # gust_std's default, an array

    mean: Annotated[Vector, Key("mean wind, mission frame", "m/s", Rule("within ±40 m/s", lambda v: abs(v) <= 40,
                                                                        {"minimum": -40, "maximum": 40}),
                                shape=(3,))]
    gust_std: Annotated[Vector, Key("stationary standard deviation of the gust, per axis (0: constant wind)", "m/s",
                                    interval(0, 20, unit="m/s"), shape=(3,))] = (0.0, 0.0, 0.0)
    gust_tau: Annotated[float, Key("correlation time of the gust; needed when gust_std is non-zero", "s",
                                   positive)] = 1.0


@dataclass(frozen=True)
class Disturbance:
    """The drone filter's acceleration-disturbance state d (guidance_service.kalman, roost.pointmass):
    per axis a first-order Gauss–Markov process, ḋ = −d/τ + √(2/τ) σ η, of correlation time ``tau``
    and stationary standard deviation ``accel_std``. Its estimate is fed forward. The filter's own
    tuning, in its own units: for gusts felt through the drag it is C_d × the gusts' σ and their τ."""

    __pydantic_config__ = FORBID

    tau: Annotated[tuple[float, float, float], Key(
        "correlation time of the disturbance, per axis (for gusts: wind.gust_tau)", "s",
        interval(0, 1000, open_lo=True, unit="s"))]
    accel_std: Annotated[tuple[float, float, float], Key(
        "stationary standard deviation of the disturbance, per axis (for gusts felt through the drag: drone.drag × "
        "wind.gust_std); all 0: no disturbance state", "m/s²", interval(0, 10, unit="m/s²"))]

    @property
    def active(self) -> bool:
        return any(s > 0 for s in self.accel_std)


@dataclass(frozen=True)
class Guidance:
    __pydantic_config__ = FORBID

    estimator: Annotated[Estimator, Key(
        "the loiter model fitted to the history; auto fits circle, drift and orbit and keeps the smallest BIC; "
        "schedule is the circle flown on a time schedule in wind (yaw crabbed), for an aircraft known to fly one "
        "(never chosen by auto)")] = "auto"
    wind_compensation: Annotated[WindCompensation, Key(
        "how the guidance meets the wind on its own drag: aircraft feeds the aircraft fit's horizontal wind forward "
        "(and into the filter's model); none ignores it (the feedback alone fights it)")] = "aircraft"
    disturbance: Annotated[Disturbance | None, Key(
        "an acceleration-disturbance state in the drone's filter, per axis first-order Gauss–Markov, its estimate fed "
        "forward, and the final metre's contact rule on its velocity covariance (docs/wind.md); absent: the 6-state "
        "filter")] = None


@dataclass(frozen=True)
class Scenario:
    """The scenario: one YAML mapping."""

    __pydantic_config__ = FORBID

    name: Annotated[str, Key("the scenario's name: run directories and Zenoh run names start with it")]
    seed: Annotated[int, Key("every random draw of the run derives from it (named streams, roost.rng); --seed "
                             "overrides it", "", Rule("in [0, 2**63)", lambda v: 0 <= v < 2**63,
                                                      {"minimum": 0, "exclusiveMaximum": 2**63}))]
    origin: Annotated[Origin, Key("WGS-84 point that is the mission frame's origin (and the NED origin of every "
                                  "MAVLink position)")]
    aircraft: Annotated[Aircraft, Key("the truth of the loitering aircraft: only the aircraft simulator and the "
                                      "judge read it")]
    history: Annotated[History, Key("the aircraft's broadcasts before comms loss: what the drone receives")]
    drone: Annotated[Drone, Key("the drone: its model, what it believes at t = 0, its GPS")]
    mission: Annotated[Mission, Key("when and how to land")]
    sim: Annotated[Sim, Key("the simulation's clock")]
    source: Annotated[str, NotAKey()] = "<memory>"   # where it was loaded from, for messages
    link: Annotated[Link, Key("the keys that sign the command link and the aircraft's broadcasts")] = Link()
    wind: Annotated[Wind | None, Key("the air's velocity = mean + first-order Gauss–Markov gust per axis; absent: "
                                     "still air")] = None
    guidance: Annotated[Guidance, Key("the guidance service's choices")] = Guidance()


# --------------------------------------------------------------------------------------------------
# Loading
# --------------------------------------------------------------------------------------------------


def parse(raw: Any, source: str = "<memory>") -> Scenario:
    """Validate a raw YAML tree into the :class:`Scenario`: each key by its declaration, then the
    checks across keys (:func:`_checked`)."""
    scn = schema.parse(Scenario, raw, source)
    return _checked(replace(scn, source=source), raw)


def _checked(scn: Scenario, raw: dict) -> Scenario:
    """Every rule that relates two keys, in one place; the scenario completed with what follows from
    them (the JSBSim section's defaults, the key files' absolute paths)."""
    source = scn.source

    def fail(key: str, msg: str):
        raise ScenarioError(f"{source}: {key}: {msg}")

    a, h, d, m, s = scn.aircraft, scn.history, scn.drone, scn.mission, scn.sim
    if a.footprint_radius < a.pad_radius:
        fail("aircraft.footprint_radius", f"must be >= aircraft.pad_radius ({a.pad_radius}), got {a.footprint_radius}")
    given = [k for k in ("vx", "vy", "vz") if getattr(h.noise_std, k) is not None]
    if given and len(given) < 3:
        missing = next(k for k in ("vx", "vy", "vz") if k not in given)
        fail(f"history.noise_std.{missing}", f"missing (the broadcast velocity needs all of vx, vy, vz; "
                                             f"got {', '.join(given)})")
    if h.t_comms_loss <= h.t_start:
        fail("history.t_comms_loss", f"must be > history.t_start ({h.t_start}), got {h.t_comms_loss}")
    if not np.allclose(d.gps.noise_cov, d.gps.noise_cov.T, rtol=0, atol=1e-12):
        fail("drone.gps.noise_cov", "must be symmetric")
    if np.linalg.eigvalsh(d.gps.noise_cov).min() <= 0:
        fail("drone.gps.noise_cov", "must be positive definite")
    for i, (start, end) in enumerate(d.gps.dropouts):
        if end <= start:
            fail(f"drone.gps.dropouts[{i}]", f"end must be > start, got {[start, end]}")
    if m.t_battery_low < h.t_comms_loss:
        fail("mission.t_battery_low", f"must be >= history.t_comms_loss ({h.t_comms_loss}), got {m.t_battery_low}")
    if s.physics_rate_hz % s.control_rate_hz:
        fail("sim.physics_rate_hz", f"must be a multiple of sim.control_rate_hz ({s.control_rate_hz}), "
                                    f"got {s.physics_rate_hz}")
    if s.duration <= m.t_battery_low:
        fail("sim.duration", f"must be > mission.t_battery_low ({m.t_battery_low}), got {s.duration}")

    ts, key = d.target_sensor, "drone.target_sensor"
    if ts is not None:
        other = "beacon" if ts.kind == "camera" else "camera"
        for k in _ONLY[other]:
            if k in raw["drone"]["target_sensor"]:
                fail(f"{key}.{k}", f"only with kind {other}, got kind {ts.kind!r}")
        if ts.max_range <= ts.min_range:
            fail(f"{key}.max_range", f"must be > {key}.min_range ({ts.min_range:g}), got {ts.max_range:g}")
        if ts.rate_hz > s.control_rate_hz:
            fail(f"{key}.rate_hz", f"must be in (0, sim.control_rate_hz], got {raw['drone']['target_sensor']['rate_hz']}")
        if ts.outlier_rate > ts.rate_hz:
            fail(f"{key}.outlier_rate", f"must be in [0, rate_hz] ({ts.rate_hz:g}), got {ts.outlier_rate:g}")

    w = scn.wind
    if w is not None and "gust_tau" not in raw["wind"] and w.gust_std.any():
        fail("wind.gust_tau", "missing (needed when wind.gust_std is non-zero)")
    wind_mean = np.zeros(3) if w is None else w.mean
    if a.model == "orbit" and w is not None:
        speed = float(np.hypot(*w.mean[:2]))
        if not a.speed > speed:
            fail("aircraft.speed", f"must be above the mean wind speed ({speed:.3g} m/s) for model orbit "
                                   f"(the aircraft must make headway at every course), got {a.speed:g}")
    if a.jsbsim is not None and a.model != "jsbsim":
        fail("aircraft.jsbsim", f"only with aircraft.model jsbsim, got model {a.model!r}")
    if a.model == "jsbsim":
        scn = replace(scn, aircraft=replace(a, jsbsim=a.jsbsim or JsbsimLoiter()))
        _check_jsbsim(scn.aircraft, wind_mean, fail)
    return replace(scn, link=_key_files(scn.link, source, fail))


def _check_jsbsim(aircraft: Aircraft, wind_mean, fail) -> None:
    """The JSBSim airframe's name against the installed package, and the bank its loiter needs; the
    airframe's own limits (stall, top level speed) need its flight model and are checked by
    sitl/jsbsim_aircraft/airframe.py."""
    js, spec = jsbsim_section, aircraft.jsbsim
    try:
        names = js.available()
    except js.MissingPackage as exc:
        fail("aircraft.jsbsim", str(exc))
    if spec.aircraft not in names:
        fail("aircraft.jsbsim.aircraft", f"unknown aircraft {spec.aircraft!r}; the jsbsim package ships: "
                                         f"{', '.join(names)}")
    v = aircraft.speed
    w = math.hypot(float(wind_mean[0]), float(wind_mean[1]))
    if spec.hold == "schedule":
        bank = math.degrees(float(js.schedule_needs(v, wind_mean, aircraft.radius)[3].max()))
        needs = f"a {bank:.1f}° bank on schedule (V_g² / (g |ρ| cos κ) with V_g = {v:g} m/s, |w| = {w:g} m/s)"
    else:
        if not v > w:
            fail("aircraft.speed", f"airspeed must exceed the mean wind speed ({w:g} m/s) with model jsbsim, got {v:g}")
        bank = math.degrees(js.steady_bank(v, w, aircraft.radius))
        needs = f"a {bank:.1f}° bank downwind ((v + |w|)² / (g |ρ|) with v = {v:g} m/s, |w| = {w:g} m/s)"
    if bank > js.BANK_SHARE * spec.max_bank:
        fail("aircraft.radius", f"the loiter needs {needs}, more than {js.BANK_SHARE:g} × aircraft.jsbsim.max_bank "
                                f"({spec.max_bank:g}°), got {aircraft.radius:g}")


def _key_files(link: Link, source: str, fail) -> Link:
    """The key files resolved against the scenario file's folder, each read once to check it."""
    from roost import signing
    files = {}
    for name in ("signing_key_file", "fleet_key_file"):
        given = getattr(link, name)
        if given is None:
            continue
        path = Path(given).expanduser()
        if not path.is_absolute() and source != "<memory>":
            path = Path(source).parent / path
        try:
            signing.read_key(path, "key")
        except signing.SigningKeyError as exc:
            fail(f"link.{name}", str(exc).removeprefix("key: "))
        files[name] = str(path.resolve())
    return Link(**files)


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
    """The scenario as a plain YAML-able tree, every key that has its default left out; parsing it
    gives the same scenario."""
    return schema.dump(Scenario, scn)


def json_schema() -> dict:
    """The JSON Schema of a scenario file, from the declaration (``drone.octocopter`` an open mapping
    here: harness.scenario_doc splices in the octocopter's own)."""
    return schema.json_schema(Scenario)
