"""`roost health`: the container healthchecks of docker-compose. Exit 0 when every condition holds.

``--udp PORT``: a socket of this machine is bound to UDP PORT (the service is listening; read from
/proc/net/udp and udp6, so the check sends nothing to the service). ``--file PATH``: PATH exists
(the recorder's telemetry, created as it subscribes).
"""

from __future__ import annotations

import sys
from pathlib import Path


def udp_ports_bound(proc_net: Path = Path("/proc/net")) -> set[int]:
    ports = set()
    for name in ("udp", "udp6"):
        try:
            lines = (proc_net / name).read_text().splitlines()[1:]
        except OSError:
            continue
        for line in lines:
            fields = line.split()
            if len(fields) > 1 and ":" in fields[1]:
                ports.add(int(fields[1].rsplit(":", 1)[1], 16))
    return ports


def cmd_health(args) -> int:
    failed = [f"udp {p} not bound" for p in args.udp if p not in udp_ports_bound()]
    failed += [f"{f} missing" for f in args.file if not Path(f).exists()]
    if failed:
        print("roost health: " + "; ".join(failed), file=sys.stderr)
        return 1
    return 0
