"""Crash and restart: the guidance service is SIGKILLed after comms loss, `roost up` restarts it, it
resumes from its journal, and the drone still lands — with the estimate of an uninterrupted run."""

from __future__ import annotations

import numpy as np
import pytest

from guidance_service import journal
from guidance_service.core import GuidanceConfig, GuidanceCore
from harness import closedloop
from roost import scenario, udp, wire
from roost.frames import local_frame
from sitl import history
from tests import attacks
from tests.reliability_support import journal_samples, kill_guidance_at
from tests.sitl_support import SITL_SCENARIOS, RoostUp, free_env

SHORT = SITL_SCENARIOS / "sitl_short.yaml"


def test_journal_survives_a_torn_line_and_restores_history_and_state(tmp_path):
    scn = scenario.load(SHORT)
    ref = closedloop.run(scn)
    path = tmp_path / journal.JOURNAL_NAME
    w = journal.JournalWriter(path)
    w.sync(ref.core, 40.0, signing_timestamp=1234, heard={(2, 2, 1): 5000})
    w.sync(ref.core, 40.5, 1234, heard={(2, 2, 1): 5000})   # nothing newer: no record
    w.sync(ref.core, 41.0, 1234, heard={(2, 2, 1): 7000, (2, 9, 1): 10})
    w.close()
    with open(path, "a") as f:
        f.write('{"k":"sample","t":41.0,"ms":99')   # the kill cut this write short
    j = journal.read(path)
    assert j["torn"] and len(j["samples"]) == scn.history.samples and j["state"]["signing_timestamp"] == 1234
    assert j["heard"] == {(2, 2, 1): 7000, (2, 9, 1): 10}
    assert sum('"k":"heard"' in line for line in path.read_text().splitlines()) == 2
    core = GuidanceCore(GuidanceConfig.from_scenario(scn))
    assert journal.restore(core, j)
    assert set(core.samples) == set(ref.core.samples)
    assert core.t_comms_lost == ref.core.t_comms_lost and core.fit is not None
    np.testing.assert_array_equal(core.fit.q, ref.core.fit.q)   # same history → the same estimate, bit for bit
    np.testing.assert_array_equal(core.kf.x, ref.core.kf.x)
    assert np.all(np.diag(core.kf.P - ref.core.kf.P) == pytest.approx(
        [journal.INFLATE_POSITION] * 3 + [journal.INFLATE_VELOCITY] * 3))
    assert core.t_battery_low is None and core.lander.phase == "hold"   # the landing is re-planned


@pytest.mark.timeout(200)
@pytest.mark.parametrize("trial", [0])
def test_sigkill_after_comms_loss_restarts_resumes_and_lands(tmp_path, trial):
    """Start the short scenario; after comms loss (at a seeded random sim time between comms loss and
    touchdown) SIGKILL the guidance service; expect the launcher to restart it, the drone's failsafe
    to hold meanwhile, LANDED, the journal holding the whole history once, and the estimate equal to
    the uninterrupted in-process run's."""
    scn = scenario.load(SHORT)
    ref = closedloop.run(scn)
    lo, hi = scn.history.t_comms_loss + 3.5, ref.verdict.t - 3.0
    t_kill = float(np.random.default_rng([2026, trial]).uniform(lo, hi))
    with RoostUp(tmp_path, SHORT) as up:
        killed = kill_guidance_at(up.run, up.run_dir, t_kill, lambda: up.proc.poll() is None)
        rc, out, err = up.wait(timeout=150)
        s = up.summary
    assert killed is not None, "the run ended before the kill"
    assert s["guidance_restarts"] and len(s["guidance_restarts"]) == 1, s.get("error")
    assert rc == 0 and s["outcome"] == "landed", (t_kill, s.get("error"), out, err)
    times = journal_samples(up.run_dir)
    expected = [wire.time_ms(t) for t in history.sample_times(scn)]
    assert sorted(times) == expected                               # intact, each sample once
    est = s["estimate"]["q"]
    np.testing.assert_allclose([est[k] for k in ("x0", "y0", "z0", "psi0", "v", "rho")], ref.core.fit.q,
                               rtol=0, atol=1e-9)
    log = (up.run_dir / "guidance.log").read_text()
    assert "resumed from" in log
    print(f"killed at t={killed:.2f} s, landed at t={s['touchdown_time']:.2f} s, miss {s['miss_distance']:.3f} m")


@pytest.mark.timeout(200)
def test_a_sender_with_the_link_key_gets_nothing_flown_while_the_service_is_down(tmp_path):
    """A separate process holding the link key sends fresh signed setpoints as the guidance service
    from an address of its own, all run long; the guidance service is SIGKILLed after comms loss and
    restarted. The drone's port knows the service's configured source address, so every one of those
    frames is refused from its bytes (``wrong_address``), before the service dies, while it is down
    and after it is back; the drone lands, flying the real service's setpoints only."""
    import multiprocessing as mp

    scn = scenario.load(SHORT)
    ref = closedloop.run(scn)
    env = free_env()
    ctx = mp.get_context("spawn")
    stop, sent = ctx.Event(), ctx.Value("l", 0, lock=False)
    insider = ctx.Process(target=attacks.keyed_setpoints,
                          args=(udp.parse_endpoint(env["ROOST_DRONE_UDP"]), env["ROOST_SIGNING_KEY"], stop, sent),
                          daemon=True)
    insider.start()
    try:
        with RoostUp(tmp_path, SHORT, env=env) as up:
            killed = kill_guidance_at(up.run, up.run_dir, scn.history.t_comms_loss + 5.0, lambda: up.proc.poll() is None)
            rc, out, err = up.wait(timeout=150)
            s = up.summary
    finally:
        stop.set()
        insider.join(10)
    rejected = s["links"]["drone"]["guidance"]["rejected"]
    print(f"the insider sent {sent.value} keyed setpoints; the guidance service killed at t={killed}, restarted "
          f"{s['guidance_restarts']}; the drone refused {rejected}; {s['outcome']}, miss {s['miss_distance']}")
    assert killed is not None and len(s["guidance_restarts"]) == 1, (s.get("error"), out, err)
    assert rc == 0 and s["outcome"] == "landed", (s.get("error"), out, err)
    # the keyed frames from elsewhere refused from their bytes, all run long
    assert rejected["wrong_address"] > 0
    assert rejected.get("replayed", 0) == 0   # the real service was never locked out by the insider's timestamps
    assert s["miss_distance"] < 2 * ref.verdict.miss_distance + 1.0


def _fly_with_a_crash(scn, t_kill: float, gap: float):
    """The closed loop, except that the guidance core dies at t_kill and a new one, restored from the
    journal's records, takes over ``gap`` s later; meanwhile nobody commands the drone (failsafe)."""
    from sitl.aircraft_sim import AircraftSim, Heartbeat
    from sitl.world import DroneWorld

    frame = local_frame(scn.origin)
    world, aircraft = DroneWorld(scn), AircraftSim(scn)
    core = GuidanceCore(GuidanceConfig.from_scenario(scn))
    saved, low, next_status, t_back = None, False, 0.0, None
    while True:
        t = world.t
        due = aircraft.due(t)
        low = low or world.battery_low_due()
        status = t + 1e-9 >= next_status          # the drone repeats its battery state every second
        next_status += 1.0 if status else 0.0
        fix = world.gps_fix()
        if core is None and t >= t_back:
            core = GuidanceCore(GuidanceConfig.from_scenario(scn))
            journal.restore(core, saved)
        if core is not None:
            for m in due:
                if isinstance(m, Heartbeat):
                    core.on_aircraft_heartbeat(t)
                else:
                    core.on_aircraft_sample(t, *wire.quantize_aircraft_sample(frame, m.t, m.y))
            if low and status:
                core.on_battery_low(t)
            if fix is not None:
                core.on_gps(t, wire.quantize_position(frame, fix))
            world.command(wire.quantize_accel(core.tick(t)), t)
            if saved is None and t >= t_kill:
                saved = {"samples": dict(core.samples), "state": journal.state_record(core, t)}
                core, t_back = None, t + gap
        verdict = world.advance()
        if verdict is not None:
            return verdict


@pytest.mark.parametrize("t_kill, gap", [(45.0, 4.0), (55.0, 0.5), (55.7, 4.0), (53.5, 10.0), (56.1, 4.0)])
def test_a_crash_in_the_last_metres_of_the_descent_is_survived(t_kill, gap):
    """In-process: the guidance core dies during the rendezvous or the final descent (55.7 s: 0.3 m
    above the pad) and comes back from its journal ``gap`` s later; the failsafe climbs clear (it must
    not brake into the aircraft), the restored core holds above the predicted pad (it must not brake
    to a fixed point either) or re-plans, and the drone lands."""
    scn = scenario.load(SHORT)
    v = _fly_with_a_crash(scn, t_kill, gap)
    assert v.outcome == "landed", v


@pytest.mark.timeout(200)
def test_a_restarted_service_refuses_the_aircraft_s_recorded_broadcasts_as_replays(tmp_path):
    """Record the aircraft's signed broadcasts where anyone can hear them (the ground-station port),
    SIGKILL the guidance service after comms loss, and once it has resumed send it the whole recording;
    expect every frame of it refused — from its bytes, as the aircraft's ids from another address than
    the aircraft's configured source (roost.intake), or as a replay (its journal knows the newest stamp
    it heard) — comms loss never ended, and the landing and estimate of the uninterrupted in-process
    run. A fresh receiver would take frames up to a minute old on a stream it had not heard, and hear
    the aircraft talking again."""
    import socket
    import threading

    from gcs import recorder
    from tests.sitl_support import free_env

    scn = scenario.load(SHORT)
    ref = closedloop.run(scn)
    env = free_env()
    ears = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    ears.bind(udp.parse_endpoint(env["ROOST_GCS_UDP"]))
    ears.settimeout(0.05)
    heard: list[bytes] = []
    done = threading.Event()

    def listen() -> None:
        while not done.is_set():
            try:
                data = ears.recv(65535)
            except OSError:
                continue
            if len(data) > 6 and data[0] == 0xFD and (data[5], data[6]) == (wire.AIRCRAFT_SYSID, wire.AIRCRAFT_COMPID):
                heard.append(data)

    th = threading.Thread(target=listen, daemon=True)
    th.start()
    try:
        with RoostUp(tmp_path, SHORT, env=env) as up:
            alive = lambda: up.proc.poll() is None
            killed = kill_guidance_at(up.run, up.run_dir, scn.history.t_comms_loss + 4.0, alive)
            log = up.run_dir / "guidance.log"
            assert attacks.wait_for(lambda: "resumed from" in log.read_text(), 30.0) or not alive()
            recording = list(heard)
            with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as mouth:
                for data in recording:
                    mouth.sendto(data, udp.parse_endpoint(env["ROOST_GUIDANCE_UDP"]))
            rc, out, err = up.wait(timeout=150)
            s = up.summary
    finally:
        done.set()
        th.join()
        ears.close()
    assert killed is not None, "the run ended before the kill"
    assert rc == 0 and s["outcome"] == "landed", (s.get("error"), out, err)
    assert s["broadcasts_signed"] is True and len(s["guidance_restarts"]) == 1
    frames = sum(len(wire.parse_datagram(wire.new_mav(255, 0), d)[0]) for d in recording)
    assert frames > scn.history.samples                       # the whole history, and its heartbeats
    link = s["links"]["guidance"]["aircraft"]
    rejected = link["rejected"]
    print(f"recording: {len(recording)} datagrams, {frames} frames; restarted service's aircraft link: {link}")
    assert link["received"] == 0, link                        # the restarted service took none of it,
    # ... and refused every frame, bar any datagram the kernel dropped (counted as overflow)
    refused = rejected.get("wrong_address", 0) + rejected.get("replayed", 0)
    assert refused == frames or (0 < refused and rejected.get("overflow")), link
    events = [e["name"] for e in recorder.read(up.run_dir / recorder.TELEMETRY)["events"]]
    assert "comms_restored" not in events
    est = s["estimate"]["q"]
    np.testing.assert_allclose([est[k] for k in ("x0", "y0", "z0", "psi0", "v", "rho")], ref.core.fit.q,
                               rtol=0, atol=1e-9)
