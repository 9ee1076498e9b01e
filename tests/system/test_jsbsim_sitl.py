"""The JSBSim aircraft under `roost up` (docs/jsbsim.md): the processes fly the very path the in-process
closed loop flies, and a ground station sees the aircraft bank."""

from __future__ import annotations

import math

import pytest

pytest.importorskip("jsbsim")

from harness import closedloop
from roost import scenario
from tests.support import SCENARIOS
from tests.sitl_support import SITL_SCENARIOS, GroundStation, RoostUp, free_env

pytestmark = pytest.mark.timeout(180)


def _lands_as_in_process(s: dict, ref, scn) -> None:
    print(f"roost up: {s['outcome']} at {s['touchdown_time']} s, miss {s['miss_distance']} m; "
          f"in-process: {ref.outcome} at {ref.t:.3f} s, miss {ref.miss_distance:.3f} m")
    assert s["outcome"] == ref.outcome == "landed"
    assert abs(s["touchdown_time"] - ref.t) <= 1.0 / scn.sim.control_rate_hz
    assert abs(s["miss_distance"] - ref.miss_distance) <= 0.05


def test_jsbsim_aircraft_lands_as_in_process_and_banks_on_the_ground_station(tmp_path):
    path = SITL_SCENARIOS / "jsbsim_short.yaml"
    scn = scenario.load(path)
    env = free_env()
    with GroundStation(env["ROOST_GCS_UDP"]) as gcs, RoostUp(tmp_path, path, env=env) as up:
        rc, out, err = up.wait()
        s = up.summary
    assert rc == 0, (out, err)
    _lands_as_in_process(s, closedloop.run(scn).verdict, scn)
    att = gcs.of("ATTITUDE", 2, 1)
    assert len(att) == scn.history.samples
    # The coordinated turn of the 500 m loiter at 24 m/s: tan φ = v² / (g R), 6.7°.
    bank = math.degrees(math.atan(24.0 ** 2 / (9.80665 * 500.0)))
    assert all(abs(math.degrees(m.roll) - bank) < 0.5 for m in att), [round(math.degrees(m.roll), 2) for m in att]
    assert all(abs(math.degrees(m.pitch)) < 5.0 for m in att)


def test_the_scheduled_loiter_in_wind_and_turbulence_lands_as_processes_as_in_process(tmp_path):
    """jsbsim_windy_scheduled (6 m/s, moderate turbulence, time-scheduled loiter), a seed that lands
    in-process: `roost up` lands it at the same tick with the same miss, and the ground station sees
    a banking, gust-shaken aircraft (roll varying round the loop, not the calm loiter's constant)."""
    path = SCENARIOS / "jsbsim_windy_scheduled.yaml"
    scn = scenario.load(path)
    seed = 24
    env = free_env()
    with GroundStation(env["ROOST_GCS_UDP"]) as gcs, RoostUp(tmp_path, path, "--seed", str(seed), env=env) as up:
        rc, out, err = up.wait(timeout=170)
        s = up.summary
    assert rc == 0, (out, err)
    _lands_as_in_process(s, closedloop.run(scn, seed).verdict, scn)
    rolls = [math.degrees(m.roll) for m in gcs.of("ATTITUDE", 2, 1)]
    assert len(rolls) >= 0.9 * scn.history.samples and max(rolls) - min(rolls) > 3.0, rolls
