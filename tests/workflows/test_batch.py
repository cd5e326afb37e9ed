"""Batches on a 2-worker Dask LocalCluster: fits identical to single-log fits, error rows for
corrupt logs, resuming without redoing finished logs, vehicles of a fleet log, update chains."""

from __future__ import annotations

import json
import shutil
from pathlib import Path

import numpy as np
import pandas as pd
import pytest

from ilctool.io.files import dumps, fit_to_dict, read_corrections, sha256_file
from ilctool.sim.archive import write_archive, write_fleet_log
from ilctool.workflows.batch import (
    LOCAL_CLUSTER_CONFIG,
    MAX_CHUNK,
    chunk_sizes,
    expand_logs,
    output_names,
    run_batch,
)
from ilctool.workflows.batch_task import (
    SUMMARY_COLUMNS,
    BatchSettings,
    process_log,
    process_logs,
)
from ilctool.workflows.fit import fit_log

pytestmark = pytest.mark.timeout(600)


@pytest.fixture(scope="module")
def client():
    from distributed import Client, LocalCluster

    with LocalCluster(n_workers=2, threads_per_worker=1, processes=True,
                      dashboard_address=":0") as cluster, Client(cluster) as c:
        yield c


@pytest.fixture(scope="module")
def archive(tmp_path_factory):
    root = tmp_path_factory.mktemp("archive")
    good, bad = write_archive(root / "logs", 5, corrupt=("truncated", "garbage",
                                                           "missing-topic"))
    return root, good, bad


def _fit_bytes(log: Path, **kw) -> bytes:
    """What ``ilctool fit LOG`` writes."""
    return dumps(fit_to_dict(fit_log(log, **kw))).encode()


def _outputs(out: Path) -> dict[str, int]:
    return {p.name: p.stat().st_mtime_ns for p in out.glob("*.fit.json")
            if not p.name.startswith(".")}


def test_fit_archive_identical_to_single_fits(archive, client, tmp_path):
    root, good, bad = archive
    out = tmp_path / "fits"
    seen = []
    result = run_batch(good + bad, out, BatchSettings("fit"), client=client,
                       progress=lambda done, total, rows: seen.append((done, total)))
    assert seen[-1] == (8, 8) and sorted(d for d, _ in seen) == list(range(1, 9))
    assert result.counts == {"ok": 5, "skipped": 0, "error": 3}
    assert [r.log for r in result.rows] == [str(p.resolve()) for p in good + bad]
    for log, row in zip(good, result.rows, strict=False):
        assert row.status == "ok" and row.message == ""
        assert (out / row.output).read_bytes() == _fit_bytes(log)
        assert row.sha256 == sha256_file(log) and row.laps == 3
        doc = json.loads((out / row.output).read_text())
        assert row.a0_norm == pytest.approx(np.linalg.norm(doc["a0"]))
        assert row.e_norm == pytest.approx(np.linalg.norm(
            np.concatenate([doc["a0"], np.ravel(doc["a"]), np.ravel(doc["b"])])))
        assert row.peak_horizontal == doc["peak_horizontal"]
    messages = {Path(r.log).name: r.message for r in result.rows if r.status == "error"}
    assert messages["bad_truncated.mcap"].startswith("bad_truncated.mcap: truncated MCAP")
    assert messages["bad_garbage.bag"].startswith("bad_garbage.bag: not a ROS 1 bag")
    assert messages["bad_no_reference.mcap"].startswith(
        "bad_no_reference.mcap: no reference topic")
    assert all("\n" not in m for m in messages.values())
    assert sorted(p.name for p in out.iterdir()) == sorted(
        [f"flight{i:03d}.fit.json" for i in range(5)] + ["summary.csv", "summary.parquet"])
    table = pd.read_parquet(out / "summary.parquet")
    csv = pd.read_csv(out / "summary.csv", keep_default_na=False, na_values=[""])
    assert tuple(table.columns) == SUMMARY_COLUMNS == tuple(csv.columns)
    pd.testing.assert_frame_equal(table, result.frame())
    np.testing.assert_allclose(csv["e_norm"], table["e_norm"], rtol=1e-15)
    assert list(csv["status"]) == list(table["status"])


def test_resume_skips_finished_logs(archive, client, tmp_path):
    root, good, bad = archive
    out = tmp_path / "fits"
    first = run_batch(good[:2], out, BatchSettings("fit"), client=client)
    assert first.counts["ok"] == 2
    before = _outputs(out)
    result = run_batch(good + bad, out, BatchSettings("fit"), client=client)
    assert [r.status for r in result.rows] == ["skipped"] * 2 + ["ok"] * 3 + ["error"] * 3
    after = _outputs(out)
    assert all(after[name] == mtime for name, mtime in before.items())  # not rewritten
    assert len(after) == 5
    # a skipped row carries the same numbers as the fresh one
    fresh = {r.output: r for r in first.rows}
    for r in result.rows[:2]:
        assert (r.laps, r.e_norm, r.peak_w, r.topic) == (
            fresh[r.output].laps, fresh[r.output].e_norm, fresh[r.output].peak_w,
            fresh[r.output].topic)
    # other settings: the outputs are not up to date, and are refused without force
    other = run_batch(good[:1], out, BatchSettings("fit", order=2), client=client)
    assert other.rows[0].status == "error" and "not up to date" in other.rows[0].message
    redone = run_batch(good[:1], out, BatchSettings("fit", order=2, force=True),
                       client=client)
    assert redone.rows[0].status == "ok"
    assert (out / "flight000.fit.json").read_bytes() == _fit_bytes(good[0], order=2)


def test_changed_log_is_not_up_to_date(archive, tmp_path):
    root, good, _ = archive
    from ilctool.sim.archive import flight, write_log_any

    a = tmp_path / "logs" / "a.mcap"
    a.parent.mkdir()
    shutil.copy(good[0], a)
    out = tmp_path / "out"
    assert run_batch([a], out, BatchSettings("fit"), workers=0).rows[0].status == "ok"
    assert run_batch([a], out, BatchSettings("fit"), workers=0).rows[0].status == "skipped"
    write_log_any(tmp_path / "other", flight(50), "mcap")
    shutil.copy(tmp_path / "other.mcap", a)  # another flight under the same name
    row = run_batch([a], out, BatchSettings("fit"), workers=0).rows[0]
    assert row.status == "error" and "exists but is not up to date" in row.message
    assert run_batch([a], out, BatchSettings("fit", force=True),
                     workers=0).rows[0].status == "ok"
    assert (out / "a.fit.json").read_bytes() == _fit_bytes(a)


@pytest.mark.parametrize("n_logs, n_workers", [(1, 1), (3, 4), (10, 2), (200, 2), (205, 1),
                                               (1000, 8), (7, 0)])
def test_chunks_cover_the_logs_few_tasks_single_logs_last(n_logs, n_workers):
    sizes = chunk_sizes(n_logs, n_workers)
    assert sum(sizes) == n_logs and all(1 <= k <= MAX_CHUNK for k in sizes)
    assert sizes == sorted(sizes, reverse=True)
    assert sizes[-min(n_logs, max(n_workers, 1)):] == [1] * min(n_logs, max(n_workers, 1))
    if n_logs >= 100:
        assert len(sizes) <= n_logs / 5


def test_chunk_task_is_the_log_tasks(archive, tmp_path):
    root, good, bad = archive
    items = [(str(p), p.stem) for p in good[:2] + bad[:1]]
    s = BatchSettings("fit")
    together = process_logs(items, str(tmp_path / "a"), s)
    alone = [process_log(p, n, str(tmp_path / "b"), s) for p, n in items]
    strip = [[(r.log, r.status, r.message, r.e_norm, r.output) for r in rows]
             for rows in together]
    assert strip == [[(r.log, r.status, r.message, r.e_norm, r.output) for r in rows]
                     for rows in alone]
    for name in ("flight000.fit.json", "flight001.fit.json"):
        assert (tmp_path / "a" / name).read_bytes() == (tmp_path / "b" / name).read_bytes()


def test_local_cluster_workers_run_without_the_profiler():
    import dask
    from distributed import Client

    from ilctool.workflows.batch import _local_cluster

    with _local_cluster(1) as cluster, Client(cluster) as c:
        got = c.run(lambda: {k: dask.config.get(k) for k in LOCAL_CLUSTER_CONFIG})
    assert list(got.values()) == [LOCAL_CLUSTER_CONFIG]


def test_task_never_raises(tmp_path):
    rows = process_log(str(tmp_path / "absent.mcap"), "absent", str(tmp_path / "o"),
                       BatchSettings("fit"))
    assert len(rows) == 1 and rows[0].status == "error"
    assert rows[0].message == "absent.mcap: no such file or directory"


def test_fleet_log_per_vehicle(client, tmp_path):
    logs = tmp_path / "logs"
    logs.mkdir()
    swarm, recs = write_fleet_log(logs / "swarm", [11, 12], "mcap")
    tree, _ = write_fleet_log(logs / "swarm_tf", [11, 12], "rosbag2", tf=True)
    singles = []
    from ilctool.sim.archive import write_log_any

    for k, rec in enumerate(recs, start=1):
        singles.append(fit_log(write_log_any(tmp_path / f"single{k}", rec, "mcap")))
    out = tmp_path / "out"
    result = run_batch([swarm, tree], out, BatchSettings("fit"), client=client)
    assert [(r.vehicle, r.topic, r.output, r.status) for r in result.rows] == [
        ("cf1", "/cf1/pose", "swarm.cf1.fit.json", "ok"),
        ("cf2", "/cf2/pose", "swarm.cf2.fit.json", "ok"),
        ("cf1", "/tf[cf1]", "swarm_tf.cf1.fit.json", "ok"),
        ("cf2", "/tf[cf2]", "swarm_tf.cf2.fit.json", "ok"),
    ]
    for name in ("swarm", "swarm_tf"):
        for k, single in enumerate(singles, start=1):
            doc = json.loads((out / f"{name}.cf{k}.fit.json").read_text())
            # the same flight as the single-vehicle log: the same fit
            np.testing.assert_array_equal(doc["a"], single.a)
            np.testing.assert_array_equal(doc["a0"], single.a0)
            assert doc["source"]["topics"]["reference"] == f"/cf{k}/cmd_full_state"
    assert singles[0].a0[0] != singles[1].a0[0]  # two different flights
    # vehicles by name: one the log lacks is an error row, the other is done (already)
    named = run_batch([swarm], out, BatchSettings("fit", vehicles=("cf2", "cf9")),
                      client=client)
    assert [(r.vehicle, r.status) for r in named.rows] == [("cf2", "skipped"), ("cf9", "error")]
    assert "no vehicle 'cf9' (vehicles found: cf1, cf2" in named.rows[1].message
    # vehicles=None: the log as one vehicle, auto-detected as ``ilctool fit`` does
    whole = run_batch([swarm], tmp_path / "whole", BatchSettings("fit", vehicles=None),
                      workers=0)
    assert whole.rows[0].status == "ok" and whole.rows[0].output == "swarm.fit.json"
    assert (tmp_path / "whole" / "swarm.fit.json").read_bytes() == _fit_bytes(swarm)


def test_update_chain(archive, client, tmp_path):
    from click.testing import CliRunner

    from ilctool.cli.main import cli
    from ilctool.io.files import write_model
    from ilctool.rig.lqr import rig_model

    root, good, bad = archive
    model = tmp_path / "model.json"
    write_model(model, rig_model())
    it1 = tmp_path / "it1"
    r1 = run_batch(good[:3] + bad[:1], it1, BatchSettings("update", model=str(model)),
                   client=client)
    assert [r.status for r in r1.rows] == ["ok"] * 3 + ["error"]
    assert all(r.message == "iteration 1" and r.output.endswith(".corrections.json")
               for r in r1.rows[:3])
    runner = CliRunner()
    ref = tmp_path / "ref.json"
    res = runner.invoke(cli, ["update", str(good[0]), "--model", str(model), "-o", str(ref)])
    assert res.exit_code == 0, res.output
    assert (it1 / "flight000.corrections.json").read_bytes() == ref.read_bytes()
    # next iteration: each log's previous corrections by its name in it1/ (the archive's logs
    # are all iteration 0, reused here as if flown with it1's corrections: the iteration check
    # of ilctool update, which refuses that, is overridden as by --force-iteration)
    it2 = tmp_path / "it2"
    r2 = run_batch(good[:4], it2, BatchSettings("update", model=str(model),
                                                previous=str(it1), check_iteration=False),
                   client=client)
    assert [r.status for r in r2.rows[:3]] == ["ok"] * 3
    assert r2.rows[3].status == "error" and "no previous corrections" in r2.rows[3].message
    corr = read_corrections(it2 / "flight001.corrections.json")
    assert corr.iteration == 2
    assert corr.provenance["previous"]["sha256"] == sha256_file(it1 /
                                                                "flight001.corrections.json")
    ref2 = tmp_path / "ref2.json"
    res = runner.invoke(cli, ["update", str(good[1]), "--model", str(model), "--previous",
                              str(it1 / "flight001.corrections.json"), "-o", str(ref2),
                              "--force-iteration"])
    assert res.exit_code == 0, res.output
    assert (it2 / "flight001.corrections.json").read_bytes() == ref2.read_bytes()
    again = run_batch(good[:3], it2, BatchSettings("update", model=str(model),
                                                   previous=str(it1), check_iteration=False),
                      client=client)
    refused = run_batch(good[:1], tmp_path / "it2b", BatchSettings("update", model=str(model),
                                                                   previous=str(it1)),
                        client=client)
    assert refused.rows[0].status == "error"
    assert "fit of iteration 0 but --previous" in refused.rows[0].message
    assert [r.status for r in again.rows] == ["skipped"] * 3


def test_inspect(archive, client, tmp_path):
    root, good, bad = archive
    result = run_batch(good[:2] + bad, tmp_path / "info", BatchSettings("inspect"),
                       client=client)
    assert [r.status for r in result.rows] == ["ok", "ok", "error", "error", "ok"]
    assert result.rows[0].laps == 6 and result.rows[0].omega == pytest.approx(4.146, abs=1e-3)
    # no reference topic: described all the same, the problem is the message
    assert "no circular reference detected" in result.rows[4].message
    doc = json.loads((tmp_path / "info" / "flight000.inspect.json").read_text())
    assert doc["sha256"] == sha256_file(good[0])
    assert doc["description"]["circle"]["complete_circles"] == 6


def test_output_names_stable_and_distinct(tmp_path):
    paths = [tmp_path / "day1" / "flight.mcap", tmp_path / "day2" / "flight.mcap",
             tmp_path / "day1" / "flight.bag", tmp_path / "day1" / "other.mcap",
             tmp_path / "day1" / "we ird#.csv"]
    for p in paths:
        p.parent.mkdir(exist_ok=True)
        p.write_bytes(b"x")
    names = output_names(paths)
    assert names == ["day1__flight.mcap", "day2__flight.mcap", "flight.bag", "other",
                     "we_ird_"]
    assert output_names(paths[3:4]) == ["other"]
    assert output_names(paths) == names
    # expand_logs: patterns, the output directory and a bag directory's own files left out
    bag = tmp_path / "day1" / "bag"
    bag.mkdir()
    (bag / "metadata.yaml").write_text("x")
    (bag / "bag_0.db3").write_bytes(b"x")
    (tmp_path / "day1" / "out").mkdir()
    (tmp_path / "day1" / "out" / "x.mcap").write_bytes(b"x")
    (tmp_path / "day1" / ".hidden.mcap").write_bytes(b"x")
    found, empty = expand_logs([str(tmp_path / "day1" / "**"), str(tmp_path / "nothing*"),
                                str(paths[3])], exclude=tmp_path / "day1" / "out")
    assert empty == [str(tmp_path / "nothing*")]
    assert [p.name for p in found] == ["bag", "flight.bag", "flight.mcap", "other.mcap",
                                       "we ird#.csv"]


def test_bad_settings_fail_before_any_task(archive, tmp_path):
    from ilctool.errors import FileFormatError, SegmentationError

    root, good, _ = archive
    with pytest.raises(FileFormatError):
        run_batch(good[:1], tmp_path / "o", BatchSettings("update", model=str(good[0])),
                  workers=0)
    with pytest.raises(SegmentationError):
        run_batch(good[:1], tmp_path / "o", BatchSettings("fit", max_gap_s=-1.0), workers=0)
    assert not (tmp_path / "o").exists()
