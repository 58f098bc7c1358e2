"""The campaign's result store: one SQLite file that survives interruption.

Each finished chunk of runs is committed in one transaction, so a killed campaign loses at most
the chunk in flight; resuming skips every (run, controller) already stored, and the primary key
makes a duplicate impossible. The spec and its digest are stored too, with the digest of the
code that flew it (:func:`code_digest`): a folder holding another spec, or results of other
kernels, is refused with one line naming the difference, or, where its owner asks
(``stale="replace"``: a bench's rungs, a tuning's validation), emptied and flown again. A stored
result is never re-read for a run it does not describe.
"""

from __future__ import annotations

import json
import math
import sqlite3
from collections.abc import Iterable
from pathlib import Path
from typing import Any

from quadtrack.errors import InputError

__all__ = ["METRIC_COLUMNS", "SCHEMA_VERSION", "ResultStore", "code_digest", "flatten_metrics",
           "load_results"]

_CODE_DIGEST: str | None = None


def check_database(path: Path) -> None:
    """Refuse an SQLite file, or its journal, write-ahead log or shared-memory file, that is a
    link or not a regular file: SQLite would write through it."""
    from quadtrack._files import check_output_file

    for p in (path, *(path.with_name(path.name + x) for x in ("-wal", "-shm", "-journal"))):
        check_output_file(p)


def code_digest() -> str:
    """Digest of the code that determines a run's results: the compiled kernels' sources
    (:data:`quadtrack._jit.SOURCE_DIGEST`) and the lane engine's (tracer and printers), with
    quadtrack's version. A store flown by other code is never re-read as this code's."""
    global _CODE_DIGEST
    if _CODE_DIGEST is None:
        import hashlib

        import quadtrack
        from quadtrack._jit import SOURCE_DIGEST

        h = hashlib.sha256(f"{quadtrack.__version__}\0{SOURCE_DIGEST}".encode())
        lanes = Path(__file__).resolve().parents[1] / "lanes"
        for f in sorted(lanes.glob("*.py")):
            h.update(f.name.encode())
            h.update(f.read_bytes())
        _CODE_DIGEST = h.hexdigest()[:16]
    return _CODE_DIGEST

_AXES = ("x", "y", "z", "heading")
_UNITS = ("x_m", "y_m", "z_m", "heading_deg")
#: Metric columns of the ``runs`` table, with where they come from in a metrics dict.
#: The layout of a store's tables (``runs``, ``meta``), recorded in SQLite's ``user_version``:
#: a store of a newer layout is refused in one line. (0: a store from before it was recorded,
#: of this layout.)
SCHEMA_VERSION = 1
METRIC_COLUMNS: dict[str, tuple[str, str]] = {
    **{f"conv_{a}_s": ("convergence_time_s", a) for a in _AXES},
    **{f"p2p_{u}": ("peak_to_peak", u) for u in _UNITS},
    **{f"rmse2_{u}": ("rmse_stage2", u) for u in _UNITS},
    **{f"rmse_{u}": ("rmse", u) for u in _UNITS},
    **{f"max2_{u}": ("max_error_stage2", u) for u in _UNITS},
    **{f"max_{u}": ("max_error", u) for u in _UNITS},
    **{f"sat_u{i}": ("saturated_fraction", f"u{i}") for i in range(1, 5)},
    **{f"effort_u{i}_N2s": ("control_effort_N2s", f"u{i}") for i in range(1, 5)},
    "max_tilt_deg": ("max_tilt_deg", ""),
    "t_end_s": ("t_end_s", ""),
    **{f"over_{a}_pct": ("overshoot_pct", a) for a in ("x", "y", "z")},
    **{f"smooth_u{i}_N": ("smoothness_N", f"u{i}") for i in range(1, 5)},
    "est_v_rmse_mps": ("estimate_rmse_mps", ""),
}


def flatten_metrics(m: dict[str, Any]) -> dict[str, float | None]:
    """The metric columns of one run (``None`` for nan)."""
    out = {}
    for col, (group, key) in METRIC_COLUMNS.items():
        val = m[group] if not key else m[group][key]
        out[col] = None if val is None or not math.isfinite(val) else float(val)
    return out


class ResultStore:
    """Open (or create) the store of a campaign.

    Parameters
    ----------
    path : path
        The SQLite file.
    spec : CampaignSpec
        The campaign.
    stale : {"refuse", "replace"}
        What a store holding another spec, or results of other code (:func:`code_digest`),
        gets: one line naming the difference (``InputError``), or its results dropped so that
        every run is flown again.
    """

    def __init__(self, path: str | Path, spec, *, stale: str = "refuse") -> None:
        self.path = Path(path)
        check_database(self.path)
        fresh = not self.path.exists()
        try:
            self.db = sqlite3.connect(self.path, timeout=60)
            self._check_schema()  # before anything writes to it
            self.db.execute("PRAGMA journal_mode=WAL")
            self.db.execute("PRAGMA synchronous=FULL")
            self._create(spec, stale)
        except sqlite3.DatabaseError as err:
            raise InputError("--out", str(self.path.parent),
                             f"holds a campaign.sqlite that cannot be used ({err}); move it "
                             "away or choose another folder") from None
        self.fresh = fresh
        #: Why stored results were dropped (``stale="replace"``), or None.
        self.replaced: str | None = getattr(self, "_replaced", None)

    def _check_schema(self) -> None:
        version = self.db.execute("PRAGMA user_version").fetchone()[0]
        if version > SCHEMA_VERSION:  # another layout: never read, never replaced
            self.db.close()
            raise InputError("--out", str(self.path.parent),
                             f"holds a campaign.sqlite of a newer quadtrack (store schema "
                             f"{version}; this one reads {SCHEMA_VERSION}); upgrade quadtrack or "
                             "choose another folder")

    def _create(self, spec, stale: str) -> None:
        version = self.db.execute("PRAGMA user_version").fetchone()[0]
        cols = ", ".join(f'"{c}" REAL' for c in METRIC_COLUMNS)
        self.db.executescript(f"""
            CREATE TABLE IF NOT EXISTS meta (key TEXT PRIMARY KEY, value TEXT NOT NULL);
            CREATE TABLE IF NOT EXISTS runs (
                run INTEGER NOT NULL, controller TEXT NOT NULL, seed TEXT NOT NULL,
                params TEXT NOT NULL, status TEXT NOT NULL, metrics TEXT NOT NULL,
                wall_time_s REAL, {cols},
                PRIMARY KEY (run, controller));
        """)
        digest, code = spec.digest, code_digest()
        meta = dict(self.db.execute("SELECT key, value FROM meta"))
        why = None
        if "digest" in meta and meta["digest"] != digest:
            why = "a different campaign (its spec or base scenario changed)"
        elif "digest" in meta and meta.get("code") != code:
            why = (f"results flown by other quadtrack code (code digest "
                   f"{meta.get('code', 'unrecorded')}, this quadtrack's is {code})")
        if why is not None and stale == "replace":
            with self.db:
                self.db.execute("DELETE FROM runs")
                self.db.execute("DELETE FROM meta")
            self._replaced = why
            meta = {}
        elif why is not None:
            self.db.close()
            raise InputError("--out", str(self.path.parent),
                             f"holds {why}; choose another folder, or remove it to fly again")
        if version != SCHEMA_VERSION:  # new, or from before stores carried their schema
            self.db.execute(f"PRAGMA user_version = {SCHEMA_VERSION}")
        if "digest" not in meta:
            with self.db:
                self.db.executemany("INSERT INTO meta VALUES (?, ?)", [
                    ("digest", digest), ("code", code), ("spec", json.dumps(spec.to_dict())),
                    ("base", json.dumps(spec.base.to_dict())), ("name", spec.name)])

    def done(self) -> set[tuple[int, str]]:
        """The (run, controller) pairs already stored."""
        return set(self.db.execute("SELECT run, controller FROM runs"))

    def add(self, results: Iterable) -> None:
        """Store finished runs, all in one transaction."""
        rows = []
        for r in results:
            flat = flatten_metrics(r.metrics)
            rows.append((r.run, r.controller, r.seed, json.dumps(r.params, sort_keys=True),
                         r.status, json.dumps(r.metrics, allow_nan=True), r.wall_time_s,
                         *flat.values()))
        q = ", ".join("?" * (7 + len(METRIC_COLUMNS)))
        try:
            with self.db:
                self.db.executemany(f"INSERT INTO runs VALUES ({q})", rows)
        except sqlite3.OperationalError as err:  # a full disk, say: the chunk is not stored
            raise InputError("--out", str(self.path.parent),
                             f"cannot store results ({err}); the campaign resumes from the last "
                             "stored chunk once this is mended") from None

    def meta(self, key: str) -> Any:
        """A stored meta value (``spec``, ``base`` decoded from JSON)."""
        row = self.db.execute("SELECT value FROM meta WHERE key = ?", (key,)).fetchone()
        return None if row is None else (json.loads(row[0]) if key in ("spec", "base")
                                         else row[0])

    def set_meta(self, key: str, value: str) -> None:
        """Store (or replace) a meta value."""
        with self.db:
            self.db.execute("INSERT OR REPLACE INTO meta VALUES (?, ?)", (key, value))

    def close(self) -> None:
        """Close the database, leaving it out of WAL mode (one self-contained file that a
        read-only mount can still read)."""
        try:
            self.db.execute("PRAGMA journal_mode=DELETE")
        except sqlite3.Error:
            pass
        self.db.close()


def load_results(out: str | Path):
    """The results of the campaign in folder ``out`` as a pandas DataFrame.

    One row per (run, controller): ``run``, ``controller``, ``seed``, ``status``, every metric
    column of :data:`METRIC_COLUMNS` (nan where undefined), the derived ``rmse2_pos_m`` (3-D
    position RMSE in stage 2), ``rmse_pos_m`` (the same over the whole flight) and
    ``max2_pos_m`` (largest per-axis error in stage 2), and one
    ``param:<field>`` column per sampled field.

    Parameters
    ----------
    out : path
        The campaign's output folder (holding ``campaign.sqlite``).
    """
    import pandas as pd

    path = Path(out) / "campaign.sqlite"
    if not path.exists():
        raise InputError("DIR", str(out), "holds no campaign (no campaign.sqlite)")
    try:
        db = sqlite3.connect(f"{path.resolve().as_uri()}?mode=ro", uri=True)
        try:
            df = pd.read_sql_query("SELECT * FROM runs ORDER BY run, controller", db)
        finally:
            db.close()
    except (sqlite3.DatabaseError, pd.errors.DatabaseError) as err:
        raise InputError("DIR", str(out), f"campaign.sqlite cannot be read ({err})") from None
    df["reason"] = [json.loads(m).get("reason", "") for m in df["metrics"]]
    df = df.drop(columns=["metrics"])
    for c in METRIC_COLUMNS:
        df[c] = pd.to_numeric(df[c], errors="coerce")
    params = df.pop("params").map(json.loads)
    if len(df):
        for key in params.iloc[0]:
            df[f"param:{key}"] = params.map(lambda p, k=key: p.get(k))
    return with_derived_columns(df)


def with_derived_columns(df):
    """Add the derived ``rmse2_pos_m``, ``rmse_pos_m`` (3-D position RMSE, stage 2 and whole
    flight) and ``max2_pos_m`` (largest per-axis stage-2 error) to a frame of metric columns."""
    import numpy as np

    df["rmse2_pos_m"] = np.sqrt(df["rmse2_x_m"] ** 2 + df["rmse2_y_m"] ** 2 + df["rmse2_z_m"] ** 2)
    df["rmse_pos_m"] = np.sqrt(df["rmse_x_m"] ** 2 + df["rmse_y_m"] ** 2 + df["rmse_z_m"] ** 2)
    df["max2_pos_m"] = df[["max2_x_m", "max2_y_m", "max2_z_m"]].max(axis=1, skipna=False)
    return df
