"""What one drawn frame of the live page costs the browser: Chromium's CPU seconds (all its
processes, and by kind of process, /proc) per frame, the page drawing the frames of a recorded run
one after the other as it draws live ones (each painted before the next), whole and in parts.

The frames are those of the replay of a run directory (gcs.web_state.replay: the state the live
server folds, a frame every 0.5 s of sim time), the tracks cut at each frame's time, served by
`roost web RUN_DIR`. Parts (``--parts``): ``all`` (what a live page does), ``values`` (the texts,
data-* attributes and lists only), ``canvases`` (the four canvases only), ``none`` (the frame taken
and nothing drawn: the floor), ``one-text`` and ``one-pixel`` (one text, or one pixel of each canvas:
what a frame costs whatever it draws).

    .venv/bin/python bench/bench_page.py [--run-dir RUN_DIR] [--repeat 3] [--parts all,values,canvases,none]
        [--baseline CHECKOUT]

Without ``--run-dir`` it flies tests/scenarios/sitl_short.yaml once (`roost up --speedup max`) first.
``--baseline`` also measures the page of another checkout of the repository (its `roost web`, run
from there with this environment's Python), interleaved with this one's part by part, so that both
see the same load.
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
# one-text: one text of the side panel rewritten, nothing else; one-pixel: one pixel of each canvas
# (what any frame costs the browser, whatever it draws)
PIXEL = "const _px = (id) => () => $(id).getContext('2d').fillRect(0, 0, 1, 1);"
PARTS = {"all": "", "values": NO_CANVAS, "canvases": "showValues = () => {};",
         "none": NO_CANVAS + " showValues = () => {};",
         "one-text": NO_CANVAS + " showValues = (f) => setText('v-t', fmt(f.t, 2) + ' s');",
         "one-pixel": PIXEL + " showValues = () => {}; drawPlan = _px('plan'); drawAlt = _px('alt');"
                      " drawSigma = _px('sigma'); drawTimeline = _px('timeline');"}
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


def browser_cpu(browser) -> dict[str, float]:
    """CPU seconds of the browser's processes so far, by kind: Chromium's --type (renderer, gpu-process,
    utility, ...; "browser" for its main process, "driver" for chromedriver)."""
    out: dict[str, float] = {}
    for pid in descendants(browser.service.process.pid):
        try:   # Chromium rewrites its command line with spaces between the arguments
            argv = Path(f"/proc/{pid}/cmdline").read_bytes().replace(b"\0", b" ").decode(errors="replace").split()
        except OSError:
            continue
        kind = "driver" if argv and argv[0].endswith("chromedriver") else next(
            (a.split("=", 1)[1] for a in argv if a.startswith("--type=")), "browser")
        if (c := cpu_seconds(pid)) is not None:
            out[kind] = out.get(kind, 0.0) + c
    return out


def _kinds(kinds: dict[str, float]) -> str:
    """The CPU per frame of the processes that took any, in ms."""
    return ", ".join(f"{k} {v * 1000:.1f}" for k, v in sorted(kinds.items()) if v >= 5e-5)


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--run-dir", help="a run directory of roost up (default: fly sitl_short once)")
    ap.add_argument("--repeat", type=int, default=3)
    ap.add_argument("--parts", default="all,values,canvases,none", help=f"of {','.join(PARTS)}")
    ap.add_argument("--baseline", help="a checkout of the repository whose page is measured too")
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
        pages = {"this": ROOT} | ({"baseline": Path(args.baseline).resolve()} if args.baseline else {})
        servers, urls = [], {}
        for name, checkout in pages.items():
            port = free_port(kind=socket.SOCK_STREAM)
            servers.append(subprocess.Popen(
                [sys.executable, "-m", "harness.cli", "web", str(run_dir), "--port", str(port), "--duration", "1800"],
                cwd=checkout, env=dict(os.environ, PYTHONPATH=str(checkout)), stdout=subprocess.DEVNULL))
            urls[name] = f"http://127.0.0.1:{port}/?open=0"
        print(f"load average {os.getloadavg()[0]:.2f}; frames of the replay of {run_dir}", flush=True)
        results: dict[tuple[str, str], list[float]] = {(n, p): [] for n in pages for p in parts}
        by_kind: dict[tuple[str, str], list[dict]] = {(n, p): [] for n in pages for p in parts}
        try:
            with chromium() as browser:
                for url in urls.values():
                    if not wait_http(url, 60):
                        raise SystemExit(f"roost web: nothing answers at {url}")
                browser.set_script_timeout(600)
                for rnd in range(args.repeat):
                    for part in parts:
                        for name in list(pages)[::1 if rnd % 2 == 0 else -1]:   # which goes first alternates
                            browser.get(urls[name])
                            if not wait_for(lambda: browser.execute_script("return replay && replay.frames.length"), 60):
                                raise SystemExit("the page did not open the run directory")
                            browser.execute_script(PARTS[part])
                            n = browser.execute_script("return replay.frames.length")
                            time.sleep(1.0)   # the page's own loading done
                            c0 = browser_cpu(browser)
                            drawn = browser.execute_async_script(DRAW, 0, n)
                            c1 = browser_cpu(browser)
                            kinds = {k: (c1[k] - c0.get(k, 0.0)) / drawn for k in c1}
                            per = sum(kinds.values())
                            results[name, part].append(per)
                            by_kind[name, part].append(kinds)
                            print(f"  round {rnd + 1} {name:<8} {part:<9} {drawn} frames, Chromium {per * 1000:.1f} ms "
                                  f"of CPU per frame ({_kinds(kinds)}); load {os.getloadavg()[0]:.2f}", flush=True)
        finally:
            for server in servers:
                server.terminate()
                server.wait(10)
    for (name, part), per in results.items():
        kinds = {k: statistics.median(r.get(k, 0.0) for r in by_kind[name, part]) for r in by_kind[name, part] for k in r}
        print(f"{name:<8} {part:<9} median {statistics.median(per) * 1000:.1f} ms of Chromium's CPU per drawn frame "
              f"({', '.join(f'{x * 1000:.1f}' for x in per)}); by process, medians: {_kinds(kinds)}")
    print(f"load average {os.getloadavg()[0]:.2f}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
