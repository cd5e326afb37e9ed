"""Run ``python -m ilctool ...`` in a subprocess with a memory cap and a time bound.

Hostile-input tests must never hang the suite or exhaust the machine: each case runs the real
command line in a child process whose address space is capped with ``RLIMIT_AS`` (default 1 GiB)
and which is killed after ``timeout_s`` seconds (``subprocess.TimeoutExpired`` fails the test).
"""

from __future__ import annotations

import os
import resource
import signal
import subprocess
import sys
from collections.abc import Callable, Sequence
from pathlib import Path

from ilctool.threads import limit_blas_threads

__all__ = ["run_capped", "popen_capped", "assert_one_line_error", "REPO_ROOT"]

REPO_ROOT = Path(__file__).resolve().parents[2]


def _limit(mem_bytes: int, fsize_bytes: int | None) -> Callable[[], None]:
    def apply() -> None:
        resource.setrlimit(resource.RLIMIT_AS, (mem_bytes, mem_bytes))
        if fsize_bytes is not None:  # a full disk: writes beyond it fail with EFBIG
            signal.signal(signal.SIGXFSZ, signal.SIG_IGN)
            resource.setrlimit(resource.RLIMIT_FSIZE, (fsize_bytes, fsize_bytes))

    return apply


def run_capped(args: Sequence[str | os.PathLike[str]], cwd: str | os.PathLike[str],
               timeout_s: float = 30, mem_bytes: int = 1 << 30,
               env: dict[str, str] | None = None, fsize_bytes: int | None = None,
               ) -> subprocess.CompletedProcess[str]:
    """Run ``python -m ilctool *args`` in ``cwd`` under an address-space cap and a timeout.

    Parameters
    ----------
    args
        Command-line arguments after ``ilctool`` (e.g. ``["fit", "log.mcap", "-o", "f.json"]``).
    cwd
        Working directory of the child.
    timeout_s
        Wall-clock bound in seconds; exceeding it raises ``subprocess.TimeoutExpired``.
    mem_bytes
        ``RLIMIT_AS`` of the child in bytes (1 GiB by default).
    env
        Extra environment variables for the child (added to a copy of ``os.environ``).
    fsize_bytes
        Optional ``RLIMIT_FSIZE`` (largest file the child may write, bytes), ``SIGXFSZ``
        ignored: simulates a full disk.

    Returns
    -------
    subprocess.CompletedProcess
        With text ``stdout`` and ``stderr``.
    """
    return subprocess.run(
        command(args), cwd=cwd, env=child_env_for(env), capture_output=True, text=True,
        timeout=timeout_s, preexec_fn=_limit(mem_bytes, fsize_bytes), check=False,
    )


def child_env_for(env: dict[str, str] | None) -> dict[str, str]:
    """The child's environment: this one, the repository on ``PYTHONPATH``, one BLAS thread."""
    child_env = dict(os.environ)
    child_env["PYTHONPATH"] = os.pathsep.join(
        [str(REPO_ROOT)] + ([child_env["PYTHONPATH"]] if child_env.get("PYTHONPATH") else []))
    # numerical libraries reserve large virtual arenas per thread; keep the child single-threaded
    limit_blas_threads(child_env)
    if env:
        child_env.update(env)
    return child_env


def command(args: Sequence[str | os.PathLike[str]]) -> list[str]:
    """The argv of ``python -m ilctool *args``."""
    return [sys.executable, "-m", "ilctool", *[str(a) for a in args]]


def popen_capped(args: Sequence[str | os.PathLike[str]], cwd: str | os.PathLike[str],
                 mem_bytes: int = 1 << 30) -> subprocess.Popen[str]:
    """:func:`run_capped` without waiting (for concurrent runs); the caller communicates."""
    return subprocess.Popen(command(args), cwd=cwd, env=child_env_for(None),
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
                            preexec_fn=_limit(mem_bytes, None))


def assert_one_line_error(proc: subprocess.CompletedProcess[str], *needles: str) -> str:
    """Assert exit 1 and exactly one ``error: ...`` line on stderr containing every needle."""
    lines = [line for line in proc.stderr.splitlines() if line.strip()]
    assert proc.returncode == 1, (proc.returncode, proc.stderr[-2000:])
    assert len(lines) == 1, proc.stderr[-2000:]
    assert lines[0].startswith("error: "), lines[0]
    assert "Traceback" not in proc.stderr
    for needle in needles:
        assert needle in lines[0], (needle, lines[0])
    return lines[0]
