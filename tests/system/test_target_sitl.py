"""The relative sensor through the real processes: `roost up --speedup max` of a camera scenario is the
in-process closed loop bit for bit, and its LANDING_TARGET frames are in the tlogs and the MCAP."""

from __future__ import annotations

import json

import pytest

from harness import closedloop
from roost import scenario, tlog, wire
from tests.sitl_support import SITL_SCENARIOS, RoostUp, free_env

M = wire.mavlink
CAMERA = SITL_SCENARIOS / "sitl_short_camera.yaml"
pytestmark = pytest.mark.timeout(180)


def test_a_camera_run_through_roost_up_is_the_in_process_run_bit_for_bit(tmp_path, monkeypatch):
    """Start the short camera scenario (outliers on: frames all flight long), wait for the verdict;
    expect the in-process verdict, miss and touchdown time to the last digit, the guidance's filter
    at every state its journal holds (each second) equal to the in-process one's in every bit, every
    frame the drone measured taken by the guidance service, and each of them in the drone's tlog and
    the MCAP. The float32 setpoint rounds most differences away before they reach the verdict, so the
    filter's float64 state is the sharper check: with the tick and fix times handed in as the world's
    t = k × dt rather than as the wire carries them it differed from t = 1 s, by 1e-16."""
    scn = scenario.load(CAMERA)
    states = {}
    record = closedloop._record

    def recording(trace, t, world, core, u):
        states[core.t_kf] = (core.kf.x.tolist(), core.kf.P.tolist())
        record(trace, t, world, core, u)

    monkeypatch.setattr(closedloop, "_record", recording)
    ref = closedloop.run(scn, record=True)
    with RoostUp(tmp_path, CAMERA, "--free-ports", "--speedup", "max", env=free_env()) as up:
        rc, out, err = up.wait(150)
        s = up.summary
    assert rc == 0, (out, err)
    assert (s["outcome"], s["miss_distance"], s["touchdown_time"]) == \
           (ref.verdict.outcome, ref.verdict.miss_distance, ref.verdict.t)
    counts = closedloop.target_counts(ref.sensor, ref.intake)
    assert s["target_sensor"] == counts
    assert counts["outliers"] > 0 and counts["accepted"] == counts["detections"] + counts["outliers"]
    # the frames as sent, in the drone's tlog: BODY_FRD, position_valid 1, at the measurements' own times
    frames = [m for _t, m in tlog.read(up.run_dir / "drone.tlog") if m.get_type() == "LANDING_TARGET"]
    assert len(frames) == counts["accepted"]
    assert all(f.frame == M.MAV_FRAME_BODY_FRD and f.position_valid == 1 for f in frames)
    fixes = ref.core.relative_fixes
    assert [f.time_usec for f in frames] == [round(x.t * 1e6) for x in fixes]
    # ... and on truth/target_sensor in the recorder's MCAP
    from mcap.reader import make_reader
    with open(up.run_dir / "telemetry.mcap", "rb") as fh:
        topics = [ch.topic for _s, ch, _m in make_reader(fh).iter_messages()]
    assert sum(t.endswith("truth/target_sensor") for t in topics) == counts["accepted"]
    journal = [json.loads(line) for line in (up.run_dir / "guidance.journal.jsonl").read_text().splitlines()]
    kept = [(e["t_kf"], (e["x"], e["P"])) for e in journal if e.get("k") == "state" and e["t_kf"] in states]
    assert len(kept) > 40
    assert all(states[t] == xP for t, xP in kept), next(t for t, xP in kept if states[t] != xP)


def test_over_fault_free_links_the_frames_and_the_landing_are_the_closed_loops():
    """harness.faultloop (the lockstep datagram by datagram) carries the frames like the processes:
    with no faults, the same fixes reach the core and the same landing follows."""
    from harness import faultloop
    from harness.relay import FaultSpec
    scn = scenario.load(CAMERA)
    ref, got = closedloop.run(scn), faultloop.run(scn, FaultSpec())
    assert got.verdict == ref.verdict
    assert [(f.t, f.r.tolist()) for f in got.core.relative_fixes] == [(f.t, f.r.tolist()) for f in ref.core.relative_fixes]
    assert len(ref.core.relative_fixes) == ref.sensor.detections + ref.sensor.outliers > 0
