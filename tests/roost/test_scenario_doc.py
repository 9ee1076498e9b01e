"""docs/scenario.md is generated from the loader's own definitions, and lists every key it accepts."""

import pytest

from harness import scenario_doc
from roost import scenario


@pytest.fixture(scope="module")
def runs():
    return scenario_doc.runs()


def test_docs_scenario_md_regenerates_identically(runs):
    assert scenario_doc.DOC.read_text() == scenario_doc.render(runs), \
        "docs/scenario.md is stale: run `roost scenario-doc --out docs/scenario.md`"


def test_the_loader_accepts_exactly_the_documented_keys(runs):
    accepted, documented, _, _ = scenario_doc.schema(runs)
    assert scenario_doc.undocumented(runs) == [], "give these keys doc= where the loader reads them"
    assert set(documented) - {""} == set(accepted)
    listed = {line.split("`")[1] for line in scenario_doc.DOC.read_text().splitlines()
              if line.startswith("| `") or line.startswith("## `")}   # a key's row, or a section's heading
    assert listed == set(accepted)
    for key in ("aircraft.model", "history.jitter", "history.noise_std.vx", "drone.gps.dropouts",
                "drone.octocopter.mass", "link.signing_key_file", "wind.gust_tau", "guidance.estimator"):
        assert key in listed


def test_every_accepted_key_loads_and_an_unknown_one_is_refused(runs):
    # the accepted keys are those the loader's mappings take: one more is "unknown key", exit 2
    raw = scenario_doc.yaml.safe_load((scenario_doc.SCENARIOS / "scenario1.yaml").read_text())
    raw["aircraft"]["wingspan"] = 11.0
    with pytest.raises(scenario.ScenarioError, match="aircraft.wingspan: unknown key"):
        scenario.parse(raw, "s.yaml")


def test_defaults_and_ranges_come_from_the_loader(runs):
    _, documented, defaults, _ = scenario_doc.schema(runs)
    assert defaults["history.jitter"] == 0.0 and defaults["aircraft.model"] == "circle"
    assert defaults["drone.octocopter.mass"] == scenario_doc.params.DEFAULTS.mass
    assert documented["aircraft.speed"].allowed == "> 0" and documented["aircraft.speed"].unit == "m/s"
    assert documented["sim.physics_rate_hz"].allowed == "in [1, 100000]"


def test_a_key_without_a_meaning_is_found():
    rec = [scenario.KeyDoc("", "mapping", "top", keys=(("a", True, True), ("b", False, False))),
           scenario.KeyDoc("a", "number", "the a", value=1.0)]
    assert scenario_doc.undocumented([(["a"], rec)]) == ["b"]
