"""Sweeps over scenario keys: ``--set KEY=V1,V2,...`` on the command line, and the grid they span.

A key is a dotted path into the scenario file (``history.samples``, ``wind.mean``); each value is
read as YAML (``25``, ``0.5``, ``true``, ``[1, 0, 0]``). Every grid point is the scenario file's tree
with the values put in and is then validated by :func:`harness.scenarios.parse`, the very check the
file itself gets, so a sweep cannot run a scenario the file could not hold; an error names the
``--set`` and the key.
"""

from __future__ import annotations

import copy
import itertools
from dataclasses import dataclass
from typing import Any

import yaml

from harness import scenarios
from roost import scenario
from roost.errors import InputError


@dataclass(frozen=True)
class Axis:
    key: str
    values: tuple[Any, ...]
    text: str              # as given, for messages and for the campaign's record


def parse_set(text: str) -> Axis:
    """``KEY=V1,V2,...`` → Axis; commas inside [...] or {...} belong to the value."""
    key, sep, rhs = text.partition("=")
    key = key.strip()
    if not sep or not key or not rhs.strip():
        raise InputError(f"--set {text!r}: expected KEY=V1,V2,... (e.g. history.samples=25,50)")
    if any(not part or not part.replace("_", "").isalnum() for part in key.split(".")):
        raise InputError(f"--set {text!r}: {key!r} is not a dotted scenario key")
    values = []
    for part in _split_top(rhs):
        try:
            values.append(yaml.safe_load(part))
        except yaml.YAMLError:
            raise InputError(f"--set {text!r}: {part.strip()!r} is not a value") from None
    if any(v is None for v in values):
        raise InputError(f"--set {text!r}: empty value")
    return Axis(key, tuple(values), text)


def _split_top(text: str) -> list[str]:
    parts, depth, cur = [], 0, ""
    for ch in text:
        depth += ch in "[{"
        depth -= ch in "]}"
        if ch == "," and depth == 0:
            parts.append(cur)
            cur = ""
        else:
            cur += ch
    parts.append(cur)
    return parts


def put(raw: Any, key: str, value: Any) -> Any:
    """A copy of the YAML tree ``raw`` with ``key`` (dotted) set to ``value``."""
    out = copy.deepcopy(raw)
    node = out
    parts = key.split(".")
    for i, part in enumerate(parts[:-1]):
        if not isinstance(node, dict):
            raise InputError(f"{'.'.join(parts[:i])}: not a mapping, cannot set {key}")
        node = node.setdefault(part, {})
    if not isinstance(node, dict):
        raise InputError(f"{'.'.join(parts[:-1])}: not a mapping, cannot set {key}")
    node[parts[-1]] = value
    return out


@dataclass(frozen=True)
class Point:
    values: dict[str, Any]          # key → value at this grid point (empty: no sweep)
    scenario: scenario.Scenario

    def label(self) -> str:
        return ", ".join(f"{k}={v}" for k, v in self.values.items())


def grid(raw: Any, source: str, axes: list[Axis]) -> list[Point]:
    """Every combination of the axes' values (the first axis varies slowest), each validated."""
    keys = [a.key for a in axes]
    if len(set(keys)) != len(keys):
        dup = next(k for k in keys if keys.count(k) > 1)
        raise InputError(f"--set {dup}: given more than once")
    points = []
    for combo in itertools.product(*(a.values for a in axes)):
        tree = raw
        for a, v in zip(axes, combo):
            try:
                tree = put(tree, a.key, v)
            except InputError as exc:
                raise InputError(f"--set {a.text}: {exc}") from None
        try:
            scn = scenarios.parse(tree, source)
        except scenario.ScenarioError as exc:
            if not axes:
                raise
            where = " ".join(f"{a.key}={v}" for a, v in zip(axes, combo))
            raise scenario.ScenarioError(f"{source} with --set {where}: "
                                         f"{str(exc).removeprefix(source + ': ')}") from None
        points.append(Point(dict(zip(keys, combo)), scn))
    return points
