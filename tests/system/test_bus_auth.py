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
from tests.sitl_support import SITL_SCENARIOS, RoostUp, free_env

SHORT = SITL_SCENARIOS / "sitl_short.yaml"
pytestmark = pytest.mark.timeout(240)
RUN = "authrun"


def _attack(ctx, endpoint: str, login, seconds: float, stop=None):
    counts = ctx.Array("l", 3, lock=False)   # one writer each
    p = ctx.Process(target=forge_bus, args=(endpoint, RUN, login, seconds, counts, stop), daemon=True)
    p.start()
    return p, counts


def _router_from_file(config_path, endpoint: str):
    """A router process configured by the very file compose's zenohd reads (zenohd -c)."""
    code = ("import sys, signal, zenoh\n"
            "cfg = zenoh.Config.from_file(sys.argv[1])\n"
            "cfg.insert_json5('listen/endpoints', '[\"' + sys.argv[2] + '\"]')\n"
            "s = zenoh.open(cfg)\nprint('up', flush=True)\nsys.stdin.read()\n")
    p = subprocess.Popen([sys.executable, "-c", code, str(config_path), endpoint], stdin=subprocess.PIPE,
                         stdout=subprocess.PIPE, text=True)
    assert p.stdout.readline().strip() == "up"
    return p


def test_the_router_refuses_strangers_and_lets_each_login_put_only_its_own_keys(tmp_path):
    """The router of zenohd.json5 (what compose runs): a client without credentials and one with a
    wrong password are refused at connection; the observer's login connects but its forged verdict,
    clock and ack reach nobody; the drone's own clock and verdict do arrive (the control), its forged
    ack does not."""
    creds = bus.write_credentials(tmp_path / "bus", RUN)
    assert all((p.stat().st_mode & 0o777) == 0o600 for p in creds.iterdir())
    endpoint = free_env()["ROOST_ZENOH"]
    router = _router_from_file(creds / bus.ROUTER_CONFIG, endpoint)
    ctx = mp.get_context("spawn")   # a fresh interpreter each: no Zenoh runtime shared across fork
    try:
        listener = bus.open_client(endpoint, "aircraft", creds)   # hears what the router forwards
        heard: list[tuple[str, dict]] = []
        lock = threading.Lock()

        def on(sample):
            with lock:
                heard.append((str(sample.key_expr), json.loads(sample.payload.to_bytes())))

        sub = listener.declare_subscriber(bus.key(RUN, "**"), on)
        password = (creds / "observer.bus").read_text().strip().partition(":")[2]
        attackers = {name: _attack(ctx, endpoint, login, 4.0) for name, login in (
            ("none", None), ("wrong", ("drone", "0" * 32)), ("observer", str(creds / "observer.bus")),
            ("observer_as_drone", ("drone", password)), ("drone", str(creds / "drone.bus")))}
        for p, _c in attackers.values():
            p.join(30)
        sub.undeclare()
        listener.close()
    finally:
        router.stdin.close()
        router.wait(10)
    counts = {name: list(c) for name, (_p, c) in attackers.items()}
    with lock:
        keys = [k for k, _v in heard]
    print(f"attackers (refused, connected, forged puts): {counts}; heard {len(heard)}: "
          f"{sorted(set(keys))}")
    for name in ("none", "wrong", "observer_as_drone"):
        assert counts[name][CONNECTED] == 0 and counts[name][CONNECT_REFUSED] > 0, counts
    assert counts["observer"][CONNECTED] == 1 and counts["observer"][FORGED] > 100, counts
    assert counts["drone"][CONNECTED] == 1
    # Only the drone's login got anything through, and only its own keys: clock and events, not the ack.
    assert {bus.key(RUN, "clock"), bus.key(RUN, "events")} == set(keys)
    assert len(keys) >= counts["drone"][FORGED] * 2 // 3 * 0.9


def test_forged_verdicts_clocks_and_acks_on_the_bus_change_nothing(tmp_path):
    """`roost up` with three attacking processes started before it (no credentials, a wrong password,
    and the observer's login read from the run directory once it is written): the run's verdict is
    the in-process closed loop's, bit for bit, exit 0, and no attacker got a forged sample through."""
    scn = scenario.load(SHORT)
    ref = closedloop.run(scn)
    env = free_env()
    env["ROOST_RUN"] = RUN
    ctx = mp.get_context("spawn")
    up = RoostUp(tmp_path, SHORT, env=env)
    stop = ctx.Event()
    attackers = {name: _attack(ctx, env["ROOST_ZENOH"], login, 200.0, stop) for name, login in (
        ("none", None), ("wrong", ("drone", "0" * 32)), ("observer", str(up.run_dir / "bus" / "observer.bus")))}
    time.sleep(1.0)   # the attackers are knocking before the router exists
    with up:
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
    assert rc == 0 and s["outcome"] == "landed", (out, err)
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
