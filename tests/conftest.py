import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parent.parent
SCENARIOS = ROOT / "scenarios"


@pytest.fixture
def scenario1():
    from roost import scenario
    return scenario.load(SCENARIOS / "scenario1.yaml")


def roost_cmd() -> list[str]:
    """The `roost` console script of the environment running the tests."""
    exe = Path(sys.executable).with_name("roost")
    return [str(exe)] if exe.exists() else [sys.executable, "-m", "harness.cli"]
