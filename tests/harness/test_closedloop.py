"""The landing mission in-process: start scenario 1, wait for comms loss, battery low, expect LANDED."""


import numpy as np
import pytest

from guidance_service.core import GuidanceConfig
from harness import campaign, closedloop
from roost import scenario
from tests.support import SCENARIOS
from tests.sitl_support import SITL_SCENARIOS


@pytest.mark.parametrize("name", ["scenario1", "scenario2", "scenario3"])
def test_standard_scenarios_land(name):
    scn = scenario.load(SCENARIOS / f"{name}.yaml")
    res = closedloop.run(scn)
    s = res.summary()
    assert s["outcome"] == "landed", s
    # Comms loss is detected by silence, after the last broadcast and before the battery event.
    assert scn.history.t_comms_loss < s["t_comms_loss_detected"] <= scn.history.t_comms_loss + 3.1
    assert s["touchdown_time"] - scn.mission.t_battery_low <= 35.0
    assert s["miss_distance"] <= scn.aircraft.pad_radius
    assert s["touchdown_relative_speed"] <= scn.mission.max_touchdown_speed
    assert 0.3 < s["predicted_miss_sigma"] < 3.0
    names = [e.name for e in res.core.events]
    assert names.index("comms_loss") < names.index("battery_low") < names.index("landing")


def test_same_seed_same_flight():
    # The short scenario (comms loss, battery low and landing in 56 s of sim) keeps this fast.
    scn = scenario.load(SITL_SCENARIOS / "sitl_short.yaml")
    a, b = closedloop.run(scn, 11), closedloop.run(scn, 11)
    assert a.verdict == b.verdict
    assert closedloop.run(scn, 12).verdict.t != a.verdict.t


def test_guidance_is_never_told_the_circle():
    scn = scenario.load(SCENARIOS / "scenario1.yaml")
    raw = scenario.to_dict(scn)
    raw["aircraft"].update(x0=-900.0, y0=40.0, z0=300.0, psi0=0.3, speed=31.0, radius=-250.0)
    raw["history"]["t_comms_loss"] = 120.0
    other = scenario.parse(raw)
    a, b = GuidanceConfig.from_scenario(scn), GuidanceConfig.from_scenario(other)
    for field in a.__dataclass_fields__:
        va, vb = getattr(a, field), getattr(b, field)
        assert (np.array_equal(va, vb) if isinstance(va, np.ndarray) else va == vb), field


def test_campaign_statistics_over_a_few_seeds():
    scn = scenario.load(SCENARIOS / "scenario3.yaml")
    stats = campaign.campaign(scn, 6, jobs=1)
    assert stats["runs"] == 6 and sum(stats["outcomes"].values()) == 6
    assert stats["landed_fraction"] == stats["outcomes"]["landed"] / 6
    assert stats["miss_ratio"] == pytest.approx(stats["miss_rms"] / stats["predicted_sigma_rms"])
    assert stats["touchdown_after_tw"]["max"] <= 35.0


def test_the_cores_construction_compiles_all_that_its_flight_calls():
    """The compiled kernels are ready (compiled or loaded from the disk cache) once a core exists, for
    the types a flight passes them: no tick compiles, whatever the filter's size."""
    from guidance_service import kalman, landing
    from roost.pointmass import DisturbedPointMass
    scn = scenario.load(SITL_SCENARIOS / "sitl_short.yaml")
    closedloop.GuidanceCore(GuidanceConfig.from_scenario(scn))
    kernels = (kalman.predict_kernel, kalman.update_kernel, landing._lawson)
    compiled = [list(k.signatures) for k in kernels]
    assert all(compiled)
    assert closedloop.run(scn, 3).verdict.outcome == "landed"
    kf = kalman.KalmanFilter.from_initial(DisturbedPointMass(0.1, 0.05, (10.0,) * 3, (0.2,) * 3), np.eye(3),
                                          [0, 0, 10], [0, 0, 0], [1, 1, 1], [1, 1, 1])
    kf.predict(np.ones(3), 0.02)
    kf.update(np.zeros(3))
    assert [list(k.signatures) for k in kernels] == compiled


def test_the_trace_of_a_camera_landing_carries_the_relative_filter_without_changing_the_flight():
    """record=True adds the relative filter's [ŝ; ĉ] and covariance to the trace (studies/close_in.py
    reads them) and flies the same flight; while the pad is tracked, the true horizontal offset lies
    within the filter's 3σ ellipse at about the χ²₂ rate (measured: 585 ticks, all inside, mean
    squared Mahalanobis distance 1.88 against χ²₂'s 2)."""
    scn = scenario.load("scenarios/scenario2_camera.yaml")
    plain, traced = closedloop.run(scn, 2), closedloop.run(scn, 2, record=True)
    assert (traced.verdict.t, traced.verdict.miss_distance, traced.verdict.relative_speed) == \
           (plain.verdict.t, plain.verdict.miss_distance, plain.verdict.relative_speed)
    a = traced.trace.arrays()
    tracked = a["precision"] == "tracking"
    assert tracked.sum() > 500 and np.all(np.isnan(a["rel"][a["precision"] == "off"]))
    err = (a["pad"][:, :2] - a["x"][:, :2] - a["rel"][:, :2])[tracked]
    P = a["rel_P"][tracked][:, :2, :2]
    d2 = np.einsum("ki,kij,kj->k", err, np.linalg.inv(P), err)
    assert np.mean(d2 <= 9.0) >= 0.95 and 1.0 < np.mean(d2) < 3.0     # χ²₂: P(≤ 9) = 0.989, mean 2
