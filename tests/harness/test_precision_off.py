"""Without a relative sensor the landing is the history-only one, bit for bit: every setpoint of these
flights hashes as it did before the precision landing existed (measured with harness.closedloop.run
on the commit before it), and the verdict is the same to the last digit."""

import hashlib

import numpy as np
import pytest

from harness import closedloop
from roost import scenario

pytestmark = pytest.mark.timeout(900)   # three whole flights, one of them JSBSim: slow on a loaded machine

# (scenario, seed) -> (outcome, repr(touchdown t), repr(miss), ticks, sha256 of the setpoints' float64 bytes)
BEFORE = {
    ("scenario1", 1): ("landed", "160.67669545118324", "1.6752986197738875", 8034,
                       "dc8ce3675ec6686ced01d0235cf31cee1f4f3a3015227f48b8d33a3b64968668"),
    ("wind_orbit", 1): ("landed", "176.20323371222617", "1.4182978908731554", 8811,
                        "9289d057e9e3ce5496c863bb7b41942fc4f6866f4ac373d563abbb39bff16fff"),
    ("jsbsim_windy_scheduled", 1): ("missed", "176.53314118708516", "11.46477566836816", 8827,
                                    "48131604d1c39e1c63fd8a72ea53c92403ed68e4b2c5eda777a67e2c5af39e6d"),
}


@pytest.mark.parametrize("name, seed", sorted(BEFORE))
def test_sensor_off_flies_the_history_only_landing_bit_for_bit(name, seed, monkeypatch):
    scn = scenario.load(f"scenarios/{name}.yaml")
    assert scn.drone.target_sensor is None
    setpoints = []
    feed = closedloop.feed

    def recording_feed(*args, **kwargs):
        u = feed(*args, **kwargs)
        setpoints.append(np.asarray(u, float).tobytes())
        return u

    monkeypatch.setattr(closedloop, "feed", recording_feed)
    r = closedloop.run(scn, seed)
    outcome, t, miss, ticks, digest = BEFORE[(name, seed)]
    assert r.core.precision is None and "precision" not in r.summary()
    assert (r.verdict.outcome, repr(float(r.verdict.t)), repr(r.verdict.miss_distance)) == (outcome, t, miss)
    assert len(setpoints) == ticks
    assert hashlib.sha256(b"".join(setpoints)).hexdigest() == digest
