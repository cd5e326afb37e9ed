"""Export corrections for flight software: ROS 2 parameter YAML.

The YAML holds one node's ``ros__parameters`` with scalars ``iteration``, ``order``,
``omega`` (rad/s), ``gamma``, the ``inputs`` name list, and one flat float list per input channel
in the order ``[r0, r_1, s_1, r_2, s_2, ..., r_N, s_N]``, so that a flight node evaluates

    v_hat_i(theta) = c[0] + sum_k c[2k-1] cos(k theta) + c[2k] sin(k theta).
"""

from __future__ import annotations

import os
import re
from pathlib import Path

from ilctool.core.types import Corrections
from ilctool.errors import CorrectionsError
from ilctool.io.files import atomic_write_text

__all__ = ["EXPORTS", "channel_coefficients", "export_path", "ros2_params_yaml", "write_export"]

_NODE_RE = re.compile(r"^[A-Za-z_][A-Za-z0-9_/]*$")


def channel_coefficients(corr: Corrections) -> dict[str, list[float]]:
    """Per input channel, ``[r0, r_1, s_1, ..., r_N, s_N]``."""
    out: dict[str, list[float]] = {}
    for i, name in enumerate(corr.inputs):
        coeffs = [float(corr.r0[i])]
        for k in range(corr.order):
            coeffs += [float(corr.r[k, i]), float(corr.s[k, i])]
        out[name] = coeffs
    return out


def ros2_params_yaml(corr: Corrections, node: str = "ilc_corrections") -> str:
    """The corrections as a ROS 2 parameters file for node ``node``."""
    if not _NODE_RE.match(node):
        raise CorrectionsError(f"invalid ROS 2 node name {node!r}")
    for name in corr.inputs:
        if not re.match(r"^[A-Za-z_][A-Za-z0-9_]*$", name):
            raise CorrectionsError(f"input name {name!r} is not a valid ROS 2 parameter name")
    lines = [
        "# ilctool corrections as ROS 2 parameters.",
        "# Per input channel: [r0, r_1, s_1, ..., r_N, s_N];",
        "# v_hat(theta) = c[0] + sum_k c[2k-1] cos(k theta) + c[2k] sin(k theta), theta in rad.",
        f"{node}:",
        "  ros__parameters:",
        f"    iteration: {corr.iteration}",
        f"    order: {corr.order}",
        f"    omega: {corr.omega!r}",
        f"    gamma: {corr.gamma!r}",
        f"    method: \"{corr.method}\"",
        "    inputs: [" + ", ".join(f'"{n}"' for n in corr.inputs) + "]",
    ]
    for name, coeffs in channel_coefficients(corr).items():
        lines.append(f"    {name}: [" + ", ".join(repr(c) for c in coeffs) + "]")
    return "\n".join(lines) + "\n"


#: Export formats by name: (function producing text, file suffix).
EXPORTS = {"ros2-params": (ros2_params_yaml, ".yaml")}


def export_path(kind: str, corrections_path: str | os.PathLike[str]) -> Path:
    """Where :func:`write_export` puts ``kind``: beside the corrections file, the format's suffix.

    Raises
    ------
    CorrectionsError
        Unknown export, or a corrections file name that already has the export's suffix (the
        export would replace the corrections file itself).
    """
    try:
        _, suffix = EXPORTS[kind]
    except KeyError:
        raise CorrectionsError(f"unknown export {kind!r}; choose one of: "
                               f"{', '.join(EXPORTS)}") from None
    source = Path(corrections_path)
    target = source.with_suffix(suffix)
    if target == source:
        raise CorrectionsError(f"{source}: the {kind} export would overwrite the corrections "
                               f"file; give the corrections another suffix than {suffix}")
    return target


def write_export(corr: Corrections, kind: str, corrections_path: str | os.PathLike[str], *,
                 force: bool = False) -> Path:
    """Write an export next to the corrections file (see :func:`export_path`)."""
    target = export_path(kind, corrections_path)
    render, _ = EXPORTS[kind]
    return atomic_write_text(target, render(corr), force=force)
