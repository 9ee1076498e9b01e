"""`roost-router`: a Zenoh router (a Python session in router mode), for runs without Docker.

`roost up` runs its router this way (with ``--refusals``); so can processes started by hand (or
docker-compose's commands, see tests/system/test_sitl_compose.py) without `zenohd`. With
``--config FILE`` it runs a zenohd configuration file (JSON5) as it is, listening on ``--zenoh``
instead of the file's endpoints (as `zenohd -c FILE -l ENDPOINT` does): docker/compose.local-router.yml
runs docker-compose's own router configuration this way, where the eclipse/zenoh image cannot be pulled.

With ``--refusals FILE`` it counts what its access control and its logins refused (harness.bus_refusals,
from Zenoh's own log, which Zenoh writes to file descriptor 1: that descriptor becomes a pipe read
here, and this script's own output keeps the original stdout) and keeps FILE up to date (JSON,
rewritten whole every REFUSALS_PERIOD s and at the end). `roost up` runs its router this way.
"""

from __future__ import annotations

import json
import os
import signal
import sys
import threading
from pathlib import Path

import zenoh

from roost import proc
from roost.bus import open_router
from harness.bus_refusals import LOG_FILTER, Refusals
from roost.errors import InputError

PROG = "roost-router"
REFUSALS_PERIOD = 0.5   # wall s between rewrites of --refusals FILE


def build_parser():
    p = proc.parser(PROG, "an embedded Zenoh router listening on --zenoh", scenario=False)
    p.add_argument("--config", metavar="FILE", help="a zenohd configuration file (JSON5) to run, listening on --zenoh")
    p.add_argument("--refusals", metavar="FILE",
                   help="count the puts and logins the router refused, into FILE (JSON, kept up to date)")
    return p


def _write_json(path: Path, obj: dict) -> None:
    part = path.with_name(f".{path.name}.part")
    part.write_text(json.dumps(obj) + "\n")
    os.replace(part, path)   # a reader never sees half of it


def _count_refusals(path: Path):
    """Zenoh's log (fd 1) into a pipe whose lines feed a Refusals, written to ``path`` every
    REFUSALS_PERIOD s; the returned function ends it and writes the last count."""
    try:
        _write_json(path, Refusals().as_dict())
    except OSError as exc:
        raise InputError(f"--refusals {path}: cannot write: {exc.strerror or exc}") from None
    read, write = os.pipe()
    sys.stdout.flush()
    sys.stdout = os.fdopen(os.dup(1), "w", buffering=1)   # our own lines: the original stdout
    os.dup2(write, 1)
    os.close(write)
    os.environ["RUST_LOG"] = LOG_FILTER
    zenoh.init_log_from_env_or("error")
    refusals, lock, done = Refusals(), threading.Lock(), threading.Event()

    def reader() -> None:
        with os.fdopen(read, "r", errors="replace") as lines:
            for line in lines:
                with lock:
                    refusals.feed(line)

    def writer() -> None:
        while not done.wait(REFUSALS_PERIOD):
            with lock:
                counts = refusals.as_dict()
            _write_json(path, counts)

    reading = threading.Thread(target=reader, daemon=True)
    reading.start()
    threading.Thread(target=writer, daemon=True).start()

    def finish() -> None:
        done.set()
        os.dup2(os.open(os.devnull, os.O_WRONLY), 1)   # the pipe's last writer gone: the reader drains it, ends
        reading.join(5.0)
        with lock:
            _write_json(path, refusals.as_dict())

    return finish


def _config(path: str, endpoint: str) -> zenoh.Config:
    """The zenohd configuration file at ``path``, listening on ``endpoint`` instead of its own endpoints."""
    try:
        cfg = zenoh.Config.from_file(path)
    except Exception as exc:   # zenoh's own error type: unreadable file, bad JSON5, unknown key
        raise InputError(f"--config {path}: {str(exc).split(' at /')[0]}") from None   # not its source line
    if json.loads(cfg.get_json("mode")) != "router":
        raise InputError(f"--config {path}: mode must be \"router\", got {cfg.get_json('mode')}")
    cfg.insert_json5("listen/endpoints", json.dumps([endpoint]))
    return cfg


def run(args) -> int:
    cfg = _config(args.config, args.zenoh) if args.config else None
    finish = _count_refusals(Path(args.refusals)) if args.refusals else None
    # With ROOST_BUS_CREDENTIALS the router takes only that run's users (roost.bus), else anyone.
    try:
        session = zenoh.open(cfg) if cfg is not None else open_router(args.zenoh, run=proc.env_or("run") or "*")
    except Exception as exc:   # zenoh raises its own error type for a bad or taken endpoint
        raise InputError(f"cannot listen on Zenoh endpoint {args.zenoh}: {exc}") from None
    print(f"{PROG}: listening on {args.zenoh}", flush=True)
    try:
        while True:
            signal.pause()   # until SIGTERM / Ctrl-C, which proc.main turns into an exit
    finally:
        session.close()
        if finish is not None:
            finish()
    return 0


def main(argv: list[str] | None = None) -> int:
    return proc.main(PROG, build_parser, run, argv)


if __name__ == "__main__":
    sys.exit(main())
