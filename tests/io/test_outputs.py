"""OpenFAST outputs shipped with pCrunch (real FAST v6 / OpenFAST runs of the NREL 5-MW and the AOC 15/50): every
``.out``/``.outb`` reads with the channel names, units and values of ``openfast_io``'s own reader, in SI."""

from __future__ import annotations

import math

import numpy as np
import pytest
from openfast_io.FAST_output_reader import FASTOutputFile

from windcontrol.errors import DataError
from windcontrol.io.openfast import read_openfast_output

# independent table of the conversions the reader must apply (unit as written in the files -> SI factor)
_FACTOR = {"kN-m": 1e3, "kN·m": 1e3, "kN": 1e3, "kW": 1e3, "deg": math.pi / 180, "deg/s": math.pi / 180,
           "deg/s^2": math.pi / 180, "rpm": math.pi / 30, "deg/sec": math.pi / 180}


def _all_outputs(pcrunch_data):
    files = sorted(pcrunch_data.rglob("*.out")) + sorted(pcrunch_data.rglob("*.outb"))
    assert len(files) == 14  # 4 .out + 10 .outb in pcrunch 2.1.5
    return files


def _reference(path):
    """openfast_io's FASTOutputFile; for the FAST v6 files it cannot read, numpy's loadtxt of the same text — both
    independent of windcontrol's code. (FASTOutputFile takes a UTF-8 decode error of the Latin-1 'kN·m' header for
    a binary file and spends ~100 s before a MemoryError, so it is not called on those.)"""
    raw = path.read_bytes()
    try:
        if path.suffix == ".out":
            raw.decode("utf-8")
    except UnicodeDecodeError:
        lines = raw.decode("latin-1").splitlines()
        names = lines[6].split()
        units = [u.strip("()") for u in lines[7].split()]
        return np.loadtxt([s for s in lines[8:] if s.strip()], ndmin=2), names, units
    f = FASTOutputFile(str(path))
    return f.data, f.info["attribute_names"], f.info["attribute_units"]


def test_every_pcrunch_output_matches_openfast_io(pcrunch_data):
    v6_files = 0
    for path in _all_outputs(pcrunch_data):
        data, names, units = _reference(path)
        res = read_openfast_output(path)
        assert [res.metadata["openfast_names"][k] for k in res.names] == names[1:], path.name
        assert [res.metadata["openfast_units"][k] for k in res.names] == units[1:], path.name
        np.testing.assert_array_equal(res.time, data[:, 0])
        for j, key in enumerate(res.names, start=1):
            k = _FACTOR.get(units[j].replace("sec", "s"), 1.0)
            # identical numbers times an exact unit factor: float rounding only (1e-12 relative)
            np.testing.assert_allclose(res[key], data[:, j] * k, rtol=1e-12, atol=0, err_msg=f"{path.name} {key}")
        v6_files += "FAST (v6" in path.read_bytes()[:200].decode("latin-1")
    assert v6_files == 3  # the DLC 2.3 files are FAST v6.10a outputs (the Latin-1 path is exercised)


def test_glossary_names_and_si_units(pcrunch_data):
    res = read_openfast_output(pcrunch_data / "DLC1p1" / "DLC1.1_0_NREL5MW_OC3_spar_0.outb")
    ref = FASTOutputFile(str(pcrunch_data / "DLC1p1" / "DLC1.1_0_NREL5MW_OC3_spar_0.outb"))
    col = {n: ref.data[:, i] for i, n in enumerate(ref.info["attribute_names"])}
    assert res.units["omega_g_hss"] == "rad/s" and res.units["torque_gen_hss"] == "N m"
    np.testing.assert_allclose(res["omega_g_hss"], col["GenSpeed"] * 2 * math.pi / 60, rtol=1e-12)
    np.testing.assert_allclose(res["pitch"], np.radians(col["BldPitch1"]), rtol=1e-12)
    np.testing.assert_allclose(res["power"], col["GenPwr"] * 1e3, rtol=1e-12)
    np.testing.assert_allclose(res["tower_base_my"], col["TwrBsMyt"] * 1e3, rtol=1e-12)
    np.testing.assert_allclose(res["blade_root_my"], col["RootMyc1"] * 1e3, rtol=1e-12)
    assert "RootMyb1" in res.names and "BldPitch2" in res.names  # the others keep their OpenFAST names
    assert res.metadata["openfast_names"]["wind"] == "Wind1VelX"


def test_truncated_and_unknown_outb_give_one_line(pcrunch_data, tmp_path):
    raw = (pcrunch_data / "Test1.outb").read_bytes()
    cut = tmp_path / "cut.outb"
    cut.write_bytes(raw[: len(raw) // 3])
    with pytest.raises(DataError, match=r"cut\.outb: expected a complete OpenFAST binary output") as e:
        read_openfast_output(cut)
    assert "\n" not in str(e.value)
    unknown = tmp_path / "v9.outb"
    unknown.write_bytes(b"\x09\x00" + raw[2:])
    with pytest.raises(DataError, match="expected an OpenFAST binary file format id 1-4, found 9"):
        read_openfast_output(unknown)
    bad = tmp_path / "x.csv"
    bad.write_text("a,b\n")
    with pytest.raises(DataError, match=r"expected suffix \.out or \.outb"):
        read_openfast_output(bad)
