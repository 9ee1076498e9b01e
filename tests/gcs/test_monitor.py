"""The monitor's view model: payloads in, the numbers a person watching reads out."""

import math

import numpy as np
import pytest

from gcs import monitor
from gcs.monitor import event_line, screen, status_line
from gcs.monitor_state import MonitorState
from guidance_service.core import GuidanceConfig, GuidanceCore
from roost import bus, circle
from sitl.history import measurements

RUN = "roost/s1"


def _tokens(line: str) -> dict:
    return dict(tok.split("=", 1) for tok in line.split())


def _feed(state, name, payload, wall=100.0, run=RUN):
    # Through the real encoder/decoder, as on the bus (NaN → null).
    return state.update(f"{run}/{name}", bus.decode(bus.encode(payload)), wall)


def test_view_from_a_real_guidance_core_after_comms_loss(scenario1):
    """Feed a GuidanceCore the scenario's history, close it by silence, and read its own payloads back."""
    core = GuidanceCore(GuidanceConfig.from_scenario(scenario1))
    t, Y = measurements(scenario1)
    for ti, y in zip(t, Y):
        core.on_aircraft_sample(float(ti), float(ti), y)
        core.tick(float(ti))
    t_now = float(t[-1]) + 4.0
    core.tick(t_now)
    assert core.fit is not None and core.t_comms_lost is not None
    state = MonitorState()
    _feed(state, "guidance/estimate", core.estimate_message(t_now))
    _feed(state, "guidance/nav", core.nav_message(t_now))
    _feed(state, "guidance/plan", core.plan_message(t_now))
    v = state.view(100.0)
    assert v.estimate.q == pytest.approx(core.fit.q, rel=0, abs=1e-9)
    assert v.estimate.sigma == pytest.approx(core.fit.std, rel=1e-12)
    assert v.estimate.residual_rms == pytest.approx(core.fit.residual_rms)
    assert v.estimate.samples == len(t)
    assert v.t_comms_lost == core.t_comms_lost and v.t_last_aircraft == pytest.approx(t[-1])
    assert v.comms == f"lost@{core.t_comms_lost:.1f}"
    assert v.nav_sigma == pytest.approx(core.kf.position_sigma)
    assert v.phase == "hold" and v.t == t_now
    tok = _tokens(status_line(v))
    assert tok["rho"] == f"{core.fit.q[5]:.1f}±{core.fit.std[5]:.1f}"
    assert tok["est_n"] == str(len(t)) and tok["phase"] == "hold"
    assert f"{core.fit.q[5]:.1f}±{core.fit.std[5]:.1f}" in screen(v)


def test_derived_errors_against_the_truth_extrapolated_to_the_estimate_time():
    state = MonitorState()
    _feed(state, "truth/drone", {"t": 10.0, "position": [1.0, 2.0, 100.0], "velocity": [3.0, -1.0, 0.5],
                                 "failsafe": False, "battery": 55.0})
    _feed(state, "guidance/nav", {"t": 10.1, "x": [1.4, 1.8, 100.1, 3.0, -1.0, 0.5], "position_sigma": 0.4})
    q = np.array([500.0, 0.0, 100.0, math.pi / 2, 24.0, 500.0])
    pos, vel, _ = circle.kinematics(q, [10.0])
    _feed(state, "truth/aircraft", {"t": 10.0, "position": pos[0], "velocity": vel[0], "psi": 1.7})
    pad = pos[0] + vel[0] * 0.2 + [3.0, 4.0, 4.0]      # predicted pad at t = 10.2, off by (3, 4) m
    _feed(state, "guidance/plan", {"t": 10.2, "phase": "rendezvous", "pad": pad, "distance_to_pad": 321.5,
                                   "predicted_miss_sigma": 1.59, "touchdown_time": 170.0, "t_last_aircraft": 9.5,
                                   "t_comms_lost": None})
    v = state.view(100.5)
    truth = np.array([1.0, 2.0, 100.0]) + 0.1 * np.array([3.0, -1.0, 0.5])
    assert v.nav_error == pytest.approx(np.linalg.norm(np.array([1.4, 1.8, 100.1]) - truth))
    assert v.pad_error == pytest.approx(5.0)
    assert v.drone.speed == pytest.approx(math.sqrt(9 + 1 + 0.25))
    assert v.aircraft.speed == pytest.approx(24.0)
    assert v.comms == "ok:0.7s"           # sim t 10.2, last broadcast heard at 9.5
    tok = _tokens(status_line(v))
    assert tok["t"] == "10.20" and tok["phase"] == "rendezvous" and tok["d_pad"] == "321.50"
    assert tok["miss_sigma"] == "1.59" and tok["pad_err"] == "5.00" and tok["battery"] == "55"
    assert "stale" not in tok
    assert set(_tokens(status_line(state.view(103.0)))["stale"].split(",")) == {
        "truth/drone", "guidance/nav", "truth/aircraft", "guidance/plan"}


def test_events_verdict_counters_and_comms_loss_from_events_alone():
    state = MonitorState()
    _feed(state, "clock", {"t": 133.0, "tick": 6650})
    lines = _feed(state, "events", {"t": 133.02, "source": "guidance", "name": "comms_loss", "text": "silent 3 s"})
    assert [event_line(*e) for e in lines] == ["event run=s1 t=133.02 source=guidance name=comms_loss text=silent 3 s"]
    assert state.view(0).comms == "lost@133.0"
    assert state.view(103.0).stale == ("clock",)
    _feed(state, "events", {"t": 168.75, "source": "drone", "name": "verdict", "text": "LANDED", "outcome": "landed",
                            "miss_distance": 1.21, "relative_speed": 0.25})
    _feed(state, "stats/drone", {"t": 168.75, "links": {"guidance": {"sent": 5, "received": 4,
                                                                     "rejected": {"bad_crc": 2, "stale": 1}},
                                                        "gcs": {"sent": 9, "received": 0, "rejected": {}}}})
    _feed(state, "counters/guidance", {"t": 160.0, "links": {"drone": {"rejected": {"bad_crc": 3}}}})
    assert state.view(0).rejected["guidance"] == {"bad_crc": 3}
    _feed(state, "stats/guidance", {"links": {"drone": {"rejected": {"bad_crc": 4}}}})
    v = state.view(0)
    assert v.verdict["outcome"] == "landed" and v.verdict["miss_distance"] == 1.21
    assert state.view(1e9).stale == ()      # after the verdict, silence is the end of the run
    assert v.rejected == {"drone": {"bad_crc": 2, "stale": 1}, "guidance": {"bad_crc": 4}}
    assert monitor.rejected_total(v) == 7
    assert _tokens(status_line(v))["verdict"] == "landed"
    for k in range(12):
        _feed(state, "events", {"t": 170.0 + k, "source": "x", "name": f"e{k}", "text": ""})
    assert [e[2] for e in state.view(0).events] == [f"e{k}" for k in range(4, 12)]


def test_a_restarted_clock_starts_a_fresh_view_but_keeps_the_events():
    state = MonitorState()
    _feed(state, "clock", {"t": 50.0, "tick": 2500})
    _feed(state, "guidance/plan", {"t": 50.0, "phase": "hold", "distance_to_pad": 400.0})
    _feed(state, "events", {"t": 50.0, "source": "drone", "name": "x", "text": "before"})
    lines = _feed(state, "clock", {"t": 0.0, "tick": 0})
    assert len(lines) == 1 and lines[0][1][2] == "restart" and "from 50.0 s to 0.0 s" in lines[0][1][3]
    v = state.view(0)
    assert v.t == 0.0 and v.distance_to_pad is None and v.restarts == 1
    assert [e[2] for e in v.events] == ["x", "restart"]
    _feed(state, "clock", {"t": 49.5, "tick": 2475})
    _feed(state, "guidance/nav", {"t": 53.0, "x": [0] * 6})  # another process's samples may run ahead
    _feed(state, "clock", {"t": 49.6, "tick": 2480})         # of a delayed batch of clock samples
    _feed(state, "clock", {"t": 49.1, "tick": 2455})         # and a small step back is no restart
    assert state.view(0).restarts == 1 and state.view(0).t == 53.0


def test_hostile_payloads_leave_fields_unknown():
    state = MonitorState()
    for name, payload in [("truth/drone", {"t": float("nan"), "position": [1, "a", 3], "velocity": None}),
                          ("guidance/nav", {"t": 1.0, "x": [1, 2, 3], "position_sigma": "big"}),
                          ("guidance/estimate", {"t": 1.0, "q": {"x0": 1.0}, "cov": [[1]]}),
                          ("guidance/estimate", {"t": 1.0, "q": [1, 2]}),
                          ("guidance/plan", {"t": True, "phase": 7, "pad": [float("inf")] * 3}),
                          ("stats/drone", {"links": {"a": {"rejected": {"x": "many"}}, "b": 3}}),
                          ("events", {"t": 2.0, "name": "\x1b[2Jspoof", "text": "a\nb"})]:
        _feed(state, name, payload)
    assert state.update("elsewhere/x", {"t": 1.0}, 0.0) == [] and state.update("roost/s1", {}, 0.0) == []
    v = state.view(0)
    assert v.drone.position is None and v.nav.position is None and v.nav_sigma is None
    assert v.estimate is None and v.phase is None and v.pad_error is None
    assert v.rejected == {"drone": {}} and v.t == 2.0
    assert "\x1b" not in screen(v) and "\n" not in v.events[-1][3]
    assert _tokens(status_line(v))["drone"] == "-"


def test_the_most_recently_heard_run_is_shown():
    state = MonitorState()
    _feed(state, "clock", {"t": 5.0}, wall=1.0, run="roost/a")
    _feed(state, "clock", {"t": 7.0}, wall=2.0, run="roost/b")
    v = state.view(2.0)
    assert v.run == "b" and v.t == 7.0 and v.runs == ("a", "b")
    assert "runs seen: a, b" in screen(v)
    assert "waiting" in screen(MonitorState().view(0.0), "tcp/x:1")


@pytest.mark.parametrize("argv, needle", [
    (["--zenoh", "foo"], "--zenoh foo"),
    (["--duration", "0"], "--duration"),
    (["--duration", "nan"], "--duration"),
    (["--run", "a/b"], "--run"),
])
def test_bad_monitor_options_are_one_line_and_exit_2(argv, needle, capsys):
    from harness import cli
    assert cli.main(["monitor", "--plain", *argv]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and needle in err[0] and err[0].startswith("roost monitor: error:")


def test_no_router_within_the_duration_is_exit_1(capsys):
    from harness import cli
    from roost import udp
    port = udp.free_port(kind=1)
    assert cli.main(["monitor", "--plain", "--zenoh", f"tcp/127.0.0.1:{port}", "--duration", "0.6"]) == 1
    assert "no Zenoh router" in capsys.readouterr().err


def test_the_relative_sensors_frames_and_what_the_guidance_took(monkeypatch):
    """Frames of a real in-process camera run, as the drone puts them on truth/target_sensor, and the
    guidance's counters: the monitor counts them, false ones apart, and shows the latency."""
    from harness import closedloop
    from roost import scenario, wire
    from tests.support import SCENARIOS
    scn = scenario.load(SCENARIOS / "scenario2_camera.yaml")
    frames = []
    world_frames = closedloop.DroneWorld.target_frames

    def spy(world):
        got = world_frames(world)
        frames.extend((world.t, f) for f in got)
        return got

    monkeypatch.setattr(closedloop.DroneWorld, "target_frames", spy)
    result = closedloop.run(scn)
    assert frames and len(frames) == result.sensor.detections + result.sensor.outliers
    state = MonitorState()
    for t, f in frames:
        msg = wire.landing_target(f.t, f.r_ned, f.q, f.kind)
        _feed(state, "truth/target_sensor", {"t": t, "t_measured": f.t, "kind": f.kind, "outlier": f.outlier,
                                             "frame": "BODY_FRD", "xyz": [msg.x, msg.y, msg.z], "q": list(msg.q),
                                             "r_ned": f.r_ned})
    _feed(state, "counters/guidance", {"t": frames[-1][0], "links": {"drone": {"sent": 1, "received": 1,
                                                                               "rejected": {"target_stale": 2}}},
                                       "relative_fixes": {"accepted": result.intake.accepted,
                                                          "refused": {"target_stale": 2}}})
    ts = state.view(100.0).target_sensor
    assert (ts.frames, ts.outliers, ts.accepted) == (len(frames), result.sensor.outliers, result.intake.accepted)
    assert ts.age == pytest.approx(math.ceil(scn.drone.target_sensor.latency * 50 - 1e-9) / 50, abs=1e-9)
    tok = _tokens(status_line(state.view(100.0)))
    assert tok["target_frames"] == str(len(frames)) and tok["target_refused"] == "2"
    assert f"{len(frames)} LANDING_TARGET frames sent" in screen(state.view(100.0))
def test_precision_state_from_a_real_core_with_a_camera():
    """A core with a relative sensor starts its acquisition at the battery-low event; the plan's
    precision block reaches the view, the status line and the screen."""
    from roost import scenario
    scn = scenario.load("scenarios/scenario2_camera.yaml")
    core = GuidanceCore(GuidanceConfig.from_scenario(scn))
    t, Y = measurements(scn)
    for ti, y in zip(t, Y):
        core.on_aircraft_sample(float(ti), float(ti), y)
        core.on_gps(float(ti), scn.drone.position)
        core.tick(float(ti))
    t_now = scn.mission.t_battery_low
    core.on_gps(float(t[-1]) + 4.0, scn.drone.position)
    core.tick(float(t[-1]) + 4.0)
    core.on_battery_low(t_now)
    core.on_gps(t_now, scn.drone.position)
    core.tick(t_now)
    plan = core.plan_message(t_now)
    assert plan["precision"]["state"] == "acquiring" and plan["precision"]["fixes"] == 0
    state = MonitorState()
    _feed(state, "guidance/plan", plan)
    v = state.view(100.0)
    assert v.precision == "acquiring" and v.rel_sigma == pytest.approx(core.precision.rel_sigma(t_now))
    tok = _tokens(status_line(v))
    assert tok["precision"] == "acquiring" and tok["target_fixes"] == "0"
    assert "precision  ACQUIRING" in screen(v)
    assert any(e.name == "landing" and "stand-off" in e.text for e in core.events)
