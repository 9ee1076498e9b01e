"""docker-compose.yml cannot rot, and is as safe as `roost up`: it validates, it declares the signing
key volume, the run directory, the guidance restart and the healthchecks, and its services' own
commands fly scenario 1 signed, leaving a full run directory.

There is no Docker engine on the test machines. So the file is checked through `docker-compose config`
(skipped when docker-compose is not installed; .ci/run installs Debian's), and each of our services'
`command` is started as a local process, in compose's dependency order (a one-shot service to its
exit, a service with a healthcheck until its check passes), with the compose environment, every
volume mapped to a local directory, its endpoints pointed at 127.0.0.1 free ports and an embedded
router (`roost-router`) standing in for the zenoh image."""

from __future__ import annotations

import json
import os
import re
import shutil
import subprocess
import sys
import time
from pathlib import Path

import pytest
import yaml

from roost import udp, wire
from tests.conftest import ROOT
from tests.sitl_support import kill_all, send_while

COMPOSE = ROOT / "docker-compose.yml"
OURS = ("init", "recorder", "guidance", "aircraft", "drone", "gcs")
START_ORDER = ("init", "recorder", "guidance", "aircraft", "drone", "gcs")


def _compose() -> dict:
    return yaml.safe_load(COMPOSE.read_text())   # PyYAML resolves the x-roost merge keys


def _interpolate(text: str, env: dict) -> str:
    """Compose's ${VAR:-default} and ${VAR}, for the values and commands we run locally."""
    return re.sub(r"\$\{(\w+)(?::-([^}]*))?\}", lambda m: env.get(m.group(1)) or (m.group(2) or ""), text)


def _docker_compose_config() -> dict:
    exe = shutil.which("docker-compose")
    if exe is None:
        pytest.skip("docker-compose is not installed (.ci/run installs Debian's docker-compose)")
    res = subprocess.run([exe, "-f", str(COMPOSE), "config"], capture_output=True, text=True, timeout=60, cwd=ROOT,
                         env={k: v for k, v in os.environ.items() if not k.startswith("ROOST_")})
    assert res.returncode == 0, res.stderr
    return yaml.safe_load(res.stdout)


def test_compose_declares_the_router_and_our_services_from_one_image():
    services = _compose()["services"]
    assert {s for s, v in services.items() if "profiles" not in v} == {"zenoh", *OURS}
    assert services["zenoh"]["image"].startswith("eclipse/zenoh")
    assert {services[s]["image"] for s in OURS} == {"roost:latest"}
    assert all(services[s]["environment"]["ROOST_ZENOH"] == "tcp/zenoh:7447" for s in OURS)
    assert (ROOT / "Dockerfile").exists()


def test_docker_compose_config_shows_the_key_volume_the_run_volume_restart_and_healthchecks():
    cfg = _docker_compose_config()
    services = cfg["services"]
    assert "roost-keys" in cfg["volumes"]

    def mounts(name):
        return {v.split(":")[1]: v.split(":")[0] for v in services[name]["volumes"]}

    # the one-shot key service writes the key into the named volume; both ends of the link read it
    assert mounts("init")["/keys"] == "roost-keys" and not services["init"]["volumes"][1].endswith(":ro")
    key = services["drone"]["environment"]["ROOST_SIGNING_KEY_FILE"]
    assert "--key-dir" in services["init"]["command"]
    key_dir = services["init"]["command"][services["init"]["command"].index("--key-dir") + 1]
    assert key == f"{key_dir}/signing.key"
    for name in ("guidance", "drone"):
        assert services[name]["environment"]["ROOST_SIGNING_KEY_FILE"] == key
        assert mounts(name)[key_dir] == "roost-keys"
        assert services[name]["depends_on"]["init"]["condition"] == "service_completed_successfully"
    # one run directory, on the host, holding every process's flight log, the journal and the summary
    run_dir = "/roost/runs/compose"
    for name in ("recorder", "guidance", "aircraft", "drone"):
        assert mounts(name)["/roost/runs"].endswith("/runs")
        argv = services[name]["command"]
        assert run_dir in " ".join(argv), name
        if name != "recorder":
            assert argv[argv.index("--tlog") + 1] == f"{run_dir}/{name}.tlog"
    assert "--journal" in services["guidance"]["command"]
    assert services["recorder"]["command"][:2] == ["roost", "record"]
    # supervised as under `roost up`, and checked
    assert services["guidance"]["restart"].startswith("on-failure")
    for name in ("recorder", "guidance", "drone"):
        assert services[name]["healthcheck"]["test"][:3] == ["CMD", "roost", "health"]
    assert services["drone"]["depends_on"]["guidance"]["condition"] == "service_healthy"
    assert services["drone"]["depends_on"]["recorder"]["condition"] == "service_healthy"


def _bin(name: str) -> str:
    exe = Path(sys.executable).with_name(name)
    return str(exe) if exe.exists() else name


class _Local:
    """Compose's view of the file system and network, mapped onto this machine."""

    def __init__(self, tmp: Path, env: dict, ports: dict[str, str]):
        self.tmp, self.env, self.ports = tmp, env, ports

    def mapping(self, svc: dict) -> list[tuple[str, str]]:
        out = [(svc.get("working_dir", "/roost"), str(ROOT))]
        for vol in svc.get("volumes", []):
            src, dst = _interpolate(vol, self.env).split(":")[:2]
            local = (ROOT / src) if src.startswith(".") else Path(src) if src.startswith("/") else self.tmp / src
            local.mkdir(parents=True, exist_ok=True)
            out.append((dst, str(local.resolve())))
        return sorted(out, key=lambda m: -len(m[0]))   # the longest container path first

    def value(self, text: str, svc: dict) -> str:
        text = _interpolate(str(text), self.env)
        for dst, local in self.mapping(svc):
            text = re.sub(rf"(?<![\w/]){re.escape(dst)}(?=/|$|\s)", local, text)
        for container_port, local_port in self.ports.items():
            if text == container_port:
                return local_port
        return text


def _wait_healthy(check: list[str], env: dict, proc: subprocess.Popen, timeout: float = 30.0) -> None:
    deadline = time.monotonic() + timeout
    while subprocess.run(check, env=env, cwd=ROOT, capture_output=True).returncode != 0:
        assert proc.poll() is None, f"{check} never passed; the service exited {proc.returncode}"
        assert time.monotonic() < deadline, f"{check} never passed"
        time.sleep(0.2)


def test_the_compose_commands_fly_scenario1_signed_to_a_full_run_directory(tmp_path):
    services = _compose()["services"]
    zenoh = f"tcp/127.0.0.1:{udp.free_port(kind=1)}"
    run = f"compose-test-{os.getpid()}"
    drone_port, guidance_port = udp.free_port(), udp.free_port()
    local = {"ROOST_ZENOH": zenoh, "ROOST_GUIDANCE_UDP": f"127.0.0.1:{guidance_port}",
             "ROOST_DRONE_UDP": f"127.0.0.1:{drone_port}", "ROOST_GCS_UDP": f"127.0.0.1:{udp.free_port()}",
             "ROOST_RUN": run, "ROOST_SPEEDUP": "max", "ROOST_RUNS": str(tmp_path / "runs")}
    fs = _Local(tmp_path, local, {"14560": str(guidance_port), "14540": str(drone_port)})
    procs: dict[str, subprocess.Popen] = {}
    router = subprocess.Popen([_bin("roost-router"), "--zenoh", zenoh], stdout=subprocess.DEVNULL,
                              stderr=subprocess.DEVNULL, start_new_session=True)
    forging = True
    try:
        for name in START_ORDER:
            svc = services[name]
            env = {k: v for k, v in os.environ.items() if not k.startswith("ROOST_")}
            env.update({k: fs.value(v, svc) for k, v in svc["environment"].items()})
            env.update({k: v for k, v in local.items() if k != "ROOST_RUNS"})   # endpoints to 127.0.0.1, our run
            argv = [fs.value(a, svc) for a in svc["command"]]
            argv[0] = _bin(argv[0])
            procs[name] = p = subprocess.Popen(argv, env=env, cwd=ROOT, stdout=subprocess.PIPE,
                                               stderr=subprocess.STDOUT, start_new_session=True)
            if name == "init":   # one-shot: the others start after it succeeded
                assert p.wait(timeout=60) == 0, p.stdout.read().decode(errors="replace")
            elif "healthcheck" in svc:
                _wait_healthy([_bin("roost")] + [fs.value(a, svc) for a in svc["healthcheck"]["test"][2:]], env, p)
        # an attacker's unsigned setpoints at the drone, all run long
        forged = wire.setpoint(0.0, [5.0, 0.0, 0.0]).pack(wire.new_mav(wire.GUIDANCE_SYSID, wire.GUIDANCE_COMPID))
        sender = send_while(lambda: forging, local["ROOST_DRONE_UDP"], [forged], period=0.2)
        rc = procs["drone"].wait(timeout=120)
        forging = False
        sender.join()
        out = {name: "" for name in procs}
        for name in ("drone", "guidance", "aircraft", "recorder"):
            assert procs[name].wait(timeout=30) in (0,), (name, procs[name].stdout.read().decode(errors="replace"))
            out[name] = procs[name].stdout.read().decode(errors="replace")
        assert rc == 0, out["drone"][-2000:]
        if procs["gcs"].poll() not in (None, 0):
            pytest.fail(procs["gcs"].stdout.read().decode(errors="replace")[-2000:])
    finally:
        forging = False
        for p in [*procs.values(), router]:
            if p.poll() is None:
                p.kill()
            p.wait()
        kill_all(run)
    # signed: neither end of the link warns that it is unsigned, and the drone refused the forgeries
    assert "unsigned" not in out["drone"] and "unsigned" not in out["guidance"], (out["drone"], out["guidance"])
    run_dir = tmp_path / "runs" / run
    assert (tmp_path / "roost-keys" / "signing.key").stat().st_mode & 0o077 == 0
    summary = json.loads((run_dir / "summary.json").read_text())
    assert summary["outcome"] == "landed" and summary["run"] == run
    assert summary["broadcasts_signed"] is True   # the fleet key from the init service
    rejected = summary["links"]["drone"]["guidance"]["rejected"]
    # unsigned, or (roost.intake) refused from its bytes as the guidance service's ids from another address
    refused = rejected.get("unsigned", 0) + rejected.get("wrong_address", 0)
    print(f"compose run {summary['outcome']}: drone refused {refused} forged setpoints ({rejected}), flew "
          f"{summary['setpoints_accepted']} signed ones")
    assert refused > 0
    for name in ("scenario.yaml", "guidance.tlog", "aircraft.tlog", "drone.tlog", "guidance.journal.jsonl",
                 "telemetry.jsonl", "telemetry.mcap"):
        assert (run_dir / name).stat().st_size > 0, name


def test_the_compose_cluster_profile_runs_a_monte_carlo_as_local_processes(tmp_path):
    """The cluster profile's scheduler and worker commands, as local processes on loopback, take
    `roost montecarlo --scheduler` and give the in-process summary."""
    import json

    from harness import montecarlo
    from roost import scenario
    from tests.conftest import roost_cmd

    services = _compose()["services"]
    assert services["scheduler"]["profiles"] == services["worker"]["profiles"] == ["cluster"]
    assert services["scheduler"]["image"] == services["worker"]["image"] == "roost:latest"
    port = udp.free_port(kind=1)

    def local(argv: list[str]) -> list[str]:
        # The compose host names and ports → loopback and a free port; one worker process.
        out = [_interpolate(str(a), {"ROOST_WORKER_PROCS": "1"}) for a in argv]
        out = [a.replace("tcp://scheduler:8786", f"tcp://127.0.0.1:{port}").replace("0.0.0.0", "127.0.0.1")
               for a in out]
        out = [str(port) if a == "8786" else a for a in out]
        return [_bin(out[0]), *out[1:]]

    procs = []
    try:
        for name in ("scheduler", "worker"):
            procs.append(subprocess.Popen(local(services[name]["command"]) +
                                          (["--death-timeout", "20"] if name == "worker" else []),
                                          cwd=tmp_path, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL,
                                          start_new_session=True))
        mc = ROOT / "scenarios" / "short_arc.yaml"
        res = subprocess.run(roost_cmd() + ["montecarlo", str(mc), "--runs", "30", "--json",
                                            "--scheduler", f"tcp://127.0.0.1:{port}"],
                             capture_output=True, text=True, timeout=120, cwd=ROOT)
        assert res.returncode == 0, res.stderr
        got = json.loads(res.stdout)
        got.pop("time_per_fit_ms")
        assert got == montecarlo.run(scenario.load(mc), 30)[0].as_dict()
    finally:
        for p in procs:
            if p.poll() is None:
                os.killpg(p.pid, 9)
            p.wait()
