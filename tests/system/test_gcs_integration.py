"""The ground station against a real `roost up` of scenario 1, as a flight procedure:

start MAVProxy headless on the ground-station port, start scenario 1 at 25× real time with
`--monitor` (a monitor attached before anything runs), wait until the drone has flown 40 s of sim
time, attach a second `roost monitor --plain` for a few seconds, wait for the verdict. Then: both
monitors showed the live values and the events of the run, each process's .tlog opens in mavlogdump.py
with exactly the message counts of the summary, MAVProxy saw both vehicles and the drone's status
texts, and `roost plot` draws the recorded run.
"""

import json
import shutil
import subprocess
import sys
import threading
import time
from pathlib import Path

import numpy as np
import pytest

from gcs import recorder
from gcs.rundir import load_run
from guidance_service import estimation
from roost import circle, scenario, wire
from roost.frames import local_frame
from tests.support import SCENARIOS, roost_cmd, wait_until
from tests.sitl_support import RoostUp, free_env

pytestmark = pytest.mark.timeout(150)
SPEEDUP = 15            # the monitor's window (ATTACH_AT + MONITOR_FOR wall s, and its start-up) must end before the verdict
ATTACH_AT = 40.0        # sim s
MONITOR_FOR = 4.0       # wall s


def _mavproxy() -> list[str] | None:
    exe = Path(sys.executable).with_name("mavproxy.py")
    if exe.exists():
        return [sys.executable, str(exe)]
    found = shutil.which("mavproxy.py")
    return [found] if found else None


def _telemetry_time(path: Path) -> float:
    """Largest sim time of a clock sample recorded so far (0 before the run starts)."""
    try:
        lines = path.read_text().splitlines()[-50:]
    except OSError:
        return 0.0
    best = 0.0
    for line in lines:
        try:
            rec = json.loads(line)
        except ValueError:
            continue
        if rec.get("key", "").endswith("/clock"):
            best = max(best, float(rec["payload"]["t"]))
    return best


def _reader(stream, sink: list) -> threading.Thread:
    th = threading.Thread(target=lambda: sink.extend(iter(stream.readline, "")), daemon=True)
    th.start()
    return th


@pytest.fixture(scope="module")
def flight(tmp_path_factory):
    tmp = tmp_path_factory.mktemp("gcs")
    env = free_env()
    mavproxy, mp_out, mp_dir = None, [], tmp / "mavproxy"
    cmd = _mavproxy()
    if cmd is not None:
        mp_dir.mkdir()
        # Focused on the drone (sysid 1) so that its STATUSTEXTs are printed; it sees every sysid anyway.
        mavproxy = subprocess.Popen(cmd + [f"--master=udpin:{env['ROOST_GCS_UDP']}", "--daemon",
                                           "--target-system=1", "--target-component=1", "--default-modules=link",
                                           # its log writer otherwise flushes only when its buffer fills,
                                           # and a terminated MAVProxy loses what was still buffered
                                           "--cmd=set flushlogs 1",
                                           f"--state-basedir={mp_dir}", f"--logfile={mp_dir / 'mav.tlog'}"],
                                    cwd=mp_dir, stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True)
        mp_thread = _reader(mavproxy.stdout, mp_out)
        wait_until(lambda: any("Waiting for heartbeat" in line for line in mp_out), timeout=30)
    monitor_out: list = []
    # A reused run directory: what an earlier run left must not end up in this run's logs.
    stale = tmp / "run"
    stale.mkdir()
    for name in ("aircraft", "guidance", "drone"):
        (stale / f"{name}.tlog").write_bytes(b"\0" * 8 + wire.attitude(0.0, 0.0).pack(wire.new_mav(9, 9)))
    (stale / recorder.TELEMETRY).write_text('{"key": "roost/old/events", "payload": {"t": 1.0, "name": "old"}}\n')
    try:
        with RoostUp(tmp, SCENARIOS / "scenario1.yaml", "--speedup", str(SPEEDUP), "--monitor", env=env) as up:
            telemetry = up.run_dir / recorder.TELEMETRY
            deadline = time.monotonic() + 60
            while _telemetry_time(telemetry) < ATTACH_AT and time.monotonic() < deadline and up.proc.poll() is None:
                time.sleep(0.05)
            mon = subprocess.Popen(roost_cmd() + ["monitor", "--plain", "--zenoh", env["ROOST_ZENOH"],
                                                  "--run", up.run, "--duration", str(MONITOR_FOR)],
                                   stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
                                   env={**env, "ROOST_BUS_CREDENTIALS": str(up.run_dir / "bus")})   # as observer
            mon_out, mon_err = mon.communicate(timeout=60)
            monitor_out = mon_out.splitlines()
            code, out, err = up.wait(120)
            summary = up.summary
            run_dir = up.run_dir
    finally:
        if mavproxy is not None:
            # Its last packets into its log: on a loaded machine MAVProxy (one Python thread) may still
            # be working through the feed when the run ends, so wait for the verdict it must print.
            deadline = time.monotonic() + 20
            while not any("AP: LANDED" in line for line in mp_out) and time.monotonic() < deadline:
                time.sleep(0.1)
            # ...and for its log writer (flushing per packet, set above) to have written them: the
            # verdict's STATUSTEXT bytes in the file.
            tlog_path = mp_dir / "mav.tlog"
            while time.monotonic() < deadline and not (tlog_path.exists() and b"LANDED: miss" in tlog_path.read_bytes()):
                time.sleep(0.2)
            mavproxy.terminate()
            try:
                mavproxy.wait(10)
            except subprocess.TimeoutExpired:
                mavproxy.kill()
                mavproxy.wait()
            mp_thread.join(5)
    assert code == 0, (out, err)
    return {"summary": summary, "run_dir": run_dir, "monitor": monitor_out, "monitor_err": mon_err, "up_out": out,
            "mavproxy": mp_out if cmd is not None else None, "mavproxy_dir": mp_dir, "tmp": tmp}


def _tokens(line: str) -> dict:
    return dict(tok.split("=", 1) for tok in line.split() if "=" in tok)


def test_monitor_attached_mid_run_shows_the_live_values_of_the_run(flight):
    tel = recorder.read(flight["run_dir"] / recorder.TELEMETRY)
    status = [_tokens(line) for line in flight["monitor"] if line.startswith("wall=")]
    assert len(status) >= 3, (flight["monitor"], flight["monitor_err"])
    # Its very first line (one second after it started) already shows the running scenario.
    assert status[0]["t"] != "-" and float(status[0]["t"]) >= ATTACH_AT
    clock_times = {round(p["t"], 3) for p in tel["clock"]}
    clock_by_wall = sorted((p["_wall"], p["t"]) for p in tel["clock"])
    plans = sorted(tel["guidance/plan"], key=lambda p: p["t"])
    checked = 0
    for s in status:
        if s["t"] == "-":
            continue
        t, wall = float(s["t"]), float(s["wall"])
        # The sim time shown is one the SITL really published, and it is live: it is no older than
        # any clock sample the recorder already had one second before the monitor printed it.
        assert round(t, 3) in clock_times or any(abs(p["t"] - t) < 1e-6 for p in plans), s
        known = [tc for w, tc in clock_by_wall if w <= wall - 1.0]
        assert not known or t >= known[-1], (s, known[-1])
        # Phase and distance to the predicted pad are those of a plan published within 0.5 s of sim time before.
        near = [p for p in plans if t - 0.5 <= p["t"] <= t + 1e-9]
        assert any(s["phase"] == p["phase"] and s["d_pad"] == ("-" if p.get("distance_to_pad") is None
                                                              else f"{p['distance_to_pad']:.2f}") for p in near), s
        assert s["comms"] != "-" and s["drone"] != "-" and s["aircraft"] != "-"
        checked += 1
    assert checked >= 3
    # Sim time moves on from line to line (how fast depends on the machine's load, not on the monitor).
    ts = [float(s["t"]) for s in status if s["t"] != "-" and "verdict" not in s]   # the run may end first
    assert len(ts) >= 2 and np.all(np.diff(ts) > 0)


def test_monitor_started_before_the_run_by_roost_up_shows_it_from_the_start_with_every_event(flight):
    tel = recorder.read(flight["run_dir"] / recorder.TELEMETRY)
    lines = flight["up_out"].splitlines()
    status = [_tokens(line) for line in lines if line.startswith("wall=")]
    live = [s for s in status if s["t"] != "-"]
    assert live and float(live[0]["t"]) < ATTACH_AT, lines[:5]
    assert all(s["run"] == flight["summary"]["run"] for s in live)
    heads = [_tokens(line.split(" text=", 1)[0]) for line in lines if line.startswith("event ")]
    shown = [(float(h["t"]), h["name"]) for h in heads]
    recorded = [(round(e["t"], 2), e["name"]) for e in tel["events"]]
    assert shown == recorded and ("verdict" in dict((n, t) for t, n in shown))


def test_each_process_tlog_opens_in_mavlogdump_with_the_summary_counts(flight):
    summary = flight["summary"]
    # During the run each process published its counters every second; they only grow, up to the final ones.
    tel = recorder.read(flight["run_dir"] / recorder.TELEMETRY)
    for name, links in summary["links"].items():
        sent = [sum(c["sent"] for c in p["links"].values()) for p in tel[f"counters/{name}"]]
        assert len(sent) > 100 and sent == sorted(sent) and sent[-1] <= sum(c["sent"] for c in links.values())
    for name, links in summary["links"].items():
        log = flight["run_dir"] / f"{name}.tlog"
        out = subprocess.run([sys.executable, "-m", "pymavlink.tools.mavlogdump", str(log)],
                             capture_output=True, text=True, timeout=60, check=True).stdout.splitlines()
        assert not any("BAD_DATA" in line for line in out)
        assert len(out) == sum(c["sent"] + c["received"] for c in links.values()), name
    # The history the guidance service received is in its log, sample for sample.
    out = subprocess.run([sys.executable, "-m", "pymavlink.tools.mavlogdump", "--types", "GLOBAL_POSITION_INT",
                          "--source-system", "2", str(flight["run_dir"] / "guidance.tlog")],
                         capture_output=True, text=True, timeout=60, check=True).stdout.splitlines()
    assert len(out) == scenario.load(SCENARIOS / "scenario1.yaml").history.samples


def test_mavproxy_sees_both_vehicles_their_positions_and_the_drone_status_texts(flight):
    if flight["mavproxy"] is None:
        pytest.skip("MAVProxy is not installed (pip install MAVProxy)")
    text = "".join(flight["mavproxy"])
    assert "Detected vehicle 1:1" in text and "Detected vehicle 2:1" in text, text
    assert "AP: LANDED" in text and "AP: battery low" in text, text
    from pymavlink import mavutil
    log = mavutil.mavlink_connection(str(flight["mavproxy_dir"] / "mav.tlog"))
    beats, pos, texts = {}, {1: [], 2: []}, []
    while (m := log.recv_msg()) is not None:
        kind, src = m.get_type(), (m.get_srcSystem(), m.get_srcComponent())
        if kind == "HEARTBEAT":
            beats[src] = m.type
        elif kind == "GLOBAL_POSITION_INT" and src[1] == 1:
            pos[src[0]].append(m)
        elif kind == "STATUSTEXT" and src == (1, 1):
            texts.append(m.text)
    M = wire.mavlink
    assert beats[(1, 1)] == M.MAV_TYPE_OCTOROTOR and beats[(2, 1)] == M.MAV_TYPE_FIXED_WING
    assert beats[(1, 191)] == M.MAV_TYPE_ONBOARD_CONTROLLER
    scn = scenario.load(SCENARIOS / "scenario1.yaml")
    frame = local_frame(scn.origin)
    # The aircraft's positions and headings are its noisy broadcasts of the true circle. UDP to a
    # ground station is best effort: at this speed-up on a loaded machine MAVProxy may drop a few
    # (seen: 49 of 50 in CI), which the guidance link, in lockstep, never does.
    assert 0.9 * scn.history.samples <= len(pos[2]) <= scn.history.samples
    for m in pos[2]:
        t, y = wire.decode_aircraft_sample(frame, m)
        truth = circle.measure(scn.aircraft.q, [t])[0]
        sigma = scn.history.noise_std.vector
        assert np.all(np.abs(y[:3] - truth[:3]) < 6 * sigma[:3])
        assert abs(circle.wrap_angle(y[3] - truth[3])) < 6 * sigma[3]
    # The drone's positions end on the pad: the last one is within the pad radius of the true pad.
    last = pos[1][-1]
    r = wire.position_from_fields(frame, last.lat, last.lon, last.alt)
    pad = circle.position(scn.aircraft.q, [last.time_boot_ms / 1000.0])[0]
    assert np.hypot(*(r - pad)[:2]) < scn.aircraft.pad_radius + 1.0
    assert all(m.hdg != wire.UNKNOWN_U16 for m in pos[2])
    assert any(t.startswith("LANDED") for t in texts)


def test_roost_plot_draws_the_recorded_run_from_its_own_history(flight):
    out = flight["tmp"] / "plots"
    r = subprocess.run(roost_cmd() + ["plot", str(flight["run_dir"]), "--out", str(out)],
                       capture_output=True, text=True, timeout=120)
    assert r.returncode == 0, r.stderr
    names = sorted(p.name for p in out.glob("*.png"))
    assert names == ["altitude.png", "errors.png", "estimate.png", "paths.png"]
    assert all((out / n).read_bytes()[:8] == b"\x89PNG\r\n\x1a\n" for n in names)
    # The history read back from the guidance service's tlog is the one it estimated from.
    run = load_run(flight["run_dir"])
    assert len(run.history_t) == run.scenario.history.samples
    refit = estimation.fit(run.history_t, run.history_y, run.scenario.history.noise_std.vector)
    flown = run.final_estimate()
    assert refit.q == pytest.approx([flown["q"][k] for k in circle.PARAMS], rel=1e-9, abs=1e-9)
    assert run.summary["outcome"] == "landed"
    assert any(e.get("name") == "verdict" for e in run.events())
    # The predicted pad the plots reconstruct is the one the guidance service flew to (its plan).
    from gcs.plots import tracks
    tr = tracks(run)
    at = {round(t, 6): i for i, t in enumerate(tr.t)}
    plans = [p for p in run.telemetry["guidance/plan"] if p.get("pad") and round(p["t"], 6) in at]
    assert len(plans) > 50
    for p in plans:
        i = at[round(p["t"], 6)]
        assert tr.pad_pred[i, :3] == pytest.approx(p["pad"], abs=1e-6)
        assert tr.pad_pred[i, 3:] == pytest.approx(p["pad_velocity"], abs=1e-6)


def test_roost_plot_reads_the_mcap_and_falls_back_to_the_jsonl(flight, tmp_path):
    """`roost plot` reads telemetry.mcap as the replay does: without the JSONL it draws the run from
    the MCAP, to the same samples as the JSONL alone; a damaged MCAP beside the JSONL is read from the
    JSONL, and the run says why."""
    from mcap.reader import make_reader

    src = flight["run_dir"]
    dirs = {}
    for name, drop in (("mcap", recorder.TELEMETRY), ("jsonl", "telemetry.mcap")):
        dirs[name] = tmp_path / name
        shutil.copytree(src, dirs[name], ignore=shutil.ignore_patterns(drop, "plots"))
    mcap, jsonl = load_run(dirs["mcap"]), load_run(dirs["jsonl"])
    assert (mcap.source, jsonl.source) == ("telemetry.mcap", "telemetry.jsonl")
    with open(src / "telemetry.mcap", "rb") as f:   # every message of the MCAP's JSON channels is read
        summary = make_reader(f).get_summary()
    json_messages = sum(n for cid, n in summary.statistics.channel_message_counts.items()
                        if summary.channels[cid].message_encoding == "json")
    assert sum(len(v) for v in mcap.telemetry.values()) > 1000
    assert sorted(mcap.telemetry) == sorted(jsonl.telemetry)
    for name, rows in jsonl.telemetry.items():
        got = mcap.telemetry[name]
        assert [{k: v for k, v in p.items() if k != "_wall"} for p in got] == \
               [{k: v for k, v in p.items() if k != "_wall"} for p in rows], name
        # the MCAP's log time is the recorder's wall time, in integer ns
        assert max(abs(a["_wall"] - b["_wall"]) for a, b in zip(got, rows)) < 1e-6, name
    assert json_messages == sum(len(v) for v in mcap.telemetry.values())
    out = tmp_path / "plots"
    r = subprocess.run(roost_cmd() + ["plot", str(dirs["mcap"]), "--out", str(out)],
                       capture_output=True, text=True, timeout=120)
    assert r.returncode == 0, r.stderr
    assert sorted(p.name for p in out.glob("*.png")) == ["altitude.png", "errors.png", "estimate.png", "paths.png"]
    # a recorder killed mid-file: the MCAP cut short, the JSONL beside it whole
    cut = tmp_path / "cut"
    shutil.copytree(src, cut, ignore=shutil.ignore_patterns("plots"))
    raw = (cut / "telemetry.mcap").read_bytes()
    (cut / "telemetry.mcap").write_bytes(raw[:len(raw) // 2])
    damaged = load_run(cut)
    assert damaged.source.startswith("telemetry.jsonl (") and "not a complete MCAP file" in damaged.source
    assert damaged.telemetry == jsonl.telemetry


def test_a_run_killed_before_comms_loss_still_plots(flight, tmp_path):
    """What a kill leaves: telemetry cut mid-line before any estimate, logs cut mid-record, no summary."""
    from gcs.plots import plot_run
    cut = tmp_path / "cut"
    cut.mkdir()
    shutil.copy(flight["run_dir"] / "scenario.yaml", cut)
    lines = (flight["run_dir"] / recorder.TELEMETRY).read_text().splitlines(keepends=True)
    first_estimate = next(i for i, line in enumerate(lines) if "/guidance/estimate" in line)
    (cut / recorder.TELEMETRY).write_text("".join(lines[:first_estimate // 2]) + lines[first_estimate // 2][:17])
    raw = (flight["run_dir"] / "guidance.tlog").read_bytes()
    (cut / "guidance.tlog").write_bytes(raw[:len(raw) // 3 + 5])
    run = load_run(cut)
    assert run.summary == {} and run.final_estimate() is None
    assert 0 < len(run.history_t) < run.scenario.history.samples
    written = plot_run(cut, tmp_path / "plots")
    assert sorted(p.name for p in written) == ["altitude.png", "errors.png", "estimate.png", "paths.png"]
