"""The computations behind the OpenFAST options of the CLI (``turbine import``, ``turbine PATH.fst``,
``identify --from-openfast``, ``simulate --wind file:*.bts``); the CLI only wires and formats."""

from __future__ import annotations

import tempfile
from pathlib import Path
from typing import Any

from windcontrol.errors import ConfigError

__all__ = ["import_turbine", "deck_summary", "identify_from_openfast", "is_deck"]


def is_deck(name_or_path: str) -> bool:
    """Whether a ``turbine`` argument names an OpenFAST deck (``.fst``)."""
    return Path(name_or_path).suffix.lower() == ".fst"


def import_turbine(fst: str | Path, out: str | Path | None, cp: str | Path | None = None,
                   discon: str | Path | None = None, allow_floating: bool = False) -> Path:
    """Write the windcontrol turbine file of a deck to ``out`` (checked by loading it back) and return its path."""
    from windcontrol.io.openfast import openfast_turbine_toml
    from windcontrol.models.turbine import load_turbine

    if out is None:
        raise ConfigError("--out: expected the NAME.toml to write, found none")
    out = Path(out)
    if out.suffix != ".toml":
        raise ConfigError(f"--out: expected a .toml file name, found {str(out)!r}")
    if not out.parent.is_dir():
        raise ConfigError(f"--out: expected an existing folder, found none at {out.parent}")
    text = openfast_turbine_toml(fst, name=out.stem, cp_table=cp, discon=discon, allow_floating=allow_floating,
                                 relative_to=out.parent)
    tmp = out.with_suffix(".toml.part")
    tmp.write_text(text)
    load_turbine(tmp.rename(out))  # validated as a windcontrol turbine file; the write is atomic
    return out


def deck_summary(fst: str | Path, cp: str | Path | None = None, discon: str | Path | None = None,
                 allow_floating: bool = False) -> dict[str, Any]:
    """:func:`~windcontrol.linear.summary.turbine_summary` of a deck plus its ``provenance``."""
    from windcontrol.io.openfast import load_openfast_turbine
    from windcontrol.linear.summary import turbine_summary

    t = load_openfast_turbine(fst, cp_table=cp, discon=discon, allow_floating=allow_floating)
    return {**turbine_summary(t), "provenance": dict(t.provenance)}


def identify_from_openfast(path: str | Path, input: str, output: str, model: str, closed_loop: bool,
                           report: Path | None) -> dict:
    """``windcontrol identify`` on an OpenFAST ``.out``/``.outb``: ``input``/``output`` are OpenFAST channel names
    (``GenTq``, ``GenSpeed``) or windcontrol glossary names, in SI after reading."""
    from windcontrol.identify_cli import identify_from_file
    from windcontrol.io.openfast import read_openfast_output

    res = read_openfast_output(path)
    back = {v: k for k, v in res.metadata["openfast_names"].items()}
    cols = {}
    for opt, name in (("--input", input), ("--output", output)):
        key = name if name in res.signals else back.get(name)
        if key is None:
            raise ConfigError(f"{opt}: expected a channel of {Path(path).name}, found {name!r} (e.g. "
                              f"{[res.metadata['openfast_names'][k] for k in res.names[:6]]})")
        cols[name] = res[key]
    import pandas as pd

    with tempfile.TemporaryDirectory(prefix="windcontrol-ident-") as tmp:
        f = Path(tmp) / (Path(path).stem + ".parquet")
        pd.DataFrame({"time": res.time, **cols}).to_parquet(f)
        out = identify_from_file(f, input, output, time="time", model=model, closed_loop=closed_loop, report=report)
    out["source"] = str(path)
    out["units"] = {input: res.units[input if input in res.signals else back[input]],
                    output: res.units[output if output in res.signals else back[output]]}
    return out
