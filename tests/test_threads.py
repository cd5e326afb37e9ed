"""ilctool.threads: the command runs numpy's BLAS on one thread and pyarrow's allocator without
its background thread, unless the user says otherwise."""

from __future__ import annotations

import os
import subprocess
import sys

import pytest

from ilctool.threads import ALLOCATOR_VARIABLES, BLAS_THREAD_VARIABLES, limit_blas_threads


def test_limit_keeps_a_users_setting_unless_told() -> None:
    env = {"OPENBLAS_NUM_THREADS": "4", "JE_ARROW_MALLOC_CONF": "narenas:1"}
    limit_blas_threads(env)
    assert env == {"OMP_NUM_THREADS": "1", "OPENBLAS_NUM_THREADS": "4", "MKL_NUM_THREADS": "1",
                   "JE_ARROW_MALLOC_CONF": "narenas:1"}
    limit_blas_threads(env, override=True)
    assert all(env[name] == "1" for name in BLAS_THREAD_VARIABLES)
    assert env["JE_ARROW_MALLOC_CONF"] == "background_thread:false"


@pytest.mark.skipif(not os.path.isdir("/proc/self/task"), reason="threads counted in /proc")
def test_pandas_imported_the_command_is_single_threaded() -> None:
    """With the variables set, numpy, pandas and pyarrow's parquet start no thread (what a
    fork of the process needs)."""
    env = {k: v for k, v in os.environ.items()
           if k not in BLAS_THREAD_VARIABLES and k not in ALLOCATOR_VARIABLES}
    code = ("import os, ilctool.cli.main, numpy, pandas, pyarrow.parquet; "
            "print(len(os.listdir('/proc/self/task')))")
    out = subprocess.run([sys.executable, "-c", code], env=env, capture_output=True,
                         text=True, check=True, timeout=60).stdout.strip()
    assert out == "1"


def _variables_seen_by_the_command(env: dict[str, str]) -> str:
    # what a command's numpy would see: the variables after the CLI module is imported
    code = ("import os, ilctool.cli.main; "
            "print(','.join(os.environ.get(v, '-') for v in "
            "('OMP_NUM_THREADS', 'OPENBLAS_NUM_THREADS', 'MKL_NUM_THREADS')))")
    return subprocess.run([sys.executable, "-c", code], env=env, capture_output=True,
                          text=True, check=True, timeout=60).stdout.strip()


def test_command_sets_one_thread_and_respects_the_user() -> None:
    base = {k: v for k, v in os.environ.items() if k not in BLAS_THREAD_VARIABLES}
    assert _variables_seen_by_the_command(base) == "1,1,1"
    assert _variables_seen_by_the_command({**base, "OPENBLAS_NUM_THREADS": "2"}) == "1,2,1"
