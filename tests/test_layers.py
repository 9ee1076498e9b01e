"""Layers read bottom-up: the shared base imports nothing above it, and nothing imports the composer.

roost/            the shared base (frames, circle, scenario, wire, udp, bus, signing, ...)
sitl/ guidance_service/ gcs/   the vehicles, the drone's brain, the ground station: import the base
harness/          what composes them all (the `roost` command, launcher, in-process mission, campaigns)

Every import statement is read from the source (top level or inside a function alike), so a lazy
import that runs the wrong way fails too.
"""
import ast
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parent.parent
BASE = "roost"
MIDDLE = ("sitl", "guidance_service", "gcs")
TOP = "harness"


def _modules(package):
    return sorted((ROOT / package).rglob("*.py"))


def _imported(path):
    """Top-level package names of everything the module imports (relative imports stay inside it)."""
    tree = ast.parse(path.read_text(), filename=str(path))
    for node in ast.walk(tree):
        if isinstance(node, ast.Import):
            for alias in node.names:
                yield node.lineno, alias.name.split(".")[0]
        elif isinstance(node, ast.ImportFrom) and node.level == 0 and node.module:
            yield node.lineno, node.module.split(".")[0]


def _violations(package, forbidden):
    return [f"{path.relative_to(ROOT)}:{line} imports {name}"
            for path in _modules(package) for line, name in _imported(path) if name in forbidden]


def test_the_packages_exist():
    for package in (BASE, *MIDDLE, TOP):
        assert _modules(package), package


def test_the_shared_base_imports_nothing_above_it():
    assert _violations(BASE, {*MIDDLE, TOP}) == []


@pytest.mark.parametrize("package", MIDDLE)
def test_nothing_below_imports_the_composer(package):
    assert _violations(package, {TOP}) == []


def test_the_checker_sees_an_upward_import(tmp_path):
    bad = tmp_path / "bad.py"
    bad.write_text("import math\n\ndef f():\n    from sitl.world import DroneWorld\n    import harness.cli\n")
    assert [name for _, name in _imported(bad)] == ["math", "sitl", "harness"]
