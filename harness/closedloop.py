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
from roost import wire
from roost.frames import local_frame
from roost.scenario import Scenario
from sitl.aircraft_sim import AircraftSim, Heartbeat
from sitl.judge import Verdict
from sitl.world import DroneWorld


@dataclass
class Trace:
    """Per-tick time series of one run (seed frame)."""

    t: list = field(default_factory=list)
    x: list = field(default_factory=list)        # true drone state [r; v]
    xhat: list = field(default_factory=list)     # filter estimate
    pos_sigma: list = field(default_factory=list)
    u: list = field(default_factory=list)
    pad: list = field(default_factory=list)      # true pad [r; v]
    pad_pred: list = field(default_factory=list)  # predicted pad [r; v] (nan before an estimate)
    phase: list = field(default_factory=list)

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
        }


def run(scn: Scenario, seed: int | None = None, *, record: bool = False) -> Result:
    seed = scn.seed if seed is None else int(seed)
    frame = local_frame(scn.origin)
    world = DroneWorld(scn, seed)
    aircraft = AircraftSim(scn, seed)
    core = GuidanceCore(GuidanceConfig.from_scenario(scn))
    trace = Trace() if record else None
    t_battery = None
    start = time.perf_counter()
    while True:
        t = world.t
        for m in aircraft.due(t):
            if isinstance(m, Heartbeat):
                core.on_aircraft_heartbeat(t)
            else:
                ts, y = wire.quantize_aircraft_sample(frame, m.t, m.y)
                core.on_aircraft_sample(t, ts, y)
        if world.battery_low_due():
            t_battery = t
            core.on_battery_low(t)
        fix = world.gps_fix()
        if fix is not None:
            core.on_gps(t, wire.quantize_position(frame, fix))
        u = core.tick(t)
        world.command(wire.quantize_accel(u), t)
        if trace is not None:
            _record(trace, t, world, core, u)
        verdict = world.advance()
        if verdict is not None:
            core.on_landed(verdict.t)
            break
    return Result(scn.name, seed, verdict, core, t_battery, time.perf_counter() - start, trace)


def _record(trace: Trace, t: float, world: DroneWorld, core: GuidanceCore, u: np.ndarray) -> None:
    from roost import circle
    trace.t.append(t)
    trace.x.append(world.x.copy())
    trace.xhat.append(core.kf.x.copy())
    trace.pos_sigma.append(core.kf.position_sigma)
    trace.u.append(np.asarray(u, float).copy())
    pad, pad_vel = world.judge.aircraft.pad_at(t, world.judge.pad_offset)
    off = np.array([0.0, 0.0, world.judge.pad_offset])
    trace.pad.append(np.concatenate([pad, pad_vel]))
    if core.fit is not None:
        p, v, _ = circle.kinematics(core.fit.q, [t])
        trace.pad_pred.append(np.concatenate([p[0] + off, v[0]]))
    else:
        trace.pad_pred.append(np.full(6, np.nan))
    trace.phase.append(core.lander.phase)
