"""ilctool: offline frequency-domain iterative learning for periodic quadrocopter trajectories.

Implements the learning scheme of Hehn & D'Andrea (ECC 2013): the repeated tracking error of a
circular flight is fitted as a truncated Fourier series in the circle's phase, mapped through the
closed-loop harmonic response and corrected round after round.
"""

from __future__ import annotations

from importlib.metadata import PackageNotFoundError, version

from ilctool.errors import IlcError

try:
    __version__ = version("ilctool")
except PackageNotFoundError:  # running from a source tree that was never installed
    __version__ = "0.0.0+unknown"

__all__ = ["IlcError", "__version__"]
