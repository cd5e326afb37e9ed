"""Paths: where a flight flew, in what phase, and the error in which frame.

One package for everything a path is detected or described by:

- :mod:`~ilctool.core.paths.circles`: the circle a reference flies, its on-circle interval;
- :mod:`~ilctool.core.paths.periodic`: any closed periodic reference: on-path interval, period,
  laps and phase;
- :mod:`~ilctool.core.paths.period`: the period from the autocorrelation, the path's own series;
- :mod:`~ilctool.core.paths.segmentation`: the circle's geometry, phase, complete circles and
  iterations;
- :mod:`~ilctool.core.paths.frames`: the error frames (rotating, inertial, along the path);
- :mod:`~ilctool.core.paths.nominal`: a nominal path given by the user, one period in phase;
- :mod:`~ilctool.core.paths.trajectory`: piecewise polynomial trajectories (Crazyflie uploads);
- :mod:`~ilctool.core.paths.passes`: the passes of an uploaded trajectory in a log;
- :mod:`~ilctool.core.paths.shaped_trajectory`: a trajectory plus setpoint offsets over a pass.

Import each name from its module; the package itself imports nothing.
"""

from __future__ import annotations

__all__: list[str] = []
