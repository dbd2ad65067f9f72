"""identify_from_file: the JSON-ready summary behind ``windcontrol identify``."""

from __future__ import annotations

import json

import numpy as np
import pandas as pd
import pytest

from windcontrol.errors import ConfigError, DataError
from windcontrol.ident import ARX, N4SID
from windcontrol.identify_cli import identify_from_file, parse_model_spec


@pytest.fixture(scope="module")
def csv_path(tmp_path_factory, helpers):
    d = helpers.novak_open(2, n=4000)
    path = tmp_path_factory.mktemp("ident") / "rec.csv"
    pd.DataFrame({"time": d.time + 3.0, "QE": d.u[:, 0] + 100.0, "omega_g": d.y[:, 0] + 2.0}).to_csv(
        path, index=False)
    return path


def test_armax_summary(csv_path, helpers):
    out = identify_from_file(csv_path, input="QE", output="omega_g", time="time", model="armax:3,3,2,1")
    json.dumps(out)  # JSON-ready
    assert out["model"] == "armax:3,3,2,1" and out["dt"] == pytest.approx(0.05)
    assert len(out["polynomials"]["A"]) == 4 and len(out["polynomials"]["C"]) == 3
    assert all(len(p) == 2 for p in out["poles_continuous"])
    wn0, z0 = helpers.novak_true_mode()
    osc = [m for m in out["modes"] if m["zeta"] < 0.5]
    assert abs(osc[0]["wn_rad_s"] / wn0 - 1) < 0.005 and abs(osc[0]["zeta"] / z0 - 1) < 0.1
    assert out["fit_percent"] > 80 and out["residuals_white"]
    poles = np.array([complex(*p) for p in out["poles_continuous"]])
    assert np.any(np.abs(poles - complex(-0.785, 16.77)) < 0.1)  # Novak's resonance pole pair


def test_delay_poles_kept_out_of_continuous_table(csv_path):
    out = identify_from_file(csv_path, input="QE", output="omega_g", dt=0.05, model="arx:2,4,2")
    json.dumps(out, allow_nan=False)  # no −inf from poles at z = 0
    assert out["delay_poles"] == 3  # B has degree nk + nb − 1 = 5 > na = 2
    assert len(out["poles_continuous"]) == 2


def test_n4sid_summary(csv_path):
    out = identify_from_file(csv_path, input="QE", output="omega_g", dt=0.05, model="n4sid:3")
    assert np.array(out["matrices"]["A"]).shape == (3, 3) and out["order"] == 3
    json.dumps(out)


def test_parse_model_spec():
    m = parse_model_spec("arx:2,3")
    assert isinstance(m, ARX) and (m.na, m.nb, m.nk) == (2, 3, 1)
    assert isinstance(parse_model_spec("n4sid"), N4SID)
    for bad, match in (("armax:3,3", "expected 3 to 4 orders"), ("foo:1", "expected one of"),
                       ("arx:a,b", "integer orders"), ("", "specification")):
        with pytest.raises(ConfigError, match=match):
            parse_model_spec(bad)


def test_bad_input(csv_path, tmp_path):
    with pytest.raises(DataError, match="column 'speed': not found"):
        identify_from_file(csv_path, input="QE", output="speed", dt=0.05)
    with pytest.raises(DataError, match=r"\.csv or \.parquet"):
        identify_from_file(tmp_path / "x.txt", input="QE", output="omega_g", dt=0.05)
    with pytest.raises(ConfigError, match="dt: expected a positive"):
        identify_from_file(csv_path, input="QE", output="omega_g", dt=-1.0)
    df = pd.read_csv(csv_path)
    df.loc[10, "time"] = df.loc[9, "time"] - 1
    df.to_csv(tmp_path / "bad.csv", index=False)
    with pytest.raises(DataError, match="strictly increasing time"):
        identify_from_file(tmp_path / "bad.csv", input="QE", output="omega_g", time="time")
    for msg in (DataError, ConfigError):
        assert issubclass(msg, ValueError)
