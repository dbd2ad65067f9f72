"""ROSCO ``DISCON.IN`` values (``value(s)  ! Name - description`` lines). ``openfast_io`` reads this file only through
ROSCO's toolbox (not a windcontrol dependency), so the few lines are read here."""

from __future__ import annotations

from pathlib import Path

from windcontrol.errors import DataError

__all__ = ["read_discon_in"]


def _value(tokens: list[str]) -> float | str | list[float]:
    if len(tokens) == 1 and tokens[0].startswith('"'):
        return tokens[0].strip('"')
    try:
        nums = [float(t) for t in tokens]
    except ValueError:
        return " ".join(tokens).strip('"')
    return nums[0] if len(nums) == 1 else nums


def read_discon_in(path: str | Path) -> dict[str, float | str | list[float]]:
    """``{name: value}`` of a ROSCO DISCON.IN (numbers as float, lists for several values, strings unquoted).

    Raises
    ------
    DataError
        The file is missing or has no ``value ! Name`` line.
    """
    p = Path(path)
    if not p.is_file():
        raise DataError(f"DISCON.IN {p}: expected an existing file, found none")
    out: dict[str, float | str | list[float]] = {}
    for line in p.read_text(errors="replace").splitlines():
        head, sep, tail = line.partition("!")
        if not sep or not head.strip() or not tail.split():
            continue
        if '"' in head:
            tokens = ['"' + head.split('"')[1] + '"']
        else:
            tokens = head.split()
        out[tail.split()[0]] = _value(tokens)
    if not out:
        raise DataError(f"DISCON.IN {p}: expected 'value ! Name' lines, found none")
    return out
