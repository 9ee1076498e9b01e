"""docs/scenario.md and the JSON Schema are generated from the keys' declaration: every declared key
is on the page with its meaning, every scenario file passes the schema, and the schema refuses what
the loader refuses."""

import copy
import json
import subprocess
import typing

import jsonschema
import pytest
import yaml

from harness import scenario_doc
from roost import scenario, schema
from sitl.octocopter import params
from tests.support import ROOT, SCENARIOS, roost_cmd

FILES = sorted(SCENARIOS.glob("*.yaml")) + sorted((ROOT / "tests" / "scenarios").glob("*.yaml"))


@pytest.fixture(scope="module")
def js():
    return scenario_doc.json_schema()


def test_docs_scenario_md_regenerates_identically(js):
    assert scenario_doc.DOC.read_text() == scenario_doc.render(js), \
        "docs/scenario.md is stale: run `roost scenario-doc --out docs/scenario.md`"


def test_every_declared_key_is_on_the_page_with_its_meaning(js):
    # the dataclasses' own fields, walked without pydantic, against the page's rows and headings
    declared = set(schema.keys(scenario.Scenario))
    declared |= {f"drone.octocopter.{k}" for k in schema.keys(params.OctocopterParams)}
    listed = {line.split("`")[1] for line in scenario_doc.DOC.read_text().splitlines()
              if line.startswith("| `") or line.startswith("## `")}
    assert listed == declared
    assert scenario_doc.undocumented(js) == []
    assert "source" not in listed   # where a scenario was loaded from is no key of the file
    for key in ("aircraft.model", "history.jitter", "history.noise_std.vx", "drone.gps.dropouts",
                "drone.octocopter.mass", "link.signing_key_file", "wind.gust_tau", "guidance.estimator",
                "drone.target_sensor.kind", "aircraft.jsbsim.hold"):
        assert key in listed


def test_defaults_units_and_ranges_come_from_the_declaration(js):
    rows = {k: p for k, p, _ in scenario_doc.rows(js)}
    assert rows["history.jitter"]["default"] == 0.0 and rows["aircraft.model"]["default"] == "circle"
    assert rows["drone.octocopter.mass"]["default"] == params.DEFAULTS.mass
    assert rows["drone.target_sensor.rate_hz"]["default"] == scenario.TargetSensor().rate_hz
    assert rows["aircraft.speed"]["x-allowed"] == "> 0" and rows["aircraft.speed"]["x-unit"] == "m/s"
    assert rows["aircraft.speed"]["exclusiveMinimum"] == 0
    assert rows["sim.physics_rate_hz"]["x-allowed"] == "in [1, 100000]"
    assert (rows["sim.physics_rate_hz"]["minimum"], rows["sim.physics_rate_hz"]["maximum"]) == (1, 100_000)
    assert rows["aircraft.model"]["enum"] == list(typing.get_args(scenario.AircraftModel))
    assert scenario_doc.kind(js, rows["drone.gps.noise_cov"]) == "3×3 list of lists"
    assert scenario_doc.kind(js, rows["drone.octocopter.inertia"]) == "list of 3 numbers"


def test_a_key_without_a_meaning_is_found():
    js = {"properties": {"a": {"type": "number", "description": "the a"}, "b": {"type": "number"}}}
    assert scenario_doc.undocumented(js) == ["b"]


@pytest.mark.parametrize("path", FILES, ids=[p.name for p in FILES])
def test_every_scenario_file_passes_the_json_schema(js, path):
    jsonschema.Draft202012Validator.check_schema(js)
    raw = yaml.safe_load(path.read_text())
    errors = [e.message for e in jsonschema.Draft202012Validator(js).iter_errors(raw)]
    assert errors == []


BAD = [("aircraft.speed", -3), ("aircraft.radius", 0), ("aircraft.speed", "fast"), ("aircraft.wingspan", 12.0),
       ("history.samples", 3), ("history.samples", 50.5), ("seed", True), ("drone.model", "blimp"),
       ("drone.position", [1, 2]), ("drone.gps.noise_cov", [[1, 0, 0], [0, 1, 0]]), ("history.noise_std.psi", -0.1),
       ("drone.octocopter", {"mass": -1}), ("drone.octocopter", {"rotors": 6}),
       ("drone.target_sensor", {"kind": "lidar"}), ("drone.target_sensor", {"noise_scale": 0}),
       ("aircraft.jsbsim", {"max_bank": 75}), ("wind", {"mean": [50.0, 0, 0]}), ("guidance", {"estimator": "spline"})]


@pytest.mark.parametrize("key,value", BAD, ids=[f"{k}={v!r}"[:40] for k, v in BAD])
def test_the_schema_refuses_what_the_loader_refuses(js, key, value):
    raw = yaml.safe_load((SCENARIOS / "scenario1.yaml").read_text())
    node = raw
    *parents, last = key.split(".")
    for k in parents:
        node = node[k]
    node[last] = copy.deepcopy(value)
    assert not jsonschema.Draft202012Validator(js).is_valid(raw)
    with pytest.raises(scenario.ScenarioError):
        s = scenario.parse(raw, "x.yaml")
        params.parse(s.drone.octocopter, "x.yaml")


def test_cli_writes_the_schema(tmp_path, js):
    out = tmp_path / "scenario.schema.json"
    res = subprocess.run(roost_cmd() + ["scenario-schema", "--out", str(out)], capture_output=True, text=True,
                         timeout=60)
    assert res.returncode == 0, res.stderr
    assert json.loads(out.read_text()) == json.loads(json.dumps(js))
    res = subprocess.run(roost_cmd() + ["scenario-schema", "--out", str(tmp_path / "absent" / "s.json")],
                         capture_output=True, text=True, timeout=60)
    assert res.returncode == 2 and res.stderr.strip().count("\n") == 0 and "cannot write" in res.stderr
