"""Report targets of every kind and their pages, made once per session (they fly the
simulators) for the page and browser tests."""

from __future__ import annotations

from pathlib import Path

import pytest

from tests.report.html_pages import make_pages, make_targets


@pytest.fixture(scope="session")
def targets(tmp_path_factory: pytest.TempPathFactory) -> dict[str, Path]:
    return make_targets(tmp_path_factory.mktemp("targets"))


@pytest.fixture(scope="session")
def pages(targets: dict[str, Path], tmp_path_factory: pytest.TempPathFactory
          ) -> dict[str, Path]:
    return make_pages(tmp_path_factory.mktemp("pages"), targets)
