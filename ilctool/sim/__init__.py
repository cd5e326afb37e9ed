"""The simulated rig: a quadrocopter balancing a pendulum on a circle, logged like a real one.

Modules (data flows top to bottom):

- :mod:`~ilctool.sim.scenarios`, :mod:`~ilctool.sim.disturbances`: what differs from the
  controller's model (repeatable disturbances, seeded noise), bundled as TOML scenarios;
- :mod:`~ilctool.sim.plant`: the nonlinear 16-state plant with its on-board rate loop, RK4;
- :mod:`~ilctool.sim.estimator`: motion capture to a latency-compensated rotating-frame state;
- :mod:`~ilctool.sim.controller`: ``v = v_bar + K x~ + v_hat(theta)`` at 50 Hz;
- :mod:`~ilctool.sim.run`: :func:`simulate` ties them into a flight, :class:`SimResult`;
- :mod:`~ilctool.sim.recording`: a flight as the log of the simulator's log contract.

The main names are importable from here (lazily, so ``import ilctool.sim`` stays light)::

    from ilctool.sim import SimConfig, simulate, to_recording
"""

from __future__ import annotations

from typing import Any

from ilctool.lazy import lazy_attribute

__all__ = ["SimConfig", "SimResult", "simulate", "Scenario", "load_scenario", "to_recording"]

_LAZY = {
    "SimConfig": "ilctool.sim.run",
    "SimResult": "ilctool.sim.run",
    "simulate": "ilctool.sim.run",
    "Scenario": "ilctool.sim.scenarios",
    "load_scenario": "ilctool.sim.scenarios",
    "to_recording": "ilctool.sim.recording",
}


def __getattr__(name: str) -> Any:
    return lazy_attribute(__name__, _LAZY, name)
