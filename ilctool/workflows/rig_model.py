"""The closed-loop model of the bundled rig under its LQR feedback, written to a model file
(``ilctool model``): :func:`write_rig_model` of a :class:`RigModelRequest`."""

from __future__ import annotations

import os
from collections.abc import Mapping
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from ilctool.io.files import write_model
from ilctool.io.outputs import check_outputs
from ilctool.rig.lqr import LqrWeights, rig_model
from ilctool.rig.parameters import INPUT_NAMES, STATE_NAMES

__all__ = ["INPUT_NAMES", "STATE_NAMES", "LINEARIZATIONS", "RigModelOutcome",
           "RigModelRequest", "write_rig_model"]

#: How A and B are obtained (:func:`ilctool.rig.lqr.rig_model`).
LINEARIZATIONS = ("analytic", "numeric")


@dataclass(frozen=True)
class RigModelRequest:
    """The rig, its circle and its LQR weights, and the model file to write.

    Parameters
    ----------
    output : path
        The model file (JSON, ``ilctool.model/1``).
    radius_m : float
        Circle radius R, m.
    rate_rad_s : float, optional
        Signed circle rate Omega, rad/s (default: the rate with ``p_bar = -R/2``).
    pendulum_length_m : float
        Pendulum length L, m.
    height_m : float
        Circle height z0, m.
    q, r : mapping name -> float
        State and input weights replacing the defaults (:class:`~ilctool.rig.lqr.LqrWeights`).
    outputs : tuple of str
        Model outputs, any of the 13 states.
    linearization : {"analytic", "numeric"}
    command : str
        The command line recorded in the model's provenance.
    force : bool
        Replace an existing file.

    Raises
    ------
    TypeError
        ``q`` or ``r`` not a mapping.
    ValueError
        An unknown linearization.
    """

    output: str | os.PathLike[str]
    radius_m: float = 0.3
    rate_rad_s: float | None = None
    pendulum_length_m: float = 0.59
    height_m: float = 1.0
    q: Mapping[str, float] = field(default_factory=dict)
    r: Mapping[str, float] = field(default_factory=dict)
    outputs: tuple[str, ...] = ("u", "v", "w")
    linearization: str = "analytic"
    command: str = "ilctool model"
    force: bool = False

    def __post_init__(self) -> None:
        for name in ("q", "r"):
            if not isinstance(getattr(self, name), Mapping):
                raise TypeError(f"{name} must be a mapping name -> weight")
        if self.linearization not in LINEARIZATIONS:
            raise ValueError(f"linearization must be one of {', '.join(LINEARIZATIONS)}, got "
                             f"{self.linearization!r}")
        object.__setattr__(self, "outputs", tuple(self.outputs))


@dataclass(frozen=True, eq=False)
class RigModelOutcome:
    """What :func:`write_rig_model` wrote.

    Attributes
    ----------
    model : ClosedLoopModel
        The model written.
    params : RigParameters
        The rig and its circle.
    nominal : Nominal
        The nominal operating point on the circle.
    path : Path
        The model file.
    """

    model: Any
    params: Any
    nominal: Any
    path: Path


def write_rig_model(request: RigModelRequest) -> RigModelOutcome:
    """Linearize the rig about its nominal circle, design the LQR gain and write the model.

    Raises
    ------
    OutputExistsError
        The file exists and not ``force`` (checked first).
    ModelError
        An unknown weight or output name, a circle the rig cannot fly, no stabilizing LQR.
    """
    from ilctool.rig.parameters import RigParameters, nominal

    out = Path(request.output)
    check_outputs([out], force=request.force)
    params = RigParameters(radius_m=request.radius_m, omega_rad_s=request.rate_rad_s,
                           pendulum_length_m=request.pendulum_length_m,
                           height_m=request.height_m)
    weights = LqrWeights().with_overrides(q=dict(request.q), r=dict(request.r))
    model = rig_model(params, weights, request.outputs, linearization=request.linearization,
                      provenance={"command": request.command})
    path = write_model(out, model, force=request.force)
    return RigModelOutcome(model=model, params=params,
                           nominal=nominal(params, check_limits=False), path=path)
