"""OpenFAST .lin files of the IEA-15 UMaineSemi (shipped with ROSCO): sizes, names in order, matrices, selection,
azimuth averages and bad files. The expected values come from the file text itself, parsed here independently."""

from __future__ import annotations

import numpy as np
import pytest

from windcontrol.errors import ConfigError, DataError
from windcontrol.io.openfast import azimuth_average, read_linearization


def _raw_table(path, marker: str, n: int) -> list[str]:
    """The description column of an operating-point table (independent of openfast_io: plain text split)."""
    lines = path.read_text().splitlines()
    k = next(i for i, s in enumerate(lines) if s.strip().startswith(marker))
    return [" ".join(s.split()[4:]) for s in lines[k + 3:k + 3 + n]]  # row, value, frame, order, text


def _raw_matrix(path, name: str) -> np.ndarray:
    lines = path.read_text().splitlines()
    k = next(i for i, s in enumerate(lines) if s.startswith(f"{name}:"))
    n = int(lines[k].split()[1])
    return np.loadtxt(lines[k + 1:k + 1 + n], ndmin=2)


def test_umaine_lin_is_106_by_106_with_the_names_in_order(umaine_lin):
    f = umaine_lin / "lin_10.1.lin"
    lin = read_linearization(f)
    assert lin.A.shape == (106, 106) and lin.B.shape == (106, 10) and lin.C.shape == (108, 106)
    assert lin.D.shape == (108, 10)
    raw_states = _raw_table(f, "Order of continuous states:", 106)
    assert [f"{n}, {u}" if u != "-" else n for n, u in zip(lin.state_names, lin.state_units, strict=True)] \
        == raw_states
    raw_inputs = _raw_table(f, "Order of inputs:", 10)
    assert [f"{n}, {u}" for n, u in zip(lin.input_names, lin.input_units, strict=True)] == raw_inputs
    assert lin.output_names[4] == "SrvD GenTq" and lin.output_units[4] == "kN-m"
    # the file prints 4 significant digits: the values are the file's to float rounding
    np.testing.assert_allclose(lin.A, _raw_matrix(f, "A"), rtol=0, atol=0)
    np.testing.assert_allclose(lin.D, _raw_matrix(f, "D"), rtol=0, atol=0)
    # header: 15 m/s, 0.7919 rad/s, 0.0144 rad (float32 in openfast_io: 1e-6 relative)
    assert lin.wind_speed == 15.0
    np.testing.assert_allclose([lin.rotor_speed, lin.azimuth], [0.7919, 0.0144], rtol=1e-6)


def test_select_and_statespace(umaine_lin):
    lin = read_linearization(umaine_lin / "lin_10.1.lin")
    sub = lin.select(states=["Variable speed generator"], inputs=["Generator torque", "collective"],
                     outputs="GenSpeed")
    assert sub.A.shape == (2, 2) and sub.input_names == ("ED Generator torque",
                                                        "ED Extended input: collective blade-pitch command")
    i = [lin.state_names.index(n) for n in sub.state_names]
    np.testing.assert_array_equal(sub.A, lin.A[np.ix_(i, i)])
    ss = sub.to_statespace()
    assert ss.state_names == sub.state_names and ss.dt is None
    with pytest.raises(ConfigError, match="states: expected a name containing 'no such state'"):
        lin.select(states="no such state")


def test_azimuth_average_of_the_12_files(umaine_lin):
    files = sorted(umaine_lin.glob("lin_10.*.lin"))
    assert len(files) == 12
    avg = read_linearization(files)
    mats = [_raw_matrix(f, "B") for f in files]
    np.testing.assert_allclose(avg.B, np.mean(mats, axis=0), rtol=1e-12)  # mean of the same numbers
    assert len(avg.azimuths) == 12 and np.isnan(avg.azimuth)
    with pytest.raises(DataError, match="expected wind speed 15 m/s"):
        azimuth_average([files[0], umaine_lin / "lin_11.1.lin"])


def test_truncated_and_foreign_lin_files_give_one_line(umaine_lin, tmp_path):
    text = (umaine_lin / "lin_10.1.lin").read_text()
    cut = tmp_path / "cut.lin"
    cut.write_text(text[: len(text) // 2])
    with pytest.raises(DataError, match=r"cut\.lin: expected") as e:
        read_linearization(cut)
    assert "\n" not in str(e.value)
    foreign = tmp_path / "foreign.lin"
    foreign.write_text("Some other program\n" * 40)
    with pytest.raises(DataError, match=r"foreign\.lin: expected an OpenFAST \.lin file") as e:
        read_linearization(foreign)
    assert "\n" not in str(e.value)
    with pytest.raises(DataError, match="expected an existing file"):
        read_linearization(tmp_path / "none.lin")
