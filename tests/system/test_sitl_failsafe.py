"""A guidance service that dies mid-flight must not hang the world: once its process is gone (its
Zenoh liveliness token withdrawn) the drone SITL stops waiting after its wall-clock command timeout,
the failsafe (hold, climb clear, then brake to hover) flies, and the run still ends with a verdict.
One that lives but hangs (stopped for good) gets the longer --stall-timeout, then the same failsafe."""

from __future__ import annotations

import signal

import pytest

from sitl.world import FAILSAFE_CLIMB_TIME
from tests.sitl_support import SITL_SCENARIOS, Processes, free_env, zenoh_watch
from tests.support import wait_until

pytestmark = pytest.mark.timeout(120)


def _events_after_losing_guidance(stop: int, *drone_args: str):
    """Fly sitl_failsafe by hand, send the guidance service ``stop`` at t ≥ 36 s; the events, truth/drone
    samples and the sim time of the signal (as the watcher saw the clock: on a loaded machine it lags the
    drone's by some ticks)."""
    env = free_env()
    scn = str(SITL_SCENARIOS / "sitl_failsafe.yaml")   # ends at 50 s of sim time
    with Processes(env) as ps:
        ps.start("roost-router")
        watch, seen = zenoh_watch(env["ROOST_ZENOH"], env["ROOST_RUN"], ("clock", "events", "truth/drone"))
        try:
            ps.start("roost-guidance", scn)
            ps.start("roost-aircraft", scn)
            # paced, so the kill lands mid-flight; a short wall timeout once the guidance service is gone
            drone = ps.start("roost-drone", scn, "--speedup", "10", *drone_args)
            wait_until(lambda: any(c["t"] >= 36.0 for c in seen["clock"]), 60)
            assert seen["clock"], ps.output("roost-drone")
            ps.procs["roost-guidance"].send_signal(stop)
            t_kill = max(c["t"] for c in seen["clock"])
            assert drone.wait(timeout=60) == 0, ps.output("roost-drone")
            wait_until(lambda: any(e["name"] == "verdict" for e in seen["events"]), 5)   # the last samples in
        finally:
            watch.close()
    return [e for e in seen["events"] if e.get("source") == "drone"], seen["truth/drone"], t_kill


@pytest.mark.parametrize("stop, drone_args, why", [
    (signal.SIGKILL, ("--command-timeout", "0.3"), "guidance service gone: no setpoint within 0.3 s wall"),
    # alive but never answering again: a hung process, not a starved one
    (signal.SIGSTOP, ("--stall-timeout", "1.5"), "guidance service alive but silent: no setpoint within 1.5 s wall"),
])
def test_losing_the_guidance_service_mid_flight_brakes_to_hover_and_still_ends_the_run(stop, drone_args, why):
    events, truth, t_kill = _events_after_losing_guidance(stop, *drone_args)
    names = [e["name"] for e in events]
    assert "guidance_timeout" in names and "failsafe" in names and names[-1] == "verdict", names
    assert next(e["text"] for e in events if e["name"] == "guidance_timeout").startswith(why)
    verdict = events[-1]
    assert verdict["outcome"] == "timeout"      # hovering, nobody flies the landing any more
    # braking to hover: long after the failsafe began (and its climb clear) the speed has decayed (BRAKE_GAIN
    # 1/s). From the drone's own timeout event, not the watcher's clock, which lags it under load.
    t_failsafe = next(e["t"] for e in events if e["name"] == "guidance_timeout")
    assert t_kill <= t_failsafe < 41.0, (t_kill, t_failsafe)
    late = [d for d in truth if d["t"] > t_failsafe + FAILSAFE_CLIMB_TIME + 5.0]
    assert late and all(d["failsafe"] for d in late)
    assert max(sum(v * v for v in d["velocity"]) ** 0.5 for d in late) < 0.5


def test_killing_the_aircraft_early_is_detected_as_comms_loss_and_the_world_goes_on():
    """The aircraft simulator dies at ~10 s, long before t_comms_loss (30 s): the drone SITL stops
    waiting for its acks, and the guidance service, which is never told, detects the silence."""
    env = free_env()
    scn = str(SITL_SCENARIOS / "sitl_failsafe.yaml")
    with Processes(env) as ps:
        ps.start("roost-router")
        watch, seen = zenoh_watch(env["ROOST_ZENOH"], env["ROOST_RUN"], ("clock", "events"))
        try:
            ps.start("roost-guidance", scn)
            aircraft = ps.start("roost-aircraft", scn)
            drone = ps.start("roost-drone", scn, "--speedup", "25", "--command-timeout", "0.3")
            wait_until(lambda: any(c["t"] >= 10.0 for c in seen["clock"]), 60)
            aircraft.kill()
            t_kill = max(c["t"] for c in seen["clock"])
            assert drone.wait(timeout=60) == 0, ps.output("roost-drone")
            wait_until(lambda: any(e["name"] == "verdict" for e in seen["events"]), 5)   # the last samples in
        finally:
            watch.close()
    events = {(e.get("source"), e["name"]): e for e in reversed(seen["events"])}   # first of each
    assert ("drone", "aircraft_timeout") in events and ("drone", "verdict") in events
    lost = events[("guidance", "comms_loss")]["t"]
    assert t_kill < lost <= t_kill + 3.0 + 1.1   # the 3 s silence rule, after the last 1 Hz heartbeat
