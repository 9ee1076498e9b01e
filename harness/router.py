"""`roost-router`: an embedded Zenoh router (a Python session in router mode), for runs without Docker.

`roost up` hosts the router in its own process; this script is for starting the processes by hand
(or from docker-compose's commands, see tests/test_sitl_compose.py) without `zenohd`.
"""

from __future__ import annotations

import signal
import sys

from roost import proc
from roost.bus import open_router
from roost.errors import InputError

PROG = "roost-router"


def build_parser():
    return proc.parser(PROG, "an embedded Zenoh router listening on --zenoh", scenario=False)


def run(args) -> int:
    try:
        session = open_router(args.zenoh)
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
