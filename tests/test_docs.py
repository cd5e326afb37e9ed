"""The documentation: it builds with warnings as errors, and every guide runs as written.

Each guide (``docs/guides/*.md``) is run the way a user copies it: every line of its ```bash
blocks, in order, in one shell started at the root of a copy of the checkout's data
(``sample_logs/``, ``tests/data/``), so the guide's own ``mkdir -p work-X && cd work-X`` puts
it in a folder of its own. Skipped: install lines, ``jupyter`` (``tests/test_notebook.py``
runs it) and lines ending in ``# not run in tests`` (they need what a test cannot have: your
own flight logs, a cluster address). A ```text block right after a bash block is what those
commands print: each of its lines must appear in their output (spacing aside).
"""

from __future__ import annotations

import re
import shlex
import shutil
import subprocess
import sys
from dataclasses import dataclass, field
from pathlib import Path

import pytest

from tests.test_readme import SKIP_MARK, join_continuations

REPO = Path(__file__).resolve().parent.parent
DOCS = REPO / "docs"
GUIDES = sorted((DOCS / "guides").glob("*.md"))
FENCE = re.compile(r"^```(\w*)[ \t]*\n(.*?)^```[ \t]*$", re.MULTILINE | re.DOTALL)
NOT_RUN = ("pip ", "python3 -m venv", "jupyter ")
MARK = "@@@ilctool-docs-command"


@dataclass
class Block:
    """The commands of one bash block and the output a ```text block after it shows."""

    commands: list[str]
    expected: list[str] = field(default_factory=list)


def _skipped(line: str) -> bool:
    _, hash_, comment = line.partition(" #")
    return line.startswith(NOT_RUN) or (bool(hash_) and
                                        comment.rstrip().endswith(SKIP_MARK[2:]))


def guide_blocks(text: str) -> list[Block]:
    """The runnable bash blocks of a guide, each with the output shown after it."""
    blocks: list[Block] = []
    last_end = -1
    last: Block | None = None
    for m in FENCE.finditer(text):
        kind, body = m.group(1), m.group(2)
        if kind == "bash":
            last = Block([ln for ln in join_continuations(body) if not _skipped(ln)])
            blocks.append(last)
        elif kind == "text" and last is not None and not text[last_end:m.start()].strip():
            last.expected.extend(ln.strip() for ln in body.splitlines() if ln.strip())
        last_end = m.end()
    return [b for b in blocks if b.commands]


def test_guide_blocks_parser():
    text = ("```bash\nmkdir -p w && cd w\nilctool a \\\n  --b c\nilctool x  # not run in tests"
            "\n```\n\n```text\nline one\n  line  two\n```\nprose\n```text\nnot output\n```\n"
            "```bash\npip install .\n```\n")
    blocks = guide_blocks(text)
    assert [b.commands for b in blocks] == [["mkdir -p w && cd w", "ilctool a --b c"]]
    assert blocks[0].expected == ["line one", "line  two"]


def _checkout_copy(tmp_path: Path) -> Path:
    """The data a guide reads, laid out as in the checkout (copies: a guide cannot change
    the repository)."""
    root = tmp_path / "checkout"
    shutil.copytree(REPO / "sample_logs", root / "sample_logs")
    shutil.copytree(REPO / "tests" / "data", root / "tests" / "data")
    return root


def _squash(text: str) -> str:
    return " ".join(text.split())


@pytest.mark.timeout(900)
@pytest.mark.parametrize("guide", GUIDES, ids=[g.stem for g in GUIDES])
def test_guide_runs_as_written(guide, tmp_path):
    blocks = guide_blocks(guide.read_text(encoding="utf-8"))
    assert blocks, f"{guide.name} has no command to run"
    assert blocks[0].commands[0].startswith("mkdir -p work-"), \
        f"{guide.name} starts in a folder of its own"
    commands = [(i, c) for i, b in enumerate(blocks) for c in b.commands]
    script = ["set -e", "exec 2>&1",
              f'ilctool() {{ {shlex.quote(sys.executable)} -m ilctool "$@"; }}']
    for n, (_, line) in enumerate(commands):
        script += [f"echo {MARK} {n}", line]
    res = subprocess.run(["bash", "-c", "\n".join(script)], cwd=_checkout_copy(tmp_path),
                         capture_output=True, text=True, timeout=840,
                         stdin=subprocess.DEVNULL)
    parts = re.split(rf"^{MARK} (\d+)\n", res.stdout, flags=re.MULTILINE)
    outputs = {int(n): out for n, out in zip(parts[1::2], parts[2::2], strict=True)}
    if res.returncode != 0:
        failed = max(outputs, default=0)
        pytest.fail(f"{guide.name}: `{commands[failed][1]}` exited {res.returncode}:\n"
                    f"{outputs.get(failed, res.stdout)[-2000:]}")
    for i, block in enumerate(blocks):
        shown = _squash("".join(outputs[n] for n, (b, _) in enumerate(commands) if b == i))
        missing = [ln for ln in block.expected if _squash(ln) not in shown]
        assert not missing, (f"{guide.name}: block {i + 1} ({block.commands[-1]}) does not "
                             f"print:\n" + "\n".join(missing))


def test_docs_build_with_warnings_as_errors(tmp_path):
    res = subprocess.run([sys.executable, "-m", "sphinx", "-W", "--keep-going", "-q", "-b",
                          "html", str(DOCS), str(tmp_path / "html")], capture_output=True,
                         text=True, timeout=600)
    assert res.returncode == 0, res.stderr[-4000:]
    assert (tmp_path / "html" / "reference.html").stat().st_size > 20_000


def test_docs_stand_alone():
    """No developer-machine path, no shared/ background document, links that resolve."""
    for doc in sorted(DOCS.rglob("*.md")):
        body = doc.read_text(encoding="utf-8")
        assert "/work/" not in body and "../shared" not in body, doc
        assert not re.search(r"\bSPEC\b", body), doc
        for target in re.findall(r"\]\(([^)#\s]+)", body):
            if not re.match(r"[a-z]+://", target):
                assert (doc.parent / target).resolve().exists(), f"{doc.name} -> {target}"
