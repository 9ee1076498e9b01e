"""`roost up`'s endpoint options as docs/protocol.md's link table lists them, and `roost --version`."""

import subprocess
from importlib.metadata import version

from roost import udp
from tests.support import roost_cmd
from tests.sitl_support import SITL_SCENARIOS, GroundStation, RoostUp, free_env, pids_with

SHORT = SITL_SCENARIOS / "sitl_short.yaml"


def test_version_is_the_installed_one():
    res = subprocess.run(roost_cmd() + ["--version"], capture_output=True, text=True, timeout=30)
    assert res.returncode == 0 and res.stdout.strip() == f"roost {version('roost')}"


def test_the_command_line_endpoints_win_over_the_environment(tmp_path):
    env = free_env()   # ROOST_* name other free ports: the options must be the ones used
    given = {name: f"127.0.0.1:{udp.free_port()}" for name in ("guidance_udp", "drone_udp", "gcs_udp")}
    zenoh = f"tcp/127.0.0.1:{udp.free_port(kind=1)}"
    argv = ["--zenoh", zenoh] + [a for name, ep in given.items() for a in ("--" + name.replace("_", "-"), ep)]
    with GroundStation(given["gcs_udp"]) as gcs, RoostUp(tmp_path, SHORT, *argv, env=env) as up:
        code, _, err = up.wait()
    assert code in (0, 1), err
    assert up.summary["endpoints"] == {"zenoh": zenoh, **given}
    # the ground station on the given port heard both vehicles; so the links on the given ports flew
    assert gcs.of("HEARTBEAT", sysid=1) and gcs.of("HEARTBEAT", sysid=2)
    assert up.summary["links"]["drone"] and up.summary["outcome"] in ("landed", "missed", "timeout")


def test_a_bad_endpoint_option_is_one_line_and_exit_2_naming_it(tmp_path):
    env = free_env()
    res = subprocess.run(roost_cmd() + ["up", str(SHORT), "--run-dir", str(tmp_path / "r"), "--drone-udp", "nowhere"],
                         capture_output=True, text=True, timeout=60, env=env)
    assert res.returncode == 2 and "--drone-udp" in res.stderr and len(res.stderr.strip().splitlines()) == 1
    assert pids_with(env["ROOST_RUN"]) == []
