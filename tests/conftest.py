"""Test-session set-up shared by every test package."""

from __future__ import annotations

import os

from ilctool.threads import limit_blas_threads

# One BLAS thread, as the ``ilctool`` command runs (ilctool.threads): set before the first test
# module imports numpy.
limit_blas_threads(os.environ)
