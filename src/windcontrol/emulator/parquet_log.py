"""Chunked Parquet log of the real-time loop: a crash loses at most the last flush interval.

The loop hands each sample (a dict) to :meth:`ParquetLog.append`, which only appends to a list. Every
``flush_every`` seconds the buffered rows go to a writer thread that writes them as one part file
``part-NNNNNN.parquet`` inside the log folder: first to a hidden temporary name, fsynced, then renamed. A part is
therefore either absent or complete — after ``kill -9`` every part reads back, and the log holds everything up to
the last flush. The loop never waits on the disk.
"""

from __future__ import annotations

import io
import logging
import os
import queue
import threading
import time
from pathlib import Path

import pandas as pd

from windcontrol.errors import ConfigError

__all__ = ["ParquetLog", "read_parquet_log", "export_log"]

log = logging.getLogger(__name__)


class ParquetLog:
    """Append rows; a background thread writes one Parquet part per ``flush_every`` seconds [s].

    Parameters
    ----------
    folder : log folder (created; parts ``part-NNNNNN.parquet``; an existing log is appended to)
    columns : column names, in order
    flush_every : flush interval [s] (the most a crash can lose, plus the time to write one part)
    text_columns : columns stored as strings; all others as float64 (one schema for every part)
    """

    def __init__(self, folder: str | Path, columns: tuple[str, ...], flush_every: float = 1.0,
                 text_columns: tuple[str, ...] = ()) -> None:
        if not flush_every > 0:
            raise ConfigError(f"flush_every: expected a positive interval [s], found {flush_every}")
        self.folder = Path(folder)
        try:
            self.folder.mkdir(parents=True, exist_ok=True)
        except OSError as exc:
            raise ConfigError(f"log: expected a folder that can be created, found {self.folder} ({exc.strerror})") \
                from exc
        import pyarrow.parquet  # noqa: F401  (import the engine now, not on the first flush inside the loop)

        self.columns = tuple(columns)
        self.text_columns = frozenset(text_columns)
        self.flush_every = float(flush_every)
        parts = sorted(self.folder.glob("part-*.parquet"))
        self._next = int(parts[-1].stem.split("-")[1]) + 1 if parts else 0
        self._rows: list[list] = []
        self._t_flush = time.monotonic()
        self._queue: queue.Queue = queue.Queue()
        self._thread = threading.Thread(target=self._writer, name="parquet-log", daemon=True)
        self._thread.start()

    def append(self, sample: dict) -> None:
        """Buffer one sample (keys ⊇ ``columns``); hand the buffer to the writer once per flush interval."""
        self._rows.append([sample[c] for c in self.columns])
        now = time.monotonic()
        if now - self._t_flush >= self.flush_every:
            self._t_flush = now
            self._hand_over()

    def _hand_over(self) -> None:
        if self._rows:
            self._queue.put((self._next, self._rows))
            self._next += 1
            self._rows = []

    def _writer(self) -> None:
        while True:
            item = self._queue.get()
            if item is None:
                return
            idx, rows = item
            final = self.folder / f"part-{idx:06d}.parquet"
            tmp = self.folder / f".part-{idx:06d}.parquet.tmp"
            try:
                df = pd.DataFrame(rows, columns=list(self.columns))
                for c in self.columns:
                    df[c] = df[c].astype(str) if c in self.text_columns else pd.to_numeric(df[c]).astype(float)
                df.to_parquet(tmp, index=False)
                with open(tmp, "rb") as f:
                    os.fsync(f.fileno())
                os.replace(tmp, final)
            except (OSError, ValueError, TypeError) as exc:  # the loop must not die for its log; say so loudly
                log.error("parquet log: could not write %s: %s", final, exc)

    def close(self, wait: bool = True) -> None:
        """Flush what is buffered and end the writer; ``wait=False`` returns at once (call :meth:`join` later —
        the real-time loop closes a log this way so that a tick never waits on the disk)."""
        self._hand_over()
        self._queue.put(None)
        if wait:
            self.join()

    def join(self, timeout: float = 10.0) -> None:
        """Wait up to ``timeout`` [s] for the writer thread to finish the parts handed to it."""
        self._thread.join(timeout)


def read_parquet_log(folder: str | Path) -> pd.DataFrame:
    """All complete parts of a log folder, in order (temporary files of an interrupted write are ignored)."""
    parts = sorted(Path(folder).glob("part-*.parquet"))
    if not parts:
        raise ConfigError(f"log: expected part-*.parquet files in {folder}, found none")
    return pd.concat([pd.read_parquet(p) for p in parts], ignore_index=True)


def export_log(folder: str | Path, fmt: str = "csv") -> bytes:
    """The complete parts of a log folder as one file's bytes: ``fmt`` 'csv' (header + rows, SI units) or
    'parquet' (one table). A log still being written gives what was flushed so far."""
    if fmt not in ("csv", "parquet"):
        raise ConfigError(f"format: expected 'csv' or 'parquet', found {fmt!r}")
    df = read_parquet_log(folder)
    if fmt == "csv":
        return df.to_csv(index=False).encode()
    buf = io.BytesIO()
    df.to_parquet(buf, index=False)
    return buf.getvalue()
