"""Does watching slow the run? `roost up --speedup max`'s real-time factor with two web pages open
against without, in one run of this script, interleaved (without, with, without, with, ...).

"With": `roost web` attached to the run's Zenoh router before the run starts, and two windows of one
headless Chromium showing its live page throughout (each drawing every frame it is sent). "Without":
the same run, no web server, no browser. The factor is the run's own (summary.json:
``realtime_factor``, sim s per wall s of the lockstep). Printed: each run's factor, the median of
each side and their ratio (the page's budget: ≥ 0.9), and the frames the server sent and dropped.

    .venv/bin/python bench/bench_web.py [--scenario scenarios/scenario1.yaml] [--repeat 3] [--rate 4]
"""

from __future__ import annotations

import argparse
import json
import os
import statistics
import subprocess
import sys
import tempfile
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT))

from roost.udp import free_port
from tests.browser_support import chromium, data, wait_for, wait_http


def _roost() -> list[str]:
    exe = Path(sys.executable).with_name("roost")
    return [str(exe)] if exe.exists() else [sys.executable, "-m", "harness.cli"]


def run(scenario: str, out: Path, zenoh: str) -> dict:
    res = subprocess.run(_roost() + ["up", scenario, "--speedup", "max", "--free-ports", "--zenoh", zenoh,
                                     "--run-dir", str(out), "--summary", str(out / "s.json")],
                         capture_output=True, text=True, env=dict(os.environ, ROOST_RUN=f"benchweb-{os.getpid()}"))
    if res.returncode not in (0, 1) or not (out / "s.json").exists():
        raise SystemExit(f"roost up failed: {res.stderr[-400:]}")
    return json.loads((out / "s.json").read_text())


def cpu_seconds(pid: int) -> float:
    """User + system CPU time of a live process (/proc/<pid>/stat, clock ticks)."""
    fields = Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()
    return (int(fields[11]) + int(fields[12])) / os.sysconf("SC_CLK_TCK")


def with_pages(scenario: str, out: Path, browser, rate: float) -> tuple[dict, dict]:
    zenoh = f"tcp/127.0.0.1:{free_port(kind=1)}"
    web = subprocess.Popen(_roost() + ["web", "--zenoh", zenoh, "--port", "0", "--rate", str(rate)],
                           stdout=subprocess.PIPE, text=True)
    try:
        url = web.stdout.readline().split()[-1]
        if not wait_http(url):
            raise SystemExit(f"roost web: nothing answers at {url}")
        browser.get(url)
        browser.switch_to.new_window("window")   # two windows: both pages visible, both drawing
        browser.get(url)
        cpu0 = cpu_seconds(web.pid)
        s = run(scenario, out, zenoh)
        cpu = cpu_seconds(web.pid) - cpu0
        shown = [wait_for(lambda: data(browser).get("t"), 10)]
        browser.switch_to.window(browser.window_handles[0])
        shown.append(wait_for(lambda: data(browser).get("t"), 10))
        browser.close()
        browser.switch_to.window(browser.window_handles[0])
        return s, {"pages_showed_t": shown, "server_cpu_s": cpu}
    finally:
        web.terminate()
        web.wait(10)


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--scenario", default=str(ROOT / "scenarios" / "scenario1.yaml"))
    ap.add_argument("--repeat", type=int, default=3)
    ap.add_argument("--rate", type=float, default=4.0, help="roost web --rate: frames per second to each page")
    args = ap.parse_args()
    print(f"load average {os.getloadavg()[0]:.2f}; scenario {args.scenario}; --speedup max; "
          f"{args.rate:g} frames/s to each page", flush=True)
    without, withp = [], []
    with tempfile.TemporaryDirectory() as tmp, chromium() as browser:
        for i in range(args.repeat):
            a = run(args.scenario, Path(tmp) / f"a{i}", f"tcp/127.0.0.1:{free_port(kind=1)}")
            b, info = with_pages(args.scenario, Path(tmp) / f"b{i}", browser, args.rate)
            if a["realtime_factor"] is None or b["realtime_factor"] is None:
                print(f"  pair {i + 1}: no factor (runs without a lockstep to time: {a.get('error')}, "
                      f"{b.get('error')}); left out", flush=True)
                continue
            without.append(a["realtime_factor"])
            withp.append(b["realtime_factor"])
            print(f"  pair {i + 1}: without {a['realtime_factor']:.2f} ({a['outcome']}), with two pages "
                  f"{b['realtime_factor']:.2f} ({b['outcome']}); pages showed sim t {info['pages_showed_t']}; "
                  f"server CPU {info['server_cpu_s']:.1f} s over the run's {b['total_wall_time']:.1f} s",
                  flush=True)
    if not without:
        raise SystemExit("no pair gave a real-time factor")
    m0, m1 = statistics.median(without), statistics.median(withp)
    print(f"real-time factor, median of {len(without)}: without {m0:.2f}, with two pages {m1:.2f}, "
          f"ratio {m1 / m0:.3f} (budget >= 0.9); load average {os.getloadavg()[0]:.2f}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
