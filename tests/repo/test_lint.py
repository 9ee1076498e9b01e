"""ruff finds nothing in the repository, with the rules pyproject.toml selects ([tool.ruff])."""

import subprocess
import sys
from pathlib import Path

from tests.support import ROOT


def _ruff() -> list[str]:
    exe = Path(sys.executable).with_name("ruff")
    return [str(exe)] if exe.exists() else [sys.executable, "-m", "ruff"]


def test_ruff_finds_nothing():
    out = subprocess.run([*_ruff(), "check", "--no-cache", "--output-format", "concise", "."], cwd=ROOT,
                         capture_output=True, text=True, timeout=120)
    assert out.returncode == 0, out.stdout + out.stderr


def test_ruff_applies_the_selection_to_the_packages():
    """The same check on an unused import and an undefined name in a module of roost/ fails."""
    out = subprocess.run([*_ruff(), "check", "--no-cache", "--output-format", "concise", "--stdin-filename",
                          "roost/example.py", "-"], cwd=ROOT, input="import os\n\nprint(undefined)\n",
                         capture_output=True, text=True, timeout=120)
    assert out.returncode == 1 and "F401" in out.stdout and "F821" in out.stdout, out.stdout + out.stderr
