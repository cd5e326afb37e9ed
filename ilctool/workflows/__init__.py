"""Workflows: the numerical core composed with the log readers and the file writers.

One module per job, called the same way by the ``ilctool`` commands and by a notebook:

- :mod:`ilctool.workflows.fit`: a flight log or plain arrays ->
  :class:`~ilctool.core.types.FourierFit` (reader -> signals -> circles -> rotating-frame
  error -> fit), and a log's description;
- :mod:`ilctool.workflows.update`: fit + model -> the next corrections, with the hard limits,
  the divergence warning, the provenance and the robust convergence report;
- :mod:`ilctool.workflows.learn`: the paper's whole experiment on the simulator (on disk or in
  memory);
- :mod:`ilctool.workflows.identify`: flight logs -> correction experiments and state data ->
  a harmonic-form model (its options: :mod:`ilctool.workflows.identify_options`);
  :mod:`ilctool.workflows.identify_files`: every method, to a file, and the whole
  ``ilctool identify`` (:mod:`ilctool.workflows.identify_reference`: ``--method reference``);
- :mod:`ilctool.workflows.simulate`: fly the simulated rig and write logs, and the excitation
  set; :mod:`ilctool.workflows.simulate_files`: the whole ``ilctool simulate``;
- :mod:`ilctool.workflows.rig_model`: the rig's closed-loop model to a file (``ilctool model``);
- :mod:`ilctool.workflows.documents`: load and save any ilctool file by its format tag.

The submodules are imported on use (none is imported here), so importing the package is light.
"""

from __future__ import annotations

__all__: list[str] = []
