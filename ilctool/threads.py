"""One BLAS thread per ilctool process, unless the user says otherwise.

ilctool's linear algebra is small (designs of a few thousand rows by tens of columns, models of
tens of states), where a multi-threaded BLAS only adds start-up and synchronisation cost, and on
a shared machine it oversubscribes the cores: a least-squares fit of a 3000 x 81 design took
17 ms on one OpenBLAS thread and 245 ms on two with the other core busy. The variables must be
set before numpy is first imported; Dask's workers set the same ones
(``distributed.nanny.pre-spawn-environ``).
"""

from __future__ import annotations

from collections.abc import MutableMapping

__all__ = ["BLAS_THREAD_VARIABLES", "limit_blas_threads"]

#: Environment variables that set the thread count of the BLAS/OpenMP libraries numpy may use.
BLAS_THREAD_VARIABLES = ("OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS")


def limit_blas_threads(environ: MutableMapping[str, str], *, override: bool = False) -> None:
    """Set each of :data:`BLAS_THREAD_VARIABLES` to ``"1"`` in ``environ``.

    Parameters
    ----------
    environ : mutable mapping
        ``os.environ`` (before numpy is imported) or a child process's environment.
    override : bool
        Replace values already set; by default a user's own setting is kept.
    """
    for name in BLAS_THREAD_VARIABLES:
        if override:
            environ[name] = "1"
        else:
            environ.setdefault(name, "1")
