"""Simulators of the paper's rig and of a quadrocopter, flying closed loop, logged like real ones.

Two vehicles, each a package:

- :mod:`ilctool.sim.rig`: the rig's simulator, a quadrocopter balancing a pendulum on a circle
  (plant, estimator, controller, the flight loop, identification experiments, the log). The
  rig itself (parameters and nominal circle, nonlinear physics, linearization, LQR) is
  :mod:`ilctool.rig`, beside this package: the simulator flies that model, the learning and
  identification use it without simulating;
- :mod:`ilctool.sim.quad`: a quadrotor under a cascaded position controller (Crazyflie, PX4)
  flying a setpoint table, with its own scenarios, closed-loop truth and log.

Shared by both, or about flights in general:

- :mod:`~ilctool.sim.scenarios`, :mod:`~ilctool.sim.disturbances`: what differs from the
  controller's model (repeatable disturbances, seeded noise and turbulence), bundled as TOML
  scenarios (the rig's; the quad's reuse the disturbance models);
- :mod:`~ilctool.sim.paths`: nominal periodic paths with exact derivatives for the quad;
- :mod:`~ilctool.sim.archive`: archives of simulated logs in every format, corrupt files
  included;
- :mod:`~ilctool.sim.rotorpy_bridge`: an exported setpoint table flown on rotorpy, an
  independent simulator.

Import each name from its module (``from ilctool.sim.rig.run import SimConfig, simulate``); the
package itself imports nothing, so ``import ilctool.sim.scenarios`` stays light.
"""

from __future__ import annotations

__all__: list[str] = []
