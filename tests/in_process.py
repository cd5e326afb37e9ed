"""``ilctool ARGV`` run in this process, for tests that read what a command prints."""

from __future__ import annotations

import pytest

from ilctool.cli.main import main

__all__ = ["run"]


def run(argv: list[object], capsys: pytest.CaptureFixture[str]) -> tuple[int, str, str]:
    """``ilctool ARGV`` in process: (exit code, stdout, stderr)."""
    try:
        main([str(a) for a in argv])
    except SystemExit as exc:
        code = int(exc.code or 0)
    else:
        code = 0
    out, err = capsys.readouterr()
    return code, out, err
