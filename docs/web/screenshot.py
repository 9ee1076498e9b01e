"""The screenshot of the README and docs/web.md: the live page of a real `roost up --web` run, taken
by headless Chromium mid-flight (not a replay).

It starts `roost up SCENARIO --speedup 2 --free-ports --web 0`, opens the page in Debian's headless
Chromium (tests/browser_support.py, as the tests do), waits until the page shows the phase ``--phase``
(default descent: both tracks, the broadcasts, the predicted path with its σ widening since comms
loss, the drone filter's σ, the predicted pad and the rendezvous), saves the page as a PNG of 256
colours (small enough to commit) and stops the run. It prints the sim time and phase the page showed.

    .venv/bin/python docs/web/screenshot.py [--scenario scenarios/scenario1.yaml] [--speedup 2]
        [--phase descent] [--out docs/web/live.png]
"""

from __future__ import annotations

import argparse
import io
import os
import signal
import subprocess
import sys
import tempfile
from pathlib import Path

ROOT = Path(__file__).resolve().parents[2]
sys.path.insert(0, str(ROOT))

from tests.browser_support import chromium, data, wait_for, wait_http  # noqa: E402
from tests.support import roost_cmd  # noqa: E402


def save_small(png: bytes, out: str) -> None:
    """The screenshot with a palette of 256 colours: the page is flat colours and thin lines."""
    from PIL import Image
    Image.open(io.BytesIO(png)).convert("RGB").quantize(256, method=Image.Quantize.FASTOCTREE).save(
        out, optimize=True)


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--scenario", default=str(ROOT / "scenarios" / "scenario1.yaml"))
    ap.add_argument("--speedup", default="2")
    ap.add_argument("--phase", default="descent", help="take it once the page shows this phase")
    ap.add_argument("--out", default=str(ROOT / "docs" / "web" / "live.png"))
    args = ap.parse_args()
    with tempfile.TemporaryDirectory() as tmp:
        up = subprocess.Popen(roost_cmd() + ["up", args.scenario, "--speedup", args.speedup, "--free-ports",
                                             "--web", "0", "--run-dir", f"{tmp}/run"],
                              stdout=subprocess.PIPE, stderr=subprocess.DEVNULL, text=True, start_new_session=True)
        try:
            url = next((line.split()[-1] for line in up.stdout if line.startswith("roost up: web page at")), None)
            if url is None or not wait_http(url):
                print(f"screenshot: no web page from roost up ({url})", file=sys.stderr)
                return 1
            with chromium() as browser:
                browser.get(url)
                shown = wait_for(lambda: (v := data(browser)).get("phase") == args.phase
                                 and v.get("predictionN") not in (None, "", "0") and v, 900, 0.2)
                if not shown:
                    print(f"screenshot: the page never showed phase {args.phase!r}", file=sys.stderr)
                    return 1
                save_small(browser.get_screenshot_as_png(), args.out)
        finally:
            if up.poll() is None:
                os.killpg(up.pid, signal.SIGTERM)   # roost up stops its processes and the page's server
            up.wait(60)
    print(f"screenshot: {args.out}, live at sim t = {float(shown['t']):.1f} s, phase {shown['phase']}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
