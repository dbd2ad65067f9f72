"""Turbines from the real OpenFAST decks shipped with ROSCO: every deck loads or is refused with a named field,
the shipped iea15mw matches its deck, and the NREL-5MW deck reproduces the shipped nrel5mw (which came from ROSCO's
toolbox reading the same deck)."""

from __future__ import annotations

import math
import re

import numpy as np
import pytest

from windcontrol.errors import ConfigError, WindControlError
from windcontrol.io.openfast import load_openfast_turbine, openfast_turbine_toml
from windcontrol.models.turbine import load_turbine

# expected outcome per deck: None = loads; otherwise a regex of the refusal (the field and reason it names)
_DECKS = {
    "NREL-5MW/NREL-5MW.fst": None,
    "IEA-15-240-RWT/IEA-15-240-RWT-Monopile/IEA-15-240-RWT-Monopile.fst": None,
    "IEA-15-240-RWT/IEA-15-240-RWT-OLAF/IEA-15-240-RWT_OLAF.fst": None,
    "BAR_10/BAR_10.fst": None,  # BeamDyn blades, but an ElastoDyn blade file too (noted)
    "IEA-15-240-RWT/IEA-15-240-RWT-UMaineSemi/IEA-15-240-RWT-UMaineSemi.fst": r"field 'CompMooring'.*floating",
    "MHK_RM1/MHK_RM1_Floating.fst": r"field 'MHK'.*marine hydrokinetic",
    "IEA-15-240-RWT/IEA-15-240-RWT-Monopile_wDTUcontroller/IEA-15-240-RWT-Monopile_wDTUcontroller.fst":
        r"field 'DLL_InFile'.*expected a ROSCO DISCON\.IN",
    "NREL_2p8_127/NREL-2p8-127.fst": r"Cp_Ct_Cq\.txt: field 'tsr': expected a uniformly spaced grid",
    "5MW_Land_Simulink/5MW_Land_Simulink.fst": r"expected an OpenFAST main input file of the format openfast_io",
}


def _field(path, name: str) -> float:
    """A 'value  Name' line of an OpenFAST/ROSCO input file, read with a regex (independent of openfast_io)."""
    m = re.search(rf"^\s*(\S+)\s+!?\s*{re.escape(name)}\b", path.read_text(), flags=re.M)
    assert m, f"{name} in {path.name}"
    return float(m.group(1))


def test_every_rosco_deck_loads_or_is_refused_with_a_named_field(test_cases):
    assert len(list(test_cases.rglob("*.fst"))) == len(_DECKS)
    for rel, refusal in _DECKS.items():
        if refusal is None:
            t = load_openfast_turbine(test_cases / rel)
            assert t.provenance["rotor.radius"].endswith(": TipRad") and t.radius > 0, rel
        else:
            with pytest.raises(WindControlError, match=refusal) as e:
                load_openfast_turbine(test_cases / rel)
            assert "\n" not in str(e.value)
    bar = load_openfast_turbine(test_cases / "BAR_10/BAR_10.fst")
    assert any("BeamDyn" in a for a in bar.assumed)
    semi = load_openfast_turbine(test_cases / "IEA-15-240-RWT/IEA-15-240-RWT-UMaineSemi/IEA-15-240-RWT-UMaineSemi.fst",
                                 allow_floating=True)
    assert any("floating deck" in a for a in semi.assumed)


def test_iea15mw_matches_its_deck(test_cases):
    t = load_turbine("iea15mw")
    d = test_cases / "IEA-15-240-RWT" / "IEA-15-240-RWT-Monopile"
    ed, dis = d / "IEA-15-240-RWT-Monopile_ElastoDyn.dat", d / "IEA-15-240-RWT-Monopile_DISCON.IN"
    # deck values copied unchanged: equal to the printed digits
    assert t.radius == _field(ed, "TipRad") and t.gearbox_ratio == _field(ed, "GBRatio") == 1.0
    assert t.params.J_g == _field(ed, "GenIner") and t.params.K_s == _field(ed, "DTTorSpr")
    assert t.params.B_s == _field(ed, "DTTorDmp")
    assert t.operation.rated_power == _field(dis, "VS_RtPwr")
    assert t.operation.rated_rotor_speed == _field(dis, "PC_RefSpd")
    assert t.params.gen_efficiency == pytest.approx(_field(d / "IEA-15-240-RWT-Monopile_ServoDyn.dat", "GenEff") / 100)
    # 150 m hub height of the IEA-15 report from TowerHt + Twr2Shft + OverHang sin(tilt); 1 mm (the deck's digits)
    assert t.hub_height == pytest.approx(150.0, abs=1e-3)
    # rotor inertia: within 1 % of the blade mass 68.5 t x (2/3 radius)^2-type estimate is too loose; instead the
    # shipped file equals a fresh import of the same deck exactly (same code path, deterministic)
    fresh = load_openfast_turbine(d / "IEA-15-240-RWT-Monopile.fst")
    assert fresh.params.J_t == t.params.J_t and fresh.spec.tower == t.spec.tower
    assert "Apache License" in (t.source.parent / "iea15mw.toml").read_text()
    assert "Apache License" in (t.source.parent / "Cp_Ct_Cq.IEA15MW.txt").read_text()


def test_nrel5mw_deck_round_trip_equals_the_shipped_turbine(test_cases, tmp_path):
    out = tmp_path / "nrel5mw_import.toml"
    out.write_text(openfast_turbine_toml(test_cases / "NREL-5MW/NREL-5MW.fst", name="imported", relative_to=tmp_path))
    assert "# NRELOffshrBsline5MW_Onshore_ElastoDyn.dat: DTTorSpr" in out.read_text()  # provenance comments
    new, ref = load_turbine(out), load_turbine("nrel5mw")
    a, b = new.spec.model_dump(), ref.spec.model_dump()
    # fields that differ for a stated reason (asserted to differ, so a change is noticed):
    differ = {
        # shipped file: modal mass chosen so the mode sits at the NREL report's 0.324 Hz (full-system value);
        # the deck's fixed-base ElastoDyn tower mode is 0.341 Hz with a 4.04e5 kg modal mass
        ("tower", "mass"), ("tower", "frequency"),
        # shipped: 6.9 rpm (NREL report's cut-in speed); ROSCO's DISCON.IN VS_MinOMSpd is 3.41 rpm (LSS)
        ("operation", "min_rotor_speed"),
    }
    checked = 0
    for sec in ("rotor", "drivetrain", "generator", "pitch", "tower", "operation"):
        for k, v in b[sec].items():
            if v is None or isinstance(v, str) or a[sec][k] is None:
                continue
            if (sec, k) in differ:
                assert not math.isclose(a[sec][k], v, rel_tol=5e-3), (sec, k)
                continue
            # 0.5 % (the criterion); J_t is 38677040.61 in both (ElastoDyn's element sum), wind_rated
            # 11.417 (derived) vs 11.4 m/s (report) is the largest difference, 0.15 %
            assert a[sec][k] == pytest.approx(v, rel=5e-3, abs=1e-12), (sec, k)
            checked += 1
    assert checked >= 20
    assert new.params.J_t == pytest.approx(38677040.613, rel=1e-9)
    np.testing.assert_allclose(new.cp_opt, ref.cp_opt, rtol=1e-9)  # the same ROSCO table


def test_missing_referenced_file_names_file_and_field(test_cases, tmp_path):
    src = test_cases / "NREL-5MW"
    for f in src.iterdir():
        if f.is_file() and f.name != "NRELOffshrBsline5MW_Onshore_ElastoDyn_Tower.dat":
            (tmp_path / f.name).symlink_to(f)
    with pytest.raises(ConfigError, match=r"NRELOffshrBsline5MW_Onshore_ElastoDyn\.dat: field 'TwrFile': expected an "
                                          r"existing referenced file, found none at .*_Tower\.dat"):
        load_openfast_turbine(tmp_path / "NREL-5MW.fst")
    with pytest.raises(ConfigError, match="fst_path: expected an existing OpenFAST .fst file"):
        load_openfast_turbine(tmp_path / "none.fst")
