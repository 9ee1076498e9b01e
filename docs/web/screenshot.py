"""The screenshot of docs/web.md: scenario 1 under `roost up --speedup 4 --web 0`, photographed by
headless Chromium mid-descent (the prediction's σ band, both tracks, the drone's σ, the phase).

    .venv/bin/python docs/web/screenshot.py [--scenario scenarios/scenario1.yaml] [--out docs/web/live.png]
"""

from __future__ import annotations

import argparse
import subprocess
import sys
import tempfile
from pathlib import Path

ROOT = Path(__file__).resolve().parents[2]
sys.path.insert(0, str(ROOT))

from tests.browser_support import chromium, data, wait_for, wait_http  # noqa: E402


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--scenario", default=str(ROOT / "scenarios" / "scenario1.yaml"))
    ap.add_argument("--out", default=str(ROOT / "docs" / "web" / "live.png"))
    ap.add_argument("--speedup", default="4")
    ap.add_argument("--phase", default="descent", help="photograph once the page shows this phase")
    args = ap.parse_args()
    roost = str(Path(sys.executable).with_name("roost"))
    with tempfile.TemporaryDirectory() as tmp:
        up = subprocess.Popen([roost, "up", args.scenario, "--free-ports", "--web", "0", "--speedup", args.speedup,
                               "--run-dir", f"{tmp}/run"], stdout=subprocess.PIPE, text=True)
        try:
            url = up.stdout.readline().split()[-1]
            if not wait_http(url):
                print(f"screenshot: nothing answers at {url}", file=sys.stderr)
                return 1
            with chromium() as browser:
                browser.get(url)
                if not wait_for(lambda: data(browser).get("phase") == args.phase, 600):
                    print(f"screenshot: the page never showed phase {args.phase}", file=sys.stderr)
                    return 1
                wait_for(lambda: False, 3.0)    # a few seconds into the phase
                browser.save_screenshot(args.out)
        finally:
            up.terminate()
            up.wait(60)
    print(f"screenshot: {args.out}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
