"""One BLAS thread per ilctool process, and no allocator thread, unless the user says otherwise.

ilctool's linear algebra is small (designs of a few thousand rows by tens of columns, models of
tens of states), where a multi-threaded BLAS only adds start-up and synchronisation cost, and on
a shared machine it oversubscribes the cores: a least-squares fit of a 3000 x 81 design took
17 ms on one OpenBLAS thread and 245 ms on two with the other core busy. The variables must be
set before numpy is first imported; Dask's workers set the same ones
(``distributed.nanny.pre-spawn-environ``).

pyarrow's allocator (its own jemalloc) starts a background thread when pyarrow is imported
(pandas imports it); without it the allocator returns memory on the allocating thread, and a
process that has imported pandas stays single-threaded, so ``ilctool batch`` can fork its
workers from it with pandas already imported (:mod:`ilctool.workflows.batch_pool`). The
variable must be set before pyarrow is first imported.
"""

from __future__ import annotations

from collections.abc import MutableMapping

__all__ = ["ALLOCATOR_VARIABLES", "BLAS_THREAD_VARIABLES", "limit_blas_threads"]

#: Environment variables that set the thread count of the BLAS/OpenMP libraries numpy may use.
BLAS_THREAD_VARIABLES = ("OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS")
#: Environment variables of allocators and their thread-free settings: pyarrow's jemalloc
#: (``JE_ARROW_MALLOC_CONF``: jemalloc's ``MALLOC_CONF`` under pyarrow's prefix).
ALLOCATOR_VARIABLES = {"JE_ARROW_MALLOC_CONF": "background_thread:false"}


def limit_blas_threads(environ: MutableMapping[str, str], *, override: bool = False) -> None:
    """Set each of :data:`BLAS_THREAD_VARIABLES` to ``"1"`` in ``environ``, and each of
    :data:`ALLOCATOR_VARIABLES` to its thread-free setting.

    Parameters
    ----------
    environ : mutable mapping
        ``os.environ`` (before numpy and pyarrow are imported) or a child process's
        environment.
    override : bool
        Replace values already set; by default a user's own setting is kept.
    """
    settings = {name: "1" for name in BLAS_THREAD_VARIABLES} | ALLOCATOR_VARIABLES
    for name, value in settings.items():
        if override:
            environ[name] = value
        else:
            environ.setdefault(name, value)
