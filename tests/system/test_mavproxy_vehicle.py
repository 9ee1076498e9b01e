"""MAVProxy, headless and unmodified, commanding the drone during `roost up` on a signed link.

The run's key is the SHA-256 of a passphrase (ROOST_SIGNING_PASSPHRASE), as MAVProxy derives it from
`signing key PASSPHRASE`. Before that command MAVProxy is an unsigned ground station: its arm is
denied and counted; after it, it is obeyed. Every command of the procedure is answered.
"""

from __future__ import annotations

import json
import subprocess
import threading
import time
from pathlib import Path

import pytest

from tests.support import SCENARIOS, wait_until
from tests.system.test_gcs_integration import _mavproxy
from tests.sitl_support import RoostUp, free_env

pytestmark = pytest.mark.timeout(180)
PASSPHRASE = "roost-test-passphrase"   # one word: MAVProxy takes the first argument


class MavProxy:
    """MAVProxy with its console on pipes: commands in, printed lines out."""

    def __init__(self, master: str, workdir: Path):
        cmd = _mavproxy()
        self.proc = subprocess.Popen(cmd + [f"--master=udpin:{master}", "--target-system=1", "--target-component=1",
                                            "--default-modules=link,param,wp,mode,arm,signing,cmdlong",
                                            f"--state-basedir={workdir}", f"--logfile={workdir / 'mav.tlog'}"],
                                     cwd=workdir, stdin=subprocess.PIPE, stdout=subprocess.PIPE,
                                     stderr=subprocess.STDOUT, text=True)
        self.lines: list[str] = []
        threading.Thread(target=lambda: self.lines.extend(iter(self.proc.stdout.readline, "")), daemon=True).start()

    def wait_for(self, text: str, timeout: float = 30.0, start: int = 0) -> str:
        deadline = time.monotonic() + timeout
        while time.monotonic() < deadline:
            for line in self.lines[start:]:
                if text in line:
                    return line
            time.sleep(0.05)
        raise AssertionError(f"MAVProxy never printed {text!r}; it printed: {''.join(self.lines[-30:])}")

    def do(self, command: str, expect: str, timeout: float = 15.0) -> str:
        start = len(self.lines)
        self.proc.stdin.write(command + "\n")
        self.proc.stdin.flush()
        return self.wait_for(expect, timeout, start)

    def close(self) -> None:
        self.proc.kill()
        self.proc.wait()


@pytest.mark.skipif(_mavproxy() is None, reason="MAVProxy is not installed (pip install MAVProxy)")
def test_mavproxy_commands_answered_unsigned_arm_denied_signed_obeyed(tmp_path):
    env = free_env()
    env.pop("ROOST_SIGNING_KEY")
    env["ROOST_SIGNING_PASSPHRASE"] = PASSPHRASE
    mp_dir = tmp_path / "mavproxy"
    mp_dir.mkdir()
    mp = MavProxy(env["ROOST_GCS_UDP"], mp_dir)
    try:
        with RoostUp(tmp_path, SCENARIOS / "scenario1.yaml", "--speedup", "1", env=env) as up:   # a slow run: time for the procedure
            mp.wait_for("Detected vehicle 1:1")
            mp.wait_for("Received 13 parameters")   # the list is fetched whole, count and index right
            assert "ACCEPTED" not in mp.do("arm throttle", "COMPONENT_ARM_DISARM:")   # unsigned: DENIED
            mp.do("signing key " + PASSPHRASE, "Setup signing key")
            # MAVProxy applies the key to its link from its main loop: arm until a signed arm is accepted
            assert wait_until(lambda: "ACCEPTED" in mp.do("arm throttle", "COMPONENT_ARM_DISARM:"), 10, poll=0.2)
            assert "LOITER" in mp.do("mode", "Available modes")
            # MAVProxy's `mode NAME` cannot set a PX4 mode (it passes PX4's triple as one float), so the
            # mode goes as the command MAVProxy would send: DO_SET_MODE custom, AUTO, LOITER
            assert "ACCEPTED" in mp.do("long DO_SET_MODE 1 4 3", "DO_SET_MODE:")
            mp.wait_for("Mode LOITER")
            assert mp.do("param show COM_OF_LOSS_T", "COM_OF_LOSS_T").split()[-1] == "0.5"
            mp.do("param set MPC_LAND_SPEED 0.9", "MPC_LAND_SPEED = 0.9")
            assert float(mp.do("param show MPC_LAND_SPEED", "MPC_LAND_SPEED").split()[-1]) == pytest.approx(0.9)
            mp.do("wp list", "Requesting 0 waypoints")
            def recorded():   # the counters/drone samples recorded so far
                return [json.loads(line) for line in (up.run_dir / "telemetry.jsonl").read_text().splitlines()
                        if '/counters/drone"' in line]

            wait_until(lambda: recorded() and recorded()[-1]["payload"]["links"]["guidance"]["rejected"]
                       .get("unsigned_command", 0) >= 1, 10, poll=0.2)
            counters = recorded()
    finally:
        mp.close()
    rejected = counters[-1]["payload"]["links"]["guidance"]["rejected"]
    assert rejected.get("unsigned_command", 0) >= 1, rejected
