"""Scenario loading: the standard files load; every kind of bad input names its key (docs/scenario.md)."""

import copy
import subprocess

import numpy as np
import pytest
import yaml

from roost import scenario
from tests.support import SCENARIOS, roost_cmd


def _raw():
    return yaml.safe_load((SCENARIOS / "scenario1.yaml").read_text())


@pytest.mark.parametrize("k,sig,n", [(1, (2.7, 2.7, 1.2, 0.02), 50), (2, (3, 3, 2, 0.05), 50),
                                     (3, (2.7, 2.7, 1.2, 0.02), 150)])
def test_standard_scenarios_are_the_problem_sets(k, sig, n):
    s = scenario.load(SCENARIOS / f"scenario{k}.yaml")
    assert s.history.samples == n
    assert np.allclose(s.history.noise_std.vector, sig)
    assert np.allclose(s.drone.position, [13, 12, 112]) and np.allclose(s.drone.velocity, 0)
    assert s.drone.drag == 0.1 and s.aircraft.pad_offset == 4.0
    assert np.allclose(s.drone.gps.noise_cov, np.diag([1, 1, 0.8]))
    assert np.allclose(s.drone.initial_cov.position, [0.9, 0.8, 0.5])
    assert np.allclose(s.drone.initial_cov.velocity, [0.2, 0.2, 0.2])


def _set(raw, dotted, value):
    node = raw
    *path, last = dotted.split(".")
    for p in path:
        node = node[p]
    if value is _DELETE:
        del node[last]
    else:
        node[last] = value


_DELETE = object()

BAD = [
    ("aircraft.speed", -3, "aircraft.speed: must be > 0, got -3"),
    ("aircraft.radius", 0, "aircraft.radius: must be non-zero"),
    ("aircraft.speed", "fast", "aircraft.speed: must be a number"),
    ("aircraft.wingspan", 12.0, "aircraft.wingspan: unknown key"),
    ("history.samples", _DELETE, "history.samples: missing"),
    ("history.samples", 3, "history.samples: must be in [4, 100000]"),
    ("history.samples", 50.5, "history.samples: must be an integer"),
    ("history.t_comms_loss", -1.0, "history.t_comms_loss: must be > 0"),
    ("history.noise_std.psi", -0.1, "history.noise_std.psi: must be >= 0"),
    ("drone.model", "blimp", "drone.model: must be one of point_mass, octocopter"),
    ("drone.position", [1, 2], "drone.position: must be a list of 3 numbers"),
    ("drone.gps.noise_cov", [[1, 0, 0], [0, -1, 0], [0, 0, 1]], "drone.gps.noise_cov: must be positive definite"),
    ("drone.gps.noise_cov", [[1, 0.5, 0], [0, 1, 0], [0, 0, 1]], "drone.gps.noise_cov: must be symmetric"),
    ("mission.t_battery_low", 100.0, "mission.t_battery_low: must be >= history.t_comms_loss"),
    ("sim.physics_rate_hz", 210, "sim.physics_rate_hz: must be a multiple of sim.control_rate_hz"),
    ("sim.duration", float("nan"), "sim.duration: must be finite"),
    ("seed", True, "seed: must be an integer"),
    ("history.jitter", "0.1", "history.jitter: must be a number, got '0.1'"),
    ("drone.gps.noise_cov", [[1, 0, 0], [0, 1, 0]], "drone.gps.noise_cov: must be a 3×3 list of lists, got"),
    ("drone.gps.noise_cov", [[1, 0, 0], [0, 1], [0, 0, 1]], "drone.gps.noise_cov[1]: must be a list of 3 numbers"),
    ("drone.gps.dropouts", [[5.0, 2.0]], "drone.gps.dropouts[0]: end must be > start, got [5.0, 2.0]"),
    ("drone.gps.dropouts", [[-1.0, 2.0]], "drone.gps.dropouts[0][0]: must be >= 0, got -1.0"),
    ("wind", None, "wind: must be a mapping, got NoneType"),
    ("source", "elsewhere.yaml", "source: unknown key"),
    ("aircraft.model", 3, "aircraft.model: must be a non-empty string, got 3"),
]


@pytest.mark.parametrize("key,value,message", BAD, ids=[b[0] + "=" + repr(b[1])[:12] for b in BAD])
def test_bad_values_name_their_key(key, value, message):
    raw = copy.deepcopy(_raw())
    _set(raw, key, value)
    with pytest.raises(scenario.ScenarioError) as exc:
        scenario.parse(raw, "x.yaml")
    text = str(exc.value)
    assert text.startswith("x.yaml: ") and message in text and "\n" not in text


def test_not_a_mapping_and_not_yaml(tmp_path):
    with pytest.raises(scenario.ScenarioError, match="must be a mapping"):
        scenario.parse([1, 2], "x.yaml")
    p = tmp_path / "broken.yaml"
    p.write_text("name: [unclosed\n")
    with pytest.raises(scenario.ScenarioError, match="not valid YAML"):
        scenario.load(p)
    with pytest.raises(scenario.ScenarioError, match="cannot read"):
        scenario.load(tmp_path / "absent.yaml")


@pytest.mark.parametrize("path", sorted(SCENARIOS.glob("*.yaml")), ids=lambda p: p.name)
def test_every_scenario_round_trips_through_to_dict(path):
    # to_dict leaves out what equals its default; the tree it writes parses to the same scenario
    s = scenario.load(path)
    tree = scenario.to_dict(s)
    again = scenario.parse(yaml.safe_load(yaml.safe_dump(tree)), str(path))
    assert scenario.to_dict(again) == tree and again.aircraft == s.aircraft and again.guidance == s.guidance
    assert again.drone.target_sensor == s.drone.target_sensor and again.history == s.history
    if s.aircraft.model == "circle":
        assert "model" not in tree["aircraft"]


def test_round_trip_through_to_dict():
    s = scenario.load(SCENARIOS / "scenario2.yaml")
    again = scenario.parse(yaml.safe_load(yaml.safe_dump(scenario.to_dict(s))), "again")
    assert again.aircraft == s.aircraft and again.history == s.history and again.sim == s.sim
    assert np.array_equal(again.drone.gps.noise_cov, s.drone.gps.noise_cov)


def test_cli_bad_scenario_is_one_line_and_exit_2(tmp_path):
    raw = _raw()
    raw["aircraft"]["speed"] = -3
    p = tmp_path / "x.yaml"
    p.write_text(yaml.safe_dump(raw))
    res = subprocess.run(roost_cmd() + ["history", str(p), "-o", str(tmp_path / "h.csv")],
                         capture_output=True, text=True, timeout=60)
    assert res.returncode == 2
    assert res.stderr.strip().count("\n") == 0
    assert "aircraft.speed: must be > 0, got -3" in res.stderr
