"""Bounded JSON/TOML loaders (ilctool.io.safe_load): every hostile shape is one ilctool error."""

from __future__ import annotations

import json

import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from ilctool.errors import FileFormatError, ScenarioError, TopicError
from ilctool.io import safe_load
from ilctool.io.safe_load import MAX_DEPTH


def nest(depth: int, open_: str = "[", close: str = "]") -> str:
    return open_ * depth + close * depth


@pytest.mark.parametrize("text, needle", [
    (nest(100_000), "nested more than 64"),
    (nest(MAX_DEPTH + 1), "nested more than 64"),
    ('{"a":' * 5000 + "1" + "}" * 5000, "nested more than 64"),
    ("1" + "0" * 4000, "4001 digits"),
    ("-" + "9" * 5000, "5000 digits"),
    ("1e400", "out of the range of a double"),
    ("[-1e999]", "out of the range of a double"),
    ("NaN", "NaN is not allowed"),
    ("[Infinity]", "Infinity is not allowed"),
    ("{", "not valid JSON"),
])
def test_hostile_json(text, needle):
    with pytest.raises(FileFormatError, match=needle) as info:
        safe_load.loads_json(text, "f.json")
    assert str(info.value).startswith("f.json: ") and "\n" not in str(info.value)


def test_bounds_are_inclusive():
    value = safe_load.loads_json(nest(MAX_DEPTH), "f.json")
    depth = 0
    while isinstance(value, list):
        depth += 1
        value = value[0] if value else None
    assert depth == MAX_DEPTH
    assert safe_load.loads_json("9" * 64, "f.json") == int("9" * 64)
    assert safe_load.loads_json("1.7976931348623157e308", "f.json") == 1.7976931348623157e308


@settings(derandomize=True, max_examples=200, deadline=None)
@given(value=st.recursive(
    st.none() | st.booleans() | st.integers(-(2**63), 2**63) | st.text(max_size=5)
    | st.floats(allow_nan=False, allow_infinity=False),
    lambda children: st.lists(children, max_size=3) | st.dictionaries(st.text(max_size=3),
                                                                      children, max_size=3),
    max_leaves=20))
def test_ordinary_json_parses_as_the_standard_library(value):
    text = json.dumps(value)
    assert safe_load.loads_json(text, "f.json") == json.loads(text)


def test_files_size_and_encoding(tmp_path):
    big = tmp_path / "big.json"
    big.write_bytes(b" " * 101)
    with pytest.raises(FileFormatError, match="101 bytes, more than the 100"):
        safe_load.load_json(big, "fit file", max_bytes=100)
    latin = tmp_path / "latin.json"
    latin.write_bytes(b'{"a": "\xe9"}')
    with pytest.raises(FileFormatError, match="not UTF-8 text at byte 7"):
        safe_load.load_json(latin)
    with pytest.raises(FileFormatError, match="no such file"):
        safe_load.load_json(tmp_path / "missing.json")
    with pytest.raises(FileFormatError, match="is a directory"):
        safe_load.load_json(tmp_path)
    (tmp_path / "empty.json").write_text("  \n")
    with pytest.raises(FileFormatError, match="empty file"):
        safe_load.load_json(tmp_path / "empty.json")


@pytest.mark.parametrize("text, needle", [
    ("a = " + nest(100_000), "nested more than 64"),
    ("a = " + "{b = " * 3000 + "1" + "}" * 3000, "nested more than 64"),
    ("a" + ".a" * 20_000 + " = 1", "dotted key of more than 64"),
    ('"a"' + '."a"' * 100 + " = 1", "dotted key of more than 64"),
    ("".join(f"[{'t.' * k}x]\n" for k in range(70)), "more than 64"),
    ("[" + "t." * 60 + "x]\n" + "k." * 10 + "v = 1\n", "nested more than 64"),
    ("a = 1" + "0" * 4000, "64-bit range"),
    ("a = 1" + "0" * 5000, "64-bit range"),
    ("a = 9223372036854775808", "64-bit range"),
    ("a = [", "not valid TOML"),
])
@pytest.mark.parametrize("error", [ScenarioError, TopicError])
def test_hostile_toml(text, needle, error):
    with pytest.raises(error, match=needle) as info:
        safe_load.loads_toml(text, "s.toml", error=error)
    assert "\n" not in str(info.value)


def test_ordinary_toml():
    text = ('name = "x"\na.b.c = 1.5\n"q.k".v = -9223372036854775808\n'
            "[t]\nlist = [1.0, 2.5, \"1.2.3\"]\n")
    assert safe_load.loads_toml(text, "s.toml") == {
        "name": "x", "a": {"b": {"c": 1.5}}, "q.k": {"v": -(2**63)},
        "t": {"list": [1.0, 2.5, "1.2.3"]}}
    assert safe_load.loads_toml("a" + ".a" * (MAX_DEPTH - 2) + " = 1", "s.toml")


def test_check_depth_is_iterative():
    deep: list = []
    for _ in range(200_000):  # far beyond the recursion limit
        deep = [deep]
    with pytest.raises(FileFormatError, match="nested more than 64"):
        safe_load.check_depth(deep, "x")


def _depth(value) -> int:
    if isinstance(value, list):
        return 1 + max((_depth(v) for v in value), default=0)
    if isinstance(value, dict):
        return 1 + max((_depth(v) for v in value.values()), default=0)
    return 0


_TRICKY = st.text(alphabet='[]{}"\\,:ab\u00e9\u2028', max_size=6)


@settings(derandomize=True, max_examples=300, deadline=None)
@given(value=st.recursive(st.integers() | _TRICKY,
                          lambda c: st.lists(c, max_size=3)
                          | st.dictionaries(_TRICKY, c, max_size=3), max_leaves=25),
       ascii_only=st.booleans())
def test_text_depth_of_large_documents_equals_the_nesting(value, ascii_only):
    text = json.dumps(value, ensure_ascii=ascii_only)
    assert safe_load._json_text_depth(text) == _depth(value)


@pytest.mark.parametrize("tail, needle", [
    ("[" * (MAX_DEPTH + 1) + "]" * (MAX_DEPTH + 1), "nested more than 64"),
    ("1e400", "out of the range"),
    ("-1E+999", "out of the range"),
    ("1" * 65, "65 digits"),
])
def test_large_documents_take_the_fast_path_with_the_same_bounds(tail, needle):
    pad = ", ".join(["0.5"] * 40_000)  # > 64 KiB of ordinary numbers
    with pytest.raises(FileFormatError, match=needle):
        safe_load.loads_json(f"[{pad}, {tail}]", "big.json")
    ok = f'[{pad}, "e123 1e400 {"9" * 10}", [[1.5e300]]]'
    assert safe_load.loads_json(ok, "big.json")[-1] == [[1.5e300]]
