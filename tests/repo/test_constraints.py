"""constraints.txt pins every dependency pyproject.toml declares, inside its range, and the venv running
the suite is the one it pins (./bootstrap installs with it; tools/lock regenerates it)."""

import tomllib
from importlib import metadata

import pytest
from packaging.markers import Marker
from packaging.requirements import Requirement
from packaging.utils import canonicalize_name
from packaging.version import Version

from tests.support import ROOT

RELOCK = "run tools/lock after changing pyproject.toml's dependencies"


def _declared() -> list[Requirement]:
    project = tomllib.loads((ROOT / "pyproject.toml").read_text())["project"]
    reqs = [Requirement(r) for r in project["dependencies"]]
    reqs += [Requirement(r) for extra in project.get("optional-dependencies", {}).values() for r in extra]
    # An extra may name another of the project's own ("roost[web]"): its packages are listed there.
    own = canonicalize_name(project["name"])
    return [r for r in reqs if canonicalize_name(r.name) != own
            and (r.marker is None or r.marker.evaluate({"extra": ""}))]


def _pins(text: str) -> dict[str, Version]:
    """{canonical name: version} of the lines of a constraints file that apply to this interpreter."""
    pins = {}
    for n, line in enumerate(text.splitlines(), 1):
        line = line.split("#", 1)[0].strip()
        if not line:
            continue
        spec, _, marker = line.partition(";")
        if marker.strip() and not Marker(marker.strip()).evaluate():
            continue
        req = Requirement(spec)
        (pin,) = req.specifier   # exactly one ==
        assert pin.operator == "==", f"constraints.txt:{n}: {line!r} is not an exact pin"
        pins[canonicalize_name(req.name)] = Version(pin.version)
    return pins


PINS = _pins((ROOT / "constraints.txt").read_text())


@pytest.mark.parametrize("req", _declared(), ids=str)
def test_every_dependency_is_pinned_inside_its_range(req):
    pin = PINS.get(canonicalize_name(req.name))
    assert pin is not None, f"{req.name} is not in constraints.txt: {RELOCK}"
    assert req.specifier.contains(pin, prereleases=True), f"constraints.txt pins {req.name} {pin}, outside {req}: {RELOCK}"


@pytest.mark.parametrize("req", _declared(), ids=str)
def test_the_venv_has_the_pinned_version(req):
    installed = Version(metadata.version(req.name))
    assert installed == PINS[canonicalize_name(req.name)], \
        f"{req.name} {installed} is installed, constraints.txt pins {PINS[canonicalize_name(req.name)]}: run ./bootstrap"


def test_the_pin_reader_refuses_ranges_and_honours_markers():
    assert _pins('numpy==2.0.1\nscipy==1.0 ; python_version < "3"\n# a comment\n') == {"numpy": Version("2.0.1")}
    with pytest.raises(AssertionError, match="not an exact pin"):
        _pins("numpy>=2\n")
