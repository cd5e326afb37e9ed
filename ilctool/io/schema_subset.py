"""A fast, conservative JSON Schema check for the keyword subset of ilctool's own schemas.

Importing :mod:`jsonschema` and building a draft 2020-12 validator costs about 85 ms, a sixth
of a whole ``ilctool fit`` on a one-hour log, although every document ilctool writes is valid.
This module proves a document valid without it, for the keywords ``schemas/*.schema.json``
use:

``type`` (one or a list), ``properties``, ``required``, ``additionalProperties`` (boolean or a
schema), ``items`` (one schema for every item), ``minItems``, ``maxItems``, ``uniqueItems``,
``minLength``, ``minimum``, ``maximum``, ``exclusiveMinimum``, ``exclusiveMaximum``,
``const`` and ``enum`` (string values), ``anyOf``, ``oneOf``, ``dependentRequired``;
annotations (``$schema``, ``$id``, ``title``, ``description``) are ignored.

It is an accelerator, not a second authority: :func:`compile_subset` refuses (returns
``None``) a schema with any other keyword, and :func:`SubsetValidator.proves_valid` answers
``True`` only when every rule holds by the same definitions as :mod:`jsonschema` (a ``number``
is a :class:`numbers.Number` but not a :class:`bool`; an ``integer`` also a float with an
integral value; arrays are :class:`list`, objects :class:`dict`). Anything else (a rule
broken, or a case it does not decide, such as ``uniqueItems`` over non-strings) is ``False``
and the caller runs :mod:`jsonschema`, which then also words the error. Tests check the two
agree on valid documents and on thousands of mutated ones (``tests/io/test_schema_subset.py``).
"""

from __future__ import annotations

import numbers
from collections.abc import Callable, Mapping
from functools import partial
from typing import Any

__all__ = ["SUPPORTED_KEYWORDS", "SubsetValidator", "compile_subset"]

#: Keywords :func:`compile_subset` understands (assertions and ignored annotations).
SUPPORTED_KEYWORDS = frozenset({
    "type", "properties", "required", "additionalProperties", "items", "minItems", "maxItems",
    "uniqueItems", "minLength", "minimum", "maximum", "exclusiveMinimum", "exclusiveMaximum",
    "const", "enum", "anyOf", "oneOf", "dependentRequired", "$schema", "$id", "title",
    "description",
})

_Check = Callable[[Any], bool]


def _is_number(x: Any) -> bool:
    return isinstance(x, numbers.Number) and not isinstance(x, bool)


def _is_integer(x: Any) -> bool:
    if isinstance(x, bool):
        return False
    if isinstance(x, float):
        return x.is_integer()
    return isinstance(x, int)


_TYPES: dict[str, _Check] = {
    "object": lambda x: isinstance(x, dict),
    "array": lambda x: isinstance(x, list),
    "string": lambda x: isinstance(x, str),
    "number": _is_number,
    "integer": _is_integer,
    "boolean": lambda x: isinstance(x, bool),
    "null": lambda x: x is None,
}


class _Refused(Exception):
    """The schema uses something outside the subset."""


def _real(x: Any) -> bool:
    # bounds compare as real numbers; a complex (a Number) is left to jsonschema
    return isinstance(x, int | float) and not isinstance(x, bool)


def _compile(schema: Any) -> _Check:
    if schema is True:
        return lambda x: True
    if schema is False:
        return lambda x: False
    if not isinstance(schema, dict):
        raise _Refused(f"schema {schema!r}")
    unknown = set(schema) - SUPPORTED_KEYWORDS
    if unknown:
        raise _Refused(", ".join(sorted(unknown)))
    checks: list[_Check] = []
    if "type" in schema:
        names = schema["type"] if isinstance(schema["type"], list) else [schema["type"]]
        if not all(isinstance(n, str) and n in _TYPES for n in names):
            raise _Refused(f"type {schema['type']!r}")
        tests = [_TYPES[n] for n in names]
        checks.append(lambda x: any(t(x) for t in tests))
    for key in ("const", "enum"):
        if key in schema:
            values = [schema[key]] if key == "const" else schema[key]
            if not isinstance(values, list) or not all(isinstance(v, str) for v in values):
                raise _Refused(f"{key} of non-strings")  # equality rules of jsonschema: left out
            allowed = frozenset(values)
            checks.append(partial(_one_of_strings, allowed=allowed))
    checks.extend(_bounds(schema))
    if "minLength" in schema:
        n_min = _count(schema, "minLength")
        checks.append(lambda x: not isinstance(x, str) or len(x) >= n_min)
    checks.extend(_array(schema))
    checks.extend(_object(schema))
    for key in ("anyOf", "oneOf"):
        if key in schema:
            subs = schema[key]
            if not isinstance(subs, list) or not subs:
                raise _Refused(key)
            branch = [_compile(s) for s in subs]
            if key == "anyOf":
                checks.append(partial(_matches, branches=branch, exactly_one=False))
            else:
                checks.append(partial(_matches, branches=branch, exactly_one=True))
    return lambda x: all(c(x) for c in checks)


def _one_of_strings(x: Any, *, allowed: frozenset[str]) -> bool:
    return isinstance(x, str) and x in allowed


def _matches(x: Any, *, branches: list[_Check], exactly_one: bool) -> bool:
    if exactly_one:
        return sum(b(x) for b in branches) == 1
    return any(b(x) for b in branches)


def _count(schema: Mapping[str, Any], key: str) -> int:
    value = schema[key]
    if not _is_integer(value) or value < 0:
        raise _Refused(f"{key} {value!r}")
    return int(value)


def _bounds(schema: Mapping[str, Any]) -> list[_Check]:
    out: list[_Check] = []
    ops: dict[str, Callable[[Any, Any], bool]] = {
        "minimum": lambda x, v: x >= v, "maximum": lambda x, v: x <= v,
        "exclusiveMinimum": lambda x, v: x > v, "exclusiveMaximum": lambda x, v: x < v}
    for key, op in ops.items():
        if key in schema:
            bound = schema[key]
            if not _real(bound):
                raise _Refused(f"{key} {bound!r}")
            out.append(partial(_within, bound=bound, op=op))
    return out


def _within(x: Any, *, bound: float, op: Callable[[Any, Any], bool]) -> bool:
    return not _is_number(x) or (_real(x) and op(x, bound))


def _array(schema: Mapping[str, Any]) -> list[_Check]:
    out: list[_Check] = []
    if "items" in schema:
        item = _compile(schema["items"])
        out.append(lambda x: not isinstance(x, list) or all(item(v) for v in x))
    if "minItems" in schema:
        lo = _count(schema, "minItems")
        out.append(lambda x: not isinstance(x, list) or len(x) >= lo)
    if "maxItems" in schema:
        hi = _count(schema, "maxItems")
        out.append(lambda x: not isinstance(x, list) or len(x) <= hi)
    if schema.get("uniqueItems") is True:
        # decided here only for strings (equality of numbers, booleans and containers follows
        # jsonschema's own rules: those arrays go to jsonschema)
        out.append(lambda x: not isinstance(x, list) or (
            all(isinstance(v, str) for v in x) and len(set(x)) == len(x)))
    elif "uniqueItems" in schema and schema["uniqueItems"] is not False:
        raise _Refused("uniqueItems")
    return out


def _object(schema: Mapping[str, Any]) -> list[_Check]:
    out: list[_Check] = []
    props = schema.get("properties", {})
    if not isinstance(props, dict):
        raise _Refused("properties")
    compiled = {k: _compile(v) for k, v in props.items()}
    if compiled:
        out.append(lambda x: not isinstance(x, dict) or all(
            c(x[k]) for k, c in compiled.items() if k in x))
    if "required" in schema:
        required = schema["required"]
        if not isinstance(required, list) or not all(isinstance(k, str) for k in required):
            raise _Refused("required")
        out.append(lambda x: not isinstance(x, dict) or all(k in x for k in required))
    if "dependentRequired" in schema:
        deps = schema["dependentRequired"]
        if not isinstance(deps, dict) or not all(
                isinstance(v, list) and all(isinstance(k, str) for k in v)
                for v in deps.values()):
            raise _Refused("dependentRequired")
        out.append(lambda x: not isinstance(x, dict) or all(
            all(k in x for k in needed) for key, needed in deps.items() if key in x))
    if "additionalProperties" in schema:
        extra = _compile(schema["additionalProperties"])
        known = frozenset(props)
        out.append(lambda x: not isinstance(x, dict) or all(
            isinstance(k, str) and (k in known or extra(v)) for k, v in x.items()))
    return out


class SubsetValidator:
    """A compiled schema of the subset: :meth:`proves_valid` is the fast check."""

    def __init__(self, check: _Check) -> None:
        self._check = check

    def proves_valid(self, document: Any) -> bool:
        """``True`` only if ``document`` is valid; ``False``: invalid or undecided."""
        try:
            return bool(self._check(document))
        except (TypeError, ValueError, RecursionError):  # e.g. an unhashable enum candidate
            return False


def compile_subset(schema: Mapping[str, Any]) -> SubsetValidator | None:
    """The fast validator of ``schema``, or ``None`` if it uses keywords outside the subset."""
    try:
        return SubsetValidator(_compile(dict(schema)))
    except _Refused:
        return None
