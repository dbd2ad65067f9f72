import math
import subprocess
import sys

import numpy as np
import pytest
from numpy.testing import assert_allclose

from windcontrol.errors import ConfigError
from windcontrol.models.turbine import list_turbines, load_turbine

NWP_TEXT = None


def _nwp_text() -> str:
    from importlib import resources

    return (resources.files("windcontrol") / "data" / "nwp400.toml").read_text()


def test_shipped_turbines_load():
    assert set(list_turbines()) >= {"nwp400", "small300w", "nrel5mw"}
    for n in list_turbines():
        t = load_turbine(n)
        assert t.radius > 0 and t.cp_max > 0


def test_units_are_converted_to_si(nrel5mw):
    assert_allclose(nrel5mw.operation.rated_rotor_speed, 12.1 * 2 * math.pi / 60, rtol=1e-12)
    assert_allclose(nrel5mw.params.J_g, 534.116 * 97**2, rtol=1e-12)
    assert_allclose(nrel5mw.params.gen_efficiency, 0.944)
    assert_allclose(nrel5mw.params.pitch_rate_max, math.radians(10))


def test_nwp400_variants():
    ident = load_turbine("nwp400")
    apriori = load_turbine("nwp400", variant="a-priori")
    assert ident.variant == "identified"
    assert (ident.params.J_t, ident.params.J_g, ident.params.K_s) == (1.4e5, 6.1e4, 1.2e7)
    assert (apriori.params.J_t, apriori.params.J_g, apriori.params.K_s) == (1.8e5, 2.3e4, 1.5e7)
    with pytest.raises(ConfigError, match=r"variant: expected one of \['a-priori', 'identified'\], found 'x'"):
        load_turbine("nwp400", variant="x")


def test_small300w_inertias():
    t = load_turbine("small300w")
    assert t.params.J_t == 1.81 and t.spec.rig.J_rig == 0.864
    assert 0.21 < t.cp_max < 0.23


def _bad(tmp_path, old, new, count=1):
    text = _nwp_text()
    assert old in text
    p = tmp_path / "bad_turbine.toml"
    p.write_text(text.replace(old, new, count))
    return p


def test_missing_field(tmp_path):
    p = _bad(tmp_path, 'K_s = "1.2e7 N m/rad"\n', "")
    with pytest.raises(ConfigError, match=r"bad_turbine.toml: field 'drivetrain.K_s': expected a value, found none"):
        load_turbine(p)


def test_negative_inertia(tmp_path):
    p = _bad(tmp_path, 'J_t = "1.4e5 kg m^2"', 'J_t = "-1.4e5 kg m^2"')
    with pytest.raises(ConfigError, match=r"field 'drivetrain.J_t': expected a positive value, found '-1.4e5 kg m\^2'"):
        load_turbine(p)


def test_unknown_unit(tmp_path):
    p = _bad(tmp_path, 'radius = "17.5 m"', 'radius = "17.5 furlong"')
    with pytest.raises(ConfigError, match=r"field 'rotor.radius': expected a unit of length among \['cm', 'km', 'm', "
                                          r"'mm'\], found 'furlong'"):
        load_turbine(p)


def test_unknown_field(tmp_path):
    p = _bad(tmp_path, 'B_s = "6.0e4 N m s/rad"', 'B_s = "6.0e4 N m s/rad"\nbogus = 3')
    with pytest.raises(ConfigError, match=r"field 'drivetrain.bogus': expected no such field"):
        load_turbine(p)


def test_bad_table_file_named(tmp_path):
    (tmp_path / "Cp_x.txt").write_text("# Pitch angle vector\n0 1\n# TSR vector\n3 2 1\n# Power coefficient\n"
                                       "1 1\n1 1\n1 1\n")
    text = _nwp_text().replace('model = "heier"', 'model = "table"\nfile = "Cp_x.txt"')
    p = tmp_path / "t.toml"
    p.write_text(text)
    with pytest.raises(ConfigError, match=r"Cp_x.txt: field 'tsr': expected strictly increasing"):
        load_turbine(p)


def test_unknown_name():
    with pytest.raises(ConfigError, match="expected a shipped name among"):
        load_turbine("nosuchturbine")


def test_cli_bad_file_one_line_exit_2(tmp_path):
    p = _bad(tmp_path, 'J_t = "1.4e5 kg m^2"', 'J_t = "-1 kg m^2"')
    r = subprocess.run([sys.executable, "-m", "windcontrol.cli", "turbine", str(p), "--json"],
                       capture_output=True, text=True, timeout=120)
    assert r.returncode == 2
    lines = [ln for ln in r.stderr.splitlines() if ln.strip()]
    assert len(lines) == 1 and "field 'drivetrain.J_t'" in lines[0] and "Traceback" not in r.stderr


def test_plant_names_and_sizes(nrel5mw):
    full = nrel5mw.plant("full")
    assert full.state_names == ("omega_r", "omega_g", "theta_s", "pitch", "pitch_rate", "torque_gen", "tower_x",
                                "tower_v")
    assert full.n_inputs == 2 and full.n_outputs == len(full.output_units)
    dx = full.derivatives(np.array([1.0, 1.0, 0.0, 0.0, 0.0, 3e6, 0.0, 0.0]), np.array([3e6, 0.0]),
                          np.array([10.0]))
    assert np.all(np.isfinite(np.asarray(dx)))
    with pytest.raises(ConfigError, match="expected one of"):
        nrel5mw.plant("three_mass")
