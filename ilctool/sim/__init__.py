"""The simulated rig: a quadrocopter balancing a pendulum on a circle, logged like a real one.

Modules (data flows top to bottom):

- :mod:`~ilctool.sim.scenarios`, :mod:`~ilctool.sim.disturbances`: what differs from the
  controller's model (repeatable disturbances, seeded noise), bundled as TOML scenarios;
- :mod:`~ilctool.sim.rig.plant`: the nonlinear 16-state plant with its on-board rate loop, RK4;
- :mod:`~ilctool.sim.rig.estimator`: motion capture to a latency-compensated rotating-frame state;
- :mod:`~ilctool.sim.rig.controller`: ``v = v_bar + K x~ + v_hat(theta)`` at 50 Hz;
- :mod:`~ilctool.sim.rig.run`: :func:`simulate` ties them into a flight, :class:`SimResult`;
- :mod:`~ilctool.sim.rig.recording`: a flight as the log of the simulator's log contract.

Import each name from its module (``from ilctool.sim.rig.run import SimConfig, simulate``); the
package itself imports nothing, so ``import ilctool.sim.scenarios`` stays light.
"""

from __future__ import annotations

__all__: list[str] = []
