import pytest

from tests.support import ROOT, SCENARIOS, roost_cmd  # noqa: F401 — for tests that still import them from here


@pytest.fixture
def scenario1():
    from roost import scenario
    return scenario.load(SCENARIOS / "scenario1.yaml")
