"""The SQLite results store: one committed row per run, UPSERT, resume, identity check."""

from __future__ import annotations

import sqlite3

import pytest

from campaigns.jobs import RunJob
from campaigns.store import ResultsStore, StoreMismatch, read_rows


def _row(sid, i, status="ok"):
    return {"scenario_id": sid, "type": "stationary", "run_index": i, "seed": 11 + i, "status": status,
            "collided": False, "nns": 5.0, "progress": 1.0, "error": None if status == "ok" else "boom",
            "jitter_json": [{"s_m": 1.0}], "_trajectory": {"ignored": True}}


def test_record_pending_and_retry_errors(tmp_path):
    jobs = [RunJob("a", i, 11 + i) for i in range(4)]
    with ResultsStore(tmp_path) as store:
        store.bind({"campaign_sha256": "h1", "planner": "expert"})
        assert store.pending(jobs) == jobs
        store.record(_row("a", 0))
        store.record(_row("a", 2, status="error"))
        assert [j.run_index for j in store.pending(jobs)] == [1, 3]
        assert [j.run_index for j in store.pending(jobs, retry_errors=True)] == [1, 2, 3]
        store.record(_row("a", 2))               # the retried run replaces its error row
        assert len(store.rows()) == 2
    rows = read_rows(tmp_path)
    assert [(r["run_index"], r["status"]) for r in rows] == [(0, "ok"), (2, "ok")]
    assert rows[0]["jitter_json"] == '[{"s_m": 1.0}]'
    # Committed rows are visible to any other connection at once (no open transaction).
    db = sqlite3.connect(tmp_path / "results.sqlite")
    assert db.execute("SELECT COUNT(*) FROM runs").fetchone()[0] == 2
    db.close()


def test_unknown_column_is_an_error(tmp_path):
    with ResultsStore(tmp_path) as store, pytest.raises(KeyError, match="bogus"):
        store.record({**_row("a", 0), "bogus": 1})


def test_store_refuses_another_campaign(tmp_path):
    with ResultsStore(tmp_path) as store:
        store.bind({"campaign_sha256": "h1", "planner": "expert"})
    with ResultsStore(tmp_path) as store:
        store.bind({"campaign_sha256": "h1", "planner": "expert"})   # same identity: resumes
        with pytest.raises(StoreMismatch, match="campaign_sha256"):
            store.bind({"campaign_sha256": "h2", "planner": "expert"})


def test_a_dir_from_an_older_version_gains_new_columns_and_keeps_its_rows(tmp_path):
    with ResultsStore(tmp_path) as store:
        store.record(_row("a", 0))
    db = sqlite3.connect(tmp_path / "results.sqlite")
    db.execute("ALTER TABLE runs DROP COLUMN safety_stats")    # as written before the column existed
    db.commit()
    db.close()
    with ResultsStore(tmp_path) as store:
        store.record({**_row("a", 1), "safety_stats": {"plans": 3}})
    rows = read_rows(tmp_path)
    assert [r["run_index"] for r in rows] == [0, 1]
    assert rows[0]["safety_stats"] is None and rows[1]["safety_stats"] == '{"plans": 3}'
