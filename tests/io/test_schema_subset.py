"""The fast schema check agrees with jsonschema on every kind of ilctool file.

Documents are generated from each schema itself (every optional field present or absent, every
``oneOf``/``anyOf`` branch, strings from enums, numbers inside and at the bounds), then mutated
(a value of another type, a key removed or added, an array emptied or grown, a number pushed
across a bound); the fast check must prove valid exactly the documents
:class:`jsonschema.Draft202012Validator` accepts.
"""

from __future__ import annotations

import copy
import json
import subprocess
import sys
from typing import Any

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from jsonschema import Draft202012Validator

from ilctool.errors import FileFormatError
from ilctool.io import files
from ilctool.io.schema_subset import compile_subset
from tests.core.conftest import random_model
from tests.io.test_files import make_fit

SCHEMAS = {kind: json.loads((files.SCHEMA_DIR / f"{kind}.schema.json").read_text())
           for kind in files.KINDS}

#: Values of other types a mutation puts in place of a value.
ODD_VALUES: list[Any] = [None, True, False, 0, -1, 1.5, -0.5, 3.0, "", "x", [], [1], ["a", "a"],
                         {}, {"k": 1}, 1e300, 2**70]


def instance(draw: st.DrawFn, schema: Any, depth: int = 0) -> Any:
    """A document valid (nearly always) under ``schema``, drawn from its keywords."""
    if schema is True or not isinstance(schema, dict):
        return draw(st.sampled_from([None, 1, "a", [1.0]]))
    for key in ("oneOf", "anyOf"):
        if key in schema:
            branch = draw(st.sampled_from(schema[key]))
            merged = {k: v for k, v in schema.items() if k != key}
            merged["properties"] = {**merged.get("properties", {}),
                                    **branch.get("properties", {})}
            merged["required"] = [*merged.get("required", []), *branch.get("required", [])]
            merged.update({k: v for k, v in branch.items()
                           if k not in ("properties", "required")})
            return instance(draw, merged, depth)
    if "const" in schema:
        return schema["const"]
    if "enum" in schema:
        return draw(st.sampled_from(schema["enum"]))
    types = schema.get("type", "object" if "properties" in schema else "null")
    kind = draw(st.sampled_from(types)) if isinstance(types, list) else types
    if kind == "object":
        props = schema.get("properties", {})
        req = set(schema.get("required", []))
        doc = {k: instance(draw, v, depth + 1) for k, v in props.items()
               if k in req or (depth < 6 and draw(st.booleans()))}
        for key, needed in schema.get("dependentRequired", {}).items():
            if key in doc:
                doc.update({k: instance(draw, props[k], depth + 1) for k in needed
                            if k not in doc})
        extra = schema.get("additionalProperties", True)
        if extra is not False and draw(st.booleans()):
            doc["extra_" + draw(st.sampled_from("abc"))] = instance(draw, extra, depth + 1)
        return doc
    if kind == "array":
        lo = schema.get("minItems", 0)
        hi = min(schema.get("maxItems", lo + 3), lo + 3)
        n = draw(st.integers(lo, hi))
        if schema.get("uniqueItems"):
            return [f"s{i}" for i in range(n)]
        return [instance(draw, schema.get("items", True), depth + 1) for _ in range(n)]
    if kind in ("number", "integer"):
        lo = schema.get("minimum", schema.get("exclusiveMinimum", -5))
        hi = schema.get("maximum", lo + 10)
        if kind == "integer":
            value: float = draw(st.integers(int(np.ceil(lo)), int(np.floor(hi))))
            if "exclusiveMinimum" in schema and value <= lo:
                value = int(np.floor(lo)) + 1
            return value
        value = draw(st.floats(lo, hi, allow_nan=False))
        if "exclusiveMinimum" in schema and value <= lo:
            value = lo + 0.5
        return value
    if kind == "string":
        return "x" * max(1, schema.get("minLength", 0))
    if kind == "boolean":
        return draw(st.booleans())
    return None


def mutate(draw: st.DrawFn, doc: Any) -> Any:
    """``doc`` with one value (anywhere in the tree) replaced, removed, added to or grown."""
    doc = copy.deepcopy(doc)
    paths: list[tuple[Any, Any]] = []

    def walk(node: Any) -> None:
        if isinstance(node, dict):
            for k, v in node.items():
                paths.append((node, k))
                walk(v)
        elif isinstance(node, list):
            for i, v in enumerate(node):
                paths.append((node, i))
                walk(v)

    walk(doc)
    if not paths:
        return draw(st.sampled_from(ODD_VALUES))
    parent, key = draw(st.sampled_from(paths))
    action = draw(st.sampled_from(["replace", "remove", "add", "grow", "nudge"]))
    if action == "replace":
        parent[key] = copy.deepcopy(draw(st.sampled_from(ODD_VALUES)))
    elif action == "remove":
        del parent[key]
    elif action == "add" and isinstance(parent, dict):
        parent[draw(st.sampled_from(["zz", "extra", "order"]))] = draw(st.sampled_from(
            ODD_VALUES))
    elif action == "grow" and isinstance(parent[key], list):
        parent[key].append(copy.deepcopy(parent[key][0]) if parent[key] else 1.0)
    elif action == "nudge" and isinstance(parent[key], int | float) \
            and not isinstance(parent[key], bool):
        parent[key] = -parent[key] - draw(st.sampled_from([0, 1, 0.5]))
    return doc


@st.composite
def documents(draw: st.DrawFn, kind: str) -> Any:
    doc = instance(draw, SCHEMAS[kind])
    return mutate(draw, doc) if draw(st.booleans()) else doc


@pytest.mark.parametrize("kind", files.KINDS)
def test_every_schema_is_inside_the_subset(kind):
    assert compile_subset(SCHEMAS[kind]) is not None


@pytest.mark.parametrize("kind", files.KINDS)
@settings(derandomize=True, max_examples=400, deadline=None)
@given(data=st.data())
def test_fast_check_agrees_with_jsonschema(kind, data):
    doc = data.draw(documents(kind))
    reference = Draft202012Validator(SCHEMAS[kind]).is_valid(doc)
    assert compile_subset(SCHEMAS[kind]).proves_valid(doc) == reference  # type: ignore[union-attr]


@pytest.mark.parametrize("kind", files.KINDS)
def test_generated_documents_are_mostly_valid(kind):
    # the generator must exercise the valid side (else agreement is only about invalid ones)
    valid = []

    @settings(derandomize=True, max_examples=100, deadline=None)
    @given(data=st.data())
    def collect(data):
        valid.append(Draft202012Validator(SCHEMAS[kind]).is_valid(
            data.draw(st.builds(lambda d: d, documents(kind)))))

    collect()
    assert sum(valid) >= 30


def test_refuses_keywords_outside_the_subset():
    assert compile_subset({"type": "object", "patternProperties": {"^a": {}}}) is None
    assert compile_subset({"$ref": "#/$defs/x"}) is None
    assert compile_subset({"enum": [1, 2]}) is None  # non-string enums: jsonschema's equality
    assert compile_subset({"dependentSchemas": {"a": {}}}) is None
    fast = compile_subset({"type": "array", "uniqueItems": True})
    assert fast is not None and not fast.proves_valid([1, 2])  # undecided -> not proven
    assert fast.proves_valid(["a", "b"]) and not fast.proves_valid(["a", "a"])


def test_type_rules_are_jsonschema_s():
    fast = compile_subset({"type": "integer", "minimum": 0})
    assert fast is not None
    assert fast.proves_valid(3) and fast.proves_valid(3.0) and not fast.proves_valid(3.5)
    assert not fast.proves_valid(True) and not fast.proves_valid(-1)
    num = compile_subset({"type": "number"})
    assert num is not None and not num.proves_valid(False) and num.proves_valid(np.float64(1))
    assert not compile_subset({"type": "array"}).proves_valid((1, 2))  # type: ignore[union-attr]


def test_invalid_document_still_gets_jsonschema_s_message(tmp_path):
    model = random_model(np.random.default_rng(0), 4, 2, 3, omega=-4.1)
    doc = files.fit_to_dict(make_fit(model))
    doc["circles"]["count"] = -1
    with pytest.raises(FileFormatError, match=r"at circles/count: -1 is less than the minimum"):
        files.validate_document(doc, "fit", "f.json")


def test_writing_and_reading_valid_files_never_imports_jsonschema(tmp_path):
    code = (
        "import sys, numpy as np\n"
        "from ilctool.core.types import FourierFit\n"
        "from ilctool.io import files\n"
        "fit = FourierFit(order=1, omega=-4.1, outputs=('u', 'v'), a0=[0.1, 0.2],\n"
        "                 a=[[0.01, 0.02]], b=[[0.03, 0.04]], a0_se=[0.001] * 2,\n"
        "                 a_se=[[0.001] * 2], b_se=[[0.001] * 2], circles=(3, 4, 5),\n"
        "                 source={'file': 'x.mcap'}, frame='rotating',\n"
        "                 se_method='circle-spread')\n"
        f"p = files.write_fit({str(tmp_path / 'f.json')!r}, fit)\n"
        "files.read_fit(p)\n"
        "print([m for m in sys.modules if m.startswith('jsonschema')])\n"
    )
    res = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True,
                         check=True)
    assert res.stdout.strip() == "[]", res.stderr
