"""docker-compose.yml cannot rot, and is as safe as `roost up`: it validates, it declares the signing
key volume, the run directory, the guidance restart and the healthchecks, and its services' own
commands fly scenario 1 signed, leaving a full run directory.

tests/system/test_compose_real.py runs the file in Docker where an engine can start. Here the file is
checked through `docker-compose config` (skipped when docker-compose is not installed; .ci/run
installs Debian's), and each of our services' `command` is started as a local process, in compose's
order, with the compose environment, every volume mapped to a local directory, its endpoints pointed
at 127.0.0.1 free ports and the router of docker/compose.local-router.yml (`roost-router --config`
on the configuration the recorder writes for zenohd, with the run's logins and access control)
standing in for the zenoh image, while two strangers (no credentials, a wrong password) knock; as
`up --exit-code-from recorder` does, the others are stopped once the recorder exits."""

from __future__ import annotations

import json
import multiprocessing as mp
import os
import re
import shutil
import subprocess
import sys
from pathlib import Path

import pytest
import yaml

from roost import udp, wire
from tests.attacks import CONNECT_REFUSED, CONNECTED, forge_bus
from tests.support import ROOT
from tests.sitl_support import kill_all, send_while

COMPOSE = ROOT / "docker-compose.yml"
LOCAL_ROUTER = ROOT / "docker" / "compose.local-router.yml"
OURS = ("recorder", "guidance", "aircraft", "drone", "gcs")
START_ORDER = ("recorder", "guidance", "aircraft", "drone", "gcs")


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


def test_docker_compose_config_shows_the_key_volume_the_run_volume_restart_and_healthchecks(tmp_path):
    cfg = _docker_compose_config()
    services = cfg["services"]
    # the keys live in a tmpfs volume: never on disk, empty at each run
    assert cfg["volumes"]["run-keys"]["driver_opts"]["type"] == "tmpfs"

    def mounts(name):
        return {v.split(":")[1]: v.split(":")[0] for v in services[name]["volumes"]}

    # the recorder writes this run's keys into the volume, then the file the others start after
    rec = services["recorder"]["command"]
    assert rec[:2] == ["roost", "record"]
    key_dir, ready = rec[rec.index("--key-dir") + 1], rec[rec.index("--ready") + 1]
    assert mounts("recorder")[key_dir] == "run-keys" and not services["recorder"]["volumes"][1].endswith(":ro")
    assert services["recorder"]["healthcheck"]["test"] == ["CMD", "roost", "health", "--file", ready]
    key = services["drone"]["environment"]["ROOST_SIGNING_KEY_FILE"]
    assert key == f"{key_dir}/signing.key"
    run_dir = "/roost/runs/compose"
    for name in ("guidance", "aircraft", "drone"):
        env = services[name]["environment"]
        assert env["ROOST_SIGNING_KEY_FILE"] == key and env["ROOST_FLEET_KEY_FILE"] == f"{key_dir}/fleet.key"
        assert mounts(name)[key_dir] == "run-keys"
        # ordered through the recorder's files, not compose's conditions (bad input must exit 2)
        assert env["ROOST_START_AFTER"] == ready and env["ROOST_HOLD_UNTIL"] == f"{run_dir}/summary.json"
    # (config spells a plain depends_on list as service_started: only the order of the start)
    assert {dep["condition"] for svc in services.values()
            for dep in (svc.get("depends_on") or {}).values()} == {"service_started"}
    # one run directory, on the host, holding every process's flight log, the journal and the summary
    for name in ("recorder", "guidance", "aircraft", "drone"):
        assert mounts(name)["/roost/runs"].endswith("/runs")
        argv = services[name]["command"]
        assert run_dir in " ".join(argv), name
        if name != "recorder":
            assert argv[argv.index("--tlog") + 1] == f"{run_dir}/{name}.tlog"
    assert "--journal" in services["guidance"]["command"]
    # supervised as under `roost up`, and checked
    assert services["guidance"]["restart"].startswith("on-failure")
    for name in ("recorder", "guidance", "drone"):
        assert services[name]["healthcheck"]["test"][:3] == ["CMD", "roost", "health"]
    # the bus closed as under `roost up`: every service logs in with its own credentials from the
    # key volume, and the router runs the configuration the recorder writes there (usrpwd + access
    # control of this run), starting once that file exists (written whole, last of the bus's files)
    creds = f"{key_dir}/bus"
    for name in OURS:
        assert services[name]["environment"]["ROOST_BUS_CREDENTIALS"] == creds, name
        assert mounts(name)[key_dir] == "run-keys"
    zenoh = services["zenoh"]
    config = f"{creds}/zenohd.json5"
    assert mounts("zenoh")[key_dir] == "run-keys" and zenoh["volumes"][0].endswith(":ro")
    assert zenoh["environment"]["ROOST_START_AFTER"] == config
    assert zenoh["entrypoint"][:2] == ["/bin/sh", "-c"]
    # the script as the container's shell gets it (config prints compose's $$ escape), its zenohd an echo
    script = zenoh["entrypoint"][2].replace("$$", "$").replace("exec /entrypoint.sh", "exec echo zenohd")
    flag = tmp_path / "zenohd.json5"
    waiting = subprocess.Popen(["/bin/sh", "-c", script], stdout=subprocess.PIPE, text=True,
                               env={"ROOST_START_AFTER": str(flag), "ROOST_ZENOH": zenoh["environment"]["ROOST_ZENOH"]})
    with pytest.raises(subprocess.TimeoutExpired):
        waiting.wait(timeout=1.0)   # no configuration yet: zenohd does not start
    flag.write_text("{}")
    assert waiting.communicate(timeout=10)[0].split() == ["zenohd", "-c", config, "-l", "tcp/0.0.0.0:7447"]
    assert list(zenoh["depends_on"]) == ["recorder"] and "zenoh" not in services["recorder"].get("depends_on", {})
    # docker/compose.local-router.yml: our router on the same file, waiting for it the same way
    local = yaml.safe_load(LOCAL_ROUTER.read_text())["services"]["zenoh"]
    assert local["entrypoint"] + local["command"][:2] == ["roost-router", "--config", config]
    assert [_interpolate(a, {}) for a in local["command"][2:]] == ["--refusals", f"{run_dir}/bus_refusals.json"]
    assert local["volumes"] == ["${ROOST_RUNS:-./runs}:/roost/runs"]
    assert "environment" not in local   # ROOST_START_AFTER and ROOST_ZENOH (where it listens) as above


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
            if not local.exists():   # a named volume, or a directory the run makes
                local.mkdir(parents=True)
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
    # the router as docker/compose.local-router.yml runs it, on the configuration file the recorder
    # writes into the key volume (and zenohd gets), started first: it waits for that file itself
    local_router = yaml.safe_load(LOCAL_ROUTER.read_text())["services"]["zenoh"]
    zenoh_svc = {**services["zenoh"], **local_router,   # compose merges the volumes by their mount point
                 "volumes": services["zenoh"]["volumes"] + local_router["volumes"]}
    argv = [fs.value(a, zenoh_svc) for a in zenoh_svc["entrypoint"] + zenoh_svc["command"]]
    assert argv[argv.index("--config") + 1] == str(tmp_path / "run-keys" / "bus" / "zenohd.json5")
    router_env = {k: v for k, v in os.environ.items() if not k.startswith("ROOST_")}
    router_env.update({k: fs.value(v, zenoh_svc) for k, v in zenoh_svc["environment"].items()}, ROOST_ZENOH=zenoh)
    router = subprocess.Popen([_bin(argv[0]), *argv[1:]], env=router_env, stdout=subprocess.DEVNULL,
                              stderr=subprocess.DEVNULL, start_new_session=True)
    forging = True
    ctx = mp.get_context("spawn")   # the bus's attackers: fresh interpreters, no Zenoh runtime shared
    stop = ctx.Event()
    strangers = {name: ctx.Array("l", 3, lock=False) for name in ("none", "wrong")}
    attackers = [ctx.Process(target=forge_bus, args=(zenoh, run, login, 170.0, strangers[name], stop), daemon=True)
                 for name, login in (("none", None), ("wrong", ("drone", "0" * 32)))]
    for p in attackers:
        p.start()
    try:
        for name in START_ORDER:   # each starts at once; ours wait for the recorder's file themselves
            svc = services[name]
            env = {k: v for k, v in os.environ.items() if not k.startswith("ROOST_")}
            env.update({k: fs.value(v, svc) for k, v in svc["environment"].items()})
            env.update({k: v for k, v in local.items() if k != "ROOST_RUNS"})   # endpoints to 127.0.0.1, our run
            argv = [fs.value(a, svc) for a in svc["command"]]
            argv[0] = _bin(argv[0])
            procs[name] = subprocess.Popen(argv, env=env, cwd=ROOT, stdout=subprocess.PIPE,
                                           stderr=subprocess.STDOUT, start_new_session=True)
        # an attacker's unsigned setpoints at the drone, all run long
        forged = wire.setpoint(0.0, [5.0, 0.0, 0.0]).pack(wire.new_mav(wire.GUIDANCE_SYSID, wire.GUIDANCE_COMPID))
        sender = send_while(lambda: forging, local["ROOST_DRONE_UDP"], [forged], period=0.2)
        rc = procs["recorder"].wait(timeout=180)
        forging = False
        stop.set()
        sender.join()
        # the others stay after their run until the recorder has exited: compose then stops them
        alive = [name for name in ("guidance", "aircraft", "drone", "gcs") if procs[name].poll() is None]
        for name in alive:
            procs[name].terminate()
        out = {}
        for name in ("recorder", "drone", "guidance", "aircraft"):
            procs[name].wait(timeout=30)
            out[name] = procs[name].stdout.read().decode(errors="replace")
        assert rc == 0, out
        assert set(alive) == {"guidance", "aircraft", "drone", "gcs"}, out
    finally:
        forging = False
        stop.set()
        for p in attackers:
            p.join(10)
        for p in [*procs.values(), router]:
            if p.poll() is None:
                p.kill()
            p.wait()
        kill_all(run)
    # signed: neither end of the link warns that it is unsigned, and the drone refused the forgeries
    assert "unsigned" not in out["drone"] and "unsigned" not in out["guidance"], (out["drone"], out["guidance"])
    run_dir = tmp_path / "runs" / run
    assert (tmp_path / "run-keys" / "signing.key").stat().st_mode & 0o077 == 0
    summary = json.loads((run_dir / "summary.json").read_text())
    assert summary["outcome"] == "landed" and summary["run"] == run
    assert summary["broadcasts_signed"] is True   # the fleet key the recorder wrote
    rejected = summary["links"]["drone"]["guidance"]["rejected"]
    # unsigned, or (roost.intake) refused from its bytes as the guidance service's ids from another address
    refused = rejected.get("unsigned", 0) + rejected.get("wrong_address", 0)
    print(f"compose run {summary['outcome']}: drone refused {refused} forged setpoints ({rejected}), flew "
          f"{summary['setpoints_accepted']} signed ones")
    assert refused > 0
    # the router took only the run's logins: a client without credentials, or with a wrong password,
    # was refused at every attempt of the run, and every service logged in with its own; the router
    # counted the refused logins, and the recorder put its counts into summary.json
    counts = {name: list(c) for name, c in strangers.items()}
    refused = summary["bus"]["refused"]
    print(f"compose router: strangers (refused, connected, puts) {counts}; summary.json's bus.refused {refused}")
    assert all(c[CONNECTED] == 0 and c[CONNECT_REFUSED] > 0 for c in counts.values()), counts
    assert 0 < refused["logins"]["no_credentials"] <= counts["none"][CONNECT_REFUSED]
    assert 0 < refused["logins"]["wrong_password"] <= counts["wrong"][CONNECT_REFUSED]
    assert refused["puts_total"] == 0   # none of them got in to put anything
    assert (tmp_path / "run-keys" / "bus" / "bus.dict").stat().st_mode & 0o077 == 0
    for name in ("scenario.yaml", "guidance.tlog", "aircraft.tlog", "drone.tlog", "guidance.journal.jsonl",
                 "telemetry.jsonl", "telemetry.mcap"):
        assert (run_dir / name).stat().st_size > 0, name


def test_the_compose_cluster_profile_runs_a_monte_carlo_as_local_processes(tmp_path):
    """The cluster profile's scheduler and worker commands, as local processes on loopback, take
    `roost montecarlo --scheduler` and give the in-process summary."""
    import json

    from harness import montecarlo
    from roost import scenario
    from tests.support import roost_cmd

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
