"""The command group: version, help, and a light start-up."""

from __future__ import annotations

import json
import subprocess
import sys

from ilctool import __version__
from ilctool.cli.main import COMMANDS

HEAVY = ("control", "cvxpy", "pandas", "matplotlib", "scipy", "mcap", "rosbags", "jsonschema")


def test_version():
    res = subprocess.run([sys.executable, "-m", "ilctool", "--version"], capture_output=True,
                         text=True)
    assert res.returncode == 0 and __version__ in res.stdout


def test_help_imports_no_heavy_library():
    code = (
        "import sys, json\n"
        "from ilctool.cli.main import main\n"
        "try:\n    main(['--help'])\nexcept SystemExit:\n    pass\n"
        f"print(json.dumps([m for m in {HEAVY!r} if m in sys.modules]))\n"
    )
    res = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True)
    assert res.returncode == 0, res.stderr
    loaded = json.loads(res.stdout.strip().splitlines()[-1])
    assert loaded == [], f"ilctool --help imported {loaded}"
    assert "Usage" in res.stdout


def test_every_listed_command_has_help_with_example():
    from click.testing import CliRunner

    from ilctool.cli.main import cli

    runner = CliRunner()
    for name in cli.list_commands(None):  # type: ignore[arg-type]
        res = runner.invoke(cli, [name, "--help"])
        assert res.exit_code == 0, (name, res.output)
        assert "Example" in res.output, name
    assert set(cli.list_commands(None)) <= set(COMMANDS)  # type: ignore[arg-type]
