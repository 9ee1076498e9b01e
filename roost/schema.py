"""The scenario file's keys, each declared once: type, default, unit, range and meaning in one field.

A section of the file is a frozen dataclass, and each of its fields is one key::

    speed: Annotated[float, Key("speed v over the ground", "m/s", positive)]
    model: Annotated[Literal["circle", "orbit"], Key("how the aircraft flies the loiter")] = "circle"

The field's type says what the value is (a number, an integer, a boolean, a non-empty string, one of a
``Literal``'s choices, a numpy vector or matrix of a ``shape``, a tuple of numbers, a section) and its
default what an absent key means (no default: the key is required). :class:`Key` adds the meaning, the
unit and the :class:`Rule` each number (or each element) must satisfy. From that one declaration:

- :func:`core` is the sections' pydantic-core schema (strict scalars, each rule an after-validator,
  unknown keys forbidden), and :func:`parse` validates a YAML tree with pydantic-core's validator of
  it; the first error becomes one line, :class:`ScenarioError`, naming the dotted key, the rule and
  the value: ``x.yaml: aircraft.speed: must be > 0, got -3``;
- :func:`json_schema` is pydantic's JSON Schema of the same core schema (for editors; ``roost
  scenario-schema``), each key's meaning its ``description``, its unit ``x-unit``, its range in words
  ``x-allowed`` as well as in the standard bounds; docs/scenario.md is rendered from it
  (harness.scenario_doc);
- :func:`dump` writes a section back as plain YAML-able data (pydantic-core's serializer), leaving
  out what equals its declared default.

Checks that relate two keys are not field rules: each section's loader keeps them in one function
(roost.scenario, sitl.octocopter.params), raising :class:`ScenarioError` with the same wording.

Numbers are strict: a boolean or a string is not a number, an integer is not a float's substitute
the other way round (50.5 is no integer), and a number must be finite. The core schema is built
here from the dataclasses rather than by pydantic's own schema generation: every process loads its
scenario at start, and importing pydantic and generating its schema cost a start several times what
pydantic-core's import and validator do. pydantic itself is imported for the JSON Schema only.
"""

from __future__ import annotations

import functools
import types
import typing
from dataclasses import MISSING, dataclass, field, fields, is_dataclass
from typing import Any, Callable, Literal

import numpy as np

from roost.errors import InputError

FORBID = {"extra": "forbid"}   # each section's pydantic config: an unknown key is an error
# A section whose default value needs the validator (a tuple default that must become an array).
FORBID_VALIDATING_DEFAULTS = {**FORBID, "validate_default": True}


class ScenarioError(InputError):
    """A scenario file that cannot be used; the message is one line naming the key."""


@dataclass(frozen=True)
class Rule:
    """What a number must satisfy: ``ok``, stated as ``text`` ("> 0", "in [4, 100000]") in the error
    and the docs, and as JSON Schema bounds (``minimum``, ``exclusiveMaximum``, ...)."""

    text: str
    ok: Callable[[float], bool]
    bounds: dict = field(default_factory=dict)


positive = Rule("> 0", lambda v: v > 0, {"exclusiveMinimum": 0})
non_negative = Rule(">= 0", lambda v: v >= 0, {"minimum": 0})
nonzero = Rule("non-zero", lambda v: v != 0, {"not": {"const": 0}})


def interval(lo: float, hi: float, *, open_lo: bool = False, open_hi: bool = False, unit: str = "") -> Rule:
    """lo ≤ v ≤ hi, either end open: "in [lo, hi]", "in (0, 180)", "in (0, 1000] s"."""
    text = f"in {'(' if open_lo else '['}{lo}, {hi}{')' if open_hi else ']'}" + (f" {unit}" if unit else "")
    ok = lambda v: (lo < v if open_lo else lo <= v) and (v < hi if open_hi else v <= hi)
    return Rule(text, ok, {"exclusiveMinimum" if open_lo else "minimum": lo,
                           "exclusiveMaximum" if open_hi else "maximum": hi})


@dataclass(frozen=True)
class Key:
    """One key's meaning, unit and rule (for a vector, of each element); ``shape`` for an
    ``np.ndarray`` field ((3,) a vector, (3, 3) a matrix); ``allowed`` states the range in the docs
    where a check across keys completes ``rule`` (e.g. "in (0, sim.control_rate_hz]")."""

    doc: str
    unit: str = ""
    rule: Rule | None = None
    allowed: str = ""
    shape: tuple[int, ...] = ()


class NotAKey:
    """Marks a dataclass field that the file cannot set (where the scenario was loaded from): the
    validator leaves it out, so that given it is an unknown key, and so does the JSON Schema."""


def _fields(cls):
    """(name, type, Key or None, dataclass field) of each key of a section, NotAKey fields left out."""
    hints = typing.get_type_hints(cls, include_extras=True)
    out = []
    for f in fields(cls):
        hint, meta = hints[f.name], ()
        if typing.get_origin(hint) is typing.Annotated:
            hint, *meta = typing.get_args(hint)
        if any(isinstance(m, NotAKey) for m in meta):
            continue
        key = next((m for m in meta if isinstance(m, Key)), None)
        out.append((f.name, _strip_none(hint), key, f))
    return out


def _strip_none(tp):
    """``X | None`` (a key whose absence is its default None) validates as X: a given null is an error."""
    if type(None) in typing.get_args(tp) and typing.get_origin(tp) in (typing.Union, types.UnionType):
        rest = [a for a in typing.get_args(tp) if a is not type(None)]
        return rest[0] if len(rest) == 1 else typing.Union[tuple(rest)]
    return tp


def _section_schema(cls):
    """pydantic-core's schema of a section's dataclass: each field's own schema, its default, and
    the section's config (``__pydantic_config__``: unknown keys forbidden, defaults validated)."""
    from pydantic_core import core_schema as cs
    config = getattr(cls, "__pydantic_config__", FORBID)
    args = []
    for name, tp, key, f in _fields(cls):
        schema = _core_schema(tp, key)
        if f.default is not MISSING:
            schema = cs.with_default_schema(schema, default=f.default,
                                            validate_default=config.get("validate_default", False))
        elif f.default_factory is not MISSING:
            schema = cs.with_default_schema(schema, default_factory=f.default_factory)
        args.append(cs.dataclass_field(name, schema))
    return cs.dataclass_schema(
        cls, cs.dataclass_args_schema(cls.__name__, args, extra_behavior=config.get("extra", "ignore")),
        [a["name"] for a in args], frozen=True)


def _core_schema(tp, key: Key | None):
    """The strict core schema of one key's type, its rule applied to each number."""
    from pydantic_core import PydanticCustomError
    from pydantic_core import core_schema as cs

    rule = key.rule if key is not None else None

    def checked(schema):
        if rule is None:
            return schema

        def check(v):
            if not rule.ok(v):
                raise PydanticCustomError("rule", "must be {rule}", {"rule": rule.text})
            return v
        return cs.no_info_after_validator_function(check, schema)

    def shaped(schema, n: int | None, what: str):
        def check(v):
            if not isinstance(v, (list, tuple)) or (n is not None and len(v) != n):
                raise PydanticCustomError("shape", what)
            return v
        return cs.no_info_before_validator_function(check, schema)

    origin, args = typing.get_origin(tp), typing.get_args(tp)
    if is_dataclass(tp):
        return _section_schema(tp)
    if tp is float:
        return checked(cs.float_schema(strict=True, allow_inf_nan=False))
    if tp is int:
        return checked(cs.int_schema(strict=True))
    if tp is bool:
        return cs.bool_schema(strict=True)
    if tp is str:
        return cs.str_schema(strict=True, min_length=1)
    if tp is dict:
        return cs.dict_schema(cs.str_schema(), cs.any_schema())
    if origin is Literal:
        choices = tuple(args)

        def choose(v):
            if v not in choices:
                raise PydanticCustomError("choice", "must be one of {choices}", {"choices": ", ".join(choices)})
            return v
        return cs.no_info_after_validator_function(choose, cs.str_schema(strict=True, min_length=1))
    if tp is np.ndarray:
        item = checked(cs.float_schema(strict=True, allow_inf_nan=False))
        for i, n in enumerate(reversed(key.shape)):
            outer = i == len(key.shape) - 1
            what = (f"must be a {'×'.join(map(str, key.shape))} list of lists" if outer and i > 0 else
                    f"must be a list of {n} numbers")
            item = shaped(cs.list_schema(item, min_length=n, max_length=n), n, what)
        return cs.no_info_after_validator_function(
            lambda v: np.array(v, dtype=float), item,
            serialization=cs.plain_serializer_function_ser_schema(lambda a: np.asarray(a).tolist()))
    if origin is tuple and args[-1] is not Ellipsis:
        return shaped(cs.tuple_schema([_core_schema(a, key) for a in args]), len(args),
                      f"must be a list of {len(args)} numbers")
    if origin is tuple:   # any number of fixed-length tuples, e.g. [start, end) windows
        n = len(typing.get_args(args[0]))
        return shaped(cs.tuple_schema([_core_schema(args[0], key)], variadic_item_index=0), None,
                      f"must be a list of lists of {n} numbers")
    raise TypeError(f"no scenario key can be a {tp!r}")


# --------------------------------------------------------------------------------------------------
# Parsing and its errors
# --------------------------------------------------------------------------------------------------


@functools.cache
def core(cls):
    """A section's core schema (pydantic-core's), built from its dataclass on first use."""
    return _section_schema(cls)


@functools.cache
def validator(cls):
    """pydantic-core's validator of a section: built in well under a millisecond from :func:`core`,
    without pydantic's own schema generation (which would cost a process start a quarter of a second)."""
    from pydantic_core import SchemaValidator
    return SchemaValidator(core(cls))


def parse(cls, raw: Any, source: str, prefix: str = ""):
    """``raw`` validated into ``cls``; the first error as a :class:`ScenarioError` naming the dotted key
    (under ``prefix``, a section's own path in the file)."""
    from pydantic_core import ValidationError
    try:
        return validator(cls).validate_python(raw)
    except ValidationError as exc:
        raise ScenarioError(message(exc.errors(include_url=False)[0], source, prefix)) from None


_MESSAGES = {   # pydantic's error types, in the file's words
    "missing": "missing", "missing_argument": "missing",
    "unexpected_keyword_argument": "unknown key", "extra_forbidden": "unknown key", "unknown_key": "unknown key",
    "dataclass_type": "must be a mapping", "dict_type": "must be a mapping", "dataclass_exact_type": "must be a mapping",
    "float_type": "must be a number", "float_parsing": "must be a number",
    "int_type": "must be an integer", "int_from_float": "must be an integer", "int_parsing": "must be an integer",
    "bool_type": "must be true or false", "bool_parsing": "must be true or false",
    "string_type": "must be a non-empty string", "string_too_short": "must be a non-empty string",
    "finite_number": "must be finite",
    "list_type": "must be a list", "tuple_type": "must be a list",
}


def message(error: dict, source: str, prefix: str = "") -> str:
    """One pydantic error as the file's one line: ``source: dotted.key: must be ..., got value``."""
    loc = [p for p in error["loc"]]
    kind, value = error["type"], error.get("input")
    if kind == "invalid_key":   # the loc ends at the offending key itself
        return f"{source}: {dotted(prefix, loc[:-1]) or '<top>'}: keys must be strings, got {loc[-1]!r}"
    key = dotted(prefix, loc) or "<top>"
    if kind in ("missing", "missing_argument", "unexpected_keyword_argument", "extra_forbidden", "unknown_key"):
        return f"{source}: {key}: {_MESSAGES[kind]}"
    if kind == "rule":
        return f"{source}: {key}: {error['msg']}, got {value}"
    if kind == "finite_number":
        return f"{source}: {key}: must be finite, got {value}"
    if kind in ("dataclass_type", "dict_type", "dataclass_exact_type"):
        return f"{source}: {key}: must be a mapping, got {type(value).__name__}"
    text = _MESSAGES.get(kind) or error["msg"]
    return f"{source}: {key}: {text}, got {show(value)}"


def dotted(prefix: str, loc) -> str:
    out = prefix
    for part in loc:
        if isinstance(part, int):
            out += f"[{part}]"
        else:
            out = f"{out}.{part}" if out else str(part)
    return out


def show(raw: Any) -> str:
    text = repr(raw)
    return text if len(text) <= 40 else text[:37] + "..."


# --------------------------------------------------------------------------------------------------
# The JSON Schema and writing back
# --------------------------------------------------------------------------------------------------


def json_schema(cls) -> dict:
    """The JSON Schema (draft 2020-12) of a section: pydantic's of its core schema, each key then given
    its ``description`` (its meaning), ``x-unit``, ``x-allowed`` (its range in words), its rule's
    bounds and its choices (``enum``)."""
    from pydantic.json_schema import GenerateJsonSchema
    js = GenerateJsonSchema().generate(core(cls), mode="validation")
    _annotate(js, cls)
    return js


def _annotate(js: dict, cls) -> None:
    js.pop("title", None)
    for name, tp, key, _ in _fields(cls):
        prop = js["properties"][name]
        prop.pop("title", None)
        if is_dataclass(tp):
            _annotate(prop, tp)
        if typing.get_origin(tp) is Literal:
            prop["enum"] = list(typing.get_args(tp))
            prop.pop("minLength", None)
        if key is None:
            continue
        if key.rule is not None:
            _bound(prop, key.rule.bounds)
        prop["description"] = key.doc
        if key.unit:
            prop["x-unit"] = key.unit
        allowed = key.allowed or _allowed(key, prop)
        if allowed:
            prop["x-allowed"] = allowed


def _allowed(key: Key, prop: dict) -> str:
    if "enum" in prop:
        return ", ".join(map(str, prop["enum"]))
    if prop.get("type") == "boolean":
        return "true, false"
    if key.rule is None:
        return ""
    return ("each " if prop.get("type") == "array" else "") + key.rule.text


def _bound(js: dict, bounds: dict) -> None:
    """Put a number's bounds on the numbers of ``js`` (itself, or its items at any depth)."""
    if js.get("type") in ("number", "integer"):
        js.update(bounds)
    for sub in [js.get("items"), *js.get("prefixItems", ())]:
        if isinstance(sub, dict):
            _bound(sub, bounds)


def dump(cls, value) -> dict:
    """``value`` (an instance of ``cls``) as plain data, every key that equals its declared default
    left out, so that the file reads as one would write it; parsing it gives ``value`` back."""
    from pydantic_core import SchemaSerializer
    data = SchemaSerializer(core(cls)).to_python(value, mode="json")
    return _prune(data, json_schema(cls))


def _prune(data, node: dict):
    if not isinstance(data, dict) or "properties" not in node:
        return data
    out = {}
    for k, v in data.items():
        prop = node["properties"].get(k)
        if prop is None or ("default" in prop and v == prop["default"]):
            continue
        out[k] = _prune(v, prop)
    return out


def keys(cls, prefix: str = "") -> list[str]:
    """Every dotted key a section declares (recursing into its sections), in declaration order."""
    out = []
    for name, tp, _, _ in _fields(cls):
        out.append(f"{prefix}.{name}" if prefix else name)
        if is_dataclass(tp):
            out += keys(tp, out[-1])
    return out


__all__ = ["Key", "NotAKey", "Rule", "ScenarioError", "FORBID", "positive", "non_negative", "nonzero", "interval",
           "core", "validator", "parse", "message", "json_schema", "dump", "keys", "show"]
