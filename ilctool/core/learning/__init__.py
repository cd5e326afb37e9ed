"""Learning: the laws, the filter across iterations, the convergence monitor, transfer.

- :mod:`~ilctool.core.learning.pinv`: the paper's law (Eq. 25), the pseudo-inverse step;
- :mod:`~ilctool.core.learning.regularized`: the regularised, constrained law (cvxpy);
- :mod:`~ilctool.core.learning.kalman`: the Kalman estimate of the repeatable error;
- :mod:`~ilctool.core.learning.supervised`: a law under the monitor (:class:`LawSettings`);
- :mod:`~ilctool.core.learning.monitor`, :mod:`~ilctool.core.learning.convergence`: did the
  last step do what it predicted, and does the law converge;
- :mod:`~ilctool.core.learning.transfer`: learned offsets carried to another speed or vehicle.

Import each name from its module. The names of :mod:`~ilctool.core.learning.pinv` are still
found here, with a ``DeprecationWarning``, for one release (this was that module's path).
"""

from __future__ import annotations

import importlib
import warnings
from typing import Any

__all__: list[str] = []


def __getattr__(name: str) -> Any:
    pinv = importlib.import_module("ilctool.core.learning.pinv")
    if name in pinv._DEPRECATED:
        return getattr(pinv, name)  # renamed there too: its warning names the new name
    if name in pinv.__all__:
        warnings.warn(f"ilctool.core.learning.{name} moved to ilctool.core.learning.pinv; the "
                      f"old path goes in the next release", DeprecationWarning, stacklevel=2)
        return getattr(pinv, name)
    raise AttributeError(f"module 'ilctool.core.learning' has no attribute {name!r}")
