"""Helpers for the SITL integration tests: free endpoints, a `roost up` that always dies with the
test, a ground station listening on the GCS port, and a look into /proc for leftover processes."""

from __future__ import annotations

import json
import os
import secrets
import select
import signal
import socket
import subprocess
import threading
import time
import uuid
from pathlib import Path

from roost import udp, wire
from tests.support import roost_cmd

SITL_SCENARIOS = Path(__file__).resolve().parent / "scenarios"


def free_env(run: str | None = None) -> dict:
    """Environment for the processes with every endpoint on a free port, and a unique run name."""
    env = dict(os.environ)
    env.update(ROOST_ZENOH=f"tcp/127.0.0.1:{udp.free_port(kind=1)}",
               ROOST_GUIDANCE_UDP=f"127.0.0.1:{udp.free_port()}",
               ROOST_DRONE_UDP=f"127.0.0.1:{udp.free_port()}",
               ROOST_GCS_UDP=f"127.0.0.1:{udp.free_port()}",
               ROOST_RUN=run or f"test-{uuid.uuid4().hex[:10]}",
               ROOST_SIGNING_KEY=secrets.token_hex(32))   # the drone link is signed, as under roost up
    return env


def pids_with(marker: str) -> list[int]:
    """Processes whose command line mentions ``marker`` (the run name is on every child's)."""
    out = []
    for d in Path("/proc").iterdir():
        if not d.name.isdigit() or int(d.name) == os.getpid():
            continue
        try:
            cmd = (d / "cmdline").read_bytes()
        except OSError:
            continue
        if marker.encode() in cmd:
            out.append(int(d.name))
    return out


def kill_all(marker: str) -> None:
    for pid in pids_with(marker):
        try:
            os.kill(pid, signal.SIGKILL)
        except ProcessLookupError:
            pass


class RoostUp:
    """`roost up` as a subprocess in its own session; on exit, nothing of the run survives."""

    def __init__(self, tmp_path: Path, scenario: str | Path, *args: str, env: dict | None = None):
        self.env = env or free_env()
        self.run = self.env["ROOST_RUN"]
        self.summary_path = tmp_path / "summary.json"
        self.run_dir = tmp_path / "run"
        self.argv = roost_cmd() + ["up", str(scenario), "--summary", str(self.summary_path),
                                   "--run-dir", str(self.run_dir), *args]
        self.proc: subprocess.Popen | None = None

    def __enter__(self) -> "RoostUp":
        self.proc = subprocess.Popen(self.argv, env=self.env, stdout=subprocess.PIPE, stderr=subprocess.PIPE,
                                     start_new_session=True, text=True)
        return self

    def wait(self, timeout: float = 120.0) -> tuple[int, str, str]:
        out, err = self.proc.communicate(timeout=timeout)
        return self.proc.returncode, out, err

    @property
    def summary(self) -> dict:
        return json.loads(self.summary_path.read_text())

    def __exit__(self, *exc) -> None:
        if self.proc is not None and self.proc.poll() is None:
            try:
                os.killpg(self.proc.pid, signal.SIGKILL)
            except ProcessLookupError:
                pass
            self.proc.wait()
        kill_all(self.run)   # children live in their own process group


class GroundStation:
    """Listens where the vehicles send ground-station traffic and keeps every decoded message.

    The listening thread only copies datagrams out of the kernel; they are parsed when asked for.
    Parsing MAVLink in pure Python as the datagrams arrive could not keep up with a vehicle running
    at 40x real time on a loaded 2-core machine, and the kernel dropped what overflowed its buffer:
    that was this test helper losing messages, not the vehicles failing to send them.
    """

    RCVBUF = 8 << 20

    def __init__(self, endpoint: str):
        self.sock = udp.MavSocket(255, 190, peer="vehicles", bind=udp.parse_endpoint(endpoint))
        self.sock.sock.setsockopt(socket.SOL_SOCKET, socket.SO_RCVBUF, self.RCVBUF)
        self._datagrams: list[bytes] = []
        self._parsed: list = []
        self._stop = threading.Event()
        self._thread = threading.Thread(target=self._loop, daemon=True)

    def _loop(self) -> None:
        sock = self.sock.sock
        while not self._stop.is_set():
            ready, _, _ = select.select([sock], [], [], 0.1)
            while ready:
                try:
                    self._datagrams.append(sock.recv(udp.MAX_DATAGRAM, socket.MSG_DONTWAIT))
                except OSError:   # nothing more waiting (BlockingIOError) or a stray ICMP error
                    break

    @property
    def messages(self) -> list:
        while len(self._parsed) < len(self._datagrams):
            msgs, _ = wire.parse_datagram(self.sock.mav, self._datagrams[len(self._parsed)])
            self._parsed.append(msgs)
        return [m for msgs in self._parsed for m in msgs]

    def __enter__(self) -> "GroundStation":
        self._thread.start()
        return self

    def __exit__(self, *exc) -> None:
        self._stop.set()
        self._thread.join()
        self.sock.close()

    def of(self, kind: str, sysid: int | None = None, compid: int | None = None) -> list:
        return [m for m in self.messages if m.get_type() == kind
                and (sysid is None or m.get_srcSystem() == sysid)
                and (compid is None or m.get_srcComponent() == compid)]

    def texts(self) -> list[str]:
        return [m.text for m in self.of("STATUSTEXT")]


def hostile_datagrams() -> dict[str, list[bytes]]:
    """What an attacker or a broken peer throws at the drone's and the guidance service's ports,
    with the counter kind each must land in."""
    guidance = wire.new_mav(wire.GUIDANCE_SYSID, wire.GUIDANCE_COMPID)
    stranger = wire.new_mav(7, 1)
    aircraft_forger = wire.new_mav(5, 1)

    def sp(**kw):
        m = wire.setpoint(0.0, [0.0, 0.0, 0.0])
        for k, v in kw.items():
            setattr(m, k, v)
        return m

    good = wire.setpoint(0.0, [1.0, 0.0, 0.0]).pack(guidance)
    bad_crc = bytearray(good)
    bad_crc[-1] ^= 0x5A
    unknown = bytearray(wire.setpoint(0.0, [0.0, 0.0, 0.0]).pack(guidance))
    unknown[7:10] = (0xEE, 0xEE, 0x00)   # a msgid no dialect has (the CRC no longer matters)
    return {
        "drone": [
            (b"\x00hello, autopilot", "unparsable"),
            (bytes(bad_crc), "bad_crc"),
            (bytes(unknown), "unknown_id"),
            (good[:20], "truncated"),
            (wire.setpoint(0.0, [1.0, 0.0, 0.0]).pack(stranger), "wrong_sender"),
            (sp(target_system=9).pack(guidance), "wrong_target"),
            (sp(coordinate_frame=wire.mavlink.MAV_FRAME_BODY_NED).pack(guidance), "wrong_frame"),
            (sp(type_mask=0).pack(guidance), "wrong_type_mask"),
            (sp(afx=float("nan")).pack(guidance), "non_finite"),
            (sp(afy=float("inf")).pack(guidance), "non_finite"),
            (sp(afz=1e6).pack(guidance), "out_of_range"),
        ],
        "aircraft": [
            (b"\xfd\x01garbage", "truncated"),
            (bytes([0x42] * 40), "unparsable"),
            (wire.heartbeat(wire.mavlink.MAV_TYPE_FIXED_WING, 0).pack(aircraft_forger), "wrong_sender"),
            (wire.mavlink.MAVLink_global_position_int_message(0, 2_000_000_000, 0, 0, 0, 0, 0, 0, 0)
             .pack(wire.new_mav(wire.AIRCRAFT_SYSID, wire.AIRCRAFT_COMPID)), "out_of_range"),
        ],
    }


def send_while(running, endpoint: str, datagrams: list[bytes], period: float = 0.05) -> threading.Thread:
    """Keep sending ``datagrams`` to ``endpoint`` every ``period`` s while ``running()``."""
    addr = udp.parse_endpoint(endpoint)

    def loop() -> None:
        import socket
        with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as s:
            while running():
                for d in datagrams:
                    s.sendto(d, addr)
                time.sleep(period)

    th = threading.Thread(target=loop, daemon=True)
    th.start()
    return th


def script(name: str) -> str:
    import sys
    exe = Path(sys.executable).with_name(name)
    return str(exe) if exe.exists() else name


class Processes:
    """Router and SITL processes started by hand (as docker-compose would), killed on exit."""

    def __init__(self, env: dict):
        self.env = env
        self.procs: dict[str, subprocess.Popen] = {}

    def start(self, name: str, *args: str) -> subprocess.Popen:
        p = subprocess.Popen([script(name), *args], env=self.env, stdout=subprocess.PIPE, stderr=subprocess.STDOUT,
                             start_new_session=True)
        self.procs[name] = p
        return p

    def output(self, name: str) -> str:
        p = self.procs[name]
        if p.poll() is None:
            p.kill()
        return p.communicate()[0].decode(errors="replace")[-3000:]

    def __enter__(self) -> "Processes":
        return self

    def __exit__(self, *exc) -> None:
        for p in self.procs.values():
            if p.poll() is None:
                p.kill()
            p.wait()
        kill_all(self.env["ROOST_RUN"])


def zenoh_watch(endpoint: str, run: str, names: tuple[str, ...], credentials=None):
    """A client session recording the payloads of ``names`` (a dict name → list), retrying until the
    router is up; ``credentials``: the run's bus credentials directory (a `roost up` run's
    RUN_DIR/bus), logged in as its observer."""
    from roost import bus
    deadline = time.monotonic() + 30
    while True:
        try:
            session = bus.open_client(endpoint, credentials=credentials)
            break
        except Exception:
            if time.monotonic() > deadline:
                raise
            time.sleep(0.2)
    b = bus.Bus(session, run)
    seen: dict[str, list] = {n: [] for n in names}
    for n in names:   # "events": the drone's and every process's events/<process>
        b.subscribe("events/**" if n == "events" else n, lambda _k, p, n=n: seen[n].append(p))
    return b, seen
