"""The image has everything `pip install .` installs: a new package or data file must not silently
break the Docker image (there is no Docker engine here to build it)."""

import tomllib

from setuptools import find_packages

from tests.conftest import ROOT


def _copied() -> set[str]:
    """Sources of the Dockerfile's COPY instructions (relative to the build context)."""
    out = set()
    for line in (ROOT / "Dockerfile").read_text().splitlines():
        words = line.split()
        if words and words[0].upper() == "COPY" and not any(w.startswith("--from") for w in words):
            out.update(w.rstrip("/") for w in words[1:-1] if not w.startswith("--"))
    return out


def _packaged() -> tuple[set[str], set[str]]:
    """(top-level package folders, other files) that pyproject.toml makes `pip install .` read."""
    project = tomllib.loads((ROOT / "pyproject.toml").read_text())
    find = project["tool"]["setuptools"]["packages"]["find"]
    packages = find_packages(str(ROOT), include=find["include"], exclude=find.get("exclude", ()))
    tops = {p.split(".")[0] for p in packages}
    files = {"pyproject.toml", project["project"]["readme"]}
    for pkg, globs in project["tool"]["setuptools"].get("package-data", {}).items():
        tops.add(pkg.split(".")[0])   # package data lives inside its package folder
    return tops, files


def test_the_dockerfile_copies_every_package_and_file_the_install_reads():
    tops, files = _packaged()
    assert {"roost", "sitl", "guidance_service", "gcs", "harness"} <= tops
    copied = _copied()
    assert tops - copied == set(), "packages pyproject installs but the image lacks"
    assert files - copied == set(), "files pip reads but the image lacks"


def test_the_image_has_the_scenarios_its_default_command_line_names():
    assert "scenarios" in _copied()


def test_every_console_script_lives_in_a_copied_package():
    scripts = tomllib.loads((ROOT / "pyproject.toml").read_text())["project"]["scripts"]
    copied = _copied()
    assert {target.split(":")[0].split(".")[0] for target in scripts.values()} <= copied
