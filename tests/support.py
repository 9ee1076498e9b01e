"""What the tests share that is not a fixture: the repository's paths and the `roost` command."""

import sys
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
SCENARIOS = ROOT / "scenarios"


def roost_cmd() -> list[str]:
    """The `roost` console script of the environment running the tests."""
    exe = Path(sys.executable).with_name("roost")
    return [str(exe)] if exe.exists() else [sys.executable, "-m", "harness.cli"]


def wait_until(condition, timeout: float, poll: float = 0.02) -> bool:
    """Poll ``condition()`` until it holds or ``timeout`` wall seconds pass; whether it held."""
    deadline = time.monotonic() + timeout
    while not condition():
        if time.monotonic() >= deadline:
            return False
        time.sleep(poll)
    return True
