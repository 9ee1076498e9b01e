"""The landing mission in-process: aircraft + drone world + guidance core, no sockets (docs/protocol.md).

The loop below is the lockstep schedule of the SITL (docs/protocol.md), tick for tick: at each control tick
the aircraft's due broadcasts, then the drone's battery event and GPS fix, then the guidance tick,
then one control period of physics. Every value crosses the same wire encodings (roost.wire) as in
the processes, so `roost campaign` measures exactly what `roost up` flies.
"""

from __future__ import annotations

import time
from dataclasses import dataclass, field

import numpy as np

from guidance_service.core import GuidanceConfig, GuidanceCore
from guidance_service.target_intake import TargetIntake, core_nav
from roost import wire
from roost.frames import local_frame
from roost.scenario import Scenario
from sitl.aircraft_sim import AircraftSim, Heartbeat
from sitl.judge import Verdict
from sitl.world import DroneWorld


@dataclass
class Trace:
    """Per-tick time series of one run (mission frame)."""

    t: list = field(default_factory=list)
    x: list = field(default_factory=list)        # true drone state [r; v]
    xhat: list = field(default_factory=list)     # filter estimate [r̂; v̂]
    pos_sigma: list = field(default_factory=list)
    u: list = field(default_factory=list)
    pad: list = field(default_factory=list)      # true pad [r; v]
    pad_pred: list = field(default_factory=list)  # predicted pad [r; v] (nan before an estimate)
    phase: list = field(default_factory=list)
    rel: list = field(default_factory=list)      # the relative filter's [ŝ; ĉ] (pad − drone; nan without one)
    rel_P: list = field(default_factory=list)    # its covariance of [ŝ; ĉ], 6×6
    precision: list = field(default_factory=list)   # the precision landing's state ("off" without a sensor)

    def arrays(self) -> dict:
        return {k: np.asarray(v) for k, v in self.__dict__.items()}


@dataclass
class Result:
    scenario: str
    seed: int
    verdict: Verdict
    core: GuidanceCore
    t_battery_low: float | None
    wall_time: float
    trace: Trace | None
    intake: TargetIntake | None = None     # with a relative sensor: what the guidance took and refused
    sensor: object = None                  # with one: sitl.target_sensor.TargetSensor (its truth counts)
    false_times: frozenset = frozenset()   # measurement times (ms) of the sensor's false detections

    def summary(self) -> dict:
        """The outcome fields of the run summary (docs/protocol.md)."""
        v, c = self.verdict, self.core
        contact = v.miss_distance is not None
        return {
            "scenario": self.scenario,
            "seed": self.seed,
            "outcome": v.outcome,
            "reason": v.reason,
            "t_comms_loss_detected": c.t_comms_lost,
            "t_battery_low": self.t_battery_low,
            "touchdown_time": v.t if contact else None,
            "miss_distance": v.miss_distance,
            "touchdown_relative_speed": v.relative_speed,
            "predicted_miss_sigma": c.predicted_sigma,
            "estimate": c.fit.as_dict() if c.fit is not None else None,
            "sim_time": v.t,
            "wall_time": self.wall_time,
            "realtime_factor": v.t / self.wall_time if self.wall_time > 0 else None,
            **({} if self.intake is None else {"target_sensor": target_counts(self.sensor, self.intake)}),
            **({} if c.precision is None else {"precision": self.precision_summary()}),
        }

    def precision_summary(self) -> dict:
        """The precision landing's counters, and how many of the fixes it flew on were false (the truth)."""
        p = self.core.precision
        fused = [int(round(t * 1000.0)) for t in p.fused_times]
        return {**p.summary(), "false_fused": sum(1 for k in fused if k in self.false_times)}


def target_counts(sensor, intake: TargetIntake) -> dict:
    """The relative sensor's counters: slots, detections, outliers (the truth), what the guidance took."""
    return {"slots": sensor.slots, "detections": sensor.detections, "outliers": sensor.outliers,
            "accepted": intake.accepted, "refused": dict(intake.refused)}


@dataclass
class Tick:
    """What the drone SITL hands the guidance service at one control tick."""

    t: float
    aircraft: list                 # the aircraft's broadcasts due at t (samples and heartbeats)
    battery_low: bool              # the battery-low event fires at this tick
    fix: np.ndarray | None         # the GPS fix of this tick, if one is due
    targets: list = field(default_factory=list)   # the relative sensor's frames arriving (sitl.target_sensor.Frame)


def fly(world: DroneWorld, aircraft: AircraftSim, step) -> Verdict:
    """The SITL's lockstep schedule, tick by tick, until the judge's verdict.

    At each control tick: the aircraft's due broadcasts, the battery event, the GPS fix, the relative
    sensor's frames (in this order: the world's random streams are drawn in it), then ``step(tick)`` — the setpoint for the
    tick, or None when none arrived (the world's failsafe flies) — then one control period of physics.
    """
    while True:
        t = world.t
        tick = Tick(t, list(aircraft.due(t)), world.battery_low_due(), world.gps_fix(), world.target_frames())
        u = step(tick)
        if u is not None:
            world.command(u, t)
        verdict = world.advance()
        if verdict is not None:
            return verdict


def feed(core: GuidanceCore, frame, t: float, aircraft: list, battery_low: bool, fix, targets=(),
         intake: TargetIntake | None = None) -> np.ndarray:
    """The guidance service's side of one tick, in its order: aircraft broadcasts, battery event, GPS
    fix ``(t_fix, position)`` already on the wire's grid, the relative sensor's LANDING_TARGET
    readings (wire.landing_target_reading) through ``intake``, then the guidance tick. Returns the
    setpoint as it crosses the wire. ``t`` is taken as the service reads it off the tick's marker."""
    t = wire.tick_time(t)
    for m in aircraft:
        if isinstance(m, Heartbeat):
            core.on_aircraft_heartbeat(t)
        else:
            core.on_aircraft_sample(t, *wire.quantize_aircraft_sample(frame, m.t, m.y))
    if battery_low:
        core.on_battery_low(t)
    if fix is not None:
        core.on_gps(*fix)
    for reading in targets:
        relative_fix(core, intake, t, reading)
    return wire.quantize_accel(core.tick(t))


def relative_fix(core: GuidanceCore, intake: TargetIntake, t: float, reading) -> None:
    """One LANDING_TARGET reading into the core, if the intake takes it (a refusal is counted there)."""
    try:
        fix = intake.accept(t, reading, core_nav(core))
    except wire.Reject:
        return
    core.on_relative_fix(t, fix)


def target_readings(frames) -> list:
    """The sensor's frames as the guidance reads them off the wire (the same float32 rounding)."""
    return [wire.landing_target_reading(wire.landing_target(f.t, f.r_ned, f.q, f.kind)) for f in frames]


def run(scn: Scenario, seed: int | None = None, *, record: bool = False) -> Result:
    seed = scn.seed if seed is None else int(seed)
    frame = local_frame(scn.origin)
    world = DroneWorld(scn, seed)
    aircraft = AircraftSim(scn, seed)
    core = GuidanceCore(GuidanceConfig.from_scenario(scn))
    intake = TargetIntake(scn.drone.target_sensor)
    trace = Trace() if record else None
    t_battery = []
    false_times = set()

    def step(tick: Tick) -> np.ndarray:
        if tick.battery_low:
            t_battery.append(tick.t)
        false_times.update(int(round(f.t * 1000.0)) for f in tick.targets if f.outlier)
        fix = None if tick.fix is None else (wire.fix_time(tick.t), wire.quantize_position(frame, tick.fix))
        u = feed(core, frame, tick.t, tick.aircraft, tick.battery_low, fix, target_readings(tick.targets), intake)
        if trace is not None:
            _record(trace, tick.t, world, core, u)
        return u

    start = time.perf_counter()
    verdict = fly(world, aircraft, step)
    core.on_landed(verdict.t)
    return Result(scn.name, seed, verdict, core, t_battery[0] if t_battery else None,
                  time.perf_counter() - start, trace, intake if scn.drone.target_sensor is not None else None,
                  world.target_sensor, frozenset(false_times))


def _record(trace: Trace, t: float, world: DroneWorld, core: GuidanceCore, u: np.ndarray) -> None:
    trace.t.append(t)
    trace.x.append(world.x.copy())
    trace.xhat.append(core.kf.x[:6].copy())
    trace.pos_sigma.append(core.kf.position_sigma)
    trace.u.append(np.asarray(u, float).copy())
    pad, pad_vel = world.judge.aircraft.pad_at(t, world.judge.pad_offset)
    off = np.array([0.0, 0.0, world.judge.pad_offset])
    trace.pad.append(np.concatenate([pad, pad_vel]))
    if core.fit is not None:
        p, v, _ = core.fit.state_at(t)
        trace.pad_pred.append(np.concatenate([p + off, v]))
    else:
        trace.pad_pred.append(np.full(6, np.nan))
    trace.phase.append(core.lander.phase)
    p = core.precision
    if p is not None and p.filter is not None:
        x, P = p.filter.peek(t)   # not at(): the record must not move the filter's memo
        trace.rel.append(x[:6].copy())
        trace.rel_P.append(P[:6, :6].copy())
    else:
        trace.rel.append(np.full(6, np.nan))
        trace.rel_P.append(np.full((6, 6), np.nan))
    trace.precision.append("off" if p is None else p.state)
