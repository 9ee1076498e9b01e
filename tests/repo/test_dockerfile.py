"""The image has everything `pip install .` installs: a new package or data file must not silently
break the Docker image (there is no Docker engine here to build it)."""

import tomllib
from fnmatch import fnmatch

from tests.support import ROOT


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
    # setuptools' find_packages, at the top level (setuptools is not in a venv from Python 3.12 on)
    tops = {d.name for d in ROOT.iterdir() if (d / "__init__.py").is_file()
            and any(fnmatch(d.name, pat) for pat in find["include"])
            and not any(fnmatch(d.name, pat) for pat in find.get("exclude", ()))}
    files = {"pyproject.toml", project["project"]["readme"]}
    for pkg in project["tool"]["setuptools"].get("package-data", {}):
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


def _instructions() -> list[tuple[str, str]]:
    """(INSTRUCTION, its text) of the Dockerfile, continuation lines joined."""
    text = (ROOT / "Dockerfile").read_text().replace("\\\n", " ")
    out = []
    for line in text.splitlines():
        words = line.strip().split(None, 1)
        if words and not words[0].startswith("#"):
            out.append((words[0].upper(), words[1] if len(words) > 1 else ""))
    return out


def test_the_base_is_python_slim_unless_told_and_the_debian_base_has_what_the_build_runs():
    ins = _instructions()
    assert ins[0] == ("ARG", "BASE=python:3.11-slim") and ins[1] == ("FROM", "${BASE}")
    # docker/base-from-debian's packages: what the build runs on a base without python:3.11-slim's
    script = (ROOT / "docker" / "base-from-debian").read_text()
    included = set(script.split("--include=")[1].split()[0].split(","))
    runs = " ".join(text for kind, text in ins if kind == "RUN")
    assert {"python3", "python3-venv", "python3-pip", "ca-certificates"} <= included
    assert "python3 -m venv" in runs and "update-ca-certificates" in runs and "bookworm" in script


def test_the_venv_comes_first_on_a_path_that_holds_both_bases_python():
    """An imported base has no PATH to extend, so the Dockerfile spells it out: the venv first, then
    python:3.11-slim's /usr/local/bin and Debian's /usr/bin (where each base's python3 lives)."""
    env = " ".join(text for kind, text in _instructions() if kind == "ENV")
    path = next(w for w in env.split() if w.startswith("PATH=")).split("=", 1)[1].split(":")
    venv = next(w for w in env.split() if w.startswith("VIRTUAL_ENV=")).split("=", 1)[1]
    assert path[0] == f"{venv}/bin" and {"/usr/local/bin", "/usr/bin", "/bin"} <= set(path)
    assert "$" not in ":".join(path)


def test_pip_in_the_image_trusts_the_bundle_the_extra_certificates_join():
    ins = _instructions()
    kinds = [kind for kind, _ in ins]
    copy = next(i for i, (kind, text) in enumerate(ins) if kind == "COPY" and "docker/ca-certificates/" in text)
    assert ins[copy][1].split()[-1] == "/usr/local/share/ca-certificates/roost/"   # update-ca-certificates reads it
    env = next(i for i, (kind, text) in enumerate(ins) if kind == "ENV" and "PIP_CERT=" in text)
    first_pip = next(i for i, (kind, text) in enumerate(ins) if kind == "RUN" and "pip install" in text)
    assert copy < env < first_pip and kinds[copy + 1] == "RUN"
    assert "PIP_CERT=/etc/ssl/certs/ca-certificates.crt" in ins[env][1]
