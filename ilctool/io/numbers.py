"""The numeric boundary of the files ilctool reads and writes: finite and plausible values.

JSON already refuses NaN and infinity (:mod:`ilctool.io.safe_load`), but ``1e300`` is a finite
number that overflows the first product it enters: offsets of ``1e300`` m, an iteration of
``1e300``, a covariance of ``-1`` or ``1e300`` reach numpy as warnings, ``inf`` rows in an export
or a ``LinAlgError`` traceback. :func:`check_document` walks the fields of a fit, corrections or
model document (on read and before a write) and refuses, in one line naming the file and the field:

- coefficients and offsets (``a0``, ``a``, ``b``, ``r0``, ``r``, ``s``, ``predicted``, the
  nominal path) beyond :data:`MAX_VALUE` in magnitude, standard errors that are negative;
- an ``iteration`` that is not an integer in ``0..MAX_ITERATION``; ``omega`` of magnitude above
  :data:`MAX_OMEGA` rad/s; a nominal period that is not in ``(0, MAX_PERIOD_S]``;
- filter covariances that are not symmetric, have a negative diagonal or eigenvalue, or entries
  beyond :data:`MAX_COVARIANCE`; a negative process noise or step scale;
- in a model, any number (matrix entry, harmonic response, parameter) beyond
  :data:`MAX_COVARIANCE`, and ``omega`` as above.

The command line turns the numerical failures that remain (a ``LinAlgError``, an overflow
warning made an error, ``FloatingPointError``) into one line too (:func:`numeric_failure`).
"""

from __future__ import annotations

from collections.abc import Iterable, Mapping
from typing import Any

import numpy as np

from ilctool.errors import FileFormatError

__all__ = ["FP_WARNINGS", "MAX_COVARIANCE", "MAX_ITERATION", "MAX_OMEGA", "MAX_PERIOD_S",
           "MAX_VALUE", "check_document", "check_iteration", "numeric_failure"]

#: numpy's floating-point warnings, made errors inside a command and a batch task (the command
#: line keeps its own copy, :data:`ilctool.cli.main._FP_WARNINGS`, to stay numpy-free).
FP_WARNINGS = r"(overflow|invalid value|divide by zero|underflow) encountered"
#: Largest magnitude of a coefficient, offset or standard error (m, rad, m/s): 1000 km.
MAX_VALUE = 1e6
#: Largest covariance entry (m^2), and largest number in a model.
MAX_COVARIANCE = 1e12
#: Largest iteration number.
MAX_ITERATION = 10**9
#: Largest path frequency, rad/s.
MAX_OMEGA = 1e4
#: Longest nominal period, s (about 11.6 days).
MAX_PERIOD_S = 1e6


def _fail(where: str, field: str, problem: str) -> FileFormatError:
    return FileFormatError(f"{where}: {field} {problem}")


def check_iteration(value: Any, where: str, field: str = "iteration") -> None:
    """Refuse an iteration that is not an integer in ``0..MAX_ITERATION``."""
    if value is None:
        return
    ok = isinstance(value, (int, np.integer)) and not isinstance(value, bool)
    if isinstance(value, float) and value.is_integer():
        ok = True
    if not ok or not 0 <= value <= MAX_ITERATION:
        raise _fail(where, field, f"is {_short(value)}; an iteration is an integer in "
                                  f"0..{MAX_ITERATION:,}")


def _short(value: Any) -> str:
    text = repr(value)
    return text if len(text) <= 40 else text[:37] + "..."


def _array(value: Any, where: str, field: str) -> np.ndarray | None:
    if value is None or isinstance(value, (str, bool)):
        return None
    try:
        arr = np.asarray(value, dtype=np.float64)
    except (TypeError, ValueError, OverflowError):
        return None  # the schema words what is wrong with its shape
    if not np.all(np.isfinite(arr)):
        raise _fail(where, field, "holds a value that is not finite")
    return arr


def _bounded(value: Any, where: str, field: str, limit: float = MAX_VALUE, *,
             nonnegative: bool = False) -> None:
    arr = _array(value, where, field)
    if arr is None or arr.size == 0:
        return
    peak = float(np.max(np.abs(arr)))
    if peak > limit:
        raise _fail(where, field, f"holds {peak:.4g}, beyond the +-{limit:.0e} ilctool "
                                  "accepts")
    if nonnegative and float(np.min(arr)) < 0.0:
        raise _fail(where, field, f"holds {float(np.min(arr)):.4g}; it cannot be negative")


def _covariances(value: Any, where: str, field: str) -> None:
    if not isinstance(value, list):
        return
    for k, item in enumerate(value):
        arr = _array(item, where, f"{field}[{k}]")
        if arr is None or arr.ndim != 2 or arr.shape[0] != arr.shape[1] or arr.size == 0:
            continue
        name = f"{field}[{k}]"
        peak = float(np.max(np.abs(arr)))
        if peak > MAX_COVARIANCE:
            raise _fail(where, name, f"holds {peak:.4g}, beyond the {MAX_COVARIANCE:.0e} "
                                     "ilctool accepts")
        if not np.allclose(arr, arr.T, rtol=1e-9, atol=1e-12 * max(peak, 1e-300)):
            raise _fail(where, name, "is not symmetric")
        if float(np.min(np.diag(arr))) < 0.0:
            raise _fail(where, name, "has a negative variance on its diagonal")
        lowest = float(np.min(np.linalg.eigvalsh((arr + arr.T) / 2.0)))
        if lowest < -1e-9 * max(peak, 1e-300):
            raise _fail(where, name, f"is not positive semi-definite (eigenvalue "
                                     f"{lowest:.4g})")


def _series(doc: Mapping[str, Any], where: str, keys: Iterable[str], prefix: str = "") -> None:
    for key in keys:
        if key in doc:
            _bounded(doc[key], where, prefix + key,
                     nonnegative=key.endswith("_se") or key in ("rms", "peak"))


def check_document(doc: Any, kind: str, where: str) -> None:
    """Refuse non-finite or absurd values in a ``fit`` or ``corrections`` document.

    Raises
    ------
    FileFormatError
        ``<where>: <field> ...`` (one line).
    """
    if not isinstance(doc, Mapping) or kind not in ("fit", "corrections", "model"):
        return
    omega = doc.get("omega")
    if isinstance(omega, (int, float)) and not isinstance(omega, bool) \
            and abs(omega) > MAX_OMEGA:
        raise _fail(where, "omega", f"is {omega:.4g} rad/s, beyond the {MAX_OMEGA:.0e} "
                                    "ilctool accepts")
    if kind == "model":
        _model_numbers(doc, where)
        return
    if kind == "fit":
        _series(doc, where, ("a0", "a", "b", "a0_se", "a_se", "b_se"))
        for key in ("rms", "peak"):
            value = doc.get(key)
            if isinstance(value, Mapping):
                _bounded(list(value.values()), where, key, nonnegative=True)
        source = doc.get("source")
        if isinstance(source, Mapping):
            check_iteration(source.get("iteration"), where, "source.iteration")
        return
    check_iteration(doc.get("iteration"), where)
    _series(doc, where, ("r0", "r", "s"))
    predicted = doc.get("predicted")
    if isinstance(predicted, Mapping):
        _series(predicted, where, ("a0", "a", "b"), "predicted.")
    nominal = doc.get("nominal")
    if isinstance(nominal, Mapping):
        _series(nominal, where, ("a0", "a", "b"), "nominal.")
        period = nominal.get("period_s")
        if isinstance(period, (int, float)) and not isinstance(period, bool) \
                and not 0.0 < period <= MAX_PERIOD_S:
            raise _fail(where, "nominal.period_s", f"is {period:.6g} s; a period is in "
                                                   f"(0, {MAX_PERIOD_S:.0e}] s")
    filt = doc.get("filter")
    if isinstance(filt, Mapping):
        _covariances(filt.get("covariance"), where, "filter.covariance")
        _covariances(filt.get("joint_covariance"), where, "filter.joint_covariance")
        for key in ("process_noise", "step_scale"):
            _bounded(filt.get(key), where, f"filter.{key}", nonnegative=True)
        params = filt.get("parameters")
        if isinstance(params, list):
            for k, theta in enumerate(params):
                _bounded(theta, where, f"filter.parameters[{k}]")


def _model_numbers(doc: Mapping[str, Any], where: str) -> None:
    """Every number of a model (matrices, harmonic responses, parameters) within
    :data:`MAX_COVARIANCE` in magnitude: a walk over the parsed document (its nesting is
    bounded by :mod:`ilctool.io.safe_load`)."""
    stack: list[tuple[str, Any]] = [(k, v) for k, v in doc.items()]
    while stack:
        field, value = stack.pop()
        if isinstance(value, Mapping):
            stack.extend((f"{field}.{k}", v) for k, v in value.items())
        elif isinstance(value, list):
            numbers = [x for x in value if isinstance(x, (int, float))
                       and not isinstance(x, bool)]
            if numbers:
                peak = max(abs(float(x)) for x in numbers)
                if peak > MAX_COVARIANCE:
                    raise _fail(where, field, f"holds {peak:.4g}, beyond the "
                                              f"{MAX_COVARIANCE:.0e} ilctool accepts")
            stack.extend((field, x) for x in value if isinstance(x, (list, Mapping)))


def numeric_failure(exc: BaseException) -> str | None:
    """The one-line message for a numerical failure no layer translated, else ``None``:
    a ``LinAlgError``, a ``FloatingPointError``, an ``OverflowError`` or a numpy
    ``RuntimeWarning`` turned into an error at the command line's boundary."""
    if isinstance(exc, np.linalg.LinAlgError):
        what = f"a linear system could not be solved ({exc})"
    elif isinstance(exc, (FloatingPointError, OverflowError, RuntimeWarning)):
        what = f"a computation left the range of floating point ({exc})"
    else:
        return None
    return (f"numerical failure: {what}; an input holds values too large, too small or "
            "degenerate to compute with (run with -v for the traceback)")
