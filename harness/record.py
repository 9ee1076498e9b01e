"""A run without the launcher (docker-compose): `roost init-run` prepares it, `roost record` records it.

`roost up` does both inside the launcher. Under docker-compose the processes are separate
containers, so a one-shot `init-run` writes fresh keys for the command link and for the aircraft's
broadcasts (the fleet key) and readies the run directory (the same preparation as `roost up`'s),
and `record` attaches to the router like a
ground station: it records every Zenoh sample of the run (telemetry.jsonl, telemetry.mcap), waits for
the drone's verdict and the processes' final stats, and writes summary.json — the same summary as
`roost up`'s, from the same functions.
"""

from __future__ import annotations

import json
import signal
import time
from pathlib import Path

from gcs.recorder import TELEMETRY, Recorder
from harness import launch
from harness import scenarios
from roost import proc, signing
from roost.bus import Bus, open_client
from roost.errors import InputError

CONNECT_WAIT = 30.0   # wall s to wait for the router (it may start after us)


def _scenario_arg(args) -> str:
    path = args.scenario or proc.env_or("scenario")
    if not path:
        raise InputError(f"no scenario: give SCENARIO or set {proc.ENV['scenario']}")
    return path


def cmd_init_run(args) -> int:
    path = _scenario_arg(args)
    scenarios.load(path)                                 # bad input fails here, before any service starts
    launch.prepare_run_dir(Path(args.run_dir), path)
    if args.key_dir:
        key_dir = Path(args.key_dir)
        try:
            key_dir.mkdir(parents=True, exist_ok=True)
            key = signing.write_new_key(key_dir)        # a fresh key per run, as `roost up` makes
            fleet = signing.write_new_key(key_dir, signing.FLEET_KEY_FILE_NAME)   # and the aircraft's
        except OSError as exc:
            raise InputError(f"--key-dir {key_dir}: cannot write the key: {exc.strerror or exc}") from None
        print(f"roost init-run: signing key {key}, fleet key {fleet}, run directory {args.run_dir}")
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
    run_dir.mkdir(parents=True, exist_ok=True)
    session = _connect(zenoh)
    bus = Bus(session, run)
    collector = launch.Collector(bus)
    recorder = Recorder(session, run, run_dir / TELEMETRY)
    previous = signal.signal(signal.SIGTERM, _stop)
    start = time.perf_counter()
    try:
        print(f"roost record: recording roost/{run}/** into {run_dir}", flush=True)
        collector.done.wait(args.timeout)
        deadline = time.monotonic() + launch.STATS_WAIT
        while time.monotonic() < deadline and not {"drone", "guidance", "aircraft"} <= set(collector.stats):
            time.sleep(0.05)
    finally:
        signal.signal(signal.SIGTERM, previous)
        recorder.close()
        bus.close()
        s = launch.summary(scn, seed, run, collector.verdict, dict(collector.stats), time.perf_counter() - start,
                           float("inf") if speedup == "max" else float(speedup))
        s["run_dir"] = str(run_dir)
        s["endpoints"] = {"zenoh": zenoh}
        (run_dir / "summary.json").write_text(json.dumps(s, indent=2, allow_nan=False, default=str) + "\n")
        session.close()
    print(launch.render(s, run_dir))
    return 0 if s["outcome"] == "landed" else 1
