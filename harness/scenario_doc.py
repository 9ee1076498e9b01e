"""`roost scenario-doc`: docs/scenario.md, generated from the loader's own definitions.

The loader (roost.scenario.parse, sitl.octocopter.params.parse) gives each
key its meaning and unit where it reads it, and its checks carry the allowed range as text. Parsing
every scenario in scenarios/ with a recording reader collects them: a mapping's record lists the keys
it accepts (those that are not an "unknown key" error), a read's record its meaning, unit and range,
and a read of an absent optional key its default. So the page cannot drift from the loader, and
:func:`undocumented` finds a key the loader accepts that nobody described.
"""

from __future__ import annotations

import copy
import json
import sys
from pathlib import Path

import yaml

from roost import scenario
from roost.errors import InputError
from sitl.octocopter import params

ROOT = Path(__file__).resolve().parent.parent
SCENARIOS = ROOT / "scenarios"
DOC = ROOT / "docs" / "scenario.md"
FIRST = "scenario1.yaml"   # its reading order is the page's order


def _join(prefix: str, key: str) -> str:
    return f"{prefix}.{key}" if prefix else key


def _parse(raw, source: str) -> list[scenario.KeyDoc]:
    rec: list = []
    scenario.parse(raw, source, record=rec)
    octo = raw["drone"].get("octocopter") or {}
    params.parse(octo, source, record=rec)
    return rec


def _without(raw: dict, key: str) -> dict:
    out = copy.deepcopy(raw)
    node = out
    *parents, last = key.split(".")
    for k in parents:
        node = node[k]
    del node[last]
    return out


def _keys_in_order(raw, prefix: str = "") -> list[str]:
    out = []
    if isinstance(raw, dict):
        for k, v in raw.items():
            out.append(_join(prefix, k))
            out += _keys_in_order(v, _join(prefix, k))
    return out


def runs(folder: Path = SCENARIOS) -> list[tuple[list[str], list[scenario.KeyDoc]]]:
    """(the file's keys in document order, the records of parsing it) for each scenario file, ``FIRST``
    first; then, for each optional key a file gives, the file without it (where that still loads), so
    that the read of the absent key shows its default."""
    paths = sorted(folder.glob("*.yaml"), key=lambda p: (p.name != FIRST, p.name))
    out = []
    for path in paths:
        raw = yaml.safe_load(path.read_text())
        source = str(path.relative_to(ROOT))
        rec = _parse(raw, source)
        out.append((_keys_in_order(raw), rec))
        for kd in rec:
            if kd.kind != "mapping":
                continue
            for k, required, present in kd.keys:
                if present and not required and not isinstance(_get(raw, _join(kd.key, k)), dict):
                    try:
                        out.append(([], _parse(_without(raw, _join(kd.key, k)), source)))
                    except scenario.ScenarioError:
                        pass   # another key needs this one (e.g. aircraft.jsbsim needs aircraft.model)
    return out


def _get(raw, key: str):
    node = raw
    for k in key.split("."):
        node = node.get(k) if isinstance(node, dict) else None
    return node


def schema(all_runs) -> tuple[dict, dict, dict, list[str]]:
    """(accepted {key: required}, documented {key: KeyDoc}, defaults {key: value}, page order)."""
    accepted: dict[str, bool] = {}
    documented: dict[str, scenario.KeyDoc] = {}
    defaults: dict[str, object] = {}
    order: list[str] = []

    def place(key: str) -> None:
        # in document order; a key a later file adds goes after the last one so far under its parent
        if key in order:
            return
        parent = key.rpartition(".")[0]
        under = [i for i, k in enumerate(order) if parent and (k == parent or k.startswith(parent + "."))]
        order.insert(under[-1] + 1 if under else len(order), key)

    for keys, rec in all_runs:
        for k in keys:
            place(k)
        present: dict[str, bool] = {}
        for kd in rec:
            if kd.kind == "mapping":
                for k, required, is_there in kd.keys:
                    accepted.setdefault(_join(kd.key, k), required)
                    present[_join(kd.key, k)] = is_there
        for kd in rec:
            if kd.key:
                place(kd.key)
            if kd.doc and kd.key not in documented:
                documented[kd.key] = kd
            if kd.kind != "mapping" and present.get(kd.key) is False and kd.key not in defaults:
                defaults[kd.key] = kd.value
    return accepted, documented, defaults, order


def undocumented(all_runs) -> list[str]:
    """Keys the loader accepts without a meaning given where it reads them (should be none)."""
    accepted, documented, _, _ = schema(all_runs)
    return sorted(set(accepted) - set(documented))


def _show(value) -> str:
    if value is None:
        return "none"
    if isinstance(value, bool):
        return "`true`" if value else "`false`"
    if isinstance(value, str):
        return f"`{value}`"
    if isinstance(value, tuple):
        value = list(value)
    return f"`{json.dumps(value)}`"


def _cell(text: str) -> str:
    return text.replace("|", "\\|")


def render(all_runs) -> str:
    accepted, documented, defaults, order = schema(all_runs)
    keys = [k for k in order if k in accepted] + sorted(set(accepted) - set(order))

    def children(prefix: str) -> list[str]:
        return [k for k in keys if k.rpartition(".")[0] == prefix]

    lines = ["# Scenario files", "",
             "<!-- Generated by `roost scenario-doc --out docs/scenario.md` from the loader's own definitions "
             "(roost/scenario.py, sitl/octocopter/params.py); do not edit by hand. -->", "",
             "Every run is one YAML file (`scenarios/*.yaml`). An unknown key, a missing one, a wrong type or "
             "a value out of range is an error naming the file and the key, e.g. "
             "`scenarios/x.yaml: aircraft.speed: must be > 0, got -3`, and exit status 2. Frames and symbols: "
             "[problem.md](problem.md). Default \"required\": the key must be given; \"none\": absent, the "
             "feature is off.", ""]
    root = documented.get("")
    sections = children("")
    scalars = [k for k in sections if documented.get(k) is None or documented[k].kind != "mapping"]
    mappings = [k for k in sections if k not in scalars]
    if root is not None:
        lines += [f"Top level: {root.doc}.", ""]
    for section in [None, *mappings]:
        rows = []

        def walk(prefix: str, depth: int, rows: list = rows) -> None:
            for k in children(prefix):
                kd = documented.get(k)
                if kd is not None and kd.kind == "mapping":
                    rows.append((k, kd))
                    walk(k, depth + 1)
                else:
                    rows.append((k, kd))

        if section is None:
            rows = [(k, documented.get(k)) for k in scalars]
            lines += ["## Top-level keys", ""]
        else:
            kd = documented.get(section)
            lines += [f"## `{section}`", "", (kd.doc[0].upper() + kd.doc[1:] + ".") if kd else "", ""]
            lines[-2] += "" if accepted.get(section) else " Optional."
            walk(section, 1)
        lines += ["| key | type | unit | default | allowed | meaning |", "|---|---|---|---|---|---|"]
        for k, kd in rows:
            if accepted[k]:
                default = "required"
            elif k in defaults:
                default = _show(defaults[k])
            else:
                default = "none"
            if kd is None:
                lines.append(f"| `{k}` | | | {default} | | **undocumented** |")
                continue
            lines.append(f"| `{k}` | {kd.kind} | {_cell(kd.unit)} | {default} | {_cell(kd.allowed)} | "
                         f"{_cell(kd.doc)} |")
        lines.append("")
    return "\n".join(lines).rstrip("\n") + "\n"


def generate() -> str:
    return render(runs())


def cmd_scenario_doc(args) -> int:
    text = generate()
    missing = undocumented(runs())
    if missing:
        raise InputError(f"scenario keys without a meaning where the loader reads them: {', '.join(missing)}")
    if args.check:
        if not DOC.exists() or DOC.read_text() != text:
            print(f"{DOC.relative_to(ROOT)} differs from the loader's definitions: "
                  "run roost scenario-doc --out docs/scenario.md", file=sys.stderr)
            return 1
        return 0
    if args.out:
        Path(args.out).write_text(text)
    else:
        sys.stdout.write(text)
    return 0
