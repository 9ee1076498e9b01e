"""The repository explains itself: no text file points at documents or numbers a user does not have.

The project's own docs/ are the reference; a comment, docstring, doc, scenario or help text that cites
an outside document by name, section sign or number fails here.
"""
import re
import subprocess

import pytest
from tests.support import ROOT

# Built from pieces so that this file does not match itself. Case does not matter.
OUTSIDE = re.compile("|".join(["(?-i:SP" + "EC)", "\u00a7", "seed 0" + "0", "source 0" + "0", r"issue [0-9]"]), re.I)
# "Seed" means the random seed and nothing else; the brief's own words stay out of the project's.
VOCABULARY = re.compile("|".join([
    r"seed[ -]fr" + "ame", "seed_po" + "les", r"seed's (slow )?po" + "les",          # the frame, the gain
    r"se" + r"ed_to_(ned|geodetic)|(ned|geodetic)_to_se" + "ed",                       # the frame's functions
    r"the se" + "ed's(?! history)", r"the se" + r"ed (writes|says|answer)", r"not in the se" + "ed",  # the brief
    "done" + "-when", r"(?<![a-z])to" + r"day'?s(?![a-z])"]), re.I)


def _tracked_text_files():
    out = subprocess.run(["git", "ls-files", "-z"], cwd=ROOT, capture_output=True, check=True).stdout
    for name in out.decode().split("\0"):
        path = ROOT / name
        if not name or not path.is_file():
            continue
        data = path.read_bytes()
        if b"\0" in data[:8192]:
            continue  # binary (images): their compressed bytes are not text anybody reads
        yield name, data.decode("utf-8", errors="replace")


def _hits(pattern):
    return [f"{name}:{n}: {line.strip()}"
            for name, text in _tracked_text_files()
            for n, line in enumerate(text.splitlines(), 1) if pattern.search(line)]


def test_no_reference_outside_the_repository():
    hits = _hits(OUTSIDE)
    assert not hits, "references to documents outside the repository:\n" + "\n".join(hits)


def test_seed_means_only_the_random_seed():
    hits = _hits(VOCABULARY)
    assert not hits, "words of the brief, or \"seed\" for something else than the random seed:\n" + "\n".join(hits)


@pytest.mark.parametrize("line", ["# Seed 0" + "00, Problem 2", "see SP" + "EC \u00a74", "ISSUE" + " 12", "Source 0" + "01's geometry"])
def test_the_outside_pattern_ignores_case(line):
    assert OUTSIDE.search(line)


@pytest.mark.parametrize("line", ["all maths in the Seed Fr" + "ame", "SEED_PO" + "LES", "the se" + "ed's poles",
                                  "the Done" + "-When", "test_x_is_to" + "days_flight", "se" + "ed_to_ned(u)", "to" + "day's filter"])
def test_the_vocabulary_pattern_catches_the_words(line):
    assert VOCABULARY.search(line)


@pytest.mark.parametrize("line", ["seed: 1", "each seed's history", "--seed S", "seeded named streams"])
def test_the_vocabulary_pattern_leaves_the_random_seed_alone(line):
    assert not VOCABULARY.search(line)


TOP = ("roost", "sitl", "guidance_service", "gcs", "harness", "docs", "scenarios", "tests", "bench", "studies", "examples")
NAMED = re.compile(r"`((?:%s)/[\w./-]+\.\w+)`|\]\(([^)#:\s]+)\)" % "|".join(TOP))


def test_every_file_the_docs_name_exists():
    """A moved or renamed file leaves no stale path in the README or docs/."""
    stale = []
    for name, text in _tracked_text_files():
        if not name.endswith(".md"):
            continue
        for m in NAMED.finditer(text):
            ref = m.group(1) or m.group(2)
            if "<" in ref or "*" in ref:
                continue
            if not ((ROOT / ref).exists() or (ROOT / name).parent.joinpath(ref).exists()):
                stale.append(f"{name}: {ref}")
    assert not stale, "paths named in the docs that do not exist:\n" + "\n".join(stale)
