"""What the process shells share: their command line and ROOST_* environment, start-up and shut-down.

Each process (roost-aircraft, roost-drone, roost-guidance, roost-router) takes its endpoints from its
command line, else from the environment (docker-compose sets these), else from the defaults of docs/protocol.md:

| option            | environment          | default             | meaning                                          |
|-------------------|----------------------|---------------------|--------------------------------------------------|
| SCENARIO          | ROOST_SCENARIO       | (required)          | scenario file, or a name in scenarios/           |
| --seed            | ROOST_SEED           | the scenario's      | seed of every random draw                        |
| --run             | ROOST_RUN            | the scenario's name | Zenoh keys are roost/<run>/...                   |
| --zenoh           | ROOST_ZENOH          | tcp/127.0.0.1:7447  | router endpoint                                  |
| --guidance-udp    | ROOST_GUIDANCE_UDP   | 127.0.0.1:14560     | the guidance service listens here for the aircraft |
| --drone-udp       | ROOST_DRONE_UDP      | 127.0.0.1:14540     | the drone SITL listens here for the guidance service |
| --gcs-udp         | ROOST_GCS_UDP        | 127.0.0.1:14550     | both vehicles send ground-station traffic here   |
| --tlog            | ROOST_TLOG           | none                | flight log of every MAVLink packet in and out    |

A listener binds to the address its host name resolves to (so in docker-compose the service name
``guidance`` works for both the guidance service and the aircraft that sends to it).
"""

from __future__ import annotations

import argparse
import os
import signal
import sys
import threading
import time
from typing import Callable

from roost import blas, tlog, udp, wire
from roost.errors import InputError
from roost.udp import Address, format_endpoint, parse_endpoint

ENV = {"scenario": "ROOST_SCENARIO", "seed": "ROOST_SEED", "run": "ROOST_RUN", "zenoh": "ROOST_ZENOH",
       "guidance_udp": "ROOST_GUIDANCE_UDP", "drone_udp": "ROOST_DRONE_UDP", "gcs_udp": "ROOST_GCS_UDP",
       "aircraft_src": "ROOST_AIRCRAFT_SRC", "guidance_src": "ROOST_GUIDANCE_SRC",
       "speedup": "ROOST_SPEEDUP", "tlog": "ROOST_TLOG", "realtime": "ROOST_REALTIME", "insecure": "ROOST_INSECURE"}
DEFAULTS = {"zenoh": wire.ZENOH_ROUTER, "guidance_udp": format_endpoint(wire.AIRCRAFT_TO_GUIDANCE),
            "drone_udp": format_endpoint(wire.GUIDANCE_TO_DRONE), "gcs_udp": format_endpoint(wire.GROUND_STATION)}


def env_or(name: str, default=None):
    value = os.environ.get(ENV[name], "")
    return value if value != "" else default


def parser(prog: str, description: str, *, scenario: bool = True) -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(prog=prog, description=description)
    if scenario:
        p.add_argument("scenario", nargs="?", default=env_or("scenario"),
                       help=f"scenario file or name (env {ENV['scenario']})")
        p.add_argument("--seed", type=int, default=env_or("seed"), help=f"override the scenario's seed (env {ENV['seed']})")
        p.add_argument("--run", default=env_or("run"), help=f"run name of the Zenoh keys (env {ENV['run']})")
    p.add_argument("--zenoh", default=env_or("zenoh", DEFAULTS["zenoh"]), metavar="ENDPOINT",
                   help=f"Zenoh router endpoint (env {ENV['zenoh']})")
    for name, what in (("guidance_udp", "the guidance service listens for the aircraft"),
                       ("drone_udp", "the drone SITL listens for the guidance service"),
                       ("gcs_udp", "ground-station traffic goes")):
        flag = "--" + name.replace("_", "-")
        p.add_argument(flag, default=env_or(name, DEFAULTS[name]), metavar="HOST:PORT",
                       help=f"where {what} (env {ENV[name]}, default {DEFAULTS[name]})")
    # Where the senders of the lockstep's links send from: configured, the receiver connects a socket
    # to its peer before the first datagram (roost.intake), so a flood started first cannot keep the
    # link from coming up. Unset: an ephemeral port, learnt from the peer's first signed frame.
    for name, what in (("aircraft_src", "the aircraft sends its broadcasts from"),
                       ("guidance_src", "the guidance service sends to the drone from")):
        p.add_argument("--" + name.replace("_", "-"), default=env_or(name), metavar="HOST:PORT",
                       help=f"where {what} (env {ENV[name]}; default an ephemeral port, learnt by the receiver)")
    p.add_argument("--tlog", default=env_or("tlog"), metavar="FILE",
                   help=f"append every MAVLink packet sent and received to this .tlog (env {ENV['tlog']})")
    p.add_argument("--lifeline", type=int, help=argparse.SUPPRESS)   # fd whose EOF means "the launcher died"
    return p


def env_flag(name: str) -> bool:
    """A ROOST_* switch: set to 1/true/yes/on."""
    return str(env_or(name, "")).strip().lower() in ("1", "true", "yes", "on")


def add_insecure(p: argparse.ArgumentParser) -> None:
    p.add_argument("--insecure", action="store_true", default=env_flag("insecure"),
                   help="run the drone link unsigned, for tools that cannot sign: anyone on it can fly the "
                        f"drone (env {ENV['insecure']}; without it a missing key is an error)")


def link_key(prog: str, args, scn) -> bytes | None:
    """The drone link's signing key; None only with --insecure (a missing key is bad input otherwise)."""
    from roost import signing
    if getattr(args, "insecure", False):
        print(f"{prog}: warning: --insecure: the drone link is unsigned, anyone on it can fly the drone",
              file=sys.stderr, flush=True)
        return None
    key = signing.key_from(None, scn.link.signing_key_file)
    if key is None:
        raise InputError(f"no signing key for the drone link: set {signing.ENV_KEY}, {signing.ENV_KEY_FILE}, "
                         f"{signing.ENV_PASSPHRASE} or the scenario's link.signing_key_file, or opt out with --insecure")
    return key


def endpoint(args, name: str) -> Address:
    return parse_endpoint(getattr(args, name), "--" + name.replace("_", "-"))


def source(args, name: str) -> Address | None:
    """A configured source endpoint (``aircraft_src``, ``guidance_src``), or None when unset."""
    value = getattr(args, name, None)
    return None if not value else endpoint(args, name)


def load_scenario(args):
    """(scenario, seed, run name) from the parsed options; InputError when missing or bad."""
    from roost.scenario import load
    if not args.scenario:
        raise InputError(f"no scenario: give SCENARIO or set {ENV['scenario']}")
    scn = load(args.scenario)
    seed = scn.seed if args.seed is None else int(args.seed)
    return scn, seed, args.run or scn.name


def _terminate(signum, frame):
    raise SystemExit(128 + signum)


def _watch_lifeline(fd: int) -> None:
    try:
        while os.read(fd, 64):
            pass
    except OSError:
        pass
    os.kill(os.getpid(), signal.SIGTERM)
    time.sleep(3.0)       # the main thread had its chance to close cleanly
    os._exit(1)


def start_lifeline(fd: int | None) -> None:
    """Exit (SIGTERM, then hard after 3 s) when the launcher holding the other end of ``fd`` dies."""
    if fd is not None:
        threading.Thread(target=_watch_lifeline, args=(fd,), daemon=True).start()


# docker-compose.yml orders its services through two files instead of compose's depends_on
# conditions, which stop `up` with compose's own error (not the recorder's status) when a service
# they wait for has exited, e.g. on bad input.
START_ENV, START_WAIT = "ROOST_START_AFTER", 300.0   # wall s
HOLD_ENV, HOLD_GRACE = "ROOST_HOLD_UNTIL", 30.0      # wall s a held process stays once the file exists


def wait_to_start(poll: float = 0.1) -> None:
    """Before its run, wait until the file ROOST_START_AFTER names exists: the recorder writes it once
    this run's keys are in place and it records."""
    path = os.environ.get(START_ENV, "")
    deadline = time.monotonic() + START_WAIT
    while path and not os.path.exists(path):
        if time.monotonic() > deadline:
            raise InputError(f"{START_ENV}: {path} did not appear within {START_WAIT:.0f} s (no recorder?)")
        time.sleep(poll)


def hold(poll: float = 0.2) -> None:
    """After its run, stay until the file ROOST_HOLD_UNTIL names exists, then HOLD_GRACE s more (SIGTERM
    ends it sooner). docker-compose.yml names the recorder's summary.json: `up --exit-code-from
    recorder` stops every service as soon as any one exits, so the recorder, which carries the verdict,
    must be the first. A process that fails (an exception, bad input) does not wait."""
    path = os.environ.get(HOLD_ENV, "")
    if not path:
        return
    while not os.path.exists(path):
        time.sleep(poll)
    time.sleep(HOLD_GRACE)


def main(prog: str, build: Callable[[], argparse.ArgumentParser], body: Callable[[argparse.Namespace], int],
         argv: list[str] | None = None) -> int:
    """Parse, install the shut-down handlers, run ``body``; InputError → one stderr line, exit 2."""
    args = build().parse_args(argv)
    blas.one_thread()   # one vehicle per process: the cores are the other processes'
    signal.signal(signal.SIGTERM, _terminate)
    start_lifeline(args.lifeline)
    try:
        wait_to_start()
        udp.log_to(tlog.open_writer(getattr(args, "tlog", None)))
        code = int(_profiled(prog, body, args) or 0)
        hold()
        return code
    except InputError as exc:
        print(f"{prog}: error: {exc}", file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        return 130


def _profiled(prog: str, body: Callable[[argparse.Namespace], int], args: argparse.Namespace) -> int:
    """``body(args)``, under cProfile when ROOST_PROFILE_DIR names a directory: DIR/<prog>.prof is
    written when the process ends (read it with ``python -m pstats`` or snakeviz)."""
    out = os.environ.get("ROOST_PROFILE_DIR", "")
    if not out:
        return body(args)
    import cProfile

    # ROOST_PROFILE_CPU: the main thread's CPU time. Not the process's: Zenoh's own threads would be
    # charged to whichever Python function was running, and a loaded machine's waits are in wall time.
    profile = cProfile.Profile(time.thread_time) if os.environ.get("ROOST_PROFILE_CPU") else cProfile.Profile()
    try:
        return profile.runcall(body, args)
    finally:
        os.makedirs(out, exist_ok=True)
        profile.dump_stats(os.path.join(out, f"{prog}.prof"))


class Every:
    """A sim-time schedule: ``due(t)`` is True at the first call at or after each multiple of ``period``."""

    def __init__(self, period: float):
        self.period = period
        self._k = 0

    def due(self, t: float) -> bool:
        if t + 1e-9 < self._k * self.period:
            return False
        while self._k * self.period <= t + 1e-9:
            self._k += 1
        return True


class BusyClock:
    """Wall time a process spends working (not waiting), per control tick, for stats/<process>."""

    def __init__(self):
        self.busy = 0.0
        self.ticks = 0
        self._cpu0 = time.process_time()
        self._wall0 = time.perf_counter()

    def as_dict(self) -> dict:
        n = max(1, self.ticks)
        return {"ticks": self.ticks, "busy_us_per_tick": 1e6 * self.busy / n,
                "cpu_us_per_tick": 1e6 * (time.process_time() - self._cpu0) / n,
                "wall_time": time.perf_counter() - self._wall0}
