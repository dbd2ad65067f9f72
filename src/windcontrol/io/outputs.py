"""OpenFAST (and FAST v6-v8) time-series outputs ``.out``/``.outb`` read through ``openfast_io.FAST_output_reader``
into a :class:`~windcontrol.sim.result.SimResult`-shaped object with SI units.

Channels with a windcontrol name are renamed (:data:`GLOSSARY`: ``GenSpeed`` → ``omega_g_hss`` [rad/s],
``RotSpeed`` → ``omega_r``, ``BldPitch1`` → ``pitch`` [rad], ``GenTq`` → ``torque_gen_hss`` [N m], ``GenPwr`` →
``power`` [W], ``Wind1VelX``/``WindVxi`` → ``wind``, ``TwrBsMyt`` → ``tower_base_my``, ``RootMyc1`` (else
``RootMyb1``) → ``blade_root_my``, ``LSShftTq``/``RotTorq`` → ``torque_shaft`` …); every other channel keeps its
OpenFAST name, converted to SI where its unit is one OpenFAST writes (kN, kN-m, kW, deg, rpm, …; others unchanged).
``metadata["openfast_names"]`` maps each signal back to its OpenFAST channel and ``metadata["openfast_units"]``
gives the file's unit.

Notes
-----
FAST v6/v7 ASCII outputs write ``kN·m`` in Latin-1 and may end with a blank line; ``openfast_io`` 5.0 opens text as
UTF-8 (then mistakes such a file for a binary one) and fails on a blank last line. Such a file is re-encoded to UTF-8
without trailing blank lines in a temporary copy, which ``openfast_io``'s ``load_ascii_output`` then reads.
"""

from __future__ import annotations

import math
import struct
import tempfile
from pathlib import Path
from typing import Any

import numpy as np

from windcontrol.errors import DataError
from windcontrol.io._common import existing_file, quiet_call

__all__ = ["GLOSSARY", "read_openfast_output", "to_si_unit"]

# OpenFAST channel -> windcontrol signal (the first entry present wins when several map to one name; the others
# keep their OpenFAST names)
GLOSSARY: dict[str, str] = {
    "GenSpeed": "omega_g_hss", "RotSpeed": "omega_r", "BldPitch1": "pitch", "GenTq": "torque_gen_hss",
    "GenPwr": "power", "Wind1VelX": "wind", "WindVxi": "wind", "TwrBsMyt": "tower_base_my",
    "RootMyc1": "blade_root_my", "RootMyb1": "blade_root_my", "LSShftTq": "torque_shaft", "RotTorq": "torque_shaft",
    "RotPwr": "power_aero", "RotThrust": "thrust", "LSShftFxa": "thrust", "TTDspFA": "tower_x",
    "TipSpdRat": "tsr", "RtTSR": "tsr", "RotCp": "cp", "RtAeroCp": "cp",
}

_DEG = math.pi / 180.0
_RPM = 2.0 * math.pi / 60.0
# file unit (normalised: lower case, "sec" -> "s", "·"/" " -> "-") -> (SI unit, factor)
_UNITS: dict[str, tuple[str, float]] = {
    "s": ("s", 1.0), "m": ("m", 1.0), "m/s": ("m/s", 1.0), "m/s^2": ("m/s^2", 1.0), "rad": ("rad", 1.0),
    "rad/s": ("rad/s", 1.0), "rad/s^2": ("rad/s^2", 1.0), "deg": ("rad", _DEG), "deg/s": ("rad/s", _DEG),
    "deg/s^2": ("rad/s^2", _DEG), "rpm": ("rad/s", _RPM), "kn": ("N", 1e3), "n": ("N", 1.0),
    "kn-m": ("N m", 1e3), "knm": ("N m", 1e3), "n-m": ("N m", 1.0), "nm": ("N m", 1.0), "kw": ("W", 1e3),
    "w": ("W", 1.0), "mw": ("W", 1e6), "-": ("-", 1.0), "": ("-", 1.0), "pa": ("Pa", 1.0), "kpa": ("Pa", 1e3),
}


def to_si_unit(unit: str) -> tuple[str, float]:
    """(SI unit, factor) of an OpenFAST unit string (``"kN-m"`` → ``("N m", 1e3)``); unknown units stay, factor 1."""
    key = unit.strip().strip("()").replace("\u00b7", "-").replace("sec", "s").replace(" ", "-").lower()
    return _UNITS.get(key, (unit.strip().strip("()"), 1.0))


def _check_binary_header(p: Path, where: str) -> None:
    raw = p.read_bytes()[:2]
    if len(raw) < 2:
        raise DataError(f"{where}: expected an OpenFAST binary output, found {len(raw)} bytes (truncated file)")
    (file_id,) = struct.unpack("<h", raw)
    if file_id not in (1, 2, 3, 4):
        raise DataError(f"{where}: expected an OpenFAST binary file format id 1-4, found {file_id} (unknown version "
                        "or not an .outb file)")


def _read_ascii(p: Path, where: str) -> tuple[np.ndarray, dict[str, Any]]:
    from openfast_io.FAST_output_reader import load_ascii_output

    raw = p.read_bytes()
    expected = "an OpenFAST ASCII output (8 header lines, then one row of numbers per time)"
    try:
        text, latin1 = raw.decode("utf-8"), False
    except UnicodeDecodeError:  # Latin-1 header (FAST v6/v7 "kN·m")
        text, latin1 = raw.decode("latin-1"), True
    trailing_blank = text.replace("\r\n", "\n").endswith("\n\n")
    if not (latin1 or trailing_blank):
        return quiet_call(load_ascii_output, str(p), where=where, expected=expected)
    with tempfile.TemporaryDirectory(prefix="windcontrol-out-") as tmp:  # a UTF-8 copy without trailing blanks
        copy = Path(tmp) / p.name
        copy.write_text(text.rstrip() + "\n", encoding="utf-8")
        return quiet_call(load_ascii_output, str(copy), where=where, expected=expected)


def read_openfast_output(path: str | Path) -> Any:
    """Read an OpenFAST ``.out`` (ASCII) or ``.outb`` (binary) output as a ``SimResult``.

    Returns
    -------
    SimResult
        ``time`` [s]; signals in SI (glossary names where one exists, OpenFAST names otherwise); ``units``;
        ``metadata``: source, description, openfast_names, openfast_units.

    Raises
    ------
    DataError
        Missing file, wrong suffix, an unknown binary format id, a truncated or unreadable file (one line).
    """
    from windcontrol.sim.result import SimResult  # the shared result container (no simulation code runs)

    p = existing_file(path, "OpenFAST output", (".out", ".outb"))
    where = f"OpenFAST output {p}"
    if p.suffix.lower() == ".outb":
        from openfast_io.FAST_output_reader import load_binary_output

        _check_binary_header(p, where)
        data, info, _ = quiet_call(load_binary_output, str(p), where=where,
                                   expected="a complete OpenFAST binary output")
    else:
        data, info = _read_ascii(p, where)
    names, units = list(info["attribute_names"]), list(info["attribute_units"])
    data = np.asarray(data, dtype=float)
    if data.ndim != 2 or data.shape[1] != len(names) or data.shape[0] < 2:
        raise DataError(f"{where}: expected {len(names)} columns and at least 2 rows, found shape {data.shape}")
    if len(units) != len(names):
        raise DataError(f"{where}: expected one unit per channel ({len(names)}), found {len(units)}")
    if names[0].lower() != "time":
        raise DataError(f"{where}: expected the first channel 'Time', found {names[0]!r}")
    signals: dict[str, np.ndarray] = {}
    si_units: dict[str, str] = {}
    of_names: dict[str, str] = {}
    of_units: dict[str, str] = {}
    rename: dict[str, str] = {}
    for of_name, wc_name in GLOSSARY.items():  # the first glossary entry present wins (RootMyc1 before RootMyb1)
        if of_name in names and wc_name not in rename.values():
            rename[of_name] = wc_name
    for j in range(1, len(names)):
        si, k = to_si_unit(units[j])
        key = rename.get(names[j], names[j])
        signals[key] = data[:, j] * k
        si_units[key], of_names[key], of_units[key] = si, names[j], units[j]
    meta = {"source": str(p), "description": info.get("description", ""), "openfast_names": of_names,
            "openfast_units": of_units, "duration": float(data[-1, 0] - data[0, 0])}
    return SimResult(data[:, 0] * to_si_unit(units[0])[1], signals, si_units, meta)
