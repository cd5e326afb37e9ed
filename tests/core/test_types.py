"""Value types refuse malformed fields with their own IlcError, never a bare builtin."""

from __future__ import annotations

import numpy as np
import pytest

from ilctool.core.types import Corrections, FourierFit, HarmonicModel
from ilctool.errors import CorrectionsError, FitError, ModelError


def _fit(**over):
    kw = dict(order=1, omega=2.0, outputs=("u",), a0=[0.0], a=[[0.0]], b=[[0.0]],
              a0_se=[0.0], a_se=[[0.0]], b_se=[[0.0]])
    return FourierFit(**{**kw, **over})


def _corr(**over):
    kw = dict(iteration=1, order=0, omega=2.0, inputs=("a",), r0=[0.0], r=[], s=[])
    return Corrections(**{**kw, **over})


def _harmonic(**over):
    kw = dict(omega=2.0, inputs=("a",), outputs=("u",), J0=[[1.0]], J=[])
    return HarmonicModel(**{**kw, **over})


@pytest.mark.parametrize("build, error, message", [
    (lambda: _fit(omega="fast"), FitError, "omega must be a number"),
    (lambda: _fit(omega=0.0), FitError, "finite and non-zero"),
    (lambda: _fit(order=None), FitError, "order must be a non-negative integer"),
    (lambda: _fit(order=1.5), FitError, "order must be a non-negative integer"),
    (lambda: _fit(peak_horizontal="x"), FitError, "peak_horizontal is not a numeric"),
    (lambda: _corr(iteration="one"), CorrectionsError, "iteration must be an integer"),
    (lambda: _corr(iteration=1.5), CorrectionsError, "iteration must be an integer"),
    (lambda: _corr(gamma="q"), CorrectionsError, "gamma must lie in"),
    (lambda: _corr(order="x"), CorrectionsError, "order must be a non-negative integer"),
    (lambda: _harmonic(omega=None), ModelError, "omega must be a number"),
    (lambda: _harmonic(J=[[[1.0, 2.0], [3.0]]]), ModelError, "J is not a numeric array"),
    (lambda: _harmonic(J=np.zeros((1, 2, 2)), J_se=[[[1.0], [2.0, 3.0]]]), ModelError,
     "J_se is not a numeric array"),
])
def test_malformed_fields(build, error, message):
    with pytest.raises(error, match=message):
        build()


def test_empty_harmonics_take_the_expected_shape():
    h = _harmonic(J=[], J_se=np.zeros(0))
    assert h.J.shape == (0, 2, 2) and h.J_se.shape == (0, 2, 2) and h.order == 0
    assert _fit(peak_horizontal=np.float64(0.25)).peak_horizontal == 0.25
