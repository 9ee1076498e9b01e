"""Layers read bottom-up: the shared base imports nothing above it, and nothing imports the composer.

roost/            the shared base (frames, circle, scenario, wire, udp, bus, signing, ...)
sitl/ guidance_service/ gcs/   the vehicles, the drone's brain, the ground station: import the base
harness/          what composes them all (the `roost` command, launcher, in-process mission, campaigns)

Every import statement is read from the source (top level or inside a function alike), so a lazy
import that runs the wrong way fails too.
"""
import ast

import pytest
from tests.support import ROOT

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


# --- each room holds what its name says ----------------------------------------------------------

def _module_name(path):
    parts = path.relative_to(ROOT).with_suffix("").parts
    return ".".join(parts[:-1] if parts[-1] == "__init__" else parts)


def _graph():
    """Module → the project's modules it imports (``from pkg import mod`` counts as ``pkg.mod``)."""
    modules = {_module_name(p): p for pkg in (BASE, *MIDDLE, TOP) for p in _modules(pkg)}
    graph = {}
    for name, path in modules.items():
        deps = set()
        for node in ast.walk(ast.parse(path.read_text(), filename=str(path))):
            if isinstance(node, ast.Import):
                deps |= {a.name for a in node.names}
            elif isinstance(node, ast.ImportFrom) and node.level == 0 and node.module:
                deps |= {f"{node.module}.{a.name}" for a in node.names} | {node.module}
        graph[name] = {d for d in deps if d in modules and d != name}
    return graph


def test_the_house_has_no_import_circle():
    graph, state, circles = _graph(), {}, []

    def visit(node, stack):
        state[node] = "open"
        for dep in sorted(graph[node]):
            if state.get(dep) == "open":
                circles.append(" -> ".join(stack[stack.index(dep):] + [dep]))
            elif dep not in state:
                visit(dep, stack + [dep])
        state[node] = "done"

    for node in sorted(graph):
        if node not in state:
            visit(node, [node])
    assert circles == []


def test_the_shared_base_holds_only_what_two_rooms_share():
    """A module of roost/ is used, directly or through other roost/ modules, by at least two of
    sitl/, guidance_service/, gcs/ and harness/; what one room alone uses lives in that room."""
    graph = _graph()
    users = {m: set() for m in graph if m.split(".")[0] == BASE and m != BASE}
    for m, deps in graph.items():
        room = m.split(".")[0]
        if room != BASE:
            for d in deps & users.keys():
                users[d].add(room)
    changed = True
    while changed:       # what a shared module needs is shared by its users
        changed = False
        for m in users:
            for d in graph[m] & users.keys():
                if not users[m] <= users[d]:
                    users[d] |= users[m]
                    changed = True
    lonely = {m: sorted(r) for m, r in users.items() if len(r) < 2}
    assert lonely == {}, f"roost/ modules that fewer than two rooms use: {lonely}"


# The suite mirrors the packages: a test of sitl/octocopter/ lives in tests/sitl/octocopter/, and so
# on; tests/system/ holds whole runs (the real processes on loopback, outside clients, attackers) and
# tests/repo/ the repository's own rules. Only support modules and fixtures sit at the top.
TEST_FOLDERS = {"roost", "sitl", "sitl/octocopter", "guidance_service", "gcs", "harness", "system", "repo"}


def test_the_tests_mirror_the_packages():
    tests = ROOT / "tests"
    loose = sorted(p.name for p in tests.glob("test_*.py"))
    assert not loose, f"test files at the top of tests/ (move them beside their package's tests): {loose}"
    folders = {str(p.parent.relative_to(tests)) for p in tests.rglob("test_*.py")}
    assert folders <= TEST_FOLDERS, f"test folders that mirror no package: {sorted(folders - TEST_FOLDERS)}"
    for folder in TEST_FOLDERS - {"system", "repo"}:
        assert (ROOT / folder).is_dir(), f"tests/{folder}/ mirrors no package {folder}/"
    for folder in folders:
        assert (tests / folder / "__init__.py").exists(), f"tests/{folder}/ has no __init__.py"
