"""Random stable MIMO closed loops for the core tests."""

from __future__ import annotations

import numpy as np

from ilctool.core.types import ClosedLoopModel


def random_model(rng: np.random.Generator, n: int, m: int, p: int, omega: float = 2.5,
                 margin: float = 0.3) -> ClosedLoopModel:
    """A random ClosedLoopModel whose A_cl is Hurwitz with the given stability margin (1/s)."""
    A = rng.normal(size=(n, n))
    A -= (np.max(np.linalg.eigvals(A).real) + margin) * np.eye(n)
    return ClosedLoopModel(
        A_cl=A, B=rng.normal(size=(n, m)), C=rng.normal(size=(p, n)), omega=omega,
        states=[f"x{i}" for i in range(n)], inputs=[f"v{i}" for i in range(m)],
        outputs=[f"y{i}" for i in range(p)],
    )
