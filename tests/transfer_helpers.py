"""Setpoint-offset models and learned corrections files with known answers, for the transfer
tests: a model whose ``G`` is a given
:class:`~ilctool.core.identification.reference_id.SecondOrderDelay` per axis, and corrections that
cancel a known disturbance exactly at their speed."""

from __future__ import annotations

from collections.abc import Sequence
from pathlib import Path

import numpy as np

from ilctool.core.identification.reference_id import SecondOrderDelay, offset_jacobians
from ilctool.core.paths.nominal import NominalPath
from ilctool.core.types import Corrections, FilterState, HarmonicModel
from ilctool.io import files

__all__ = ["FITS", "figure8", "model_with", "learned_corrections", "gains"]

FITS = (SecondOrderDelay(3.0, 0.7, 0.05, lead_s=0.3), SecondOrderDelay(3.0, 0.7, 0.05, lead_s=0.3),
        SecondOrderDelay(5.0, 0.9, 0.02))


def figure8(period_s: float) -> NominalPath:
    """A figure-eight (x at k = 1, y at k = 2) of 1 m at 1 m height."""
    a = np.zeros((2, 3))
    b = np.zeros((2, 3))
    b[0, 0] = 1.0
    b[1, 1] = 0.5
    return NominalPath(period_s, np.array([0.0, 0.0, 1.0]), a, b)


def gains(omega: float, order: int, fits: Sequence[SecondOrderDelay] = FITS) -> np.ndarray:
    k = np.arange(order + 1) * omega
    G = np.column_stack([f.response(k) for f in fits])
    G[0] = 1.0
    return G


def model_with(identified: Sequence[float], fits: Sequence[SecondOrderDelay] = FITS,
               harmonics: int = 4, reference_fit: bool = True) -> HarmonicModel:
    """A setpoint-offset model (``identify --method reference`` layout) with ``G = fits`` and
    measured points at ``identified`` (rad/s); ``reference_fit=False``: the harmonic form
    alone (no frequency response)."""
    omega = min(identified)
    J0, J = offset_jacobians(gains(omega, harmonics, fits))
    params: dict[str, object] = {"kind": "setpoint-offsets", "frame": "inertial",
                                 "points": [{"axis": "x", "k": 1, "omega": float(w), "re": 1.0,
                                             "im": 0.0, "se": 0.01, "amplitude_m": 1.0,
                                             "laps": 3, "source": "synthetic"}
                                            for w in identified]}
    if reference_fit:
        params["reference_fit"] = {a: {**f.as_dict(), "borrowed": False, "pool": "each"}
                                   for a, f in zip("xyz", fits, strict=True)}
    return HarmonicModel(omega=omega, inputs=("x", "y", "z"), outputs=("x", "y", "z"), J0=J0,
                         J=J, method="reference", parameters=params,
                         provenance={"tool": "test"})


def learned_corrections(path: Path, nominal: NominalPath, D: np.ndarray, *, order: int = 2,
                        sd_m: float = 1e-3, fits: Sequence[SecondOrderDelay] = FITS,
                        kalman: bool = True) -> Path:
    """Write corrections that cancel ``D`` (complex (order + 1, 3)) exactly at the nominal's
    speed through ``fits``: ``C = -((G - 1) N + D) / G``; predicted error zero with covariance
    ``sd_m^2 I`` (a Kalman filter state when ``kalman``)."""
    G = gains(nominal.omega, order, fits)
    N = np.zeros((order + 1, 3), dtype=complex)
    N[0] = nominal.a0
    m = min(order, nominal.order)
    N[1:m + 1] = nominal.a[:m] - 1j * nominal.b[:m]
    C = -((G - 1.0) * N + D) / G
    zeros = np.zeros((order, 3)).tolist()
    cov = tuple([sd_m**2 * np.eye(3)] + [sd_m**2 * np.eye(6)] * order)
    corr = Corrections(
        iteration=5, order=order, omega=nominal.omega, inputs=("x", "y", "z"),
        r0=C[0].real, r=C[1:].real, s=-C[1:].imag, gamma=1.0, method="pinv",
        predicted={"outputs": ["x", "y", "z"], "a0": [0.0, 0.0, 0.0], "a": zeros, "b": zeros},
        constraints={"law": "kalman" if kalman else "fixed"}, provenance={"tool": "test"},
        filter=FilterState(covariance=cov, process_noise=2.5e-4, step_scale=1.0) if kalman
        else None,
        nominal=nominal.as_dict(), frame="inertial")
    files.write_corrections(path, corr, force=True)
    return path
