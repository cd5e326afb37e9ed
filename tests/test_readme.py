"""Every ``ilctool`` command of the README's ```bash blocks works, literally, in order.

The commands run in one temporary directory (state flows from one to the next, as for a user
typing them) holding a copy of ``sample_logs/``, an ``archive/`` of the bundled logs and links
to the real flights of ``../shared/data/nanobench/`` that the README names. Skipped: lines that
are not ``ilctool`` commands (the install lines, ``jupyter``: tests/test_notebook.py runs that
one) and lines ending in ``# not run in tests`` (commands that need what a test cannot have:
your own flight logs, a cluster address).
"""

from __future__ import annotations

import re
import shlex
import shutil
import subprocess
import sys
import time
from pathlib import Path

import pytest

REPO = Path(__file__).resolve().parent.parent
README = REPO / "README.md"
SKIP_MARK = "# not run in tests"
BLOCK = re.compile(r"^```bash[ \t]*\n(.*?)^```", re.MULTILINE | re.DOTALL)


def join_continuations(block: str) -> list[str]:
    """The command lines of one ```bash block, continuation lines joined, comments dropped."""
    lines: list[str] = []
    pending = ""
    for raw in block.splitlines():
        line = raw.rstrip()
        if line.endswith("\\"):
            pending += line[:-1].rstrip() + " "
            continue
        line = (pending + line.strip()).strip()
        pending = ""
        if line and not line.startswith("#"):
            lines.append(line)
    return lines


def bash_lines(text: str) -> list[str]:
    """The command lines of the ```bash blocks of ``text``, continuation lines joined."""
    return [line for block in BLOCK.findall(text) for line in join_continuations(block)]


def readme_commands(text: str) -> list[str]:
    """The ``ilctool`` lines to run (without those marked ``# not run in tests``)."""
    return [ln for ln in bash_lines(text)
            if ln.startswith("ilctool ") and not _marked(ln)]


def _marked(line: str) -> bool:
    """``... # not run in tests`` or ``... # a note; not run in tests``."""
    _, hash_, comment = line.partition(" #")
    return bool(hash_) and comment.rstrip().endswith(SKIP_MARK[2:])


def _argv(line: str) -> list[str]:
    """The line run by bash as it is (globs, quotes, comments), ``ilctool`` being this
    interpreter's (``python -m ilctool``, the console script's entry point)."""
    assert shlex.split(line, comments=True)[0] == "ilctool"
    prelude = f'ilctool() {{ {shlex.quote(sys.executable)} -m ilctool "$@"; }}\n'
    return ["bash", "-c", prelude + line]


def test_bash_lines_parser():
    text = ("x\n```bash\n# comment\nilctool a  # note\nilctool b \\\n    --c d\n\n```\n"
            "```\nilctool not-bash\n```\n```bash\nilctool e  # not run in tests\n"
            "ilctool f  # a note; not run in tests\n```\n")
    assert bash_lines(text) == ["ilctool a  # note", "ilctool b --c d",
                                "ilctool e  # not run in tests",
                                "ilctool f  # a note; not run in tests"]
    assert readme_commands(text) == ["ilctool a  # note", "ilctool b --c d"]
    res = subprocess.run(_argv("ilctool --version  # a comment"), capture_output=True,
                         text=True, timeout=60)
    assert res.returncode == 0 and res.stdout.startswith("ilctool")


def test_readme_stands_alone():
    """No reference to a document that is not in the repository; linked docs exist."""
    text = README.read_text(encoding="utf-8")
    assert not re.search(r"\bSPEC\b", text)
    for target in re.findall(r"\]\(([^)#\s]+)", text):
        if not re.match(r"[a-z]+://", target):
            assert (REPO / target).exists(), f"README links to missing {target}"
    assert len(text.splitlines()) <= 250, "the README stays short: guides go to docs/"
    for doc in ("benchmarks/README.md", "sample_logs/README.md", "docs/conventions.md"):
        body = (REPO / doc).read_text(encoding="utf-8")
        assert not re.search(r"\bSPEC\b", body), doc
        assert "/work/" not in body, f"{doc} names a developer-machine path"


def _workdir(tmp_path: Path) -> Path:
    """A directory like a user's: ``sample_logs/`` copied in, an ``archive/`` of the bundled
    logs (for ``ilctool batch``), the real flights the README names
    (``../shared/data/nanobench/``, a sibling of the checkout) linked in by name and reachable
    as ``../shared`` too."""
    work = tmp_path / "work"
    shutil.copytree(REPO / "sample_logs", work / "sample_logs")
    shutil.copytree(REPO / "tests" / "data", work / "tests" / "data")
    # an archive of flight logs for `ilctool batch`: the bundled ones
    (work / "archive").mkdir()
    for path in sorted((REPO / "sample_logs").glob("*.*")):
        if path.suffix in (".mcap", ".bag"):
            (work / "archive" / path.name).symlink_to(path)
    # the shared directory is a sibling of the checkout (CI); a worktree sits one deeper
    shared = next((p for p in (REPO.parent / "shared", REPO.parent.parent / "shared")
                   if p.is_dir()), None)
    if shared is not None:
        (tmp_path / "shared").symlink_to(shared, target_is_directory=True)
        for path in sorted((shared / "data" / "nanobench").glob("*")):
            (work / path.name).symlink_to(path)
    return work


def test_readme_commands_run(tmp_path):
    commands = readme_commands(README.read_text(encoding="utf-8"))
    assert len(commands) >= 10
    work = _workdir(tmp_path)
    failures, timings = [], []
    start = time.perf_counter()
    for line in commands:
        t0 = time.perf_counter()
        res = subprocess.run(_argv(line), cwd=work, capture_output=True, text=True,
                             timeout=300, stdin=subprocess.DEVNULL)
        timings.append((time.perf_counter() - t0, line))
        if res.returncode != 0:
            failures.append(f"{line}\n  exit {res.returncode}: {res.stderr.strip()[-500:]}")
    slowest = ", ".join(f"{t:.1f} s {ln[:40]}" for t, ln in sorted(timings)[-3:])
    print(f"{len(commands)} README commands in {time.perf_counter() - start:.1f} s; "
          f"slowest: {slowest}")
    assert not failures, "README commands failed:\n" + "\n".join(failures)


@pytest.mark.parametrize("doc", ["README.md", "sample_logs/README.md"])
def test_fenced_sample_commands_name_files_that_exist(doc):
    """``sample_logs/...`` paths in the docs exist."""
    text = (REPO / doc).read_text(encoding="utf-8")
    base = REPO if doc == "README.md" else REPO / "sample_logs"
    for name in set(re.findall(r"sample_logs/[\w./-]+\w", text)):
        assert (REPO / name).exists(), name
    if doc != "README.md":
        for name in set(re.findall(r"`(\w+\.(?:mcap|bag))`", text)):
            assert (base / name).exists(), name
