"""Flight procedures with the real processes (`roost up`): router, aircraft, drone SITL, guidance service.

Each test starts a run the way a user does, watches it the way a ground station does, and checks the
outcome against the in-process closed loop (the shells must add nothing)."""

from __future__ import annotations

import os
import signal
import socket
import subprocess

import pytest

from gcs import recorder
from harness import closedloop
from roost import scenario, udp, wire
from tests.support import SCENARIOS, roost_cmd, wait_until
from tests.sitl_support import (SITL_SCENARIOS, GroundStation, RoostUp, free_env, hostile_datagrams, pids_with,
                                send_while)

M = wire.mavlink
pytestmark = pytest.mark.timeout(180)


def _same_as_closed_loop(summary: dict, scn, *, miss_tol: float) -> None:
    ref = closedloop.run(scn).verdict
    period = 1.0 / scn.sim.control_rate_hz
    assert summary["outcome"] == ref.outcome
    assert abs(summary["touchdown_time"] - ref.t) <= period
    assert abs(summary["miss_distance"] - ref.miss_distance) <= miss_tol


def test_scenario1_lands_within_35_s_of_battery_low_while_under_attack(tmp_path):
    """Start scenario 1 with a ground station on the GCS port and garbage thrown at both listening
    ports; wait for comms loss, battery low; expect LANDED within 35 s of t_battery_low, every hostile
    datagram counted under its kind, and the same landing as the in-process closed loop."""
    scn = scenario.load(SCENARIOS / "scenario1.yaml")
    env = free_env()
    hostile = hostile_datagrams()
    with GroundStation(env["ROOST_GCS_UDP"]) as gcs, RoostUp(tmp_path, SCENARIOS / "scenario1.yaml", env=env) as up:
        running = lambda: up.proc.poll() is None
        send_while(running, env["ROOST_DRONE_UDP"], [d for d, _ in hostile["drone"]], period=0.1)
        send_while(running, env["ROOST_GUIDANCE_UDP"], [d for d, _ in hostile["aircraft"]], period=0.1)
        rc, out, err = up.wait()
        s = up.summary
    assert rc == 0, (out, err)
    assert s["outcome"] == "landed"
    # comms loss is detected by silence: after the last broadcast, within the 3 s timeout and a tick
    assert scn.history.t_comms_loss < s["t_comms_loss_detected"] <= scn.history.t_comms_loss + 3.0 + 0.05
    assert s["t_battery_low"] == pytest.approx(scn.mission.t_battery_low, abs=1e-6)
    assert 0.0 < s["touchdown_time"] - s["t_battery_low"] <= 35.0
    assert s["miss_distance"] <= scn.aircraft.pad_radius
    assert s["touchdown_relative_speed"] <= scn.mission.max_touchdown_speed
    assert s["predicted_miss_sigma"] > 0 and s["estimate"]["converged"]
    _same_as_closed_loop(s, scn, miss_tol=0.05)

    # the hostile datagrams were counted, by kind, and changed nothing above
    drone_rejects = s["links"]["drone"]["guidance"]["rejected"]
    guidance_rejects = s["links"]["guidance"]["aircraft"]["rejected"]
    # the drone link is signed (roost.signing), and a datagram from anyone but the peer is refused from
    # its bytes (roost.intake): framing first, then an unsigned frame stops there, before its CRC is read
    framing = {"unparsable", "truncated"}
    assert {k if k in framing else "unsigned" for _, k in hostile["drone"]} <= set(drone_rejects), drone_rejects
    # ... and so are the aircraft's broadcasts (the fleet key roost up writes), whose port also knows
    # its sender's ids
    assert {k if k in framing | {"wrong_sender"} else "unsigned"
            for _, k in hostile["aircraft"]} <= set(guidance_rejects), guidance_rejects
    # ... and no honest message was lost: every tick got its setpoint
    assert s["links"]["guidance"]["drone"]["sent"] >= s["processes"]["drone"]["ticks"]

    # the ground station saw both vehicles, their positions and the events
    assert {m.type for m in gcs.of("HEARTBEAT", 1, 1)} == {M.MAV_TYPE_OCTOROTOR}
    assert {m.type for m in gcs.of("HEARTBEAT", 2, 1)} == {M.MAV_TYPE_FIXED_WING}
    assert {m.type for m in gcs.of("HEARTBEAT", 1, 191)} == {M.MAV_TYPE_ONBOARD_CONTROLLER}
    assert len(gcs.of("GLOBAL_POSITION_INT", 2, 1)) == scn.history.samples
    assert len(gcs.of("GLOBAL_POSITION_INT", 1, 1)) >= 10 * s["touchdown_time"] - 2
    texts = " | ".join(gcs.texts())
    assert "battery low" in texts and "LANDED" in texts and "aircraft silent" in texts


def test_lockstep_is_deterministic_across_speedups(tmp_path):
    """The same scenario and seed at --speedup max and --speedup 20: same outcome, touchdown within
    one control period, miss within 1 cm (and both as the in-process closed loop); the same
    recording of the flight, however the bus put its samples together, the truth of both vehicles
    at 10 Hz of sim time to the verdict."""
    path = SITL_SCENARIOS / "sitl_short.yaml"
    scn = scenario.load(path)
    runs, flights = {}, {}
    for speed in ("max", "20"):
        d = tmp_path / speed
        d.mkdir()
        with RoostUp(d, path, "--speedup", speed) as up:
            rc, out, err = up.wait()
            assert rc in (0, 1), err
            runs[speed] = up.summary
        rec = recorder.read(up.run_dir / recorder.TELEMETRY)
        flights[speed] = {name: [{k: v for k, v in p.items() if k != "_wall"} for p in rec[name]]
                          for name in ("clock", "aircraft/ack", "truth/aircraft", "truth/drone", "guidance/nav",
                                       "guidance/plan")}
    assert flights["max"] == flights["20"]
    truth_t = [p["t"] for p in flights["max"]["truth/aircraft"]]
    assert truth_t == [p["t"] for p in flights["max"]["truth/drone"]]
    assert len(truth_t) == int(runs["max"]["sim_time"] * 10) + 1 and truth_t[-1] > runs["max"]["sim_time"] - 0.1
    fast, paced = runs["max"], runs["20"]
    assert fast["outcome"] == paced["outcome"] == "landed"
    assert abs(fast["touchdown_time"] - paced["touchdown_time"]) <= 1.0 / scn.sim.control_rate_hz
    assert abs(fast["miss_distance"] - paced["miss_distance"]) <= 0.01
    # paced means paced: never faster than 20 × wall time (how much slower depends on the machine's load,
    # which a test cannot know, so no lower bound)
    assert 0.0 < paced["realtime_factor"] <= 20.0 * 1.02
    _same_as_closed_loop(fast, scn, miss_tol=0.05)


@pytest.mark.parametrize("sig", [signal.SIGKILL, signal.SIGTERM, signal.SIGINT])
def test_killing_the_launcher_leaves_no_process_and_frees_the_ports(sig, tmp_path):
    """Kill `roost up` mid-flight: SIGTERM/SIGINT run its handlers, which stop the process group;
    after SIGKILL no handler can run, and the children notice their lifeline and go."""
    env = free_env()
    with RoostUp(tmp_path, SCENARIOS / "scenario1.yaml", "--speedup", "5", env=env) as up:
        assert wait_until(lambda: len(pids_with(up.run)) >= 3, 60, poll=0.1), "the processes did not start"
        tlog = up.run_dir / "drone.tlog"
        assert wait_until(lambda: tlog.exists() and tlog.stat().st_size > 10_000, 60), "the flight did not start"
        os.kill(up.proc.pid, sig)
        up.proc.wait()
        wait_until(lambda: not pids_with(up.run), 10, poll=0.1)
        assert pids_with(up.run) == []
    for name in ("ROOST_DRONE_UDP", "ROOST_GUIDANCE_UDP"):
        with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as s:
            s.bind(udp.parse_endpoint(env[name]))   # raises if a process still holds it


@pytest.mark.parametrize("case, needle", [("missing", "cannot read"), ("negative speed", "aircraft.speed")])
def test_bad_input_is_one_line_and_exit_2(case, needle, tmp_path):
    path = tmp_path / "bad.yaml"
    if case == "negative speed":
        path.write_text((SCENARIOS / "scenario1.yaml").read_text().replace("speed: 24.0", "speed: -3.0"))
    env = free_env()
    res = subprocess.run(roost_cmd() + ["up", str(path), "--run-dir", str(tmp_path / "r")], capture_output=True,
                         text=True, timeout=60, env=env)
    assert res.returncode == 2
    assert len(res.stderr.strip().splitlines()) == 1 and needle in res.stderr
    assert pids_with(env["ROOST_RUN"]) == []


def test_a_bad_endpoint_in_the_environment_is_exit_2_naming_it(tmp_path):
    env = free_env()
    env["ROOST_GCS_UDP"] = "nowhere"
    res = subprocess.run(roost_cmd() + ["up", str(SCENARIOS / "scenario1.yaml"), "--run-dir", str(tmp_path / "r")],
                         capture_output=True, text=True, timeout=60, env=env)
    assert res.returncode == 2 and "--gcs-udp" in res.stderr and len(res.stderr.strip().splitlines()) == 1
    assert pids_with(env["ROOST_RUN"]) == []


@pytest.mark.slow
@pytest.mark.parametrize("name", ["scenario2", "scenario3", "wind_orbit"])
def test_scenarios_land_as_in_process(name, tmp_path):
    scn = scenario.load(SCENARIOS / f"{name}.yaml")
    with RoostUp(tmp_path, SCENARIOS / f"{name}.yaml") as up:
        rc, out, err = up.wait()
    assert rc == 0, (out, err)
    _same_as_closed_loop(up.summary, scn, miss_tol=0.05)
