"""The SITL's lockstep over faulty links, in-process: the closed loop of harness.closedloop with every
MAVLink datagram the processes exchange passed through harness.relay.FaultQueue, on a virtual wall
clock, so that loss, duplication, reordering and delay act as they do between the real processes.

What it models, datagram by datagram, is the processes' protocol (sitl/drone.py,
guidance_service/service.py), not a simplification of it:

- aircraft → guidance: each broadcast due at the tick (the drone has the aircraft's ack before it
  goes on, so these leave first); the guidance service reads them when a tick marker arrives;
- drone → guidance: [GPS fix +] [the relative sensor's LANDING_TARGET frames +] tick marker in one datagram; the battery state every second of sim
  time (and at the event); the marker again every ``MARKER_RETRY`` of wall time until the setpoint
  for the tick arrives or ``stall_timeout`` passes (the drone's --stall-timeout: this guidance
  service's process never dies; then the world's failsafe flies);
- guidance → drone: the setpoint answering a tick; a repeated marker for the tick it has already
  handled gets the same answer again, an older one nothing; the drone takes only the setpoint for
  its current tick (duplicates and stale answers are ignored).

The virtual wall clock advances only by link delays and the drone's waits (computation is free), so
``Result.wall_waited`` is what the faults cost in wall time, and the outcome is a pure function of
(scenario, seed, fault spec). With no faults it flies exactly harness.closedloop.run.
"""

from __future__ import annotations

import time
from dataclasses import dataclass

import numpy as np

from guidance_service.core import GuidanceConfig, GuidanceCore
from guidance_service.target_intake import TargetIntake
from harness import closedloop
from harness.relay import FaultQueue, FaultSpec
from roost import rng, wire
from roost.frames import local_frame
from roost.scenario import Scenario
from sitl.aircraft_sim import AircraftSim, Heartbeat
from sitl.drone import MARKER_RETRY, STATUS_PERIOD, build_parser as _drone_parser
from sitl.judge import Verdict
from sitl.world import DroneWorld


def drone_timeouts() -> tuple[float, float]:
    """The drone SITL's defaults of --stall-timeout (its wait for a live guidance service) and
    --lost-wait (wall s)."""
    p = _drone_parser()
    return p.get_default("stall_timeout"), p.get_default("lost_wait")


@dataclass
class Result:
    scenario: str
    seed: int
    verdict: Verdict
    core: GuidanceCore
    wall_waited: float          # virtual wall s the drone spent waiting for setpoints
    ticks: int
    ticks_without_setpoint: int
    links: dict                 # FaultQueue counters per link
    samples_delivered: list     # aircraft sample times as delivered to the core (duplicates included)
    wall_time: float            # real s this run took in-process


class _Guidance:
    """The service's side of the protocol around a GuidanceCore (what service.py does with sockets)."""

    def __init__(self, core: GuidanceCore, frame, intake: TargetIntake):
        self.core, self.frame, self.intake = core, frame, intake
        self.t = -1.0
        self.answer: np.ndarray | None = None
        self.aircraft: list = []
        self.battery_low = False
        self.fix = None
        self.targets: list = []                     # LANDING_TARGET readings since the last tick
        self.samples_delivered: list[float] = []   # every aircraft sample time handed to the core, copies too

    def on_datagram(self, item) -> tuple[float, np.ndarray] | None:
        kind = item[0]
        if kind == "battery":
            self.battery_low = self.battery_low or item[1]
            return None
        _, t, fix, targets = item
        if fix is not None:
            self.fix = (wire.fix_time(t), wire.quantize_position(self.frame, fix))
        if t > self.t:   # a copy or a late one: the signed link refuses it as replayed (its frames too)
            self.targets += targets
        if t == self.t and self.answer is not None:
            return t, self.answer
        if t < self.t:
            return None
        self.t = t
        self.samples_delivered += [m.t for m in self.aircraft if not isinstance(m, Heartbeat)]
        self.answer = closedloop.feed(self.core, self.frame, t, self.aircraft, self.battery_low, self.fix,
                                      self.targets, self.intake)
        self.aircraft, self.battery_low, self.fix, self.targets = [], False, None, []
        return t, self.answer


def run(scn: Scenario, faults: FaultSpec, seed: int | None = None, *, stall_timeout: float | None = None,
        lost_wait: float | None = None) -> Result:
    seed = scn.seed if seed is None else int(seed)
    default_timeout, default_lost = drone_timeouts()
    stall_timeout = default_timeout if stall_timeout is None else stall_timeout
    lost_wait = default_lost if lost_wait is None else lost_wait
    frame = local_frame(scn.origin)
    world = DroneWorld(scn, seed)
    aircraft = AircraftSim(scn, seed)
    core = GuidanceCore(GuidanceConfig.from_scenario(scn))
    guidance = _Guidance(core, frame, TargetIntake(scn.drone.target_sensor))
    air, up, down = (FaultQueue(faults, rng.stream(seed, f"faults.{name}"))
                     for name in ("aircraft", "drone_to_guidance", "guidance_to_drone"))
    w = 0.0
    next_status = 0.0
    low = False
    lost = False
    missing = ticks = 0

    def step(tick: closedloop.Tick) -> np.ndarray | None:
        """The drone's side of the tick over the faulty links: send, then wait for the setpoint."""
        nonlocal w, next_status, low, lost, missing, ticks
        t = tick.t
        for m in tick.aircraft:
            air.push(w, m)
        if tick.battery_low:
            low = True
            up.push(w, ("battery", True))
        up.push(w, ("tick", t, tick.fix, closedloop.target_readings(tick.targets)))
        if t + 1e-9 >= next_status:
            up.push(w, ("battery", low))
            while next_status <= t + 1e-9:
                next_status += STATUS_PERIOD
        deadline = w + (min(lost_wait, stall_timeout) if lost else stall_timeout)
        retry = w + MARKER_RETRY
        u = None
        while u is None:
            for m in air.pop_due(w):
                guidance.aircraft.append(m)
            for item in up.pop_due(w):
                answer = guidance.on_datagram(item)
                if answer is not None:
                    down.push(w, answer)
            for t_cmd, u_cmd in down.pop_due(w):
                if t_cmd == t and u is None:
                    u = u_cmd
            if u is not None or w >= deadline:
                break
            if w >= retry:
                up.push(w, ("tick", t, None, []))
                retry = w + MARKER_RETRY
            due = [d for d in (air.next_due(), up.next_due(), down.next_due()) if d is not None and d > w]
            w = min([retry, deadline] + due)
        ticks += 1
        lost = u is None
        missing += lost
        return u

    start = time.perf_counter()
    verdict = closedloop.fly(world, aircraft, step)
    core.on_landed(verdict.t)
    links = {"aircraft": dict(air.counts), "drone_to_guidance": dict(up.counts), "guidance_to_drone": dict(down.counts)}
    return Result(scn.name, seed, verdict, core, w, ticks, missing, links, guidance.samples_delivered,
                  time.perf_counter() - start)
