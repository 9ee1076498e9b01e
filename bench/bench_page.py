"""What one drawn frame of the live page costs the browser: Chromium's CPU seconds (all its
processes, /proc) per frame, the page drawing the frames of a recorded run one after the other as it
draws live ones (each painted before the next), whole and in parts.

The frames are those of the replay of a run directory (gcs.web_state.replay: the state the live
server folds, a frame every 0.5 s of sim time), the tracks cut at each frame's time, served by
`roost web RUN_DIR`. Parts (``--parts``): ``all`` (what a live page does), ``values`` (the texts,
data-* attributes and lists only), ``canvases`` (the four canvases only), ``none`` (the frame taken
and nothing drawn: the floor).

    .venv/bin/python bench/bench_page.py [--run-dir RUN_DIR] [--repeat 3] [--parts all,values,canvases,none]

Without ``--run-dir`` it flies tests/scenarios/sitl_short.yaml once (`roost up --speedup max`) first.
"""

from __future__ import annotations

import argparse
import os
import socket
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT))

from bench.bench_web import cpu_seconds, descendants
from roost.udp import free_port
from tests.browser_support import chromium, wait_for, wait_http
from tests.support import roost_cmd

NO_CANVAS = "drawPlan = drawAlt = drawSigma = drawTimeline = () => {};"
PARTS = {"all": "", "values": NO_CANVAS, "canvases": "showValues = () => {};",
         "none": NO_CANVAS + " showValues = () => {};"}
# Draw the replay's frames in order, as live: render() of each, then wait for its paint.
DRAW = """
const [start, n, done] = [arguments[0], arguments[1], arguments[arguments.length - 1]];
const frames = replay.frames, tracks = replay.tracks;
replay = null;   // render() as live (bounds grown, not reset per frame)
let i = 0;
const step = () => {
  if (i >= n) return done(i);
  const f = frames[(start + i++) % frames.length];
  render(f, cut(tracks, f.t));
  requestAnimationFrame(() => setTimeout(step, 0));
};
step();
"""


def browser_cpu(browser) -> float:
    return sum(c for pid in descendants(browser.service.process.pid) if (c := cpu_seconds(pid)) is not None)


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--run-dir", help="a run directory of roost up (default: fly sitl_short once)")
    ap.add_argument("--repeat", type=int, default=3)
    ap.add_argument("--parts", default=",".join(PARTS))
    args = ap.parse_args()
    parts = args.parts.split(",")
    if not set(parts) <= set(PARTS):
        raise SystemExit(f"--parts: a list of {', '.join(PARTS)}, got {args.parts!r}")
    with tempfile.TemporaryDirectory() as tmp:
        run_dir = Path(args.run_dir) if args.run_dir else Path(tmp) / "run"
        if not args.run_dir:
            subprocess.run(roost_cmd() + ["up", str(ROOT / "tests/scenarios/sitl_short.yaml"), "--speedup", "max",
                                          "--free-ports", "--run-dir", str(run_dir)],
                           check=True, stdout=subprocess.DEVNULL, env=dict(os.environ, ROOST_RUN=f"benchpage-{os.getpid()}"))
        port = free_port(kind=socket.SOCK_STREAM)
        server = subprocess.Popen(roost_cmd() + ["web", str(run_dir), "--port", str(port), "--duration", "900"],
                                  stdout=subprocess.DEVNULL)
        print(f"load average {os.getloadavg()[0]:.2f}; frames of the replay of {run_dir}", flush=True)
        results: dict[str, list[float]] = {p: [] for p in parts}
        try:
            with chromium() as browser:
                url = f"http://127.0.0.1:{port}/?open=0"
                if not wait_http(url, 60):
                    raise SystemExit(f"roost web: nothing answers at {url}")
                browser.set_script_timeout(600)
                for rnd in range(args.repeat):
                    for part in parts:
                        browser.get(url)
                        if not wait_for(lambda: browser.execute_script("return replay && replay.frames.length"), 60):
                            raise SystemExit("the page did not open the run directory")
                        browser.execute_script(PARTS[part])
                        n = browser.execute_script("return replay.frames.length")
                        time.sleep(1.0)   # the page's own loading done
                        c0 = browser_cpu(browser)
                        drawn = browser.execute_async_script(DRAW, 0, n)
                        per = (browser_cpu(browser) - c0) / drawn
                        results[part].append(per)
                        print(f"  round {rnd + 1} {part:<9} {drawn} frames, Chromium {per * 1000:.1f} ms of CPU per "
                              f"frame; load {os.getloadavg()[0]:.2f}", flush=True)
        finally:
            server.terminate()
            server.wait(10)
    for part in parts:
        print(f"{part:<9} median {statistics.median(results[part]) * 1000:.1f} ms of Chromium's CPU per drawn frame")
    print(f"load average {os.getloadavg()[0]:.2f}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
