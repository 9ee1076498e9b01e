"""docker-compose.yml run for real, in Docker: the documented command flies scenario 1 and exits with
the verdict, as `roost up` does.

Built once per test run with `docker build --network host`: the base from Debian's packages
(docker/base-from-debian, kept once made) unless ROOST_TEST_BASE names another, and Roost's image on
it, with this machine's CA bundle given through docker/ca-certificates/ (so pip trusts the proxy
that reaches PyPI here). Then the command of docs/compose.md,
`docker-compose -f docker-compose.yml -f docker/compose.local-router.yml up --exit-code-from recorder`
(the router from our own image on the configuration the recorder writes for zenohd: the run's
logins and access control; eclipse/zenoh cannot be pulled here), with attackers at the router,
with one more override: every service on the host's network and every endpoint on a free 127.0.0.1
port, so no traffic uses the bridge's private addresses. Skipped, with the reason, only where no
Docker engine runs and none can be started (docker/start-engine), or no compose is installed.
"""

from __future__ import annotations

import io
import json
import multiprocessing as mp
import os
import shutil
import ssl
import subprocess
import tarfile
import threading
import uuid
from pathlib import Path

import pytest
import yaml

from roost import udp, wire
from tests.attacks import CONNECT_REFUSED, CONNECTED, FORGED, forge_bus
from tests.support import ROOT
from tests.sitl_support import send_while

BASE_FROM_DEBIAN = "roost-base:bookworm"
IMAGE = "roost:latest"            # what docker-compose.yml runs
RUN_TIMEOUT = 1800                # wall s; a loaded 2-core machine took 4 min for one landed run
SEED = 2                          # not the scenario's own, so the test sees ROOST_SEED reach every service
SERVICES = ("zenoh", "recorder", "guidance", "aircraft", "drone", "gcs")


def _run(argv: list[str], timeout: float = 900, **kw) -> subprocess.CompletedProcess:
    return subprocess.run(argv, capture_output=True, text=True, timeout=timeout, **kw)


def _compose_cli() -> list[str]:
    """Compose v2 (`docker compose`) where installed, else v1 (Debian's docker-compose)."""
    if _run(["docker", "compose", "version"], timeout=30).returncode == 0:
        return ["docker", "compose"]
    if shutil.which("docker-compose"):
        return ["docker-compose"]
    pytest.skip("no docker compose and no docker-compose (.ci/run installs Debian's docker-compose)")


def _build_context() -> io.BytesIO:
    """The Dockerfile's build context as a tar: the repository's files it copies, and this machine's CA
    bundle in docker/ca-certificates/ (added here, so nothing is written into the checkout)."""
    buf = io.BytesIO()
    skip = {"__pycache__", ".venv", "runs"}
    # GNU format: from a PAX tar (Python's default) Docker 20.10 read a garbled Dockerfile
    with tarfile.open(fileobj=buf, mode="w", format=tarfile.GNU_FORMAT) as tar:
        for name in ("Dockerfile", "pyproject.toml", "README.md", "roost", "sitl", "guidance_service", "gcs",
                     "harness", "scenarios", "docker"):
            tar.add(ROOT / name, arcname=name,
                    filter=lambda ti: None if set(Path(ti.name).parts) & skip or ti.name.endswith(".crt") else ti)
        bundle = os.environ.get("PIP_CERT") or ssl.get_default_verify_paths().cafile
        if bundle and Path(bundle).is_file():
            tar.add(bundle, arcname="docker/ca-certificates/machine.crt")
    buf.seek(0)
    return buf


@pytest.fixture(scope="module")
def engine():
    """A Docker engine and Roost's image, built once; the daemon is stopped at the end if we started it."""
    if shutil.which("docker") is None:
        pytest.skip("no docker command (.ci/run installs docker.io)")
    started = _run([str(ROOT / "docker" / "start-engine")], timeout=120)
    if started.returncode != 0:
        pytest.skip(started.stderr.strip().splitlines()[-1])
    pid = int(started.stdout) if started.stdout.strip() else None
    try:
        compose = _compose_cli()
        base = os.environ.get("ROOST_TEST_BASE")
        if not base:
            if shutil.which("debootstrap") is None:
                base = "python:3.11-slim"   # pulled from Docker Hub
            else:
                made = _run([str(ROOT / "docker" / "base-from-debian"), BASE_FROM_DEBIAN])
                assert made.returncode == 0, made.stdout + made.stderr
                base = BASE_FROM_DEBIAN
        built = subprocess.run(["docker", "build", "--network", "host", "--build-arg", f"BASE={base}",
                                "-t", IMAGE, "-"], input=_build_context().read(), capture_output=True, timeout=1800)
        assert built.returncode == 0, built.stdout.decode()[-3000:] + built.stderr.decode()[-3000:]
        yield compose
    finally:
        if pid is not None:
            os.kill(pid, 15)
            _run(["sh", "-c", f"while kill -0 {pid} 2>/dev/null; do sleep 0.5; done"], timeout=60)


class Project:
    """One `docker-compose up` of docker-compose.yml under its own project name, on loopback."""

    def __init__(self, compose: list[str], tmp: Path, scenario: str = "scenarios/scenario1.yaml"):
        self.compose, self.tmp = compose, tmp
        self.name = f"roost-test-{uuid.uuid4().hex[:8]}"
        self.run = "compose"
        self.zenoh = zenoh = f"tcp/127.0.0.1:{udp.free_port(kind=1)}"
        self.guidance_port, self.drone_port = udp.free_port(), udp.free_port()
        endpoints = {"ROOST_ZENOH": zenoh, "ROOST_GUIDANCE_UDP": f"127.0.0.1:{self.guidance_port}",
                     "ROOST_DRONE_UDP": f"127.0.0.1:{self.drone_port}"}
        services = {name: {"network_mode": "host", "environment": endpoints} for name in SERVICES}
        for name in ("recorder", "guidance", "aircraft", "drone"):
            services[name]["volumes"] = [f"{tmp}/scenarios:/roost/test-scenarios:ro"]
        for name, port in (("guidance", self.guidance_port), ("drone", self.drone_port)):
            services[name]["healthcheck"] = {"test": ["CMD", "roost", "health", "--udp", str(port)]}
        (tmp / "scenarios").mkdir(parents=True, exist_ok=True)
        self.override = tmp / "host-network.yml"
        self.override.write_text(yaml.safe_dump({"version": "3.8", "services": services}))
        self.env = {k: v for k, v in os.environ.items() if not k.startswith("ROOST_")}
        self.env.update(ROOST_SCENARIO=scenario, ROOST_SEED=str(SEED), ROOST_RUN=self.run, ROOST_SPEEDUP="max",
                        ROOST_RUNS=str(tmp / "runs"), ROOST_GCS_UDP=f"127.0.0.1:{udp.free_port()}")

    def argv(self, *args: str) -> list[str]:
        return [*self.compose, "-p", self.name, "-f", str(ROOT / "docker-compose.yml"),
                "-f", str(ROOT / "docker" / "compose.local-router.yml"), "-f", str(self.override), *args]

    def up(self) -> subprocess.CompletedProcess:
        """The documented command: its exit status is the recorder's."""
        return _run(self.argv("up", "--exit-code-from", "recorder"), timeout=RUN_TIMEOUT, env=self.env, cwd=ROOT)

    def down(self) -> list[str]:
        """`down -v`; the project's containers left afterwards, running or not (none, it should be)."""
        res = _run(self.argv("down", "-v", "--remove-orphans"), timeout=300, env=self.env, cwd=ROOT)
        assert res.returncode == 0, res.stderr
        left = _run(["docker", "ps", "-a", "-q", "--filter", f"label=com.docker.compose.project={self.name}"])
        return left.stdout.split()

    @property
    def run_dir(self) -> Path:
        return self.tmp / "runs" / self.run


def _roost_up_in_image(out: Path) -> subprocess.CompletedProcess:
    """`roost up` of the same scenario and seed in the same image (same code, same libraries)."""
    return _run(["docker", "run", "--rm", "--network", "host", "-v", f"{out}:/out", IMAGE,
                 "roost", "up", "scenarios/scenario1.yaml", "--seed", str(SEED), "--speedup", "max",
                 "--free-ports", "--run-dir", "/out/run", "--summary", "/out/summary.json"], timeout=RUN_TIMEOUT)


def _bus_attackers(project: Project):
    """Three separate processes at compose's router for the whole run: no credentials, a wrong
    password, and the observer's own login read from the key volume on the Docker host (as root may),
    the control that the router was up and reachable for them all."""
    root = _run(["docker", "info", "-f", "{{.DockerRootDir}}"], timeout=60).stdout.strip() or "/var/lib/docker"
    observer = Path(root) / "volumes" / f"{project.name}_run-keys" / "_data" / "bus" / "observer.bus"
    ctx = mp.get_context("spawn")   # fresh interpreters: no Zenoh runtime shared across a fork
    stop = ctx.Event()
    counts = {name: ctx.Array("l", 3, lock=False) for name in ("none", "wrong", "observer")}
    procs = [ctx.Process(target=forge_bus, args=(project.zenoh, project.run, login, RUN_TIMEOUT, counts[name], stop),
                         daemon=True)
             for name, login in (("none", None), ("wrong", ("drone", "0" * 32)), ("observer", str(observer)))]
    for p in procs:
        p.start()
    return stop, procs, counts


def _up_and_down(project: Project, results: dict, key: str) -> None:
    try:
        results[key] = project.up()
    finally:
        results[key + " left"] = project.down()


def _concurrently(*jobs) -> None:
    threads = [threading.Thread(target=fn, args=args) for fn, *args in jobs]
    for th in threads:
        th.start()
    for th in threads:
        th.join()


@pytest.mark.timeout(2 * RUN_TIMEOUT)   # the image's build included; a loaded machine is slow
def test_compose_up_exits_with_the_verdict_lands_as_roost_up_signed_and_down_leaves_nothing(engine, tmp_path):
    """Scenario 1 under compose with an attacker at the drone's port, then `roost up` of it in the same
    image; then a scenario that misses (exit 1) beside a scenario file that does not exist (exit 2)."""
    landed = Project(engine, tmp_path / "landed")
    results: dict = {}
    forging = True
    forged = wire.setpoint(0.0, [5.0, 0.0, 0.0]).pack(wire.new_mav(wire.GUIDANCE_SYSID, wire.GUIDANCE_COMPID))
    sender = send_while(lambda: forging, f"127.0.0.1:{landed.drone_port}", [forged], period=0.2)
    stop, attackers, counts = _bus_attackers(landed)
    try:
        _up_and_down(landed, results, "landed")
    finally:
        forging = False
        stop.set()
        sender.join()
        for p in attackers:
            p.join(30)
    res = results["landed"]
    assert res.returncode == 0, res.stdout[-4000:] + res.stderr[-2000:]
    assert results["landed left"] == []
    # after it, not beside it: on a loaded machine two lockstep runs at once pass `roost up`'s wall limit
    reference = tmp_path / "roost-up"
    reference.mkdir()
    ref = _roost_up_in_image(reference)
    assert ref.returncode == 0, ref.stdout[-3000:]
    got = json.loads((landed.run_dir / "summary.json").read_text())
    want = json.loads((reference / "summary.json").read_text())
    assert (got["seed"], got["outcome"]) == (want["seed"], want["outcome"]) == (SEED, "landed")
    assert (got["miss_distance"], got["touchdown_time"]) == (want["miss_distance"], want["touchdown_time"])
    for name in ("scenario.yaml", "guidance.tlog", "aircraft.tlog", "drone.tlog", "guidance.journal.jsonl",
                 "telemetry.jsonl", "telemetry.mcap", "summary.json"):
        assert (landed.run_dir / name).stat().st_size > 0, name
    # signed: the fleet key reached the aircraft and the guidance service, the link key both ends of
    # the command link, and the drone refused the unsigned setpoints (roost.intake may refuse them
    # from their bytes as the guidance service's ids from another address)
    assert got["broadcasts_signed"] is True
    rejected = got["links"]["drone"]["guidance"]["rejected"]
    refused = rejected.get("unsigned", 0) + rejected.get("wrong_address", 0)
    print(f"compose: {got['outcome']}, miss {got['miss_distance']:.3f} m (roost up: {want['miss_distance']:.3f} m), "
          f"{got['wall_time']:.1f} s wall; the drone refused {refused} forged setpoints ({rejected})")
    assert refused > 0 and got["setpoints_accepted"] > 0
    assert "unsigned" not in res.stdout
    # compose's router took only the run's logins: the strangers were refused at every attempt, while
    # the observer's login got in (the router was there for them all) and its forged verdict, clocks
    # and acks changed nothing (the verdict above is roost up's, bit for bit)
    bus = {name: list(c) for name, c in counts.items()}
    print(f"compose's router: attackers (refused, connected, forged puts) {bus}")
    assert bus["none"][CONNECTED] == bus["wrong"][CONNECTED] == 0, bus
    assert bus["none"][CONNECT_REFUSED] > 0 and bus["wrong"][CONNECT_REFUSED] > 0, bus
    assert bus["observer"][CONNECTED] == 1 and bus["observer"][FORGED] > 100, bus

    missed = Project(engine, tmp_path / "missed", scenario="test-scenarios/too_fast.yaml")
    scn = yaml.safe_load((ROOT / "scenarios" / "scenario1.yaml").read_text())
    scn["mission"]["max_touchdown_speed"] = 0.2   # scenario 1 touches down at 0.37-0.45 m/s: "too fast"
    (tmp_path / "missed" / "scenarios" / "too_fast.yaml").write_text(yaml.safe_dump(scn))
    bad = Project(engine, tmp_path / "bad", scenario="scenarios/no_such_scenario.yaml")
    _concurrently((_up_and_down, missed, results, "missed"), (_up_and_down, bad, results, "bad"))
    assert results["missed"].returncode == 1, results["missed"].stdout[-4000:]
    summary = json.loads((missed.run_dir / "summary.json").read_text())
    assert (summary["outcome"], summary["reason"]) == ("missed", "too fast")
    assert results["bad"].returncode == 2, results["bad"].stdout[-4000:]
    assert "no_such_scenario.yaml: cannot read" in results["bad"].stdout
    assert not (bad.run_dir / "summary.json").exists()
    assert results["missed left"] == results["bad left"] == []
