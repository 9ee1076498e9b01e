"""A scenario as the `roost` commands load it: the file's schema (roost.scenario), then what only the
vehicles' own models can check (a JSBSim airframe's stall and top level speeds), so that a scenario no
vehicle can fly is bad input, exit 2, before any process starts."""

from __future__ import annotations

from pathlib import Path
from typing import Any

from roost import scenario
from roost.scenario import Scenario
from sitl.jsbsim_aircraft import airframe


def load(path: str | Path) -> Scenario:
    return checked(scenario.load(path), str(path))


def parse(raw: Any, source: str = "<memory>") -> Scenario:
    return checked(scenario.parse(raw, source), source)


def checked(scn: Scenario, source: str) -> Scenario:
    airframe.check(scn, source)
    return scn
