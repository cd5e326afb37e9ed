"""Workflows: the numerical core composed with the log readers and the file writers.

One module per job, called the same way by the ``ilctool`` commands and by a notebook:

- :mod:`ilctool.workflows.fit`: a flight log -> :class:`~ilctool.core.types.FourierFit`
  (reader -> signals -> circles -> rotating-frame error -> fit), and a log's description;
- :mod:`ilctool.workflows.learn`: the paper's whole experiment on the simulator;
- :mod:`ilctool.workflows.identify`: flight logs -> identification data;
- :mod:`ilctool.workflows.simulate`: fly the simulated rig and write logs.

The submodules are imported on use (none is imported here), so importing the package is light.
"""

from __future__ import annotations

__all__: list[str] = []
