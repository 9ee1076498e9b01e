"""The screenshot of docs/web.md: scenario 1 flown by `roost up --speedup max`, its run directory
opened by `roost web` in headless Chromium at its last frame (both tracks, the broadcasts, the
prediction's σ against time, the drone's σ, the phase, the events and the verdict).

    .venv/bin/python docs/web/screenshot.py [--scenario scenarios/scenario1.yaml | --run-dir DIR] [--out docs/web/live.png]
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
    ap.add_argument("--run-dir", help="photograph this run directory of roost up instead of flying one")
    args = ap.parse_args()
    roost = str(Path(sys.executable).with_name("roost"))
    with tempfile.TemporaryDirectory() as tmp:
        run_dir = args.run_dir or f"{tmp}/run"
        if not args.run_dir:
            subprocess.run([roost, "up", args.scenario, "--free-ports", "--speedup", "max", "--run-dir", run_dir],
                           check=False, capture_output=True)
        web = subprocess.Popen([roost, "web", run_dir, "--port", "0", "--duration", "600"],
                               stdout=subprocess.PIPE, text=True)
        try:
            url = web.stdout.readline().split()[-1]
            if not wait_http(url):
                print(f"screenshot: nothing answers at {url}", file=sys.stderr)
                return 1
            with chromium() as browser:
                browser.set_script_timeout(300)
                browser.get(url)
                if not wait_for(lambda: data(browser).get("t"), 300):
                    print("screenshot: the replay did not load", file=sys.stderr)
                    return 1
                browser.save_screenshot(args.out)
        finally:
            web.terminate()
            web.wait(30)
    print(f"screenshot: {args.out}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
