"""LANDING_TARGET at the guidance: the two frames it takes (BODY_FRD rotated by q, LOCAL_NED as PX4
reads it), everything it refuses counted by kind — in-process and from another process speaking
MAVLink to the real guidance service."""

from __future__ import annotations

import math
import socket
import time

import numpy as np
import pytest

from guidance_service.target_intake import STALE_MARGIN, TargetIntake
from harness.closedloop import target_readings
from roost import signing, target, udp, wire
from roost.scenario import TargetSensor
from sitl.target_sensor import Frame
from tests.support import SCENARIOS, wait_until
from tests.sitl_support import Processes, free_env, zenoh_watch

M = wire.mavlink
DECLARED = TargetSensor()
pytestmark = pytest.mark.timeout(120)


def _lt(t, xyz, q=(1.0, 0.0, 0.0, 0.0), frame=M.MAV_FRAME_BODY_FRD, valid=1, kind=M.LANDING_TARGET_TYPE_VISION_FIDUCIAL):
    x, y, z = xyz
    return M.MAVLink_landing_target_message(int(round(t * 1e6)), 0, frame, 0.0, 0.0, math.sqrt(x * x + y * y + z * z),
                                            0.0, 0.0, x, y, z, list(q), kind, valid)


def test_body_frd_is_rotated_by_q_into_the_mission_frame():
    rng = np.random.default_rng(3)
    for _ in range(50):
        q = rng.standard_normal(4)
        q /= np.linalg.norm(q)
        r_ned = rng.uniform(-20, 20, 3)
        frd = target.quat_to_rot(q).T @ r_ned
        assert np.allclose(target.body_frd_to_mission(frd, q), [r_ned[0], r_ned[1], -r_ned[2]], atol=1e-12)
        assert np.allclose(target.mission_to_body_frd(target.body_frd_to_mission(frd, q), q), frd, atol=1e-12)
    # yaw 90°: the body's forward is east; a target 5 m ahead and 10 m down is 5 m east, 10 m below
    q90 = target.quat_from_euler(0.0, 0.0, math.pi / 2)
    assert np.allclose(target.body_frd_to_mission([5.0, 0.0, 10.0], q90), [0.0, 5.0, -10.0], atol=1e-12)
    # roll 30° right: body down leans to the west of straight down... and the vector rotates with it
    roll = target.quat_from_euler(math.radians(30), 0.0, 0.0)
    assert np.allclose(target.body_frd_to_mission([0.0, 0.0, 10.0], roll), [0.0, -5.0, -10 * math.cos(math.radians(30))])


def test_the_wire_round_trip_is_float32_and_consistent():
    f = Frame(2.34, 120, np.array([1.2345678, -0.5, 14.0]), target.quat_from_euler(0.05, -0.02, 1.1), "camera", False)
    msg = wire.landing_target(f.t, f.r_ned, f.q, f.kind)
    assert (msg.frame, msg.position_valid, msg.type) == (M.MAV_FRAME_BODY_FRD, 1, M.LANDING_TARGET_TYPE_VISION_FIDUCIAL)
    assert msg.time_usec == 2_340_000
    # ArduPilot reads the unit vector as (−tan angle_y, tan angle_x, 1) and (x, y, z) / distance
    los = np.array([-math.tan(msg.angle_y), math.tan(msg.angle_x), 1.0])
    assert np.allclose(los / np.linalg.norm(los), np.array([msg.x, msg.y, msg.z]) / msg.distance, atol=1e-6)
    packed = wire.new_mav(1, 1)
    parsed = wire.new_mav(1, 191).parse_buffer(msg.pack(packed))[0]
    (reading,) = target_readings([f])
    assert wire.decode_landing_target(parsed)[0] == reading[0]
    assert np.array_equal(wire.decode_landing_target(parsed)[2], reading[2])
    assert np.array_equal(wire.decode_landing_target(parsed)[3], reading[3])
    r = target.body_frd_to_mission(reading[2], reading[3])
    assert np.allclose(r, [f.r_ned[0], f.r_ned[1], -f.r_ned[2]], atol=1e-5)


def test_local_ned_is_the_pads_position_less_the_guidances_own():
    intake = TargetIntake(DECLARED)
    nav = (np.array([10.0, 20.0, 100.0]), np.array([1.0, 0.0, 0.0]), 0.25 * np.eye(3), 5.0)
    reading = wire.landing_target_reading(_lt(5.2, (40.0, 25.0, -90.0), frame=M.MAV_FRAME_LOCAL_NED))
    fix = intake.accept(5.2, reading, nav)
    assert np.allclose(fix.r, [40.0 - 10.2, 25.0 - 20.0, 90.0 - 100.0])
    assert np.allclose(fix.cov, target.camera_cov(fix.r[2], 0.0, 1.0) + 0.25 * np.eye(3))


def test_refusals_in_process_are_counted_by_kind():
    intake = TargetIntake(DECLARED)
    fix = intake.accept(1.0, wire.landing_target_reading(_lt(0.96, (0.5, 0.2, 12.0))))
    assert fix.t == 0.96 and fix.kind == "camera"
    assert np.allclose(fix.cov, target.camera_cov(-12.0, 0.0, 1.0))
    bad = {"target_not_valid": _lt(1.0, (0, 0, 5), valid=0),
           "target_frame": _lt(1.0, (0, 0, 5), frame=M.MAV_FRAME_LOCAL_ENU),
           "non_finite": _lt(1.0, (math.nan, 0, 5)),
           "target_bad_q": _lt(1.0, (0, 0, 5), q=(0.5, 0, 0, 0))}
    for kind, msg in bad.items():
        with pytest.raises(wire.Reject) as e:
            wire.landing_target_reading(msg)
        assert e.value.kind == kind
    for kind, t_meas, t_now in (("target_stale", 0.90, 1.02), ("target_stale", 0.96, 1.02),
                                ("target_future", 1.10, 1.02),
                                ("target_stale", 1.01 - DECLARED.latency - STALE_MARGIN - 0.02, 1.01)):
        with pytest.raises(wire.Reject) as e:
            intake.accept(t_now, wire.landing_target_reading(_lt(t_meas, (0, 0, 5))))
        assert e.value.kind == kind
    assert intake.refused == {"target_stale": 3, "target_future": 1} and intake.accepted == 1
    with pytest.raises(wire.Reject) as e:
        TargetIntake(None).accept(1.0, wire.landing_target_reading(_lt(1.0, (0, 0, 5))))
    assert e.value.kind == "target_unexpected"


def test_omega_is_estimated_from_the_attitude_change():
    intake = TargetIntake(DECLARED)
    rate = 0.5   # rad/s of yaw
    for k in range(3):
        t = 1.0 + 0.04 * k
        q = target.quat_from_euler(0.0, 0.0, rate * t)
        fix = intake.accept(t + 0.05, wire.landing_target_reading(_lt(t, (0.0, 0.0, 10.0), q=q)))
    assert fix.cov[0, 0] == pytest.approx(target.camera_sigma(10.0, rate, 1.0) ** 2, rel=1e-4)


def test_bad_landing_targets_from_another_process_are_counted_by_kind():
    """The real guidance service, and this test as its drone: a good frame in each of the two frames
    is taken, and every bad kind is refused and counted on the drone link of summary's counters."""
    env = free_env()
    key = bytes.fromhex(env[signing.ENV_KEY])
    me = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    me.bind(udp.parse_endpoint(env["ROOST_DRONE_UDP"]))
    stranger = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    drone = wire.new_mav(wire.DRONE_SYSID, wire.DRONE_COMPID)
    signing.enable(drone, key, signing.DRONE_LINK_ID)
    forger = wire.new_mav(wire.DRONE_SYSID, wire.DRONE_COMPID)
    signing.enable(forger, bytes.fromhex("a5" * 32), signing.DRONE_LINK_ID)
    unsigned = wire.new_mav(wire.DRONE_SYSID, wire.DRONE_COMPID)
    listener = wire.new_mav(0, 0)
    signing.enable(listener, key, 7)

    def pack(mav, *msgs) -> bytes:
        out = b""
        for m in msgs:
            out += m.pack(mav)
            mav.seq = (mav.seq + 1) % 256
        return out

    def answers(ms: int, seconds: float = 20.0):
        end = time.monotonic() + seconds
        me.settimeout(0.1)
        while time.monotonic() < end:
            try:
                data, addr = me.recvfrom(4096)
            except socket.timeout:
                continue
            for m in listener.parse_buffer(data) or []:
                if m.get_type() == "SET_POSITION_TARGET_LOCAL_NED" and m.time_boot_ms == ms:
                    return addr
        raise AssertionError(f"no setpoint for tick {ms} ms")

    with Processes(env) as ps:
        ps.start("roost-router")
        bus, seen = zenoh_watch(env["ROOST_ZENOH"], env["ROOST_RUN"], ("stats/guidance",))
        ps.start("roost-guidance", str(SCENARIOS / "scenario2_camera.yaml"))
        guidance = None
        end = time.monotonic() + 30
        me.settimeout(0.2)
        while guidance is None and time.monotonic() < end:   # its hellos
            try:
                _data, guidance = me.recvfrom(4096)
            except socket.timeout:
                pass
        assert guidance is not None, ps.output("roost-guidance")
        me.sendto(pack(drone, wire.heartbeat(M.MAV_TYPE_OCTOROTOR, M.MAV_AUTOPILOT_PX4), wire.tick_marker(0.98)), guidance)
        answers(980)
        # tick 1.00: one good frame of each convention
        me.sendto(pack(drone, _lt(0.96, (0.5, 0.2, 12.0)),
                       _lt(0.98, (0.0, 0.0, -90.0), frame=M.MAV_FRAME_LOCAL_NED), wire.tick_marker(1.0)), guidance)
        answers(1000)
        # tick 1.02: each bad kind the service must refuse and count
        me.sendto(pack(drone, _lt(1.0, (0, 0, 5), valid=0), _lt(1.0, (0, 0, 5), frame=M.MAV_FRAME_LOCAL_ENU),
                       _lt(1.0, (math.nan, 0, 5)), _lt(1.0, (0, 0, math.inf)), _lt(0.90, (0, 0, 5)),
                       _lt(5.0, (0, 0, 5)), _lt(1.0, (0, 0, 5), q=(0.5, 0, 0, 0))), guidance)
        me.sendto(pack(forger, _lt(1.01, (0, 0, 5))), guidance)          # forged: the wrong key
        me.sendto(pack(unsigned, _lt(1.01, (0, 0, 5))), guidance)         # unsigned
        stranger.sendto(pack(drone, _lt(1.01, (0, 0, 5))), guidance)     # a copy of a signed frame, from elsewhere
        me.sendto(pack(drone, wire.tick_marker(1.02)), guidance)
        answers(1020)
        bus.put("events", {"t": 1.02, "source": "drone", "name": "verdict", "outcome": "timeout"})
        wait_until(lambda: seen["stats/guidance"], timeout=20)
        bus.close()
    me.close()
    stranger.close()
    assert seen["stats/guidance"], "no stats/guidance"
    st = seen["stats/guidance"][0]
    rejected = st["links"]["drone"]["rejected"]
    assert {k: rejected.get(k) for k in ("target_not_valid", "target_frame", "non_finite", "target_stale",
                                         "target_future", "target_bad_q", "bad_signature", "unsigned", "wrong_address")} == {
        "target_not_valid": 1, "target_frame": 1, "non_finite": 2, "target_stale": 1, "target_future": 1,
        "target_bad_q": 1, "bad_signature": 1, "unsigned": 1, "wrong_address": 1}, rejected
    assert st["relative_fixes"] == {"accepted": 2, "refused": {"target_stale": 1, "target_future": 1}}
