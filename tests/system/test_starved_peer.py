"""A peer that is alive but gets no CPU must not be taken for a dead one: `roost up` at --speedup max,
the guidance service (or the aircraft) stopped with SIGSTOP for a second of wall time mid-run, twice
the drone's --command-timeout, then continued. The lockstep waits for it (its Zenoh liveliness
token is still held), and the run is the in-process loop's, bit for bit. What a dead peer does
(failsafe, restart) is tests/system/test_sitl_failsafe.py and test_restart.py."""

from __future__ import annotations

import json
import os
import signal
import time

import pytest

from harness import closedloop
from roost import scenario
from tests.reliability_support import last_state, pid_of
from tests.sitl_support import SITL_SCENARIOS, RoostUp

SHORT = SITL_SCENARIOS / "sitl_short.yaml"   # comms loss at 30 s, battery low at 35 s
STOP_FOR = 1.0   # wall s: twice --command-timeout's default
pytestmark = pytest.mark.timeout(240)


def _drone_events(run_dir) -> list[dict]:
    out = []
    for line in (run_dir / "telemetry.jsonl").read_text().splitlines():
        rec = json.loads(line)
        if rec["key"].endswith("/events") and rec["payload"].get("source") == "drone":
            out.append(rec["payload"])
    return out


@pytest.mark.parametrize("process, script, module, t_stop", [
    ("guidance", "roost-guidance", "guidance_service.service", 40.0),   # in the rendezvous, after battery low
    ("aircraft", "roost-aircraft", "sitl.aircraft", 12.0),              # while it still broadcasts
])
def test_a_peer_stopped_for_a_second_mid_run_changes_nothing(tmp_path, process, script, module, t_stop):
    scn = scenario.load(SHORT)
    ref = closedloop.run(scn)
    with RoostUp(tmp_path, SHORT, "--speedup", "max") as up:
        running = lambda: up.proc.poll() is None
        stopped_at = None
        while running() and stopped_at is None:
            state = last_state(up.run_dir)   # the guidance service journals its state every sim second
            pid = pid_of(up.run, script, module)
            if state is not None and state["t"] >= t_stop and pid is not None:
                os.kill(pid, signal.SIGSTOP)
                stopped_at = state["t"]
                time.sleep(STOP_FOR)
                still_running = running()
                os.kill(pid, signal.SIGCONT)
            time.sleep(0.005)
        rc, out, err = up.wait(timeout=200)
        s = up.summary
    assert stopped_at is not None and still_running, "the run ended before the stop"
    events = [e["name"] for e in _drone_events(up.run_dir)]
    heard = s["links"]["guidance"]["aircraft"]["received"]
    print(f"{process} stopped {STOP_FOR} s at t={stopped_at:.1f} s; miss {s['miss_distance']} m at "
          f"{s['touchdown_time']} s (in-process {ref.verdict.miss_distance} m at {ref.verdict.t} s); "
          f"{s['setpoints_accepted']} setpoints for {s['processes']['drone']['ticks']} ticks; {heard} broadcasts heard; "
          f"drone events {events}")
    assert rc == 0 and s["outcome"] == "landed", (out, err)
    assert "guidance_timeout" not in events and "aircraft_timeout" not in events, events
    assert s["touchdown_time"] == ref.verdict.t and s["miss_distance"] == ref.verdict.miss_distance
    assert s["setpoints_accepted"] == s["processes"]["drone"]["ticks"]
    assert heard == s["links"]["aircraft"]["guidance"]["sent"] > 0
    assert s["guidance_restarts"] == []
