"""The relative sensor through the real processes: `roost up --speedup max` of a camera scenario is the
in-process closed loop bit for bit, and its LANDING_TARGET frames are in the tlogs and the MCAP."""

from __future__ import annotations

import pytest

from harness import closedloop
from roost import scenario, tlog, wire
from tests.sitl_support import SITL_SCENARIOS, RoostUp, free_env

M = wire.mavlink
CAMERA = SITL_SCENARIOS / "sitl_short_camera.yaml"
pytestmark = pytest.mark.timeout(180)


def test_a_camera_run_through_roost_up_is_the_in_process_run_bit_for_bit(tmp_path):
    """Start the short camera scenario (outliers on: frames all flight long), wait for the verdict;
    expect the in-process verdict, miss and touchdown time to the last digit, every frame the drone
    measured taken by the guidance service, and each of them in the drone's tlog and the MCAP."""
    scn = scenario.load(CAMERA)
    ref = closedloop.run(scn)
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
