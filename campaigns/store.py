"""The results store: DIR/results.sqlite, table `runs` (DESIGN.md, "Results").

One row per run, committed when the run ends, keyed by (scenario_id, run_index) with an
UPSERT, so a campaign killed at any moment (SIGKILL included) loses no finished run and
never duplicates one. Only the parent process writes. The `meta` table holds the
campaign file's content hash and the effective planner/controller/safety: resuming into
a DIR made by another campaign is refused.
"""

from __future__ import annotations

import json
import sqlite3
from collections.abc import Iterable, Mapping
from pathlib import Path
from typing import Any

from campaigns.jobs import RunJob

# (column, SQL type). The order is the table's column order.
COLUMNS: tuple[tuple[str, str], ...] = (
    ("scenario_id", "TEXT NOT NULL"),
    ("type", "TEXT NOT NULL"),
    ("run_index", "INTEGER NOT NULL"),
    ("seed", "INTEGER NOT NULL"),
    ("world", "TEXT"),
    ("route", "TEXT"),
    ("ego_speed_mps", "REAL"),
    # Jitter of the target actor (control runs: NULL); every actor's in jitter_json.
    ("jitter_s_m", "REAL"),
    ("jitter_l_m", "REAL"),
    ("jitter_yaw_deg", "REAL"),
    ("jitter_time_s", "REAL"),
    ("jitter_json", "TEXT"),
    ("redraws", "INTEGER"),
    ("status", "TEXT NOT NULL"),           # ok | error
    ("collided", "INTEGER"),
    ("collision_time_s", "REAL"),
    ("collision_actor_kind", "TEXT"),
    ("collision_with_target", "INTEGER"),
    ("v_i", "REAL"),                       # impact speed, m/s
    ("v_r", "REAL"),                       # reference (no_action) impact speed, m/s
    ("nns", "REAL"),                       # NULL for control runs
    ("progress", "REAL"),                  # distance_m / expert_distance_m
    ("distance_m", "REAL"),                # along the route
    ("ref_distance_m", "REAL"),            # no_action's distance in the same time
    ("expert_distance_m", "REAL"),         # the expert reference's distance in the same time
    ("sim_time_s", "REAL"),
    ("offroad", "INTEGER"),
    ("offroad_time_s", "REAL"),
    ("min_target_distance_m", "REAL"),
    ("max_abs_jerk_mps3", "REAL"),
    ("max_lat_accel_mps2", "REAL"),
    ("max_lateral_offset_m", "REAL"),
    ("tracker_fallbacks", "INTEGER"),
    # The driving score (campaigns.metrics, docs/campaigns.md "Scores"): its measurements ...
    ("oncoming_time_s", "REAL"),           # ego centre beyond the centre line, s
    ("min_ttc_s", "REAL"),                 # least projected time to collision under 0.95 s (NULL: none)
    ("comfort_min_lon_accel_mps2", "REAL"),   # filtered 10 Hz extremes (nuPlan's comfort signals)
    ("comfort_max_lon_accel_mps2", "REAL"),
    ("comfort_max_abs_lat_accel_mps2", "REAL"),
    ("comfort_max_abs_jerk_mps3", "REAL"),
    ("comfort_max_abs_lon_jerk_mps3", "REAL"),
    ("comfort_max_abs_yaw_rate_radps", "REAL"),
    ("comfort_max_abs_yaw_accel_radps2", "REAL"),
    # ... its components, each in [0, 1], and the score
    ("ds_collision", "REAL"),
    ("ds_drivable_area", "REAL"),
    ("ds_driving_direction", "REAL"),
    ("ds_making_progress", "REAL"),
    ("ds_ego_progress", "REAL"),
    ("ds_ttc", "REAL"),
    ("ds_comfort", "REAL"),
    ("driving_score", "REAL"),
    ("planner_ms_mean", "REAL"),
    ("planner_ms_max", "REAL"),
    ("controller_ms_mean", "REAL"),
    ("controller_ms_max", "REAL"),
    ("render_ms_mean", "REAL"),
    ("wall_s", "REAL"),
    ("ref_wall_s", "REAL"),
    ("planner", "TEXT"),
    ("controller", "TEXT"),
    ("safety", "TEXT"),
    ("safety_stats", "TEXT"),              # JSON: the safety layer's counts for the run (NULL: none)
    ("error", "TEXT"),
    ("finished_at", "REAL"),
)
COLUMN_NAMES = tuple(c for c, _ in COLUMNS)
# Columns that measure the machine, not the run: excluded when comparing runs for determinism.
TIMING_COLUMNS = ("planner_ms_mean", "planner_ms_max", "controller_ms_mean", "controller_ms_max",
                  "render_ms_mean", "wall_s", "ref_wall_s", "finished_at")

DB_NAME = "results.sqlite"


class StoreMismatch(RuntimeError):
    """The result DIR was made by another campaign (or other planner/controller)."""


def check_identity(out_dir: str | Path, existing: Mapping[str, str], identity: Mapping[str, str]) -> None:
    """Raise StoreMismatch when a DIR's recorded identity (its meta) differs from this
    run's in any key both have."""
    diffs = [f"{k}: DIR has {existing[k]!r}, this run has {v!r}"
             for k, v in identity.items() if k in existing and existing[k] != v]
    if diffs:
        raise StoreMismatch(f"{out_dir} holds results of a different campaign; refusing to "
                            f"resume into it ({'; '.join(diffs)}). Use another --out DIR.")


class ResultsStore:
    """DIR/results.sqlite. `pending(jobs)` says what still has to run; `record(row)`
    commits one run at once."""

    def __init__(self, out_dir: str | Path):
        self.out_dir = Path(out_dir)
        self.out_dir.mkdir(parents=True, exist_ok=True)
        self.path = self.out_dir / DB_NAME
        self._db = sqlite3.connect(self.path, timeout=30.0, isolation_level=None)
        self._db.row_factory = sqlite3.Row
        self._db.execute("PRAGMA journal_mode=WAL")
        self._db.execute("PRAGMA synchronous=FULL")   # a committed row survives power loss too
        cols = ",\n  ".join(f"{c} {t}" for c, t in COLUMNS)
        self._db.execute(f"CREATE TABLE IF NOT EXISTS runs (\n  {cols},\n"
                         "  PRIMARY KEY (scenario_id, run_index))")
        self._db.execute("CREATE TABLE IF NOT EXISTS meta (key TEXT PRIMARY KEY, value TEXT NOT NULL)")
        self._add_missing_columns()

    def _add_missing_columns(self) -> None:
        """A DIR written by an older version lacks newer columns: add them (NULL in old rows)
        so that resuming into it keeps its finished runs."""
        present = {r[1] for r in self._db.execute("PRAGMA table_info(runs)")}
        for name, sql_type in COLUMNS:
            if name not in present:
                self._db.execute(f"ALTER TABLE runs ADD COLUMN {name} {sql_type.replace(' NOT NULL', '')}")

    # ------------------------------------------------------------------ meta
    def meta(self) -> dict[str, str]:
        return {r["key"]: r["value"] for r in self._db.execute("SELECT key, value FROM meta")}

    def bind(self, identity: Mapping[str, str]) -> None:
        """Claim the DIR for a campaign identity (campaign_sha256, planner, ...), or
        raise StoreMismatch when it already belongs to another one."""
        check_identity(self.out_dir, self.meta(), identity)
        self._db.execute("BEGIN IMMEDIATE")
        for k, v in identity.items():
            self._db.execute("INSERT INTO meta(key, value) VALUES (?, ?) ON CONFLICT(key) DO NOTHING",
                             (k, str(v)))
        self._db.execute("COMMIT")

    def set_meta(self, key: str, value: str) -> None:
        self._db.execute("INSERT INTO meta(key, value) VALUES (?, ?) "
                         "ON CONFLICT(key) DO UPDATE SET value = excluded.value", (key, str(value)))

    # ------------------------------------------------------------------ runs
    def done_keys(self, include_errors: bool = True) -> set[tuple[str, int]]:
        sql = "SELECT scenario_id, run_index FROM runs" + ("" if include_errors else " WHERE status = 'ok'")
        return {(r[0], int(r[1])) for r in self._db.execute(sql)}

    def pending(self, jobs: Iterable[RunJob], retry_errors: bool = False) -> list[RunJob]:
        """The jobs without a finished row (with retry_errors, failed rows count as unfinished)."""
        done = self.done_keys(include_errors=not retry_errors)
        return [j for j in jobs if (j.scenario_id, j.run_index) not in done]

    def record(self, row: Mapping[str, Any]) -> None:
        """Insert or replace one run's row and commit it."""
        # Keys starting with "_" (e.g. "_trajectory") ride along with a row but are not stored here.
        unknown = {k for k in row if not k.startswith("_")} - set(COLUMN_NAMES)
        if unknown:
            raise KeyError(f"row has columns the runs table lacks: {sorted(unknown)}")
        values = [_sql_value(row.get(c)) for c in COLUMN_NAMES]
        placeholders = ", ".join("?" for _ in COLUMN_NAMES)
        updates = ", ".join(f"{c}=excluded.{c}" for c in COLUMN_NAMES
                            if c not in ("scenario_id", "run_index"))
        self._db.execute("BEGIN IMMEDIATE")
        try:
            self._db.execute(f"INSERT INTO runs ({', '.join(COLUMN_NAMES)}) VALUES ({placeholders}) "
                             f"ON CONFLICT(scenario_id, run_index) DO UPDATE SET {updates}", values)
            self._db.execute("COMMIT")
        except BaseException:
            self._db.execute("ROLLBACK")
            raise

    def rows(self) -> list[dict[str, Any]]:
        cur = self._db.execute("SELECT * FROM runs ORDER BY scenario_id, run_index")
        return [dict(r) for r in cur]

    def close(self) -> None:
        self._db.close()

    def __enter__(self) -> ResultsStore:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()


def _sql_value(v: Any) -> Any:
    if isinstance(v, bool):
        return int(v)
    if isinstance(v, (dict, list, tuple)):
        return json.dumps(v)
    if hasattr(v, "item"):  # numpy scalars
        return v.item()
    return v


def read_rows(out_dir: str | Path) -> list[dict[str, Any]]:
    """All rows of a result DIR (read-only use: reports)."""
    path = Path(out_dir) / DB_NAME
    if not path.exists():
        raise FileNotFoundError(f"{out_dir} has no {DB_NAME}: not a campaign result DIR")
    db = sqlite3.connect(f"file:{path}?mode=ro", uri=True)
    db.row_factory = sqlite3.Row
    try:
        return [dict(r) for r in db.execute("SELECT * FROM runs ORDER BY scenario_id, run_index")]
    finally:
        db.close()


def read_meta(out_dir: str | Path) -> dict[str, str]:
    path = Path(out_dir) / DB_NAME
    db = sqlite3.connect(f"file:{path}?mode=ro", uri=True)
    try:
        return {k: v for k, v in db.execute("SELECT key, value FROM meta")}
    finally:
        db.close()
