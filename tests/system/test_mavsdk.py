"""Unmodified MAVSDK (the `mavsdk` wheel, its C++ library inside) against `roost up --realtime`.

MAVSDK cannot sign, so these runs take the explicit `--insecure` opt-in. One ground station watches a
whole guided landing on the ground-station port; one offboard client flies the drone itself with
`--without guidance` on the offboard port.
"""

from __future__ import annotations

import json
import subprocess
import sys
import threading
import time

import numpy as np
import pytest

from tests.sitl_support import SITL_SCENARIOS, RoostUp, free_env
from tests.support import ROOT, wait_until

mavsdk = pytest.importorskip("mavsdk", reason="MAVSDK (pip mavsdk>=4) is not installed")
from mavsdk.plugins.action import Action, ActionError
from mavsdk.plugins.param import Param
from mavsdk.plugins.telemetry import FlightMode, LandedState, Telemetry

from sitl.vehicle.protocol import vehicle_params

pytestmark = pytest.mark.timeout(240)
EXAMPLES = ROOT / "examples"
SPEEDUP = 2   # free-running on a shared 2-core machine: a stall of 0.5 s of wall time is 1 s of sim


def _connect(url: str, sysid: int = 1, timeout: float = 30.0):
    m = mavsdk.Mavsdk(mavsdk.Configuration.create_with_component_type(mavsdk.ComponentType.GROUND_STATION))
    assert m.add_any_connection(url) == mavsdk.ConnectionResult.SUCCESS
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        systems = {s.get_system_id(): s for s in m.get_systems()}
        if sysid in systems and systems[sysid].has_autopilot():
            return m, systems[sysid], systems
        time.sleep(0.2)
    raise AssertionError(f"MAVSDK did not discover system {sysid} on {url}")


def _truth(run_dir, key: str) -> list[dict]:
    out = []
    for line in (run_dir / "telemetry.jsonl").read_text().splitlines():
        rec = json.loads(line)
        if rec["key"].endswith(key):
            out.append({"wall": rec["wall"], **rec["payload"]})
    return out


def test_mavsdk_follows_a_guided_landing_and_commands_the_drone(tmp_path, request):
    env = free_env()
    with RoostUp(tmp_path, SITL_SCENARIOS / "sitl_short.yaml", "--realtime", "--speedup", str(SPEEDUP),
                 "--insecure", env=env) as up:
        m, drone, systems = _connect(f"udpin://{env['ROOST_GCS_UDP']}")
        request.addfinalizer(m.destroy)   # now, not whenever the garbage collector runs
        tel, act, par = Telemetry(drone), Action(drone), Param(drone)
        samples, stop, modes = [], threading.Event(), []
        mode_sub = tel.subscribe_flight_mode(lambda mode, _ud: modes.append(mode))

        def watch():
            while not stop.is_set():
                samples.append({"wall": time.time(), "mode": tel.flight_mode(), "armed": tel.armed(),
                                "in_air": tel.in_air(), "landed": tel.landed_state(), "pos": tel.position(),
                                "vel": tel.velocity_ned(), "battery": tel.battery().remaining_percent})
                time.sleep(0.05)
        th = threading.Thread(target=watch, daemon=True)
        th.start()
        # Parameters: every one listed, and a set takes effect (read back, and echoed by the vehicle).
        params = par.get_all_params()
        assert sorted(p.name for p in params.float_params) == sorted(p.name for p in vehicle_params())
        assert not params.int_params
        par.set_param_float("MPC_LAND_SPEED", 0.9)
        assert par.get_param_float("MPC_LAND_SPEED") == pytest.approx(0.9)
        # Arming is answered (accepted: the drone is armed in the air); disarming in the air is refused.
        act.arm()
        with pytest.raises(ActionError, match="DENIED"):
            act.disarm()
        aircraft_seen = wait_until(lambda: 2 in {x.get_system_id() for x in m.get_systems()}, 10.0)
        rc, out, err = up.wait()
        wait_until(lambda: samples[-1]["landed"] == LandedState.ON_GROUND and not samples[-1]["armed"], 5)
        stop.set()
        th.join()
        tel.unsubscribe_flight_mode(mode_sub)
        s = up.summary
    assert rc == 0 and s["outcome"] == "landed", (out, err)
    assert aircraft_seen
    # HOLD until the guidance service streams setpoints and switches, then OFFBOARD to the touchdown
    first_offboard = modes.index(FlightMode.OFFBOARD)
    assert FlightMode.HOLD in modes[:first_offboard], modes[:first_offboard + 1]
    flying = [x for x in samples if x["in_air"] and x["mode"] != FlightMode.UNKNOWN]   # once a heartbeat is in
    assert flying and all(x["armed"] and x["landed"] == LandedState.IN_AIR for x in flying)
    last = samples[-1]
    assert last["landed"] == LandedState.ON_GROUND and not last["in_air"] and not last["armed"]
    assert s["links"]["drone"]["gcs"]["sent"] > 0
    # position, velocity and battery: the drone's truth at the same wall time, within what 10 Hz
    # telemetry and a few ms of latency at 4x allow
    truth = _truth(up.run_dir, "truth/drone")
    walls = np.array([tr["wall"] for tr in truth])
    from roost.frames import local_frame
    from roost.scenario import load
    frame = local_frame(load(SITL_SCENARIOS / "sitl_short.yaml").origin)
    checked = 0
    for x in flying[::10]:
        if np.isnan(x["pos"].latitude_deg):
            continue
        tr = truth[int(np.argmin(np.abs(walls - x["wall"])))]
        r = frame.geodetic_to_mission(x["pos"].latitude_deg, x["pos"].longitude_deg, x["pos"].absolute_altitude_m)
        assert np.linalg.norm(r - np.array(tr["position"])) < 8.0
        v = np.array([x["vel"].north_m_s, x["vel"].east_m_s, -x["vel"].down_m_s])
        assert np.linalg.norm(v - np.array(tr["velocity"])) < 2.0
        assert abs(x["battery"] - tr["battery"]) < 3.0
        checked += 1
    assert checked >= 5


def test_mavsdk_example_flies_the_drone_offboard_to_a_point_and_holds_it(tmp_path, request):
    """Bring your own guidance: examples/mavsdk_offboard.py on the offboard port arms, starts offboard,
    flies 36 m off and holds the point within 1 m; a parameter set by another MAVSDK client (the
    speed limit of the vehicle's own position controller) is what it flies with."""
    env = free_env()
    with RoostUp(tmp_path, SITL_SCENARIOS / "sitl_short.yaml", "--realtime", "--speedup", str(SPEEDUP),
                 "--insecure", "--without", "guidance", env=env):
        m, drone, _ = _connect(f"udpout://{env['ROOST_DRONE_UDP']}")
        request.addfinalizer(m.destroy)
        tel, par = Telemetry(drone), Param(drone)
        par.set_param_float("MPC_XY_VEL_MAX", 3.0)
        assert par.get_param_float("MPC_XY_VEL_MAX") == pytest.approx(3.0)
        example = subprocess.Popen([sys.executable, str(EXAMPLES / "mavsdk_offboard.py"), "--url",
                                    f"udpout://{env['ROOST_DRONE_UDP']}", "--north", "30", "--east", "-20", "--up", "5",
                                    "--seconds", str(70.0 / SPEEDUP)], stdout=subprocess.PIPE,
                                   stderr=subprocess.DEVNULL, text=True)
        speeds = []
        while example.poll() is None:
            v = tel.velocity_ned()
            speeds.append(float(np.hypot(v.north_m_s, v.east_m_s)))
            time.sleep(0.05)
        out = example.stdout.read()
        mode = tel.flight_mode()
    assert example.returncode == 0, out
    distances = [float(line.split()[2]) for line in out.splitlines() if " distance " in line]
    assert distances[0] > 20.0, out
    held = distances[-int(20.0 / SPEEDUP):]   # the last 20 s of sim time
    assert max(held) < 1.0, out
    assert max(speeds) < 3.0 + 0.3 and max(speeds) > 2.5
    assert mode == FlightMode.HOLD   # the example stopped offboard: the vehicle holds where it is


