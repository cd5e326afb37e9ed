"""Identification: the harmonic response :math:`J_k` from experiments and from ordinary flights.

- :mod:`~ilctool.core.identification.excitation`: the design of the perturbation experiments;
- :mod:`~ilctool.core.identification.estimation`: :math:`J_k` with standard errors from them;
- :mod:`~ilctool.core.identification.refinement`: a prior :math:`J_k` refined from the learning
  history;
- :mod:`~ilctool.core.identification.reference_id`: a setpoint -> position response from
  flights of a periodic path.

Import each name from its module; the package itself imports nothing.
"""

from __future__ import annotations

__all__: list[str] = []
