import pytest

from tests.support import SCENARIOS


@pytest.fixture
def scenario1():
    from roost import scenario
    return scenario.load(SCENARIOS / "scenario1.yaml")
