"""The identification experiments of the simulated rig: one perturbation per flight.

:func:`excitation_set` is the perturbation set of
:func:`~ilctool.core.identification.excitation.excitation_design` for the rig's inputs, with default
amplitudes sized for it (responses of 2-6 cm at the default circle, far above the noise of the
``paper`` scenario's fits and small enough for the loop to stay linear).
:func:`ilctool.workflows.simulate.fly_excitation` flies them and writes the files.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence

from ilctool.core.identification.excitation import excitation_design
from ilctool.core.types import Corrections
from ilctool.rig.parameters import INPUT_NAMES, RigParameters

__all__ = ["DEFAULT_AMPLITUDES", "NO_EFFECT", "excitation_set"]

#: Perturbation amplitude per rig input: thrust m/s^2, rates rad/s.
DEFAULT_AMPLITUDES: Mapping[str, float] = {"a": 1.5, "mu_dot": 0.45, "nu_dot": 0.45,
                                           "alpha_dot": 0.45}


#: Rig inputs that move none of the errors u, v, w, p, q: the heading rate (the rotating-frame
#: errors do not depend on the heading; the physics model's J_k have zero columns for it).
#: ``ilctool identify --fly-excitation`` neither excites nor identifies them unless asked to.
NO_EFFECT: tuple[str, ...] = ("alpha_dot",)


def excitation_set(order: int = 1, amplitudes: Mapping[str, float] | None = None, *,
                   params: RigParameters | None = None, design: str = "separate",
                   base: Corrections | None = None,
                   inputs: Sequence[str] = INPUT_NAMES) -> list[Corrections]:
    """The perturbation set for the rig (baseline first); see
    :func:`~ilctool.core.identification.excitation.excitation_design`."""
    amps = {k: v for k, v in DEFAULT_AMPLITUDES.items() if k in inputs}
    amps.update(dict(amplitudes or {}))   # an unknown name is refused by excitation_design
    omega = (params or RigParameters()).omega if base is None else base.omega
    return excitation_design(order, inputs, amps, omega, design=design, base=base)
