"""A run without the launcher (docker-compose): `roost record` prepares it and records it.

`roost up` does both inside the launcher. Under docker-compose the processes are separate
containers. The recorder comes first: with ``--key-dir`` it writes fresh keys for the command link
and for the aircraft's broadcasts (the fleet key) and readies the run directory (the same
preparation as `roost up`'s; `roost init-run` does only this). It then attaches to the router like
a ground station, records every Zenoh sample of the run (telemetry.jsonl, telemetry.mcap), writes
``--ready FILE`` (its healthcheck: the other services start once it is healthy, so they read this
run's keys), waits for the drone's verdict and the processes' final stats, writes summary.json —
the same summary as `roost up`'s, from the same functions — and exits with the verdict's status
(0 landed, 1 missed or timeout, 2 bad input), which `docker-compose up --exit-code-from recorder`
returns.
"""

from __future__ import annotations

import functools

import json
import signal
import time
from pathlib import Path

from gcs import foxglove_msgs
from gcs.recorder import TELEMETRY, Recorder
from harness import launch
from harness import scenarios
from roost import proc, signing
from roost.bus import PUBLISHES, ROUTER_CONFIG, Bus, credentials_dir, open_client, write_credentials
from roost.errors import InputError
from roost.frames import local_frame

CONNECT_WAIT = 30.0   # wall s to wait for the router (it may start after us)


def _scenario_arg(args) -> str:
    path = args.scenario or proc.env_or("scenario")
    if not path:
        raise InputError(f"no scenario: give SCENARIO or set {proc.ENV['scenario']}")
    return path


def _prepare(scenario_path: str, run_dir: Path, key_dir: str | None, run: str = "*") -> None:
    """The run directory readied and, given ``key_dir``, a fresh key per run in it for the command link
    and one for the aircraft's broadcasts, as `roost up` makes, and the bus credentials of run ``run``
    in ``key_dir/bus/`` (roost.bus.write_credentials). Every per-run secret is made here."""
    launch.prepare_run_dir(run_dir, scenario_path)
    if key_dir:
        key_dir = Path(key_dir)
        try:
            key_dir.mkdir(parents=True, exist_ok=True)
            key = signing.write_new_key(key_dir)
            fleet = signing.write_new_key(key_dir, signing.FLEET_KEY_FILE_NAME)
            # and the bus's: one login per process, the router's dictionary and its zenohd.json5
            creds = write_credentials(key_dir / launch.BUS_DIR, run)
        except OSError as exc:
            raise InputError(f"--key-dir {key_dir}: cannot write the key: {exc.strerror or exc}") from None
        print(f"roost: signing key {key}, fleet key {fleet}, bus credentials {creds} (zenohd -c "
              f"{creds / ROUTER_CONFIG}), run directory {run_dir}", flush=True)


def cmd_init_run(args) -> int:
    path = _scenario_arg(args)
    scenarios.load(path)                                 # bad input fails here, before any service starts
    _prepare(path, Path(args.run_dir), args.key_dir, args.run or proc.env_or("run") or "*")
    return 0


def _connect(endpoint: str):
    deadline = time.monotonic() + CONNECT_WAIT
    while True:
        try:
            return open_client(endpoint)
        except Exception as exc:   # zenoh's own error type
            if time.monotonic() > deadline:
                raise InputError(f"--zenoh {endpoint}: no router: {exc}") from None
            time.sleep(0.5)


def _write_ready(path: Path) -> None:
    try:
        path.parent.mkdir(parents=True, exist_ok=True)
        path.write_text("recording\n")
    except OSError as exc:
        raise InputError(f"--ready {path}: cannot write: {exc.strerror or exc}") from None


def _stop(signum, frame):
    raise SystemExit(128 + signum)   # unwinds through the finally below: files closed, summary written


def cmd_record(args) -> int:
    path = _scenario_arg(args)
    scn = scenarios.load(path)
    seed = args.seed if args.seed is not None else proc.env_or("seed")
    try:
        seed = scn.seed if seed is None else int(seed)
    except ValueError:
        raise InputError(f"{proc.ENV['seed']}: must be an integer, got {seed!r}") from None
    run = args.run or proc.env_or("run") or scn.name
    zenoh = args.zenoh or proc.env_or("zenoh", proc.DEFAULTS["zenoh"])
    speedup = proc.env_or("speedup", "max")
    run_dir = Path(args.run_dir)
    if args.key_dir:
        _prepare(path, run_dir, args.key_dir, run)
    run_dir.mkdir(parents=True, exist_ok=True)
    session = _connect(zenoh)
    bus = Bus(session, run)
    collector = launch.Collector(bus)
    recorder = Recorder(session, run, run_dir / TELEMETRY)
    print(f"roost record: recording roost/{run}/** into {run_dir}", flush=True)
    if args.ready:
        _write_ready(Path(args.ready))
    previous = signal.signal(signal.SIGTERM, _stop)
    start = time.perf_counter()
    try:
        collector.done.wait(args.timeout)
        deadline = time.monotonic() + launch.STATS_WAIT
        while time.monotonic() < deadline and not {"drone", "guidance", "aircraft"} <= set(collector.stats):
            time.sleep(0.05)
    finally:
        signal.signal(signal.SIGTERM, previous)
        recorder.close(typed=functools.partial(foxglove_msgs.frames, frame=local_frame(scn.origin)))
        bus.close()
        s = launch.summary(scn, seed, run, collector.verdict, dict(collector.stats), time.perf_counter() - start,
                           float("inf") if speedup == "max" else float(speedup))
        s["run_dir"] = str(run_dir)
        s["endpoints"] = {"zenoh": zenoh}
        creds = credentials_dir()
        if creds is not None:   # what the router refused, where it counts (roost-router --refusals)
            s["bus"] = {"credentials": str(creds), "users": sorted(PUBLISHES),
                        "refused": launch.read_refusals(run_dir / launch.REFUSALS)}
        (run_dir / "summary.json").write_text(json.dumps(s, indent=2, allow_nan=False, default=str) + "\n")
        session.close()
    print(launch.render(s, run_dir))
    return 0 if s["outcome"] == "landed" else 1
