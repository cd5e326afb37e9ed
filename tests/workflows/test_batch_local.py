"""A local batch starts worker processes only when the work pays for them: few logs run in
this process; more fit here while the cluster starts, the rest go to it, the outputs the same
byte for byte."""

from __future__ import annotations

from pathlib import Path

import pytest

from ilctool.sim.archive import write_archive
from ilctool.workflows import batch
from ilctool.workflows.batch import run_batch
from ilctool.workflows.batch_task import BatchSettings


@pytest.fixture(scope="module")
def logs(tmp_path_factory: pytest.TempPathFactory) -> list[Path]:
    good, bad = write_archive(tmp_path_factory.mktemp("local") / "logs", 6, circles=6.0,
                              corrupt=("garbage",))
    return good + bad


def _outputs(directory: Path) -> dict[str, bytes]:
    return {p.name: p.read_bytes() for p in sorted(directory.glob("*.fit.json"))}


def test_few_logs_run_in_this_process(logs, tmp_path, monkeypatch):
    def no_cluster(n: int) -> None:
        raise AssertionError("a local cluster was started for a few logs")

    monkeypatch.setattr(batch, "_local_cluster", no_cluster)
    result = run_batch(logs, tmp_path / "a", BatchSettings("fit"), workers=2)
    assert result.counts == {"ok": 6, "skipped": 0, "error": 1}


def test_the_cluster_takes_over_the_queue_and_the_outputs_are_the_same(logs, tmp_path):
    ref = run_batch(logs, tmp_path / "ref", BatchSettings("fit"), workers=0)
    got = run_batch(logs, tmp_path / "two", BatchSettings("fit"), workers=2,
                    in_process_below=0)
    assert [(r.log, r.status, r.message) for r in got.rows] == \
        [(r.log, r.status, r.message) for r in ref.rows]
    assert _outputs(tmp_path / "two") == _outputs(tmp_path / "ref")
    assert len(_outputs(tmp_path / "ref")) == 6
