"""The lockstep's batching (roost.lockstep, sitl.lookahead): which ticks one request covers, what the
drone keeps of the answers, what the guidance service repeats, and that the look-ahead flags every
tick at which the drone really has input for the guidance service."""

from __future__ import annotations

import math

import numpy as np

from roost import lockstep, proc, scenario
from sitl.aircraft_sim import AircraftSim
from sitl.drone import STATUS_PERIOD
from sitl.lookahead import InputSchedule
from sitl.world import DroneWorld
from tests.support import SCENARIOS


def test_span_runs_up_to_the_next_input_and_asks_each_tick_once():
    asked = []

    def due(k):
        asked.append(k)
        return k % 5 == 0

    assert lockstep.span(0, due) == [0, 1, 2, 3, 4]
    assert lockstep.span(5, due) == [5, 6, 7, 8, 9]
    assert asked == list(range(1, 11))
    assert lockstep.span(0, lambda k: False, max_ahead=7) == list(range(7))
    assert lockstep.span(3, lambda k: True) == [3]


def test_ahead_keeps_answers_to_asked_ticks_only_once_and_drops_flown_ones():
    a = lockstep.Ahead()
    a.ask([100, 120, 140])
    assert a.missing() == [100, 120, 140]
    assert not a.offer(160, "x")                    # not asked
    assert a.offer(120, "b") and not a.offer(120, "b2")   # a duplicate is stale
    assert a.offer(100, "a")
    assert a.missing() == [140] and a.get(100) == "a" and a.get(120) == "b"
    a.flown(100)
    assert not a.covers(100) and a.covers(120) and a.covers(140)
    assert not a.offer(100, "late")                 # flown: stale
    a.flown(120)
    assert a.missing() == [140] and a.get(120) is None
    a.ask([160])
    assert not a.covers(140) and a.missing() == [160]


def test_answers_repeat_the_recent_ticks():
    ans = lockstep.Answers(keep=3)
    for k in range(5):
        ans.add(k, f"sp{k}")
    assert [ans.get(k) for k in range(5)] == [None, None, "sp2", "sp3", "sp4"]


def test_retry_timer_follows_rfc6298_backs_off_and_skips_repeated_requests():
    timer = lockstep.RetryTimer(floor=0.004, ceiling=0.1)
    assert timer.timeout() == 0.004                  # no round trip yet: the floor
    timer.answered(0.010, repeated=False)            # first sample: SRTT = R, RTTVAR = R/2
    assert timer.srtt == 0.010 and timer.rttvar == 0.005
    assert abs(timer.timeout() - (0.010 + 4 * 0.005)) < 1e-12
    timer.answered(0.002, repeated=False)            # RTTVAR from the old SRTT, then SRTT
    assert abs(timer.rttvar - (0.75 * 0.005 + 0.25 * 0.008)) < 1e-12
    assert abs(timer.srtt - (0.875 * 0.010 + 0.125 * 0.002)) < 1e-12
    before = (timer.srtt, timer.rttvar)
    timer.answered(5.0, repeated=True)               # Karn: an answer to a repeated request says nothing
    assert (timer.srtt, timer.rttvar) == before
    base = timer.timeout()
    timer.backoff()
    assert abs(timer.timeout() - 2 * base) < 1e-12
    for _ in range(10):
        timer.backoff()
    assert timer.timeout() == 0.1                    # the ceiling
    timer.answered(0.001, repeated=False)            # an answer resets the back-off
    assert timer.timeout() < 0.1
    fast = lockstep.RetryTimer(floor=0.004, ceiling=0.1)
    for _ in range(50):
        fast.answered(0.0001, repeated=False)
    assert fast.timeout() == 0.004                   # a fast link still waits the floor


def test_the_look_ahead_flags_every_tick_with_input_for_the_guidance():
    """Fly scenario 1's world through comms loss, battery low and GPS dropouts-free fixes, recording
    the ticks at which the drone sends the guidance service something (aircraft broadcasts due, a GPS
    fix, the battery event, a heartbeat with the battery status); the look-ahead, asked in advance as the
    drone asks it, flags each of them, and batches the rest (mean span well above one tick)."""
    scn = scenario.load(SCENARIOS / "scenario1.yaml")
    dt = 1.0 / scn.sim.control_rate_hz
    world, aircraft = DroneWorld(scn, scn.seed), AircraftSim(scn, scn.seed)
    status = proc.Every(STATUS_PERIOD)
    look = InputSchedule(scn, scn.seed, dt, STATUS_PERIOD)
    n = int(round(min(scn.mission.t_battery_low + 5.0, scn.sim.duration) / dt))
    spans, k_next = [], 0
    for k in range(n):
        assert abs(world.t - k * dt) < 1e-9
        has_input = bool(aircraft.due(world.t)) | (world.gps_fix() is not None) | world.battery_low_due() \
            | status.due(world.t)
        if k == k_next:
            spans.append(lockstep.span(k, look.due))
            k_next = k + len(spans[-1])
        else:
            assert not has_input, f"tick {k} (t={world.t:.2f} s) has input but was batched"
        world.command(np.zeros(3), world.t)
        world.advance()
    mean = np.mean([len(s) for s in spans])
    print(f"{n} ticks in {len(spans)} requests: {mean:.2f} ticks per round trip")
    assert mean > 3.0


def test_the_aircrafts_next_broadcast_time_says_when_due_hands_one_out():
    """next_time() is what the drone clocks the aircraft ahead by: due(t) is not empty exactly at
    the ticks t reaching it, and it moves only when due hands the broadcasts out."""
    scn = scenario.load(SCENARIOS / "scenario1.yaml")
    sim = AircraftSim(scn, scn.seed)
    dt = 1.0 / scn.sim.control_rate_hz
    handed = 0
    for k in range(int(round((scn.history.t_comms_loss + 2.0) / dt))):
        t = k * dt
        ahead = sim.next_time()
        assert sim.next_time() == ahead   # looking does not consume
        due = sim.due(t)
        assert bool(due) == (ahead <= t + 1e-9)
        assert all(m.t == ahead for m in due[:1])
        handed += len(due)
    assert sim.next_time() == math.inf
    assert handed == scn.history.samples + int(scn.history.t_comms_loss) + 1   # the samples and 1 Hz heartbeats
