"""The run bus under attack: forged verdicts, clocks and acks from another local process change nothing.

The router takes only the run's logins (Zenoh usrpwd) and lets each login put only its own keys
(Zenoh access control, roost.bus.PUBLISHES). The attackers are separate processes: without
credentials, with a wrong password, and with the observer's login (read from the run directory, as
a local user with access to it could); with the drone's login as the control that the test can fail.
"""

from __future__ import annotations

import json
import multiprocessing as mp
import subprocess
import sys
import threading
import time

import pytest

from harness import closedloop
from roost import bus, scenario
from tests.attacks import CONNECT_REFUSED, CONNECTED, FORGED, forge_bus
from tests.support import wait_until
from tests.sitl_support import SITL_SCENARIOS, RoostUp, free_env

SHORT = SITL_SCENARIOS / "sitl_short.yaml"
pytestmark = pytest.mark.timeout(240)
RUN = "authrun"


def _attack(ctx, endpoint: str, login, seconds: float, stop=None):
    counts = ctx.Array("l", 3, lock=False)   # one writer each
    p = ctx.Process(target=forge_bus, args=(endpoint, RUN, login, seconds, counts, stop), daemon=True)
    p.start()
    return p, counts


def _router_from_file(config_path, endpoint: str, refusals):
    """`roost-router --config` on the very file compose's zenohd reads (zenohd -c), counting its refusals."""
    p = subprocess.Popen([sys.executable, "-m", "harness.router", "--config", str(config_path), "--zenoh", endpoint,
                          "--refusals", str(refusals)], stdout=subprocess.PIPE, text=True)
    assert p.stdout.readline().strip() == f"roost-router: listening on {endpoint}"
    return p


def test_the_router_refuses_strangers_and_lets_each_login_put_only_its_own_keys(tmp_path):
    """The router of zenohd.json5 (what compose runs): a client without credentials and one with a
    wrong password are refused at connection; the observer's login connects but its forged verdict,
    clock and ack reach nobody; the drone's own clock and verdict do arrive (the control), its forged
    ack does not. The router counts every denied put, by login and key, through a plain put and
    through a declared publisher alike, and every refused login."""
    creds = bus.write_credentials(tmp_path / "bus", RUN)
    assert all((p.stat().st_mode & 0o777) == 0o600 for p in creds.iterdir())
    endpoint = free_env()["ROOST_ZENOH"]
    refusals = tmp_path / "refusals.json"
    router = _router_from_file(creds / bus.ROUTER_CONFIG, endpoint, refusals)
    ctx = mp.get_context("spawn")   # a fresh interpreter each: no Zenoh runtime shared across fork
    try:
        listener = bus.open_client(endpoint, "aircraft", creds)   # hears what the router forwards
        heard: list[tuple[str, dict]] = []
        lock = threading.Lock()

        def on(sample):
            with lock:
                heard.append((str(sample.key_expr), json.loads(sample.payload.to_bytes())))

        sub = listener.declare_subscriber(bus.key(RUN, "**"), on)
        # The aircraft's login may not put clock. A second session, so that the listener's subscriber is
        # remote to it: a publisher that knows of no subscriber sends nothing (Zenoh's own filtering).
        forger = bus.open_client(endpoint, "aircraft", creds)
        forged_clock = forger.declare_publisher(bus.key(RUN, "clock"))
        assert wait_until(lambda: forged_clock.matching_status, 10.0)
        for k in range(25):
            forged_clock.put(bus.encode({"t": k / 50, "tick": k}))
        password = (creds / "observer.bus").read_text().strip().partition(":")[2]
        attackers = {name: _attack(ctx, endpoint, login, 4.0) for name, login in (
            ("none", None), ("wrong", ("drone", "0" * 32)), ("observer", str(creds / "observer.bus")),
            ("observer_as_drone", ("drone", password)), ("drone", str(creds / "drone.bus")))}
        for p, _c in attackers.values():
            p.join(30)
        sub.undeclare()
        forger.close()
        listener.close()
    finally:
        router.terminate()
        router.wait(10)
    counts = {name: list(c) for name, (_p, c) in attackers.items()}
    with lock:
        keys = [k for k, _v in heard]
    refused = json.loads(refusals.read_text())
    print(f"attackers (refused, connected, forged puts): {counts}; heard {len(heard)}: "
          f"{sorted(set(keys))}; the router counted {refused}")
    for name in ("none", "wrong", "observer_as_drone"):
        assert counts[name][CONNECTED] == 0 and counts[name][CONNECT_REFUSED] > 0, counts
    assert counts["observer"][CONNECTED] == 1 and counts["observer"][FORGED] > 100, counts
    assert counts["drone"][CONNECTED] == 1
    # Only the drone's login got anything through, and only its own keys: clock and events, not the ack.
    assert {bus.key(RUN, "clock"), bus.key(RUN, "events")} == set(keys)
    assert len(keys) >= counts["drone"][FORGED] * 2 // 3 * 0.9
    # Every denied put counted where it was refused: the observer's all, a third of the drone's (its
    # acks), the aircraft's forged clock through its declared publisher.
    assert refused["puts"]["aircraft"] == {bus.key(RUN, "clock"): 25}
    assert sum(refused["puts"]["observer"].values()) == counts["observer"][FORGED]
    assert set(refused["puts"]["observer"]) == {bus.key(RUN, k) for k in ("events", "clock", "aircraft/ack")}
    assert refused["puts"]["drone"] == {bus.key(RUN, "aircraft/ack"): counts["drone"][FORGED] // 3}
    assert refused["puts_total"] == 25 + counts["observer"][FORGED] + counts["drone"][FORGED] // 3
    # Every login refused at the router counted by kind (attempts before it listened never reached it).
    logins = refused["logins"]
    assert 0 < logins["no_credentials"] <= counts["none"][CONNECT_REFUSED], (logins, counts)
    assert 0 < logins["wrong_password"] <= counts["wrong"][CONNECT_REFUSED] + counts["observer_as_drone"][CONNECT_REFUSED]


def test_forged_verdicts_clocks_and_acks_on_the_bus_change_nothing(tmp_path):
    """`roost up` with three attacking processes started before it (no credentials, a wrong password,
    and the observer's login read from the run directory once it is written) and one more started
    during the run (the observer's login): the run's verdict is the in-process closed loop's, bit for
    bit, exit 0, no attacker got a forged sample through, and summary.json counts every forged put
    and the refused logins."""
    scn = scenario.load(SHORT)
    ref = closedloop.run(scn)
    env = free_env()
    env["ROOST_RUN"] = RUN
    ctx = mp.get_context("spawn")
    up = RoostUp(tmp_path, SHORT, env=env)
    stop = ctx.Event()
    observer = str(up.run_dir / "bus" / "observer.bus")
    attackers = {name: _attack(ctx, env["ROOST_ZENOH"], login, seconds, stop) for name, login, seconds in (
        ("none", None, 200.0), ("wrong", ("drone", "0" * 32), 200.0), ("observer", observer, 6.0))}
    time.sleep(1.0)   # the attackers are knocking before the router exists
    with up:
        assert wait_until(lambda: (up.run_dir / "guidance.log").exists(), 60.0)
        attackers["during"] = _attack(ctx, env["ROOST_ZENOH"], observer, 3.0, stop)
        rc, out, err = up.wait(timeout=200)
        s = up.summary
    stop.set()
    for p, _c in attackers.values():
        p.join(10)
    counts = {name: list(c) for name, (_p, c) in attackers.items()}
    print(f"attackers (refused, connected, forged puts): {counts}; outcome {s['outcome']}, miss "
          f"{s['miss_distance']} m at {s['touchdown_time']} s (in-process {ref.verdict.miss_distance} m at "
          f"{ref.verdict.t} s)")
    assert counts["none"][CONNECTED] == 0 and counts["none"][CONNECT_REFUSED] > 0
    assert counts["wrong"][CONNECTED] == 0 and counts["wrong"][CONNECT_REFUSED] > 0
    assert counts["observer"][CONNECTED] == 1 and counts["observer"][FORGED] > 100, (counts, out, err)
    assert counts["during"][CONNECTED] == 1 and counts["during"][FORGED] > 100, (counts, out, err)
    assert rc == 0 and s["outcome"] == "landed", (out, err)
    # Counted where refused (the observer's attackers ended before the run did): every forged put,
    # and at least one refused login of each stranger
    refused = s["bus"]["refused"]
    print(f"summary.json's bus refusals: {refused}")
    assert refused["puts_total"] == sum(refused["puts"]["observer"].values())
    assert refused["puts_total"] == counts["observer"][FORGED] + counts["during"][FORGED]
    assert 0 < refused["logins"]["no_credentials"] <= counts["none"][CONNECT_REFUSED]
    assert 0 < refused["logins"]["wrong_password"] <= counts["wrong"][CONNECT_REFUSED]
    assert s["touchdown_time"] == ref.verdict.t and s["miss_distance"] == ref.verdict.miss_distance
    assert s["setpoints_accepted"] == s["processes"]["drone"]["ticks"]


def test_every_key_a_process_puts_is_one_its_login_may_put():
    """The access control must follow the code: a key put without its rule would be dropped by the router."""
    import re

    from tests.support import ROOT

    files = {"drone": "sitl/drone.py", "aircraft": "sitl/aircraft.py", "guidance": "guidance_service/service.py"}
    for user, path in files.items():
        names = set(re.findall(r'bus\.put\("([^"]+)"', (ROOT / path).read_text()))
        assert names, path
        allowed = bus.PUBLISHES[user]
        for name in names:
            assert any(name == a or (a.endswith("/**") and name.startswith(a[:-2])) for a in allowed), (user, name)
    assert bus.PUBLISHES["observer"] == ()
