"""JSON file contracts: schema round trips, atomic writes, and every kind of bad file."""

from __future__ import annotations

import json

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from jsonschema import Draft202012Validator

from ilctool.core.types import ClosedLoopModel, Corrections, FourierFit
from ilctool.errors import FileFormatError, OutputExistsError
from ilctool.io import files
from tests.core.conftest import random_model


def make_fit(model: ClosedLoopModel, order: int = 1, seed: int = 0) -> FourierFit:
    rng = np.random.default_rng(seed)
    p = model.n_outputs
    return FourierFit(order=order, omega=model.omega, outputs=model.outputs,
                      a0=rng.normal(size=p), a=rng.normal(size=(order, p)),
                      b=rng.normal(size=(order, p)), a0_se=np.full(p, 0.01),
                      a_se=np.full((order, p), 0.01), b_se=np.full((order, p), 0.01),
                      circles=(3, 4, 5), rms=np.full(p, 0.1), peak=np.full(p, 0.3),
                      peak_horizontal=0.4, source={"file": "x.mcap", "sha256": "0" * 64})


@pytest.fixture
def model():
    return random_model(np.random.default_rng(0), 4, 2, 3, omega=-4.1)


def test_schemas_are_valid_draft_2020_12():
    for kind in files.KINDS:
        schema = json.loads((files.SCHEMA_DIR / f"{kind}.schema.json").read_text())
        Draft202012Validator.check_schema(schema)
        assert schema["$schema"].endswith("2020-12/schema")


def test_model_round_trip_is_exact(tmp_path, model):
    path = files.write_model(tmp_path / "m.json", model)
    back = files.read_model(path)
    for name in ("A_cl", "B", "C"):
        np.testing.assert_array_equal(getattr(back, name), getattr(model, name))
    assert back.omega == model.omega and back.outputs == model.outputs
    text = path.read_text()
    assert json.loads(text)["format"] == "ilctool.model/1"
    assert text == files.dumps(json.loads(text))  # sorted keys, stable


@settings(max_examples=30, deadline=None)
@given(values=st.lists(st.floats(min_value=-1e6, max_value=1e6, width=64), min_size=3,
                       max_size=3))
def test_floats_survive_exactly(tmp_path_factory, values):
    # any float64 an offset may hold (beyond +-1e6 is refused: io.numbers.MAX_VALUE)
    d = tmp_path_factory.mktemp("f")
    c = Corrections(iteration=1, order=0, omega=2.0, inputs=("a", "b", "c"), r0=values,
                    r=np.zeros((0, 3)), s=np.zeros((0, 3)), gamma=0.3, method="pinv")
    back = files.read_corrections(files.write_corrections(d / "c.json", c))
    assert back.r0.tolist() == list(values)


def test_fit_and_corrections_round_trip(tmp_path, model):
    fit = make_fit(model, order=2)
    back = files.read_fit(files.write_fit(tmp_path / "f.json", fit))
    np.testing.assert_array_equal(back.b, fit.b)
    assert back.circles == (3, 4, 5) and back.peak_horizontal == 0.4
    corr = Corrections(iteration=2, order=2, omega=model.omega, inputs=model.inputs,
                       r0=[1.0, 2.0], r=[[0.1, 0.2], [0.3, 0.4]], s=[[0.5, 0.6], [0.7, 0.8]],
                       gamma=0.3, method="pinv",
                       predicted={"outputs": list(model.outputs), "a0": [0, 0, 0],
                                  "a": [[0, 0, 0]] * 2, "b": [[0, 0, 0]] * 2},
                       provenance={"fit": {"sha256": "ab"}})
    back = files.read_corrections(files.write_corrections(tmp_path / "c.json", corr))
    np.testing.assert_array_equal(back.s, corr.s)
    np.testing.assert_allclose(back.evaluate(np.array([0.0, 1.0])),
                               corr.evaluate(np.array([0.0, 1.0])))


def test_refuses_overwrite_without_force_and_leaves_no_temp(tmp_path, model):
    path = files.write_model(tmp_path / "m.json", model)
    before = path.read_bytes()
    with pytest.raises(OutputExistsError, match="already exists"):
        files.write_model(path, model)
    assert path.read_bytes() == before
    files.write_model(path, model, force=True)
    assert sorted(p.name for p in tmp_path.iterdir()) == ["m.json"]


def test_unwritable_outputs_are_one_line_errors(tmp_path, model):
    from ilctool.errors import OutputError, OutputExistsError

    (tmp_path / "plain").write_text("x")
    with pytest.raises(OutputError, match="cannot create the directory"):
        files.write_model(tmp_path / "plain" / "m.json", model)
    with pytest.raises(OutputExistsError, match="is a directory"):
        files.write_model(tmp_path, model, force=True)
    assert sorted(p.name for p in tmp_path.iterdir()) == ["plain"]


def test_sha256_of_file_and_directory(tmp_path):
    (tmp_path / "d").mkdir()
    (tmp_path / "d" / "a").write_bytes(b"abc")
    import hashlib
    assert files.sha256_file(tmp_path / "d" / "a") == hashlib.sha256(b"abc").hexdigest()
    assert len(files.sha256_file(tmp_path / "d")) == 64


def _doc(tmp_path, model):
    return json.loads(files.write_model(tmp_path / "good.json", model).read_text())


@pytest.mark.parametrize("mutate, message", [
    (lambda d: d.pop("B"), "at .*: .*'B'|required"),
    (lambda d: d.update(format="ilctool.fit/1"), "format tag 'ilctool.fit/1'"),
    (lambda d: d.pop("format"), "no format tag"),
    (lambda d: d.update(B=d["B"][:-1]), "B has 3 rows but A_cl has 4 states"),
    (lambda d: d.update(C=[[1.0]]), "C has 1 columns"),
    (lambda d: d.update(omega="fast"), "at omega"),
    (lambda d: d.update(outputs=["u", "u", "w"]), "non-unique|unique"),
])
def test_bad_model_files(tmp_path, model, mutate, message):
    doc = _doc(tmp_path, model)
    mutate(doc)
    bad = tmp_path / "bad.json"
    bad.write_text(json.dumps(doc))
    with pytest.raises(FileFormatError, match=message) as info:
        files.read_model(bad)
    assert "bad.json" in str(info.value) and "\n" not in str(info.value)


@pytest.mark.parametrize("content, message", [
    (b"", "empty file"),
    (b"{not json", "not valid JSON"),
    (b"[1, 2]", "expected a JSON object"),
    (b"\xff\xfe\x00", "not UTF-8"),
])
def test_unreadable_files(tmp_path, content, message):
    bad = tmp_path / "bad.json"
    bad.write_bytes(content)
    with pytest.raises(FileFormatError, match=message):
        files.read_fit(bad)


def test_nan_is_refused_on_read_and_write(tmp_path, model):
    doc = _doc(tmp_path, model)
    text = json.dumps(doc).replace(str(doc["omega"]), "NaN", 1)
    (tmp_path / "nan.json").write_text(text)
    with pytest.raises(FileFormatError, match="NaN"):
        files.read_model(tmp_path / "nan.json")
    with pytest.raises(FileFormatError, match="non-finite"):
        files.dumps({"x": float("nan")})


def test_missing_file_and_directory(tmp_path):
    with pytest.raises(FileFormatError, match="no such file"):
        files.read_corrections(tmp_path / "nope.json")
    with pytest.raises(FileFormatError, match="is a directory"):
        files.read_corrections(tmp_path)


def test_harmonic_model_round_trip_and_forms(tmp_path, model):
    from ilctool.core.harmonic import harmonic_matrices
    from ilctool.core.types import HarmonicModel

    Js = harmonic_matrices(model, 2)
    h = HarmonicModel(omega=model.omega, inputs=model.inputs, outputs=model.outputs, J0=Js[0],
                      J=np.stack(Js[1:]), J0_se=np.zeros_like(Js[0]),
                      J_se=np.zeros((2, *Js[1].shape)), method="test")
    both = files.write_model(tmp_path / "both.json", model, harmonic=h)
    back = files.read_model(both)
    assert isinstance(back, HarmonicModel) and back.order == 2
    np.testing.assert_array_equal(back.J, h.J)
    assert isinstance(files.read_model(both, form="state-space"), ClosedLoopModel)
    only = files.write_model(tmp_path / "h.json", h)
    assert isinstance(files.read_model(only), HarmonicModel)
    with pytest.raises(FileFormatError, match="no state-space form"):
        files.read_model(only, form="state-space")
    with pytest.raises(FileFormatError, match="no harmonic form"):
        files.read_model(files.write_model(tmp_path / "ss.json", model), form="harmonic")
    # a ragged J (valid for the schema: arrays of arrays of numbers) is a one-line file error
    doc = json.loads(only.read_text())
    doc["harmonic"]["J"][1] = doc["harmonic"]["J"][1][:-1] + [doc["harmonic"]["J"][1][-1][:1]]
    (tmp_path / "ragged.json").write_text(json.dumps(doc))
    with pytest.raises(FileFormatError, match="ragged.json: model: J is not a numeric array"):
        files.read_model(tmp_path / "ragged.json")
    # the update law gives the same corrections from either form
    from ilctool.core.learning.pinv import law_update

    fit = make_fit(model, order=2)
    a = law_update(fit, model).corrections
    b = law_update(fit, back).corrections
    np.testing.assert_allclose(a.r, b.r)
    np.testing.assert_allclose(a.s, b.s)
    np.testing.assert_allclose(a.r0, b.r0)


def test_model_size_is_capped_before_validation(tmp_path, model):
    doc = files.model_to_dict(model)
    n = files.MAX_MODEL_STATES + 1
    doc.update(states=[f"x{i}" for i in range(n)], A_cl=[[0] * n] * n)
    path = tmp_path / "big.json"
    path.write_text(json.dumps(doc))
    with pytest.raises(FileFormatError, match=f"big.json: model has {n} states .*256"):
        files.read_model(path)
    doc = files.model_to_dict(model)
    doc["outputs"] = [f"y{i}" for i in range(files.MAX_CHANNELS + 1)]
    path.write_text(json.dumps(doc))
    with pytest.raises(FileFormatError, match="65 outputs"):
        files.read_model(path)


def test_hostile_json_files_are_one_line(tmp_path, model):
    good = json.loads(files.write_model(tmp_path / "m.json", model).read_text())
    cases = {
        "deep": '{"format": "ilctool.model/1", "x": ' + "[" * 100_000 + "]" * 100_000 + "}",
        "digits": json.dumps(good).replace(json.dumps(good["omega"]), "1" + "0" * 4000),
        "inf": json.dumps(good).replace(json.dumps(good["omega"]), "-1e999"),
        "tag": json.dumps({**good, "format": "x" * 10_000}),
    }
    for name, text in cases.items():
        (tmp_path / f"{name}.json").write_text(text)
        with pytest.raises(FileFormatError) as info:
            files.read_model(tmp_path / f"{name}.json")
        message = str(info.value)
        assert message.startswith(str(tmp_path / f"{name}.json") + ": ")
        assert "\n" not in message and len(message) < 300
