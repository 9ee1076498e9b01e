"""The README is the front door: from it a newcomer reaches every doc, every link's port and every
Zenoh key, and it stays short enough to read."""

import re

from roost import bus, wire
from tests.support import ROOT

README = (ROOT / "README.md").read_text()


def test_the_readme_links_every_doc():
    linked = set(re.findall(r"\]\((docs/[^)#\s]+\.md)", README))
    docs = {str(p.relative_to(ROOT)) for p in (ROOT / "docs").rglob("*.md")}
    assert docs - linked == set(), "docs the README does not link"


def test_the_readme_names_every_port_and_zenoh_key():
    for host, port in (wire.AIRCRAFT_TO_GUIDANCE, wire.GUIDANCE_TO_DRONE, wire.GROUND_STATION):
        assert f"UDP {host}:{port}" in README
    assert wire.ZENOH_ROUTER in README
    for key in bus.KEYS:
        assert re.search(rf"(?<![\w/]){re.escape(key)}(/<process>)?(?![\w/])", README), key


def test_the_readme_is_a_door_not_a_diary():
    assert len(README.splitlines()) <= 160
