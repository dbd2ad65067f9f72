"""Integrity checks of a campaign result store (``windcontrol campaign status`` and ``report``).

A store is sound when its catalogue agrees with the campaign it holds and every catalogued file is the one that
was written: every case row equals the case the campaign expands to (types included), every status is a known
one, every ``done`` batch names its Parquet parts by paths relative to and inside the store, each part's SHA-256
equals the one recorded when it was written, and each part holds exactly the batch's cases. Each problem is one
line naming the file (or catalogue row) and what was expected and found.
"""

from __future__ import annotations

import hashlib
import math
from pathlib import Path
from typing import TYPE_CHECKING, Any

from windcontrol.errors import DataError

if TYPE_CHECKING:
    from windcontrol.campaign.store import BatchRecord, CampaignStore

__all__ = ["file_sha256", "part_path", "store_problems", "missing_checksums"]

_CASE_COLUMNS = ("turbine", "controller", "variant", "settings", "wind_index", "wind_type", "wind_speed", "seed")


def file_sha256(path: Path) -> str:
    """Hex SHA-256 of a file's bytes."""
    with open(path, "rb") as fh:
        return hashlib.file_digest(fh, "sha256").hexdigest()


def part_path(folder: Path, name: object, what: str) -> Path:
    """The catalogued file ``name`` inside ``folder`` (``results/`` or ``timeseries/`` of the store).

    Raises
    ------
    DataError
        ``name`` is not a plain relative path that stays inside ``folder`` (absolute, ``..``, or a link out).
    """
    if not isinstance(name, str) or not name:
        raise DataError(f"{what}: expected a file name relative to {folder}, found {name!r}")
    p = Path(name)
    if p.is_absolute() or ".." in p.parts:
        raise DataError(f"{what}: expected a file name relative to and inside {folder}, found {name!r}")
    full = folder / p
    if not full.resolve().is_relative_to(folder.resolve()):
        raise DataError(f"{what}: expected a file inside {folder}, found {name!r} leading to {full.resolve()}")
    return full


def _case_problems(store: CampaignStore, rows: list[tuple], batch_sizes: dict[int, int]) -> list[str]:
    from windcontrol.campaign.spec import expand_cases
    from windcontrol.campaign.store import STATUSES

    db = store.db_path
    expected = {c.case_id: c.row() for c in expand_cases(store.campaign)}
    found_ids = {r[0] for r in rows}
    out = []
    if found_ids != set(expected):
        missing, extra = sorted(set(expected) - found_ids), sorted(found_ids - set(expected))
        out.append(f"{db}: table 'cases': expected case ids 0-{len(expected) - 1}, found {len(missing)} missing "
                   f"{missing[:5]} and {len(extra)} unknown {extra[:5]}")
    per_batch: dict[Any, int] = {}
    for case_id, batch_id, status, *values in rows:
        per_batch[batch_id] = per_batch.get(batch_id, 0) + 1
        if status not in STATUSES:
            out.append(f"{db}: case {case_id}: field 'status': expected one of {list(STATUSES)}, found {status!r}")
        exp = expected.get(case_id)
        if exp is None:
            continue
        for col, v in zip(_CASE_COLUMNS, values, strict=True):
            want = exp[col]
            ok = (v is None) if isinstance(want, float) and math.isnan(want) else \
                (type(v) is type(want) and v == want)
            if not ok:
                out.append(f"{db}: case {case_id}: field '{col}': expected {want!r} (from the campaign), found {v!r}")
    for b, n in per_batch.items():
        if batch_sizes.get(b) != n:
            out.append(f"{db}: batch {b!r}: expected a batch of {n} cases in table 'batches', found "
                       f"{batch_sizes.get(b)!r}")
    return out


def _part_problems(store: CampaignStore, b: BatchRecord, case_ids: list[int]) -> list[str]:
    out = []
    for label, name, digest, folder, required in (("file", b.file, b.sha256, store.results_dir, True),
                                                  ("ts_file", b.ts_file, b.ts_sha256, store.timeseries_dir, False)):
        if name is None and not required:
            continue
        where = f"{store.db_path}: batch {b.batch_id}: field '{label}'"
        try:
            path = part_path(folder, name, where)
        except DataError as exc:
            out.append(str(exc))
            continue
        if not path.is_file():
            out.append(f"{path}: expected the Parquet part of batch {b.batch_id}, found no file")
            continue
        content = _content_problems(path, case_ids)  # an unreadable or foreign part: that is the news
        if content:
            out += content
            continue
        actual = file_sha256(path)
        if digest is None:
            out.append(f"{path}: expected a SHA-256 recorded in the catalogue, found none")
        elif actual != digest:
            out.append(f"{path}: expected SHA-256 {digest[:16]}… (as written), found {actual[:16]}… (the file was "
                       "changed after it was written)")
    return out


def _content_problems(path: Path, case_ids: list[int]) -> list[str]:
    from windcontrol.campaign.store import _read

    try:
        df = _read(path)
    except DataError as exc:
        return [str(exc)]
    if "case_id" not in df.columns:
        return [f"{path}: expected a 'case_id' column, found columns {list(df.columns)[:8]}"]
    got = sorted({int(c) for c in df["case_id"].dropna()})
    if got != case_ids or df["case_id"].isna().any():
        return [f"{path}: expected cases {case_ids}, found {got}"]
    return []


def _cases_by_batch(rows: list[tuple]) -> dict[Any, list[int]]:
    """Case ids per batch id, from ``case_rows`` rows (case_id, batch_id, ...)."""
    out: dict[Any, list[int]] = {}
    for case_id, batch_id, *_ in rows:
        out.setdefault(batch_id, []).append(case_id)
    return out


def store_problems(store: CampaignStore) -> list[str]:
    """Every problem of the store (empty: sound). See the module docstring.

    Raises
    ------
    DataError
        The catalogue itself cannot be read (not an SQLite database, tables missing).
    """
    from windcontrol.campaign.store import STATUSES

    out = store.digest_problems()
    batches = store.batches()
    rows = store.case_rows(_CASE_COLUMNS)
    out += _case_problems(store, rows, {b.batch_id: b.n_cases for b in batches})
    cases_of = _cases_by_batch(rows)
    status_of: dict[Any, set[str]] = {}
    for _, batch_id, status, *_ in rows:
        status_of.setdefault(batch_id, set()).add(status)
    for b in batches:
        if b.status not in STATUSES:
            out.append(f"{store.db_path}: batch {b.batch_id}: field 'status': expected one of {list(STATUSES)}, "
                       f"found {b.status!r}")
            continue
        if b.status in ("done", "failed") and status_of.get(b.batch_id, {b.status}) != {b.status}:
            out.append(f"{store.db_path}: batch {b.batch_id}: expected its cases '{b.status}' like the batch, found "
                       f"{sorted(map(str, status_of[b.batch_id]))}")
        if b.status == "done":
            out += _part_problems(store, b, sorted(cases_of.get(b.batch_id, [])))
    return out


def missing_checksums(store: CampaignStore) -> list[tuple[int, str, Path, str]]:
    """The done batches' parts that have no SHA-256 in the catalogue (stores written before the checksums
    existed) and read back whole with exactly their cases: ``(batch_id, field, path, sha256 of the file now)``.

    Parts with any other problem are left out (:func:`store_problems` reports them); recording a checksum only
    trusts a part's present content, it does not vouch for it.
    """
    cases_of = _cases_by_batch(store.case_rows(_CASE_COLUMNS))
    out = []
    for b in store.batches("done"):
        ids = sorted(cases_of.get(b.batch_id, []))
        for field, name, digest, folder in (("sha256", b.file, b.sha256, store.results_dir),
                                            ("ts_sha256", b.ts_file, b.ts_sha256, store.timeseries_dir)):
            if name is None or digest is not None:
                continue
            try:
                path = part_path(folder, name, f"batch {b.batch_id}")
            except DataError:
                continue
            if path.is_file() and not _content_problems(path, ids):
                out.append((b.batch_id, field, path, file_sha256(path)))
    return out
