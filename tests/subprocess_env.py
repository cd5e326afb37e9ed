"""The environment of a subprocess the tests start, numerical libraries on one thread."""

from __future__ import annotations

import os

from ilctool.threads import limit_blas_threads

__all__ = ["env_without_threads"]


def env_without_threads() -> dict[str, str]:
    """The environment for a subprocess, with numerical libraries on one thread."""
    env = dict(os.environ)
    limit_blas_threads(env, override=True)
    return env
