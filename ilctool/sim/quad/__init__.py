"""The bundled quad: a quadrotor under a cascaded position controller, flying a setpoint table.

A second vehicle beside the pendulum rig (:mod:`ilctool.sim.rig`), for learning on position-
controlled flight stacks (Crazyflie, PX4, ArduPilot): corrections are setpoint offsets and the
model is the closed loop's response from setpoint to position. Modules (data flows top down):

- :mod:`~ilctool.sim.quad.scenarios`: tilt lag, command delay, thrust mismatch, wind and drag,
  turbulence, motion-capture noise (the rig's disturbance models and TOML tables where they fit);
- :mod:`~ilctool.sim.quad.params`: the vehicle and its PID position -> velocity -> attitude
  cascade with velocity and acceleration feed-forward;
- :mod:`~ilctool.sim.quad.schedule`: the setpoints of a flight: an approach along the path from
  hover, then one period (a setpoint table or a :class:`~ilctool.core.paths.nominal.NominalPath`)
  looped from row 0;
- :mod:`~ilctool.sim.quad.run`: :func:`simulate_quad` flies it, :class:`QuadResult`;
- :mod:`~ilctool.sim.quad.linear`: the truth for tests: ``G(j w)`` per axis, the steady error;
- :mod:`~ilctool.sim.quad.recording`: a flight as a log (every format of
  :mod:`ilctool.io.writers`).

Import each name from its module (``from ilctool.sim.quad.run import QuadConfig,
simulate_quad``); the package itself imports nothing.
"""

from __future__ import annotations

__all__: list[str] = []
