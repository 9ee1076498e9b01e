"""Where a process's time goes per control tick, from the profiles `ROOST_PROFILE_DIR` writes.

Each function's own time (cProfile's tottime) is put in one bin: the MAVLink codec (pymavlink's pack,
parse and decode, roost.mavcodec, struct, the CRC), signing (SHA-256, roost.signing), socket calls
(sendto, recvfrom, select), Zenoh (roost.bus, its JSON, the zenoh session's calls), and the rest
(the maths, the lockstep, the glue: the rest of the process's loop, start-up left out). Divided
by the drone's control ticks (the calls of its tick
in its profile, so a run stopped early is still read right).

    ROOST_PROFILE_CPU=1 ROOST_PROFILE_DIR=DIR roost up scenarios/scenario1.yaml --speedup max --free-ports
    .venv/bin/python bench/profile_split.py DIR

With ROOST_PROFILE_CPU the clock is the main thread's CPU time, so neither the waits of a loaded
machine nor Zenoh's own threads are in it; the profiler's own cost per call is, and it weighs most
on what makes many small calls. The last column, calls per tick (the project's functions,
pymavlink's and json's, and the builtins they call), is a count: the same whatever the machine's load.
"""

from __future__ import annotations

import argparse
import pstats
from pathlib import Path

BINS = ("codec", "signing", "socket", "zenoh", "rest")


def bin_of(filename: str, name: str) -> str:
    where = f"{filename}:{name}".lower()
    if any(w in where for w in ("sha256", "_hashlib", "hmac", "roost/signing.py", "sign_packet", "check_signature",
                                "mavcodec.py:signature", "mavcodec.py:_keyed_sha256")):
        return "signing"
    if any(w in where for w in ("pymavlink", "mavcodec.py", "_struct", "fastcrc", "mcrf4xx")):
        return "codec"
    if any(w in where for w in ("socket", "select", "sendto", "recvfrom")):
        return "socket"
    if any(w in where for w in ("zenoh", "roost/bus.py", "json", "builtins.publisher", "builtins.session")):
        return "zenoh"
    return "rest"


LOOPS = {"roost-drone": "sitl/drone.py", "roost-guidance": "guidance_service/service.py",
         "roost-aircraft": "sitl/aircraft.py"}


def split(prof: Path) -> dict[str, float]:
    """Seconds of own time per bin; 'rest' is what else the process's loop took (its ``run``'s
    cumulative time, so start-up, imports and compiled kernels loading are not in it)."""
    out = dict.fromkeys(BINS, 0.0)
    loops = []
    for (filename, _line, name), (_cc, _nc, tottime, cumtime, _callers) in pstats.Stats(str(prof)).stats.items():
        out[bin_of(filename, name)] += tottime
        if name == "run" and filename.endswith(LOOPS.get(prof.stem, "?")):
            loops.append(cumtime)
    measured = sum(out[b] for b in BINS if b != "rest")
    out["total"] = min(loops) if loops else measured + out["rest"]   # the innermost run: the loop itself
    out["rest"] = out["total"] - measured
    return out


_OURS = ("/roost/", "/sitl/", "/guidance_service/", "/harness/", "pymavlink", "/json/")


def calls(prof: Path) -> int:
    """Calls of the project's functions (and pymavlink's, json's), and of the builtins they call."""
    n = 0
    for (filename, _line, _name), (_cc, nc, _tt, _ct, callers) in pstats.Stats(str(prof)).stats.items():
        if any(w in filename for w in _OURS):
            n += nc
        elif filename == "~":   # a builtin: the calls made from our functions
            n += sum(v[1] for (f, _l, _n), v in callers.items() if any(w in f for w in _OURS))
    return n


def ticks_of(drone_prof: Path) -> int:
    """The control ticks the drone flew: the calls of its lockstep tick."""
    for (filename, _line, name), (_cc, calls, *_rest) in pstats.Stats(str(drone_prof)).stats.items():
        if filename.endswith("sitl/drone.py") and name == "tick":
            return calls
    raise SystemExit(f"{drone_prof}: no call of sitl/drone.py's tick in it")


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("dir", type=Path, help="the ROOST_PROFILE_DIR of one run")
    args = ap.parse_args()
    ticks = ticks_of(args.dir / "roost-drone.prof")
    print(f"µs per control tick ({ticks} ticks); own time of each function, binned")
    print(f"{'process':<10}" + "".join(f"{b:>9}" for b in (*BINS, "total")) + f"{'calls':>9}")
    for prof in sorted(args.dir.glob("*.prof")):
        s = split(prof)
        print(f"{prof.stem.removeprefix('roost-'):<10}" + "".join(f"{1e6 * s[b] / ticks:9.0f}" for b in (*BINS, "total"))
              + f"{calls(prof) / ticks:9.0f}")


if __name__ == "__main__":
    main()
