"""Shared plumbing of the OpenFAST readers: calling ``openfast_io`` quietly and turning its errors into one line."""

from __future__ import annotations

import contextlib
import io as _io
import logging
from collections.abc import Callable
from pathlib import Path
from typing import Any

from windcontrol.errors import DataError

__all__ = ["quiet_call", "existing_file"]

_log = logging.getLogger("windcontrol.io")


def existing_file(path: str | Path, what: str, suffixes: tuple[str, ...] | None = None) -> Path:
    """``path`` as a Path after checking that it is a file (with one of ``suffixes``), else ``DataError``."""
    p = Path(path)
    if not p.is_file():
        raise DataError(f"{what} {p}: expected an existing file, found none")
    if suffixes is not None and p.suffix.lower() not in suffixes:
        raise DataError(f"{what} {p}: expected suffix {' or '.join(suffixes)}, found {p.suffix!r}")
    return p


def quiet_call(fn: Callable[..., Any], *args: Any, where: str, expected: str) -> Any:
    """Call an ``openfast_io`` reader with its prints captured (logged at DEBUG: the library never prints) and any
    failure re-raised as one ``DataError`` line naming the file and what was expected."""
    buf = _io.StringIO()
    try:
        with contextlib.redirect_stdout(buf):
            out = fn(*args)
    except Exception as exc:  # openfast_io raises bare Exception, struct.error, ValueError, IndexError …
        msg = " ".join(str(exc).split()) or type(exc).__name__
        raise DataError(f"{where}: expected {expected}, found an unreadable file ({type(exc).__name__}: "
                        f"{msg[:200]})") from exc
    finally:
        text = buf.getvalue().strip()
        if text:
            _log.debug("openfast_io (%s): %s", where, text)
    return out
