"""A forged aircraft history during `roost up`: another process sends a fake loiter 60 m off the true
one as 2/1 to the guidance service's aircraft port, interleaved with the genuine broadcasts, and
heartbeats past the true comms loss. With the fleet key nothing of it is kept and the run is the
clean one; without it, the estimate moves and the history's consistency check flags it."""

from __future__ import annotations

import numpy as np
import pytest
import yaml

from harness import closedloop
from roost import scenario, signing, udp
from tests import attacks
from tests.sitl_support import SITL_SCENARIOS, RoostUp, free_env
from tests.support import PROCESSES, start_process

SHORT = SITL_SCENARIOS / "sitl_short.yaml"
OFFSET = (0.0, 60.0)
pytestmark = pytest.mark.timeout(180)


def _attacked_run(tmp_path, env: dict, *, heartbeats_until: float, stop_at: float, signed_too: bool,
                  path=SHORT, speedup: str = "max"):
    scn = scenario.load(path)
    stop, sent = PROCESSES.Event(), PROCESSES.Array("l", 3)
    # the forger listens on the ground-station port before the run starts, so it hears every broadcast
    forger = start_process(attacks.forge_history, scn, udp.parse_endpoint(env["ROOST_GCS_UDP"]),
                           udp.parse_endpoint(env["ROOST_GUIDANCE_UDP"]), OFFSET, heartbeats_until, stop_at,
                           stop, sent, signed_too)
    try:
        with RoostUp(tmp_path, path, "--speedup", speedup, env=env) as up:
            rc, out, err = up.wait(timeout=150)
            return rc, up.summary, list(sent), (out, err)
    finally:
        stop.set()
        forger.join(5)


def test_with_the_fleet_key_a_forged_history_is_refused_and_the_run_is_the_clean_one(tmp_path):
    """Forged samples and heartbeats (unsigned, wrongly signed, and replays of genuine frames heard on
    the ground-station port) until 4 s before touchdown; expect each one refused and counted, before
    and after the aircraft fell silent, as the aircraft's ids from an address that is not its
    configured source (roost.intake pins it), comms loss detected when it did, and the
    estimate, touchdown and miss of the in-process closed loop to the last digit. Paced at 5x, so
    that the forger outlasts the aircraft by seconds of wall time."""
    scn = scenario.load(SHORT)
    ref = closedloop.run(scn)
    stop_at = ref.verdict.t - 4.0
    assert stop_at > scn.history.t_comms_loss + 10.0
    rc, s, sent, logs = _attacked_run(tmp_path, free_env(), heartbeats_until=stop_at, stop_at=stop_at,
                                      signed_too=True, speedup="5")
    rejected = s["links"]["guidance"]["aircraft"]["rejected"]
    print(f"forged messages sent: unsigned {sent[0]}, bad signature {sent[1]}, replayed {sent[2]}; "
          f"refused: {rejected}; estimate {s['estimate']['q']}")
    assert rc == 0 and s["outcome"] == "landed", logs
    assert s["broadcasts_signed"] is True
    assert min(sent) > 100
    # every forged message refused and counted from its bytes, the heartbeats forged once the aircraft
    # had fallen silent too (so they are not "hearing the aircraft"): the aircraft's ids from another
    # address than its configured source, whatever their signature
    assert sum(rejected.get(k, 0) for k in ("unsigned", "bad_signature", "replayed", "wrong_address")) == sum(sent)
    assert rejected.get("wrong_address", 0) == sum(sent), rejected
    assert s["t_comms_loss_detected"] == pytest.approx(ref.core.t_comms_lost, abs=1e-9)
    q = np.array(list(s["estimate"]["q"].values()))
    assert np.array_equal(q, ref.core.fit.q)
    assert s["touchdown_time"] == pytest.approx(ref.verdict.t, abs=1e-9)
    assert s["miss_distance"] == pytest.approx(ref.verdict.miss_distance, abs=1e-12)


def test_without_the_fleet_key_the_forgery_moves_the_estimate_and_is_flagged(tmp_path):
    """The same fake loiter, unsigned, into a run without a fleet key, heartbeats only during the
    history (so comms loss is still detected): expect the estimate dragged towards the fake (tens of
    metres, against the clean fit's metre) and the history's consistency check failing."""
    raw = yaml.safe_load(SHORT.read_text())
    raw["sim"]["duration"] = 70.0        # the drone chases the wrong pad: no need to watch it until 120 s
    path = tmp_path / "short.yaml"
    path.write_text(yaml.safe_dump(raw))
    scn = scenario.load(path)
    ref = closedloop.run(scn)
    env = free_env()
    env[signing.FLEET_ENV_KEY] = "off"
    rc, s, sent, logs = _attacked_run(tmp_path, env, heartbeats_until=scn.history.t_comms_loss,
                                      stop_at=scn.history.t_comms_loss + 1.0, signed_too=False, path=path)
    q = np.array(list(s["estimate"]["q"].values()))
    shift = float(np.hypot(*(q[:2] - ref.core.fit.q[:2])))
    check = s["history_check"]
    print(f"forged {sent[0]} unsigned messages; estimate centre moved {shift:.1f} m; outcome {s['outcome']}, "
          f"miss {s['miss_distance']}; history check {check}")
    assert s["broadcasts_signed"] is False and sent[0] > 100
    assert shift > 10.0
    assert check["consistent"] is False and check["p_value"] < 1e-6
