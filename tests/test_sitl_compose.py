"""docker-compose.yml cannot rot: it validates, and its services' own commands fly scenario 1.

There is no Docker engine on the test machines. So the file is validated with `docker-compose config`
(skipped when docker-compose is not installed; .ci/run installs Debian's), and each of our services'
`command` is started as a local process with the compose environment, its endpoints pointed at
127.0.0.1 free ports and an embedded router (`roost-router`) standing in for the zenoh image."""

from __future__ import annotations

import os
import re
import shutil
import subprocess
import sys
import threading
import time
from pathlib import Path

import pytest
import yaml

from roost import bus, udp
from tests.conftest import ROOT
from tests.sitl_support import kill_all

COMPOSE = ROOT / "docker-compose.yml"
OURS = ("guidance", "aircraft", "drone", "gcs")


def _compose() -> dict:
    return yaml.safe_load(COMPOSE.read_text())   # PyYAML resolves the x-roost merge keys


def _interpolate(text: str, env: dict) -> str:
    """Compose's ${VAR:-default} and ${VAR}, for the values and commands we run locally."""
    return re.sub(r"\$\{(\w+)(?::-([^}]*))?\}", lambda m: env.get(m.group(1)) or (m.group(2) or ""), text)


def test_compose_file_validates_with_docker_compose():
    exe = shutil.which("docker-compose")
    if exe is None:
        pytest.skip("docker-compose is not installed (.ci/run installs Debian's docker-compose)")
    res = subprocess.run([exe, "-f", str(COMPOSE), "config", "-q"], capture_output=True, text=True, timeout=60,
                         cwd=ROOT)
    assert res.returncode == 0, res.stderr


def test_compose_declares_the_router_and_our_services_from_one_image():
    services = _compose()["services"]
    assert set(services) == {"zenoh", *OURS}
    assert services["zenoh"]["image"].startswith("eclipse/zenoh")
    assert {services[s]["image"] for s in OURS} == {"roost:latest"}
    assert all(services[s]["environment"]["ROOST_ZENOH"] == "tcp/zenoh:7447" for s in OURS)
    assert (ROOT / "Dockerfile").exists()


def _bin(name: str) -> str:
    exe = Path(sys.executable).with_name(name)
    return str(exe) if exe.exists() else name


def test_the_compose_commands_fly_scenario1_to_the_verdict_as_local_processes(tmp_path):
    services = _compose()["services"]
    zenoh = f"tcp/127.0.0.1:{udp.free_port(kind=1)}"
    run = f"compose-test-{os.getpid()}"
    local = {"ROOST_ZENOH": zenoh, "ROOST_GUIDANCE_UDP": f"127.0.0.1:{udp.free_port()}",
             "ROOST_DRONE_UDP": f"127.0.0.1:{udp.free_port()}", "ROOST_GCS_UDP": f"127.0.0.1:{udp.free_port()}",
             "ROOST_RUN": run, "ROOST_SPEEDUP": "max"}
    procs: dict[str, subprocess.Popen] = {}
    verdicts: list[dict] = []
    got = threading.Event()
    router = subprocess.Popen([_bin("roost-router"), "--zenoh", zenoh], stdout=subprocess.DEVNULL,
                              stderr=subprocess.DEVNULL, start_new_session=True)
    session = None
    try:
        deadline = time.monotonic() + 30
        while session is None:
            try:
                session = bus.open_client(zenoh)
            except Exception:
                if time.monotonic() > deadline:
                    raise
                time.sleep(0.2)
        watcher = bus.Bus(session, run)
        watcher.subscribe("events", lambda _k, p: (verdicts.append(p), got.set()) if p.get("name") == "verdict"
                          else None)
        for name in ("guidance", "aircraft", "drone", "gcs"):
            svc = services[name]
            env = dict(os.environ)
            env.update({k: _interpolate(str(v), local) for k, v in svc["environment"].items()})
            env.update(local)   # endpoints to 127.0.0.1, the run to ours
            argv = [_interpolate(str(a), local) for a in svc["command"]]
            if name == "gcs" and not (ROOT / "gcs" / "monitor.py").exists():
                continue   # the monitor is another issue's; its service is declared all the same
            argv[0] = _bin(argv[0])
            procs[name] = subprocess.Popen(argv, env=env, cwd=ROOT, stdout=subprocess.PIPE,
                                           stderr=subprocess.STDOUT, start_new_session=True)
        rc = procs["drone"].wait(timeout=120)
        assert rc == 0, procs["drone"].stdout.read().decode(errors="replace")[-2000:]
        assert got.wait(5.0), "no verdict on events"
        assert verdicts[0]["outcome"] == "landed", verdicts[0]
        for name in ("guidance", "aircraft"):   # they leave by themselves on the verdict
            assert procs[name].wait(timeout=15) == 0, procs[name].stdout.read().decode(errors="replace")[-2000:]
        if "gcs" in procs:
            assert procs["gcs"].poll() in (None, 0), procs["gcs"].stdout.read().decode(errors="replace")[-2000:]
    finally:
        if session is not None:
            session.close()
        for p in [*procs.values(), router]:
            if p.poll() is None:
                p.kill()
            p.wait()
        kill_all(run)
