"""`roost-router`: an embedded Zenoh router (a Python session in router mode), for runs without Docker.

`roost up` hosts the router in its own process; this script is for starting the processes by hand
(or from docker-compose's commands, see tests/system/test_sitl_compose.py) without `zenohd`. With
``--config FILE`` it runs a zenohd configuration file (JSON5) as it is, listening on ``--zenoh``
instead of the file's endpoints (as `zenohd -c FILE -l ENDPOINT` does): docker/compose.local-router.yml
runs docker-compose's own router configuration this way, where the eclipse/zenoh image cannot be pulled.
"""

from __future__ import annotations

import json
import signal
import sys

import zenoh

from roost import proc
from roost.bus import open_router
from roost.errors import InputError

PROG = "roost-router"


def build_parser():
    p = proc.parser(PROG, "an embedded Zenoh router listening on --zenoh", scenario=False)
    p.add_argument("--config", metavar="FILE", help="a zenohd configuration file (JSON5) to run, listening on --zenoh")
    return p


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
    return 0


def main(argv: list[str] | None = None) -> int:
    return proc.main(PROG, build_parser, run, argv)


if __name__ == "__main__":
    sys.exit(main())
