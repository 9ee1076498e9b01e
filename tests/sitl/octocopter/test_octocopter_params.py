"""The drone.octocopter block: defaults, and errors that name the key."""

import copy

import pytest
import yaml

from roost import scenario
from sitl.octocopter import params
from tests.support import SCENARIOS


def test_model_octocopter_alone_is_valid():
    raw = yaml.safe_load((SCENARIOS / "scenario1.yaml").read_text())
    raw["drone"]["model"] = "octocopter"
    raw["drone"].pop("octocopter", None)
    scn = scenario.parse(raw, "s.yaml")
    p = params.parse(scn.drone.octocopter, scn.source)
    assert p == params.DEFAULTS
    # Thrust margin: the scenario's 8 m/s² horizontal command plus gravity fits with room to steer.
    need = p.mass * (8.0 ** 2 + 9.81 ** 2) ** 0.5
    assert need < 0.7 * p.max_thrust


def test_values_are_taken():
    p = params.parse({"mass": 2.0, "inertia": [0.03, 0.03, 0.05], "frame": "x", "controller": "passivity",
                      "estimator_order": 3, "thrust_coefficient": 5e-6}, "s.yaml")
    assert (p.mass, p.inertia, p.frame, p.controller, p.estimator_order) == (2.0, (0.03, 0.03, 0.05), "x", "passivity", 3)


@pytest.mark.parametrize("raw,msg", [
    ({"mass": -1}, "s.yaml: drone.octocopter.mass: must be > 0, got -1"),
    ({"mass": "heavy"}, "s.yaml: drone.octocopter.mass: must be a number, got 'heavy'"),
    ({"rotors": 6}, "s.yaml: drone.octocopter.rotors: unknown key"),
    ({"frame": "hexa"}, "s.yaml: drone.octocopter.frame: must be one of plus, x, got 'hexa'"),
    ({"controller": "pid"}, "s.yaml: drone.octocopter.controller: must be one of"),
    ({"inertia": [1, 2]}, "s.yaml: drone.octocopter.inertia: must be a list of 3 numbers"),
    ({"inertia": [0.01, 0.01, 0.5]}, "s.yaml: drone.octocopter.inertia: must satisfy the triangle inequality"),
    ({"ground_clip": 0.25}, "s.yaml: drone.octocopter.ground_clip: must be > 0.25"),
    ({"omega_min": 1200}, "s.yaml: drone.octocopter.omega_min: must be < omega_max"),
    ({"thrust_coefficient": 1e-6}, "s.yaml: drone.octocopter.thrust_coefficient: gives 8 N at omega_max"),
    ({"rotor_radius": 0.2}, "s.yaml: drone.octocopter.rotor_radius: must be < arm_length"),
    ({"estimator_order": 0}, "s.yaml: drone.octocopter.estimator_order: must be in [1, 200], got 0"),
    ({"estimator_order": 1.5}, "s.yaml: drone.octocopter.estimator_order: must be an integer"),
    ({"rate_hz": True}, "s.yaml: drone.octocopter.rate_hz: must be an integer"),
    ([1, 2], "s.yaml: drone.octocopter: must be a mapping"),
])
def test_bad_values_name_the_key(raw, msg):
    with pytest.raises(scenario.ScenarioError) as e:
        params.parse(copy.deepcopy(raw), "s.yaml")
    assert str(e.value).startswith(msg)
    assert "\n" not in str(e.value)


def test_vehicle_from_scenario_uses_its_drag_and_block(scenario1):
    from dataclasses import replace

    from sitl.octocopter.vehicle import from_scenario

    scn = replace(scenario1, drone=replace(scenario1.drone, model="octocopter", octocopter={"mass": 1.8}))
    v = from_scenario(scn)
    assert v.params.mass == 1.8 and v.drag == scn.drone.drag
    assert v.position == pytest.approx(scn.drone.position)
    bad = replace(scn, drone=replace(scn.drone, octocopter={"mass": 0}))
    with pytest.raises(scenario.ScenarioError, match="drone.octocopter.mass: must be > 0"):
        from_scenario(bad)
