"""``base.guarded`` translates the parsers' own exceptions only: a bug stays a traceback."""

from __future__ import annotations

import struct
import subprocess
import sys
from pathlib import Path

import pytest

from ilctool.errors import LogFormatError, ResourceLimitError
from ilctool.io import limits
from ilctool.io.readers import open_log
from ilctool.io.readers.mcap_reader import McapReader
from ilctool.io.signals import Recording, TopicData
from ilctool.io.writers import write_log


@pytest.fixture(scope="module")
def mcap(tmp_path_factory: pytest.TempPathFactory) -> Path:
    import numpy as np

    rec = Recording([TopicData("/p", "geometry_msgs/msg/PoseStamped", np.arange(5),
                               np.zeros((5, 7)))])
    return write_log(tmp_path_factory.mktemp("g") / "g.mcap", rec)


class _Planned(McapReader):
    """The real MCAP reader whose read plan raises ``exc`` (what a bug or a parser would)."""

    exc: BaseException = TypeError("unsupported operand type(s) for +: 'int' and 'NoneType'")

    def _plan(self, *args, **kwargs):  # noqa: ANN002, ANN003, ANN202
        raise self.exc


@pytest.mark.parametrize("exc", [TypeError("bug"), AttributeError("'NoneType' has no 'x'"),
                                 KeyError("k"), IndexError("list index out of range")])
def test_a_bug_is_not_a_corrupt_file(mcap, exc):
    reader = _Planned(mcap)
    reader.exc = exc
    with reader, pytest.raises(type(exc)) as err:
        reader.read("/p")
    assert not isinstance(err.value, LogFormatError)


@pytest.mark.parametrize("exc", [struct.error("unpack requires a buffer of 8 bytes"),
                                 UnicodeDecodeError("utf-8", b"\xff", 0, 1, "invalid start"),
                                 EOFError("end of stream")])
def test_parser_errors_name_the_file(mcap, exc):
    reader = _Planned(mcap)
    reader.exc = exc
    with reader, pytest.raises(LogFormatError, match=r"^g\.mcap: corrupt or truncated data"):
        reader.read("/p")


def test_limits_get_the_file_name(mcap):
    reader = _Planned(mcap)
    reader.exc = limits.exceeded("a chunk", 10, 5, "unit_bytes")
    with reader, pytest.raises(ResourceLimitError, match=r"^g\.mcap: a chunk: 10 B exceeds the "
                               r"unit_bytes limit of 5 B \(set ILCTOOL_MAX_MEMORY"):
        reader.read("/p")
    with open_log(mcap) as log:  # the real reader is untouched
        assert len(log.read("/p")) == 5


def test_a_bug_is_a_traceback_under_verbose(mcap, tmp_path):
    """Through the CLI: a bug inside a reader is not reported as a corrupt file."""
    script = (
        "import sys\n"
        "from ilctool.io.readers import mcap_reader\n"
        "def _plan(self, *a, **k):\n"
        "    raise TypeError('deliberate bug')\n"
        "mcap_reader.McapReader._plan = _plan\n"
        "from ilctool.cli.main import main\n"
        "sys.exit(main(['-v', 'inspect', sys.argv[1], '--topics', sys.argv[2]]))\n"
    )
    toml = tmp_path / "t.toml"
    toml.write_text('[measured]\ntopic = "/p"\n[reference]\ntopic = "/p"\n')
    proc = subprocess.run([sys.executable, "-c", script, str(mcap), str(toml)],
                          capture_output=True, text=True, timeout=60, check=False)
    assert proc.returncode != 0
    assert "TypeError: deliberate bug" in proc.stderr
    assert "corrupt or truncated" not in proc.stderr
