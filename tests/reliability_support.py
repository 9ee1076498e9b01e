"""Helpers for the reliability tests and benches: find a run's processes and ports, kill the guidance
service at a chosen sim time, read its journal."""

from __future__ import annotations

import json
import os
import signal
import time
from pathlib import Path

from guidance_service.journal import JOURNAL_NAME
from tests.sitl_support import pids_with


def pid_of(run: str, script: str, module: str) -> int | None:
    for pid in pids_with(run):
        try:
            cmd = Path(f"/proc/{pid}/cmdline").read_bytes()
        except OSError:
            continue
        if script.encode() in cmd or module.encode() in cmd:
            return pid
    return None


def udp_ports(pid: int) -> list[int]:
    """The UDP ports the sockets of process ``pid`` are bound to (Linux /proc)."""
    inodes = set()
    try:
        for fd in os.listdir(f"/proc/{pid}/fd"):
            try:
                target = os.readlink(f"/proc/{pid}/fd/{fd}")
            except OSError:
                continue
            if target.startswith("socket:["):
                inodes.add(target[8:-1])
        lines = Path(f"/proc/{pid}/net/udp").read_text().splitlines()[1:]
    except OSError:
        return []
    ports = []
    for line in lines:
        f = line.split()
        if f[9] in inodes:
            ports.append(int(f[1].split(":")[1], 16))
    return sorted(set(ports))   # a port may have several sockets (roost.intake: listen + peer)


PROCESSES = (("guidance", "roost-guidance", "guidance_service.service"),
             ("aircraft", "roost-aircraft", "sitl.aircraft"),
             ("drone", "roost-drone", "sitl.drone"))


def process_ports(run: str, alive, timeout: float, ready=lambda: True, poll: float = 0.02) -> dict[str, list[int]]:
    """The UDP ports of each process of ``run`` (name → ports), once every process has its sockets
    (the guidance service two: the aircraft's and the drone link's) and ``ready()`` holds, or what was
    found when ``timeout`` s pass or ``alive()`` turns false."""
    ports: dict[str, list[int]] = {}
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline and alive():
        for name, script, module in PROCESSES:
            pid = pid_of(run, script, module)
            ports[name] = udp_ports(pid) if pid else []
        if len(ports["guidance"]) >= 2 and ports["aircraft"] and ports["drone"] and ready():
            break
        time.sleep(poll)
    return ports


def last_state(run_dir: Path) -> dict | None:
    try:
        lines = (run_dir / JOURNAL_NAME).read_text().splitlines()
    except OSError:
        return None
    for line in reversed(lines):
        if '"k":"state"' in line:
            try:
                return json.loads(line)
            except ValueError:
                continue
    return None


def journal_samples(run_dir: Path) -> list[int]:
    out = []
    for line in (run_dir / JOURNAL_NAME).read_text().splitlines():
        if '"k":"sample"' in line:
            out.append(json.loads(line)["ms"])
    return out


def kill_guidance_at(run: str, run_dir: Path, t_kill: float, running, timeout: float = 120.0) -> float | None:
    """SIGKILL the guidance service once its journal shows comms loss and sim time ≥ t_kill; the sim
    time of its last journaled state then, or None if the run ended first."""
    deadline = time.monotonic() + timeout
    while running() and time.monotonic() < deadline:
        s = last_state(run_dir)
        if s is not None and s.get("t_comms_lost") is not None and s["t"] >= t_kill:
            pid = pid_of(run, "roost-guidance", "guidance_service.service")
            if pid is not None:
                os.kill(pid, signal.SIGKILL)
                return float(s["t"])
        time.sleep(0.003)
    return None
