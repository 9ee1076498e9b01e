"""The repository explains itself: no text file points at documents or numbers a user does not have.

The project's own docs/ are the reference; a comment, docstring, doc, scenario or help text that cites
an outside document by name, section sign or number fails here.
"""
import re
import subprocess
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
# Built from pieces so that this file does not match itself.
OUTSIDE = re.compile("|".join(["SP" + "EC", "\u00a7", "seed 0" + "0", "source 0" + "0", "[Ii]ssue [0-9]"]))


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


def test_no_reference_outside_the_repository():
    hits = [f"{name}:{n}: {line.strip()}"
            for name, text in _tracked_text_files()
            for n, line in enumerate(text.splitlines(), 1) if OUTSIDE.search(line)]
    assert not hits, "references to documents outside the repository:\n" + "\n".join(hits)


TOP = ("roost", "sitl", "guidance_service", "gcs", "harness", "docs", "scenarios", "tests", "bench")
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
