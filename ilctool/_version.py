"""The installed version of ilctool, for the files every layer writes.

Lower layers (io, model, sim) import the version from here, never from the package root, whose
lazy names reach into workflows.
"""

from __future__ import annotations

from functools import cache

__all__ = ["package_version"]


@cache
def package_version() -> str:
    """The version of the installed distribution, or ``0.0.0+unknown`` in a bare source tree.

    Read on first call: ``importlib.metadata`` costs about 40 ms at import.
    """
    from importlib.metadata import PackageNotFoundError, version

    try:
        return version("ilctool")
    except PackageNotFoundError:  # running from a source tree that was never installed
        return "0.0.0+unknown"
