"""The bundled rig's model: parameters, nonlinear dynamics, linearization and LQR design.

Import each name from the module that defines it (one import path per name):

- :mod:`~ilctool.rig.parameters`: :class:`~ilctool.rig.parameters.RigParameters`, the nominal
  circle, the state, input and output names;
- :mod:`~ilctool.rig.physics`: the 16-state inertial plant, the rotating-frame dynamics and
  the conversions between them, RK4 steps;
- :mod:`~ilctool.rig.linearize`: the rotating-frame dynamics linearized about the circle;
- :mod:`~ilctool.rig.lqr`: the rig's LQR feedback and closed-loop model;
- :mod:`~ilctool.rig.identify`: least-squares identification of that closed loop.

Light to import: importing the package loads none of them; scipy and python-control are
imported inside the functions that need them.
"""

from __future__ import annotations

__all__: list[str] = []
