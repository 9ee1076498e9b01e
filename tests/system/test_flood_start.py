"""A flood started before `roost up`: the links still come up, and the run is the clean one.

One flooding process (random 60-byte datagrams and unsigned setpoints, a plain sendto loop) at the
drone's port and the guidance service's aircraft port, from before the launcher starts to the end of
the run. The aircraft and the guidance service send from configured ports, so each receiver's socket
is connected to its peer before the first datagram (roost.intake): the flood queues apart.
"""

from __future__ import annotations

import pytest

from harness import closedloop
from roost import scenario, udp
from tests.flooders import flood
from tests.sitl_support import SITL_SCENARIOS, RoostUp, free_env
from tests.support import PROCESSES, start_process

SHORT = SITL_SCENARIOS / "sitl_short.yaml"
pytestmark = pytest.mark.timeout(240)


def test_a_flood_started_before_the_run_changes_nothing(tmp_path):
    scn = scenario.load(SHORT)
    ref = closedloop.run(scn)
    env = free_env()
    targets = [udp.parse_endpoint(env["ROOST_DRONE_UDP"]), udp.parse_endpoint(env["ROOST_GUIDANCE_UDP"])]
    # From a fork server, not a fork of this (threaded) test process; running before the launcher starts.
    stop, sent = PROCESSES.Event(), PROCESSES.Value("l", 0, lock=False)
    flooder = start_process(flood, targets, stop, sent)
    try:
        with RoostUp(tmp_path, SHORT, env=env) as up:
            rc, out, err = up.wait(timeout=200)
            s = up.summary
    finally:
        stop.set()
        flooder.join(10)
    aircraft = s["links"]["aircraft"]["guidance"]
    heard = s["links"]["guidance"]["aircraft"]
    drone = s["links"]["drone"]["guidance"]
    print(f"flood: {sent.value} datagrams; guidance heard {heard['received']} of the aircraft's {aircraft['sent']} "
          f"(refused {heard['rejected']}); drone refused {drone['rejected']}; miss {s['miss_distance']} m at "
          f"{s['touchdown_time']} s (in-process {ref.verdict.miss_distance} m at {ref.verdict.t} s); "
          f"real-time factor {s['realtime_factor']}")
    assert sent.value > 10_000
    assert rc == 0 and s["outcome"] == "landed", (out, err)
    assert heard["received"] == aircraft["sent"] > 0          # every broadcast heard
    assert heard["rejected"].get("unparsable", 0) + drone["rejected"].get("unparsable", 0) > 0   # the flood arrived
    assert s["touchdown_time"] == ref.verdict.t and s["miss_distance"] == ref.verdict.miss_distance
    assert s["setpoints_accepted"] == s["processes"]["drone"]["ticks"]
