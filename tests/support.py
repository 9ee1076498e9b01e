"""What the tests share that is not a fixture: the repository's paths and the `roost` command."""

import multiprocessing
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


# Helper processes (forgers, floods) start from a fork server: forking the test process itself, which
# runs threads (Zenoh's, the test runner's), could deadlock the child, and warns from Python 3.12 on.
# Their events and shared counters must come from this same context.
PROCESSES = multiprocessing.get_context("forkserver")


def _announce_and_run(started, target, args) -> None:
    started.set()
    target(*args)


def start_process(target, *args, timeout: float = 60.0):
    """``target(*args)`` in a daemon process of its own (``target`` importable by name); returns the
    process once the child has imported what it needs and entered ``target``."""
    started = PROCESSES.Event()
    proc = PROCESSES.Process(target=_announce_and_run, args=(started, target, args), daemon=True)
    proc.start()
    assert started.wait(timeout), f"{target.__name__} did not start within {timeout} s"
    return proc

