"""The simulated rig: a quadrocopter balancing a pendulum on a circle, logged like a real one.

Its parameters, physics and LQR live in :mod:`ilctool.rig`; this package flies them:

- :mod:`~ilctool.sim.rig.plant`: the nonlinear 16-state plant with its on-board rate loop, RK4;
- :mod:`~ilctool.sim.rig.estimator`: motion capture to a latency-compensated rotating-frame
  state;
- :mod:`~ilctool.sim.rig.controller`: ``v = v_bar + K x~ + v_hat(theta)`` at 50 Hz;
- :mod:`~ilctool.sim.rig.run`: :func:`~ilctool.sim.rig.run.simulate` ties them into a flight;
- :mod:`~ilctool.sim.rig.excitation`: the identification experiments, one perturbation per
  flight;
- :mod:`~ilctool.sim.rig.recording`: a flight as the log of the simulator's log contract.

Import each name from its module; the package itself imports nothing.
"""

from __future__ import annotations

__all__: list[str] = []
