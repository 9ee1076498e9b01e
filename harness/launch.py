"""`roost up SCENARIO`: start the router and the three processes, wait for the verdict, stop, summarise.

The Zenoh router is `roost-router`, a process of its own that counts what it refuses
(harness.bus_refusals); this one logs in to it as an observer. Aircraft, guidance service and drone
SITL are separate OS processes (their console scripts) in one new process group of their own. They
are stopped by signalling that group; if this process dies without cleaning up (even SIGKILL),
each child sees the write end of a "lifeline" pipe close and exits by itself, so no orphan survives.

The run directory (default runs/<scenario>-<UTC timestamp>/) gets scenario.yaml (a copy of the file),
summary.json, one log per process, one .tlog per process (its MAVLink traffic, see roost.tlog) and
telemetry.jsonl (every Zenoh sample of the run, recorded here by gcs.recorder). ``--free-ports`` gives every link a port the OS says is free,
so that runs (and tests) can coexist; otherwise the endpoints are ROOST_* or the defaults of docs/protocol.md.
"""

from __future__ import annotations

import atexit
import functools
import json
import os
import re
import shutil
import signal
import socket
import subprocess
import sys
import threading
import time
from dataclasses import asdict, dataclass
from datetime import datetime, timezone
from pathlib import Path

from gcs import foxglove_msgs
from gcs.mcaplog import MCAP
from gcs.recorder import TELEMETRY, Recorder
from gcs.web import check_rate
from guidance_service.journal import JOURNAL_NAME
from harness import scenarios
from roost import proc, scenario, signing
from roost import bus as zbus
from roost.bus import Bus, key, open_client
from roost.errors import InputError
from roost.frames import local_frame
from harness.relay import FaultSpec, UdpRelay
from roost.udp import free_port, parse_endpoint

# name -> (console script, module), in start order: the drone last, it waits for the others.
PROCESSES = {"guidance": ("roost-guidance", "guidance_service.service"),
             "aircraft": ("roost-aircraft", "sitl.aircraft"),
             "drone": ("roost-drone", "sitl.drone")}
VIEWERS = ("monitor", "web", "foxglove")   # children that watch the run: their exit does not end it
STATS_WAIT = 5.0     # wall s to wait for every process's stats after the verdict
VIEWER_WAIT = 30.0   # wall s for a viewer's server (--web, --foxglove) to listen before the run starts
STOP_WAIT = 3.0      # wall s between SIGTERM and SIGKILL
BUS_DIR = "bus"      # RUN_DIR/bus/: the run's bus credentials (roost.bus.write_credentials), mode 0600
REFUSALS = "bus_refusals.json"   # RUN_DIR/...: what the router refused (roost-router --refusals)
ROUTER_WAIT = 60.0   # wall s for the router to take our login
MAX_RESTARTS = 5     # times the guidance service is restarted (from its journal) if it dies mid-run


@dataclass(frozen=True)
class Endpoints:
    zenoh: str
    guidance_udp: str
    drone_udp: str
    gcs_udp: str

    @classmethod
    def choose(cls, zenoh: str | None, free: bool, **given: str | None) -> "Endpoints":
        """Each link's endpoint: the command line's (``given``: guidance_udp, drone_udp, gcs_udp), else a
        free port with ``free``, else ROOST_*, else the default. Checked here, so a bad one fails before
        any child starts."""
        if zenoh is None:
            zenoh = f"tcp/127.0.0.1:{free_port(kind=1)}" if free else proc.env_or("zenoh", proc.DEFAULTS["zenoh"])
        udp = []
        for name in ("guidance_udp", "drone_udp", "gcs_udp"):
            flag = f"--{name.replace('_', '-')}"
            value, where = given.get(name), flag
            if value is None and free:
                value = f"127.0.0.1:{free_port()}"
            elif value is None:
                value, where = proc.env_or(name, proc.DEFAULTS[name]), f"{flag} (env {proc.ENV[name]})"
            parse_endpoint(value, where)
            udp.append(value)
        return cls(zenoh, *udp)

    def argv(self) -> list[str]:
        return ["--zenoh", self.zenoh, "--guidance-udp", self.guidance_udp, "--drone-udp", self.drone_udp,
                "--gcs-udp", self.gcs_udp]


def script(name: str, module: str) -> list[str]:
    """The console script of this environment, or ``python -m module`` when it is not installed."""
    exe = Path(sys.executable).with_name(name)
    return [str(exe)] if exe.exists() else [sys.executable, "-m", module]


def start_router(run_dir: Path, endpoint: str, env: dict) -> subprocess.Popen:
    """The run's Zenoh router, `roost-router` apart from the Group (it outlives the others' stop, for
    their last samples), counting what it refuses into RUN_DIR/bus_refusals.json; on a lifeline of
    its own, so it ends with us whatever happens (stop_router ends it first)."""
    read, write = os.pipe()
    try:
        with open(run_dir / "router.log", "ab") as log:
            p = subprocess.Popen(script("roost-router", "harness.router") + [
                "--zenoh", endpoint, "--refusals", str(run_dir / REFUSALS), "--lifeline", str(read)],
                stdin=subprocess.DEVNULL, stdout=log, stderr=subprocess.STDOUT, pass_fds=(read,), env=env,
                start_new_session=True)
    finally:
        os.close(read)
    p.lifeline = write
    return p


def connect_router(router: subprocess.Popen, endpoint: str, credentials: Path, run_dir: Path):
    """Our observer session at the router, once it listens; InputError if it exits first (its error)."""
    deadline = time.monotonic() + ROUTER_WAIT
    while True:
        if router.poll() is not None:
            tail = (run_dir / "router.log").read_text(errors="replace").strip().splitlines()[-1:]
            raise InputError(f"--zenoh {endpoint}: the router did not start: {' '.join(tail) or router.returncode}")
        try:
            return open_client(endpoint, "observer", credentials)
        except Exception as exc:   # zenoh's own error type: not listening yet
            if time.monotonic() > deadline:
                raise InputError(f"--zenoh {endpoint}: no router within {ROUTER_WAIT:.0f} s: {exc}") from None
            time.sleep(0.1)


def stop_router(router: subprocess.Popen) -> None:
    try:
        os.close(router.lifeline)
    except OSError:
        pass
    if router.poll() is None:
        router.terminate()
        try:
            router.wait(STOP_WAIT)
        except subprocess.TimeoutExpired:
            router.kill()
            router.wait()


def read_refusals(path: Path) -> dict | None:
    """What the router refused (harness.bus_refusals), or None if it wrote nothing."""
    try:
        return json.loads(path.read_text())
    except (OSError, ValueError):
        return None


class Group:
    """The child processes: one process group, one lifeline, stopped together."""

    def __init__(self, log_dir: Path):
        self.log_dir = log_dir
        self.procs: dict[str, subprocess.Popen] = {}
        self.pgid: int | None = None
        self._read, self._write = os.pipe()

    def start(self, name: str, argv: list[str], env: dict | None = None, console: bool = False) -> subprocess.Popen:
        """``console``: the child writes to our terminal (the monitor) instead of RUN_DIR/<name>.log
        (appended to: a restarted process keeps its predecessor's log)."""
        log = None if console else open(self.log_dir / f"{name}.log", "ab")
        p = subprocess.Popen(argv + ["--lifeline", str(self._read)], stdin=subprocess.DEVNULL, stdout=log,
                             stderr=None if console else subprocess.STDOUT, pass_fds=(self._read,), env=env,
                             process_group=0 if self.pgid is None else self.pgid)
        if log is not None:
            log.close()
        if self.pgid is None:
            self.pgid = p.pid
        self.procs[name] = p
        return p

    def wait(self, timeout: float) -> bool:
        deadline = time.monotonic() + timeout
        for p in self.procs.values():
            try:
                p.wait(max(0.0, deadline - time.monotonic()))
            except subprocess.TimeoutExpired:
                return False
        return True

    def stop(self) -> None:
        if self.pgid is not None:
            for sig in (signal.SIGTERM, signal.SIGKILL):
                try:
                    os.killpg(self.pgid, sig)
                except ProcessLookupError:
                    break
                if self.wait(STOP_WAIT):
                    break
            for p in self.procs.values():
                if p.poll() is None:
                    p.kill()
                    p.wait()
        for fd in (self._read, self._write):
            try:
                os.close(fd)
            except OSError:
                pass
        self._read = self._write = -1
        self.pgid = None

    def log_tail(self, name: str, lines: int = 5) -> str:
        try:
            text = (self.log_dir / f"{name}.log").read_text(errors="replace").strip().splitlines()
        except OSError:
            return ""
        return " | ".join(text[-lines:])


class Collector:
    """What the launcher hears on Zenoh: the verdict, the events, each process's final stats."""

    def __init__(self, bus: Bus):
        self.verdict: dict | None = None
        self.events: list[dict] = []
        self.stats: dict[str, dict] = {}
        self.done = threading.Event()
        self._lock = threading.Lock()
        self._verdict_key = key(bus.run, "events")   # the drone's: only its user may put it (roost.bus)
        bus.subscribe("events/**", self._on_event)   # the drone's events and events/<process>
        bus.subscribe("stats/*", self._on_stats)

    def _on_event(self, key_expr: str, payload: dict) -> None:
        with self._lock:
            self.events.append(payload)
            if payload.get("name") == "verdict" and key_expr == self._verdict_key:
                self.verdict = payload
                self.done.set()

    def _on_stats(self, key: str, payload: dict) -> None:
        with self._lock:
            self.stats[key.rsplit("/", 1)[-1]] = payload

    def first_event(self, name: str) -> dict | None:
        with self._lock:
            return next((e for e in self.events if e.get("name") == name), None)


def summary(scn, seed: int, run: str, verdict: dict | None, stats: dict, total_wall: float, speedup: float) -> dict:
    """The run summary (docs/protocol.md) from the verdict and the processes' final stats."""
    drone, guidance = stats.get("drone", {}), stats.get("guidance", {})
    v = verdict or {}
    contact = v.get("miss_distance") is not None
    sim_time, wall = drone.get("sim_time"), drone.get("run_wall_time")
    return {
        "scenario": scn.name,
        "seed": seed,
        "run": run,
        "outcome": v.get("outcome"),
        "reason": v.get("reason", "no verdict" if verdict is None else ""),
        "t_comms_loss_detected": guidance.get("t_comms_loss_detected"),
        "t_battery_low": drone.get("t_battery_low"),
        "touchdown_time": v.get("t") if contact else None,
        "miss_distance": v.get("miss_distance"),
        "touchdown_relative_speed": v.get("relative_speed"),
        "predicted_miss_sigma": guidance.get("predicted_miss_sigma"),
        "estimate": guidance.get("estimate"),
        "history_check": guidance.get("history_check"),   # is the history one loiter (a forged one is not)
        "sim_time": sim_time,
        "wall_time": wall,                       # the lockstep, tick 0 to the verdict
        "realtime_factor": sim_time / wall if sim_time and wall else None,
        "total_wall_time": total_wall,           # including start-up and shut-down
        "speedup": "max" if speedup == float("inf") else speedup,
        "links": {name: s.get("links", {}) for name, s in stats.items()},
        "setpoints_accepted": drone.get("setpoints_accepted"),
        "broadcasts_signed": guidance.get("fleet_signed"),   # the guidance service took signed history only
        "round_trips": drone.get("setpoint_requests"),   # batched lockstep requests (roost.lockstep)
        "aircraft_waits": drone.get("aircraft_waits"),     # ticks at which the drone waited for the aircraft's ack
        "aircraft_waited": drone.get("aircraft_waited"),   # and the wall s it waited in all
        "realtime": drone.get("realtime"),                 # free-running (no lockstep)
        "clock_slipped": drone.get("clock_slipped"),       # free-running: wall s the drone fell behind and slipped
        "denied_unsigned": drone.get("denied_unsigned"),   # unsigned flight-affecting input refused, by kind
        "processes": {name: {k: s.get(k) for k in ("ticks", "busy_us_per_tick", "cpu_us_per_tick")}
                      for name, s in stats.items()},
        # With a relative sensor: its slots, detections and outliers (the drone's truth) and what the
        # guidance took and refused (its refusals are also in links, by kind).
        **({"target_sensor": {**drone["target_sensor"], **guidance.get("relative_fixes", {})}}
           if "target_sensor" in drone else {}),
    }


def _fmt(x, spec: str = ".2f", unit: str = "") -> str:
    return "—" if x is None else f"{x:{spec}}{unit}"


def render(s: dict, run_dir: Path) -> str:
    est = (s.get("estimate") or {}).get("q") or {}
    lines = [
        f"roost up {s['scenario']} (seed {s['seed']}, speedup {s['speedup']}): {str(s['outcome']).upper()}"
        + (f" ({s['reason']})" if s.get("reason") else ""),
        f"  comms loss detected  {_fmt(s['t_comms_loss_detected'], '.2f', ' s')}",
        f"  battery low          {_fmt(s['t_battery_low'], '.2f', ' s')}",
        f"  touchdown            {_fmt(s['touchdown_time'], '.2f', ' s')}",
        f"  miss distance        {_fmt(s['miss_distance'], '.3f', ' m')}   "
        f"(predicted sigma {_fmt(s['predicted_miss_sigma'], '.3f', ' m')})",
        f"  relative speed       {_fmt(s['touchdown_relative_speed'], '.3f', ' m/s')}",
        "  estimate             " + (", ".join(f"{k}={v:.3f}" for k, v in est.items()) if est else "—"),
        f"  sim {_fmt(s['sim_time'], '.1f', ' s')} in {_fmt(s['wall_time'], '.2f', ' s')} wall: "
        f"real-time factor {_fmt(s['realtime_factor'], '.1f')}",
    ]
    for name, links in sorted(s["links"].items()):
        parts = []
        for peer, c in sorted(links.items()):
            rej = sum(c.get("rejected", {}).values())
            parts.append(f"{peer}: {c.get('sent', 0)} sent, {c.get('received', 0)} received, {rej} rejected")
        lines.append(f"  {name:<9} " + "; ".join(parts))
    lines.append(f"  run directory        {run_dir}")
    return "\n".join(lines)


def _exit_on_signal(signum, frame):
    raise SystemExit(128 + signum)   # unwinds through cmd_up's finally, which stops the children


def _run_name(text: str) -> str:
    return re.sub(r"[^A-Za-z0-9_.-]", "_", text)


def prepare_run_dir(run_dir: Path, scenario_path: str) -> None:
    """The run directory made ready for a fresh run (also docker-compose's, by `roost init-run`)."""
    try:
        run_dir.mkdir(parents=True, exist_ok=True)
    except OSError as exc:
        raise InputError(f"--run-dir {run_dir}: cannot create: {exc.strerror or exc}") from None
    shutil.copyfile(scenario.resolve(scenario_path), run_dir / "scenario.yaml")
    (run_dir / JOURNAL_NAME).unlink(missing_ok=True)   # a reused run directory must not resume an old run
    for name in PROCESSES:   # nor append to an old run's flight logs (a restarted process appends to its own)
        (run_dir / f"{name}.tlog").unlink(missing_ok=True)
    for name in ("summary.json", TELEMETRY, MCAP):     # nor show an old run's outcome while this one flies
        (run_dir / name).unlink(missing_ok=True)


def cmd_up(args) -> int:
    realtime = getattr(args, "realtime", False)
    without = set(getattr(args, "without", None) or ())
    if getattr(args, "speedup", None) is None:
        args.speedup = 1.0 if realtime else float("inf")
    if realtime and args.speedup == float("inf"):
        raise InputError("--realtime: --speedup must be a number (the wall clock paces the world), got max")
    if without and not realtime:
        raise InputError("--without guidance: needs --realtime (the lockstep needs its guidance service)")
    scn = scenarios.load(args.scenario)
    faults = FaultSpec.parse(args.link_faults) if getattr(args, "link_faults", None) else None
    seed = scn.seed if args.seed is None else int(args.seed)
    stamp = datetime.now(timezone.utc).strftime("%Y%m%dT%H%M%SZ")
    run = _run_name(os.environ.get("ROOST_RUN") or f"{scn.name}-{stamp}-{os.getpid()}")
    run_dir = Path(args.run_dir) if args.run_dir else Path("runs") / f"{scn.name}-{stamp}"
    ep = Endpoints.choose(args.zenoh, getattr(args, "free_ports", False),
                          **{name: getattr(args, name, None) for name in ("guidance_udp", "drone_udp", "gcs_udp")})
    web_port = getattr(args, "web", None)
    if web_port is not None and not 0 <= web_port <= 65535:
        raise InputError(f"--web: a TCP port 0..65535, got {web_port}")
    if web_port == 0:
        web_port = free_port(kind=socket.SOCK_STREAM)
    fox_port = getattr(args, "foxglove", None)
    if fox_port is not None and not 0 <= fox_port <= 65535:
        raise InputError(f"--foxglove: a TCP port 0..65535, got {fox_port}")
    if fox_port == 0:
        fox_port = free_port(kind=socket.SOCK_STREAM)
    viewer_rate = getattr(args, "viewer_rate", None)
    if viewer_rate is not None:
        check_rate(viewer_rate, "--viewer-rate")
    rate = [] if viewer_rate is None else ["--rate", repr(viewer_rate)]
    prepare_run_dir(run_dir, args.scenario)
    env = dict(os.environ)
    insecure = getattr(args, "insecure", False)
    if not insecure and signing.key_from(env, scn.link.signing_key_file) is None:
        env[signing.ENV_KEY_FILE] = str(signing.write_new_key(run_dir).resolve())   # a fresh key per run
    if not signing.fleet_key_off(env) and signing.fleet_key_from(env, scn.link.fleet_key_file) is None:
        env[signing.FLEET_ENV_KEY_FILE] = str(signing.write_new_key(run_dir, signing.FLEET_KEY_FILE_NAME).resolve())
    # Per-run bus credentials: the router takes only these users, each putting only its own keys.
    credentials = zbus.write_credentials(run_dir / BUS_DIR, run)
    env[zbus.CREDENTIALS_ENV] = str(credentials.resolve())
    group = Group(run_dir)
    router = start_router(run_dir, ep.zenoh, {**env, "ROOST_RUN": run})
    try:
        session = connect_router(router, ep.zenoh, credentials, run_dir)
    except BaseException:
        stop_router(router)
        group.stop()
        raise
    bus = Bus(session, run)
    collector = Collector(bus)
    recorder = Recorder(session, run, run_dir / TELEMETRY)
    relays = _relays(ep, faults, seed) if faults is not None else {}
    atexit.register(group.stop)
    previous = signal.signal(signal.SIGTERM, _exit_on_signal)
    start = time.perf_counter()
    restarts: list[float] = []   # wall s into the run at which the guidance service was restarted
    try:
        common = [str(scenario.resolve(args.scenario)), "--seed", str(seed), "--run", run, *ep.argv()]
        _SOURCES = _sources()
        speed = "max" if args.speedup == float("inf") else repr(args.speedup)
        # The viewers first, each listening before the lockstep starts: their start-up (imports, the
        # Zenoh subscription) falls outside the run's clock, and they see the run from its first sample.
        if getattr(args, "monitor", False):
            group.start("monitor", script("roost", "harness.cli") + ["monitor", "--zenoh", ep.zenoh, "--run", run],
                        env, console=True)
        if web_port is not None:
            _start_viewer(group, "web", script("roost", "harness.cli") + [
                "web", "--zenoh", ep.zenoh, "--run", run, "--port", str(web_port), *rate], env, "--web", web_port)
            print(f"roost up: web page at http://127.0.0.1:{web_port}/", flush=True)
        if fox_port is not None:
            _start_viewer(group, "foxglove", script("roost", "harness.cli") + [
                "foxglove", str(scenario.resolve(args.scenario)), "--zenoh", ep.zenoh, "--run", run,
                "--port", str(fox_port), *rate], env, "--foxglove", fox_port)
            print(f"roost up: Foxglove WebSocket at ws://127.0.0.1:{fox_port}/", flush=True)
        argvs = {}
        for name, (exe, module) in PROCESSES.items():
            if name in without:
                continue
            extra = ["--speedup", speed] if name == "drone" else []
            extra += ["--realtime"] if realtime and name != "aircraft" else []
            extra += ["--offboard-wait", "0"] if name == "drone" and "guidance" in without else []
            extra += ["--insecure"] if insecure and name != "aircraft" else []
            extra += ["--tlog", str(run_dir / f"{name}.tlog")]
            if name == "guidance":
                extra += ["--journal", str(run_dir / JOURNAL_NAME)]
            if name in relays:   # argparse keeps the last value: the sender of a faulty link talks to its relay
                extra += [_RELAYED[name][0], relays[name].endpoint]
            elif not relays:   # the lockstep's senders from ports of their own, known to their receivers
                extra += [opt for opt, src, users in _SOURCES if name in users for opt in (opt, src)]
            argvs[name] = script(exe, module) + common + extra
            group.start(name, argvs[name], env)
        def restart(name: str) -> bool:
            # Supervision: a guidance service that dies mid-run comes back from its journal; the
            # drone's failsafe holds the vehicle meanwhile. Anything else dying ends the run.
            if name != "guidance" or len(restarts) >= MAX_RESTARTS:
                return False
            restarts.append(time.perf_counter() - start)
            group.start(name, argvs[name], env)
            return True

        # every tick pays a faulty link's delay (twice: marker and answer) in wall time
        slack = 0.0 if faults is None else 4.0 * scn.sim.duration * scn.sim.control_rate_hz * (
            faults.delay + faults.jitter + faults.reorder * faults.hold)
        failure = _wait_verdict(collector, group, scn, args.speedup, restart, slack)
        deadline = time.monotonic() + STATS_WAIT
        while time.monotonic() < deadline and not set(PROCESSES) - without <= set(collector.stats):
            time.sleep(0.02)
        group.wait(STOP_WAIT)
    finally:
        group.stop()
        atexit.unregister(group.stop)
        signal.signal(signal.SIGTERM, previous)
        for relay in relays.values():
            relay.close()
        recorder.close(typed=functools.partial(foxglove_msgs.frames, frame=local_frame(scn.origin)))
        bus.close()
        stop_router(router)
    s = summary(scn, seed, run, collector.verdict, dict(collector.stats), time.perf_counter() - start, args.speedup)
    s["run_dir"] = str(run_dir)
    s["endpoints"] = asdict(ep)
    s["guidance_restarts"] = restarts
    # The bus took only these logins, each putting only its own keys (roost.bus; docs/security.md).
    s["bus"] = {"credentials": str(credentials), "users": sorted(zbus.PUBLISHES),
                "refused": read_refusals(run_dir / REFUSALS)}
    if relays:
        s["link_faults"] = {"spec": faults.as_text(), **{name: r.stats() for name, r in relays.items()}}
    if failure:
        s["error"] = failure
    text = json.dumps(s, indent=2, allow_nan=False, default=str)
    (run_dir / "summary.json").write_text(text + "\n")
    if args.summary:
        Path(args.summary).write_text(text + "\n")
    print(render(s, run_dir))
    if failure:
        print(f"roost up: error: {failure}", file=sys.stderr)
    return 0 if s["outcome"] == "landed" else 1


def _sources() -> tuple:
    """(option, endpoint, processes given it): where the aircraft and the guidance service send their
    lockstep datagrams from, configured so that the receiver's socket is connected to its peer before
    the first datagram (roost.intake); a relay (--link-faults) sends from a port of its own instead."""
    return (("--aircraft-src", f"127.0.0.1:{free_port()}", ("aircraft", "guidance")),
            ("--guidance-src", f"127.0.0.1:{free_port()}", ("guidance", "drone")))


# sender -> (its option naming the listener, the Endpoints field of that listener)
_RELAYED = {"aircraft": ("--guidance-udp", "guidance_udp"), "guidance": ("--drone-udp", "drone_udp")}


def _relays(ep: Endpoints, faults: FaultSpec, seed: int) -> dict:
    """One fault-injecting relay in front of each listener of a MAVLink link, keyed by the sender."""
    out = {}
    for sender, (_flag, listener) in _RELAYED.items():
        out[sender] = UdpRelay(("127.0.0.1", 0), parse_endpoint(getattr(ep, listener)), faults, seed,
                               name=sender).start()
    return out


def _start_viewer(group: Group, name: str, argv: list[str], env: dict, flag: str, port: int) -> None:
    """Start viewer ``name`` and wait until it listens on 127.0.0.1:``port``, which it says in its log
    (not a connection test: another process may hold the port). Before the run has started, a viewer
    that exits or does not listen within VIEWER_WAIT is the InputError of its ``flag`` (a taken port,
    say), with the last line of its log."""
    log = group.log_dir / f"{name}.log"
    start = log.stat().st_size if log.exists() else 0   # a reused run directory's log is appended to
    p = group.start(name, argv, env)
    said = f"127.0.0.1:{port}/".encode()
    deadline = time.monotonic() + VIEWER_WAIT
    while time.monotonic() < deadline:
        with open(log, "rb") as f:
            f.seek(start)
            if said in f.read():
                return
        if p.poll() is not None:
            break
        time.sleep(0.05)
    why = group.log_tail(name, 1) or (f"exited with status {p.returncode}" if p.poll() is not None
                                      else f"not listening after {VIEWER_WAIT:.0f} s")
    raise InputError(f"{flag} {port}: the {name} server did not start: {why}")


def _wait_verdict(collector: Collector, group: Group, scn, speedup: float, restart=None,
                  slack: float = 0.0) -> str | None:
    """None once the verdict is in; else why there will be none (a process died, or far too slow).
    ``restart(name)`` may bring a dead process back (True) instead of ending the run; ``slack``
    wall seconds are added to the limit (injected link delays)."""
    limit = scn.sim.duration / min(speedup, 10.0) + 120.0 + slack
    deadline = time.monotonic() + limit
    while not collector.done.wait(0.1):
        for name, p in list(group.procs.items()):
            if p.poll() is not None and name not in VIEWERS and not collector.done.is_set():
                if p.returncode != 0 and restart is not None and restart(name):
                    continue
                collector.done.wait(1.0)   # a verdict may still be in flight from a process that just ended
                if not collector.done.is_set():
                    return f"{name} exited with status {p.returncode} before a verdict: {group.log_tail(name)}"
        if time.monotonic() > deadline:
            return f"no verdict after {limit:.0f} s of wall time"
    return None
