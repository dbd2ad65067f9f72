"""The result store of a campaign: one folder that loses nothing.

Layout of ``DIR``::

    campaign.toml        the campaign file as given (frozen)
    campaign.json        the normalised, validated campaign, its digest and the case/batch counts
    versions.json        software versions of the first run (later runs are listed in the catalogue)
    catalogue.sqlite     cases and batches with their status; every change is one SQLite transaction
    results/batch-NNNNN.parquet      per-case statistics and DELs of one batch
    timeseries/batch-NNNNN.parquet   logged signals of one batch (if the campaign keeps them)

Parquet files are written to a temporary name in the same folder, flushed to disk and renamed, so a file either
exists complete or not at all; only then does one transaction mark the batch and its cases ``done``. A runner
killed at any point leaves at worst a stale temporary file (removed on reopen) or a complete file whose batch is
still ``pending`` (rewritten by the same deterministic batch on resume): every case ends in exactly one file.
Statuses: ``pending`` → ``running`` → ``done`` | ``failed``; ``running`` returns to ``pending`` on reopen.

Integrity: the catalogue records each part's SHA-256 (verified by ``status`` and ``report``, see
:mod:`windcontrol.campaign.integrity`); part names are relative to ``results/`` and ``timeseries/``. A runner holds
an exclusive lock on ``runner.lock`` while it runs, so that ``status`` tells batches a living runner is running from
ones left ``running`` by a runner that was killed.
"""

from __future__ import annotations

import fcntl
import json
import logging
import os
import socket
import sqlite3
import time
from collections.abc import Iterator, Sequence
from contextlib import contextmanager
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from pydantic import ValidationError

from windcontrol.campaign.integrity import file_sha256, part_path, store_problems
from windcontrol.campaign.spec import Campaign, Case
from windcontrol.errors import ConfigError, DataError

__all__ = ["CampaignStore", "BatchRecord", "runner_lock", "software_versions_all", "write_parquet_atomic"]

log = logging.getLogger(__name__)

_SCHEMA = """
CREATE TABLE IF NOT EXISTS meta (key TEXT PRIMARY KEY, value TEXT NOT NULL);
CREATE TABLE IF NOT EXISTS batches (
    batch_id INTEGER PRIMARY KEY, status TEXT NOT NULL, n_cases INTEGER NOT NULL, attempts INTEGER NOT NULL,
    file TEXT, ts_file TEXT, worker TEXT, wall_s REAL, started REAL, finished REAL, error TEXT, sha256 TEXT,
    ts_sha256 TEXT);
CREATE TABLE IF NOT EXISTS cases (
    case_id INTEGER PRIMARY KEY, batch_id INTEGER NOT NULL, turbine TEXT, controller TEXT, variant INTEGER,
    settings TEXT, wind_index INTEGER, wind_type TEXT, wind_speed REAL, seed INTEGER, status TEXT NOT NULL,
    finished REAL, error TEXT);
CREATE INDEX IF NOT EXISTS cases_batch ON cases(batch_id);
CREATE TABLE IF NOT EXISTS sessions (
    id INTEGER PRIMARY KEY AUTOINCREMENT, started REAL, executor TEXT, versions TEXT);
"""
STATUSES = ("pending", "running", "done", "failed")


def software_versions_all() -> dict[str, str]:
    """Versions of Python and every package a campaign result depends on (including Dask and pyarrow)."""
    from importlib import metadata

    from windcontrol.report import software_versions

    out = software_versions()
    for pkg in ("dask", "distributed", "pyarrow", "pydantic", "rainflow"):
        try:
            out[pkg] = metadata.version(pkg)
        except metadata.PackageNotFoundError:
            out[pkg] = "not installed"
    return out


def write_parquet_atomic(df: Any, path: Path, metadata: dict[str, Any] | None = None) -> Path:
    """Write a DataFrame as Parquet atomically: temporary file in the same folder, fsync, rename.

    Parameters
    ----------
    df : pandas.DataFrame
    path : Path  final file
    metadata : dict, optional  JSON-ready, stored in the schema metadata under ``windcontrol``
    """
    import pyarrow as pa
    import pyarrow.parquet as pq

    table = pa.Table.from_pandas(df, preserve_index=False)
    if metadata:
        meta = dict(table.schema.metadata or {})
        meta[b"windcontrol"] = json.dumps(metadata, default=str).encode()
        table = table.replace_schema_metadata(meta)
    tmp = path.with_name(f".{path.name}.tmp-{os.getpid()}")
    with open(tmp, "wb") as fh:
        pq.write_table(table, fh)
        fh.flush()
        os.fsync(fh.fileno())
    os.replace(tmp, path)
    try:
        fd = os.open(path.parent, os.O_RDONLY)
    except OSError:  # some file systems do not open folders; the rename is still atomic
        return path
    try:
        os.fsync(fd)
    finally:
        os.close(fd)
    return path


@dataclass(frozen=True)
class BatchRecord:
    """A batch row of the catalogue."""

    batch_id: int
    status: str
    n_cases: int
    attempts: int
    file: str | None
    ts_file: str | None
    worker: str | None
    wall_s: float | None
    error: str | None
    sha256: str | None = None
    ts_sha256: str | None = None


class CampaignStore:
    """A campaign's result folder (see the module docstring). Open with :meth:`create` or :meth:`open`.

    Only the process running the campaign writes the catalogue; workers return their results to it.
    """

    def __init__(self, folder: Path, campaign: Campaign) -> None:
        self.folder = Path(folder)
        self.campaign = campaign
        self.db_path = self.folder / "catalogue.sqlite"
        self.results_dir = self.folder / "results"
        self.timeseries_dir = self.folder / "timeseries"
        self._info: dict[str, Any] | None = None

    # -- opening -----------------------------------------------------------------------------------------
    @classmethod
    def create(cls, folder: str | Path, campaign: Campaign, text: str, cases: Sequence[Case],
               batch_of: Sequence[int], executor: str = "") -> CampaignStore:
        """Create the store, or reopen it for a resume if it holds the same campaign.

        Parameters
        ----------
        folder : the result folder (created)
        campaign, text : the validated campaign and its file text
        cases : all cases;  batch_of : the batch id of each case
        executor : description of the executor of this session (recorded)

        Raises
        ------
        ConfigError
            The folder holds a different campaign (its digest differs).
        """
        folder = Path(folder)
        frozen = folder / "campaign.json"
        if frozen.exists():
            old = _read_json(frozen)
            if old.get("digest") != campaign.digest():
                raise ConfigError(f"--out {folder}: expected the folder of this campaign (or a new folder), found "
                                  f"the results of a different campaign {old.get('campaign', {}).get('name')!r} "
                                  "(its campaign.json differs)")
            store = cls(folder, campaign)
            store._recover()
        else:
            try:
                folder.mkdir(parents=True, exist_ok=True)
            except OSError as exc:
                raise ConfigError(f"--out {folder}: expected a folder that can be created, found {exc.strerror} "
                                  f"({exc.filename})") from exc
            store = cls(folder, campaign)
            for stale in ("catalogue.sqlite", "catalogue.sqlite-wal", "catalogue.sqlite-shm"):
                (folder / stale).unlink(missing_ok=True)  # a store whose creation was interrupted
            store._initialise(text, cases, batch_of)
        store._record_session(executor)
        return store

    @classmethod
    def open(cls, folder: str | Path) -> CampaignStore:
        """Open an existing store read-mostly (status, report).

        Raises
        ------
        ConfigError
            ``folder`` is not a campaign result folder.
        """
        folder = Path(folder)
        frozen = folder / "campaign.json"
        if not frozen.is_file() or not (folder / "catalogue.sqlite").is_file():
            raise ConfigError(f"DIR: expected a campaign result folder (campaign.json, catalogue.sqlite), "
                              f"found none in {folder}")
        info = _read_json(frozen)
        try:
            camp = Campaign.model_validate(info["campaign"])
        except (KeyError, TypeError, ValidationError) as exc:
            first = exc.errors()[0]["msg"] if isinstance(exc, ValidationError) else f"{type(exc).__name__}: {exc}"
            raise DataError(f"{frozen}: expected the store's validated campaign under 'campaign', found an invalid "
                            f"record ({first})") from None
        store = cls(folder, camp)
        store._info = info
        return store

    @contextmanager
    def _db(self) -> Iterator[sqlite3.Connection]:
        """A connection; any SQLite error (a damaged file, a missing table) becomes one DataError naming it."""
        try:
            conn = sqlite3.connect(self.db_path, timeout=30.0, isolation_level=None)
        except sqlite3.Error as exc:
            raise DataError(f"{self.db_path}: expected a readable SQLite catalogue, found: {exc}") from exc
        try:
            conn.execute("PRAGMA journal_mode=WAL")
            conn.execute("PRAGMA synchronous=FULL")
            yield conn
        except sqlite3.DatabaseError as exc:
            raise DataError(f"{self.db_path}: expected a readable SQLite catalogue, found: {exc}") from exc
        finally:
            conn.close()

    @contextmanager
    def _tx(self) -> Iterator[sqlite3.Connection]:
        """One transaction (BEGIN IMMEDIATE … COMMIT; rolled back on any error)."""
        with self._db() as conn:
            conn.execute("BEGIN IMMEDIATE")
            try:
                yield conn
            except BaseException:
                conn.execute("ROLLBACK")
                raise
            conn.execute("COMMIT")

    def _initialise(self, text: str, cases: Sequence[Case], batch_of: Sequence[int]) -> None:
        self.results_dir.mkdir(exist_ok=True)
        self.timeseries_dir.mkdir(exist_ok=True)
        (self.folder / "campaign.toml").write_text(text, encoding="utf-8")
        n_batches = max(batch_of) + 1 if batch_of else 0
        with self._tx() as conn:
            for stmt in _SCHEMA.strip().split(";"):
                if stmt.strip():
                    conn.execute(stmt)
            sizes: dict[int, int] = {}
            for b in batch_of:
                sizes[b] = sizes.get(b, 0) + 1
            conn.executemany("INSERT INTO batches VALUES (?, 'pending', ?, 0, NULL, NULL, NULL, NULL, NULL, NULL, "
                             "NULL, NULL, NULL)", sorted(sizes.items()))
            conn.executemany(
                "INSERT INTO cases VALUES (:case_id, :batch_id, :turbine, :controller, :variant, :settings, "
                ":wind_index, :wind_type, :wind_speed, :seed, 'pending', NULL, NULL)",
                [{**c.row(), "batch_id": b} for c, b in zip(cases, batch_of, strict=True)])
            conn.execute("INSERT INTO meta VALUES ('digest', ?)", (self.campaign.digest(),))
        _write_json_atomic(self.folder / "versions.json", software_versions_all())
        # campaign.json last: its presence marks a complete store
        _write_json_atomic(self.folder / "campaign.json", {
            "campaign": self.campaign.model_dump(mode="json"), "digest": self.campaign.digest(),
            "n_cases": len(cases), "n_batches": n_batches, "created": time.time()})

    def _recover(self) -> None:
        """After a crash: remove stale temporary files, return ``running`` work to ``pending``, and re-queue a
        ``done`` batch whose file is missing or unreadable."""
        import pyarrow.parquet as pq

        for d in (self.results_dir, self.timeseries_dir):
            for tmp in d.glob(".*.tmp-*"):
                log.info("removing stale temporary file %s", tmp)
                tmp.unlink()
        self._migrate()
        self.release_running()
        with self._tx() as conn:
            rows = conn.execute("SELECT batch_id, file, ts_file FROM batches WHERE status = 'done'").fetchall()
            for b, f, ts in rows:
                ok = True
                for name, d in ((f, self.results_dir), (ts, self.timeseries_dir)):
                    if name is None:
                        continue
                    try:
                        pq.read_metadata(part_path(d, name, f"batch {b}"))
                    except (OSError, ValueError) as exc:  # DataError is a ValueError
                        log.warning("batch %d: file %s unreadable (%s); re-queued", b, name, exc)
                        ok = False
                if not ok:
                    conn.execute("UPDATE batches SET status = 'pending', file = NULL, ts_file = NULL "
                                 "WHERE batch_id = ?", (b,))
                    conn.execute("UPDATE cases SET status = 'pending' WHERE batch_id = ?", (b,))

    def _migrate(self) -> None:
        """Add the checksum columns to a catalogue written before they existed (their rows stay NULL)."""
        with self._tx() as conn:
            cols = {r[1] for r in conn.execute("PRAGMA table_info(batches)").fetchall()}
            for c in ("sha256", "ts_sha256"):
                if c not in cols:
                    conn.execute(f"ALTER TABLE batches ADD COLUMN {c} TEXT")

    def _record_session(self, executor: str) -> None:
        vers = software_versions_all()
        first = _read_json(self.folder / "versions.json")
        diff = {k: (first.get(k), v) for k, v in vers.items() if first.get(k) != v and k != "platform"}
        if diff:
            log.warning("software versions differ from the first run of this campaign: %s", diff)
        with self._tx() as conn:
            conn.execute("INSERT INTO sessions (started, executor, versions) VALUES (?, ?, ?)",
                         (time.time(), executor, json.dumps(vers)))

    # -- work ----------------------------------------------------------------------------------------------
    def batches(self, status: str | None = None) -> list[BatchRecord]:
        """Batch rows (all, or those with ``status``)."""
        with self._db() as conn:
            cols = {r[1] for r in conn.execute("PRAGMA table_info(batches)").fetchall()}
        sums = "sha256, ts_sha256" if {"sha256", "ts_sha256"} <= cols else "NULL, NULL"
        q = f"SELECT batch_id, status, n_cases, attempts, file, ts_file, worker, wall_s, error, {sums} FROM batches"
        args: tuple = ()
        if status is not None:
            q += " WHERE status = ?"
            args = (status,)
        with self._db() as conn:
            return [BatchRecord(*r) for r in conn.execute(q + " ORDER BY batch_id", args).fetchall()]

    def todo(self, retry_failed: bool = False) -> list[int]:
        """Batch ids still to run (``pending``, plus ``failed`` with ``retry_failed``)."""
        statuses = ("pending", "failed") if retry_failed else ("pending",)
        return [b.batch_id for b in self.batches() if b.status in statuses]

    def mark_running(self, batch_ids: Sequence[int]) -> None:
        """Mark batches (and their cases) ``running`` (submitted in this session); counts an attempt each."""
        now = time.time()
        with self._tx() as conn:
            conn.executemany("UPDATE batches SET status = 'running', attempts = attempts + 1, started = ? "
                             "WHERE batch_id = ?", [(now, b) for b in batch_ids])
            conn.executemany("UPDATE cases SET status = 'running' WHERE batch_id = ?", [(b,) for b in batch_ids])

    def release_running(self) -> None:
        """Return unfinished ``running`` batches and cases to ``pending`` (end of a session, or after a crash)."""
        with self._tx() as conn:
            conn.execute("UPDATE batches SET status = 'pending' WHERE status = 'running'")
            conn.execute("UPDATE cases SET status = 'pending' WHERE status = 'running'")

    def commit_batch(self, batch_id: int, results: Any, timeseries: Any | None, worker: str, wall_s: float) -> None:
        """Write a finished batch: Parquet files atomically, then one transaction marking it ``done``.

        Parameters
        ----------
        batch_id : int
        results : pandas.DataFrame  one row per case, with a ``case_id`` column
        timeseries : pandas.DataFrame or None  logged signals with ``case_id`` and ``time`` [s]
        worker : str  where it ran;  wall_s : float  its wall time [s]
        """
        expected = self.case_ids(batch_id)
        got = sorted(int(c) for c in results["case_id"])
        if got != expected:
            raise DataError(f"batch {batch_id}: expected results for cases {expected}, found {got}")
        meta = {"campaign": self.campaign.name, "digest": self.campaign.digest(), "batch_id": batch_id}
        name = f"batch-{batch_id:05d}.parquet"
        sha = file_sha256(write_parquet_atomic(results, self.results_dir / name, meta))
        ts_name = ts_sha = None
        if timeseries is not None:
            ts_name = name
            ts_sha = file_sha256(write_parquet_atomic(timeseries, self.timeseries_dir / ts_name, meta))
        now = time.time()
        with self._tx() as conn:
            conn.execute("UPDATE batches SET status = 'done', file = ?, ts_file = ?, worker = ?, wall_s = ?, "
                         "finished = ?, error = NULL, sha256 = ?, ts_sha256 = ? WHERE batch_id = ?",
                         (name, ts_name, worker, wall_s, now, sha, ts_sha, batch_id))
            conn.execute("UPDATE cases SET status = 'done', finished = ?, error = NULL WHERE batch_id = ?",
                         (now, batch_id))

    def fail_batch(self, batch_id: int, error: str, worker: str) -> None:
        """Mark a batch and its cases ``failed`` with the error message (one transaction)."""
        with self._tx() as conn:
            conn.execute("UPDATE batches SET status = 'failed', error = ?, worker = ?, finished = ? "
                         "WHERE batch_id = ?", (error, worker, time.time(), batch_id))
            conn.execute("UPDATE cases SET status = 'failed', error = ? WHERE batch_id = ?", (error, batch_id))

    # -- reading -------------------------------------------------------------------------------------------
    def case_ids(self, batch_id: int) -> list[int]:
        with self._db() as conn:
            return [r[0] for r in conn.execute("SELECT case_id FROM cases WHERE batch_id = ? ORDER BY case_id",
                                               (batch_id,)).fetchall()]

    def counts(self) -> dict[str, int]:
        """Number of cases per status (every status present, zeros included) and ``total``."""
        with self._db() as conn:
            rows = dict(conn.execute("SELECT status, COUNT(*) FROM cases GROUP BY status").fetchall())
        out = {s: int(rows.get(s, 0)) for s in STATUSES}
        out["total"] = int(sum(rows.values()))  # cases of an unknown status count too (verify names them)
        return out

    def case_rows(self, columns: Sequence[str]) -> list[tuple]:
        """``(case_id, batch_id, status, *columns)`` of every catalogue case, values as stored."""
        with self._db() as conn:
            return conn.execute(f"SELECT case_id, batch_id, status, {', '.join(columns)} FROM cases "
                                "ORDER BY case_id").fetchall()

    def digest_problems(self) -> list[str]:
        """The campaign's digest against the one in ``campaign.json`` and the one in the catalogue."""
        want = self.campaign.digest()
        info = self._info or _read_json(self.folder / "campaign.json")
        with self._db() as conn:
            row = conn.execute("SELECT value FROM meta WHERE key = 'digest'").fetchone()
        out = []
        if info.get("digest") != want:
            out.append(f"{self.folder / 'campaign.json'}: field 'digest': expected {want[:16]}… (of its campaign), "
                       f"found {str(info.get('digest'))[:16]}…")
        if row is None or row[0] != want:
            out.append(f"{self.db_path}: table 'meta': expected digest {want[:16]}…, found "
                       f"{None if row is None else str(row[0])[:16] + '…'}")
        return out

    # -- the runner's lock ---------------------------------------------------------------------------------
    def runner_alive(self) -> bool:
        """Whether a runner holds this store's lock now."""
        try:
            fd = os.open(self.folder / "runner.lock", os.O_RDONLY)
        except FileNotFoundError:
            return False
        try:
            fcntl.flock(fd, fcntl.LOCK_SH | fcntl.LOCK_NB)
        except BlockingIOError:
            return True
        finally:
            os.close(fd)
        return False

    def status(self) -> dict[str, Any]:
        """Cases and batches by status as ``status`` shows them: ``running`` only while a runner lives; work left
        ``running`` by a runner that died counts as ``pending`` (``stale_running`` batches; a resume reruns it)."""
        cases, batches = self.counts(), self.batches()
        by = {s: sum(b.status == s for b in batches) for s in STATUSES}
        stale = 0
        if by["running"] and not self.runner_alive():
            stale = by["running"]
            by["pending"] += by.pop("running")
            by["running"] = 0
            cases["pending"] += cases["running"]
            cases["running"] = 0
        return {"cases": cases, "batches": by, "stale_running": stale}

    def cases_frame(self) -> Any:
        """The catalogue's cases as a DataFrame."""
        import pandas as pd

        with self._db() as conn:
            return pd.read_sql_query("SELECT * FROM cases ORDER BY case_id", conn)

    def sessions(self) -> list[dict[str, Any]]:
        with self._db() as conn:
            rows = conn.execute("SELECT id, started, executor FROM sessions ORDER BY id").fetchall()
        return [{"id": i, "started": s, "executor": e} for i, s, e in rows]

    def results_frame(self) -> Any:
        """Per-case results of every ``done`` batch joined with the catalogue, ordered by ``case_id``.

        Raises
        ------
        DataError
            A catalogued file is missing or unreadable, or a case appears in more than one file.
        """
        import pandas as pd

        parts = []
        for b in self.batches("done"):
            path = part_path(self.results_dir, b.file, f"{self.db_path}: batch {b.batch_id}: field 'file'")
            part = _read(path)
            if "case_id" not in part.columns:
                raise DataError(f"{path}: expected a 'case_id' column, found columns {list(part.columns)[:8]}")
            parts.append(part)
        if not parts:
            return pd.DataFrame()
        df = pd.concat(parts, ignore_index=True)
        dup = df["case_id"][df["case_id"].duplicated()]
        if len(dup):
            raise DataError(f"results: expected each case once, found cases {sorted(dup.tolist())[:10]} repeated")
        cat = self.cases_frame().drop(columns=["status", "finished", "error"])
        return cat.merge(df, on="case_id", how="inner").sort_values("case_id").reset_index(drop=True)

    def timeseries_frame(self, case_id: int) -> Any:
        """Logged signals of one case (``time`` [s] and SI signal columns), if the campaign kept them."""
        with self._db() as conn:
            row = conn.execute("SELECT b.ts_file FROM cases c JOIN batches b USING (batch_id) WHERE c.case_id = ?",
                               (case_id,)).fetchone()
        if row is None or row[0] is None:
            raise DataError(f"case {case_id}: expected stored time series, found none")
        df = _read(part_path(self.timeseries_dir, row[0], f"{self.db_path}: case {case_id}: field 'ts_file'"))
        if "case_id" not in df.columns:
            raise DataError(f"{self.timeseries_dir / row[0]}: expected a 'case_id' column, found none")
        return df[df["case_id"] == case_id].drop(columns=["case_id"]).reset_index(drop=True)

    def record_missing_checksums(self) -> list[Path]:
        """Record the SHA-256 of every done part that has none (a store written before the checksums existed)
        and reads back whole with its cases (:func:`.integrity.missing_checksums`); returns the parts recorded.
        It holds the runner lock while it writes, so it refuses a store a runner is writing.

        Raises
        ------
        ConfigError
            Another runner holds the store's lock.
        """
        from windcontrol.campaign.integrity import missing_checksums

        with runner_lock(self.folder):
            found = missing_checksums(self)
            with self._tx() as conn:
                for batch_id, field, _, digest in found:
                    conn.execute(f"UPDATE batches SET {field} = ? WHERE batch_id = ? AND {field} IS NULL",
                                 (digest, batch_id))
        for _, _, path, _ in found:
            log.info("campaign: recorded the SHA-256 of %s", path)
        return [path for _, _, path, _ in found]

    def verify(self) -> list[str]:
        """Check the catalogue against the campaign and every catalogued file against its checksum and cases;
        the problems found, one line each (empty: the store is sound). See :mod:`windcontrol.campaign.integrity`.

        Raises
        ------
        DataError
            The catalogue itself is unreadable.
        """
        return store_problems(self)


def _read(path: Path) -> Any:
    import pyarrow as pa
    import pyarrow.parquet as pq

    try:
        return pq.read_table(path).to_pandas()
    except (OSError, pa.ArrowInvalid) as exc:
        raise DataError(f"{path}: expected a readable Parquet file, found: {exc}") from exc


@contextmanager
def runner_lock(folder: str | Path) -> Iterator[None]:
    """Hold ``folder/runner.lock`` exclusively while a runner writes the store (the folder is created; the kernel
    releases the lock when the runner dies, however it dies).

    Raises
    ------
    ConfigError
        The folder cannot be created, or another living runner holds the lock.
    """
    folder = Path(folder)
    try:
        folder.mkdir(parents=True, exist_ok=True)
        fd = os.open(folder / "runner.lock", os.O_RDWR | os.O_CREAT, 0o644)
    except OSError as exc:
        raise ConfigError(f"--out {folder}: expected a folder that can be created and written, found "
                          f"{exc.strerror} ({exc.filename})") from exc
    try:
        try:
            fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
        except BlockingIOError:
            holder = os.pread(fd, 200, 0).decode(errors="replace").strip() or "unknown"
            raise ConfigError(f"--out {folder}: expected a folder no other runner is writing, found one running "
                              f"({holder})") from None
        os.ftruncate(fd, 0)
        os.pwrite(fd, f"{socket.gethostname()}:{os.getpid()}".encode(), 0)
        yield
    finally:
        os.close(fd)


def _read_json(path: Path) -> dict[str, Any]:
    """A JSON object file of the store, or DataError naming it (unreadable, not JSON, not an object)."""
    try:
        obj = json.loads(path.read_text(encoding="utf-8"))
    except OSError as exc:
        raise DataError(f"{path}: expected a readable file, found {exc.strerror}") from exc
    except (UnicodeDecodeError, json.JSONDecodeError) as exc:
        raise DataError(f"{path}: expected a JSON record of the store, found unreadable content ({exc})") from None
    if not isinstance(obj, dict):
        raise DataError(f"{path}: expected a JSON object, found {type(obj).__name__}")
    return obj


def _write_json_atomic(path: Path, obj: Any) -> None:
    tmp = path.with_name(f".{path.name}.tmp-{os.getpid()}")
    with open(tmp, "w", encoding="utf-8") as fh:
        json.dump(obj, fh, indent=1, sort_keys=True, default=str)
        fh.flush()
        os.fsync(fh.fileno())
    os.replace(tmp, path)

